"""``tubeplan benchmark``: measured speed and tube figures, printed as medians and tables."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from tubeplan.commands.base import (
    CommandError,
    add_maze_arguments,
    maze_shapes,
    single_threaded_torch,
)
from tubeplan.files import MODELS_DIR, atomic_write_json


def cmd_benchmark(args: argparse.Namespace) -> int:
    from tubeplan.certify.models.model_file import load_model
    from tubeplan.evaluate import benchmarks
    from tubeplan.evaluate.plan_run import DEFAULT_MODEL

    model_paths = [Path(m) for m in (args.model or [str(MODELS_DIR / DEFAULT_MODEL)])]
    if args.what == "plan" and args.family:
        return _benchmark_plan_family(args, model_paths)
    models = {str(path): load_model(path) for path in model_paths}
    if args.what == "controller":
        repeats = args.repeats if args.repeats is not None else 2000
        result = benchmarks.controller_cost(models, repeats=repeats)
        print(
            f"controller cost per call, one state per call along a tracking run, {result['calls']} calls, "
            "the controllers taking turns in blocks:"
        )
        names = [k for k in result if k != "calls"]
        base = result[names[0]]["median_s"]
        for name in names:
            r = result[name]
            if "unavailable" in r:  # e.g. the onnx row without onnxruntime
                print(f"  {name:<45} {r['unavailable']}")
                continue
            print(
                f"  {name:<45} median {r['median_s'] * 1e6:10.1f} us   p10 {r['p10_s'] * 1e6:10.1f}   "
                f"p90 {r['p90_s'] * 1e6:10.1f}   x{r['median_s'] / base:.1f} of the first"
                + (f", x{r['numpy_ratio']:.2f} of its numpy" if "numpy_ratio" in r else "")
            )
        return 0
    if args.what == "tubes":
        _print_tube_table(models)
        return 0
    if args.what == "envelope":
        from tubeplan.evaluate.envelope import envelope_row, envelope_table

        envelope_rows = [envelope_row(path, model) for path, model in models.items()]
        first = next(iter(models.values())).system
        states = tuple(first.state_names[i] for i in first.dynamics_states)
        if args.json:
            print(json.dumps([row.to_data() for row in envelope_rows], indent=2))
        else:
            print(
                "tube gains per unit sigma (budget 0 where certified), consistent sigma and the nominal's "
                "envelope inside X_cert (from each model's recorded verification):"
            )
            print(envelope_table(envelope_rows, states))
        return 0
    model_path = model_paths[0]
    model = models[str(model_path)]
    args.repeats = args.repeats if args.repeats is not None else 5
    paths = [Path(p) for p in args.scenarios] or sorted(Path("scenarios").glob("*.yaml"))
    rows = benchmarks.planning_time(paths, model, model_path, repeats=args.repeats)
    print(f"scenario file to solved trajectory, {args.repeats} runs each ({model_path}):")
    print(
        f"  {'scenario':<20} {'status':<14} {'median':>8} {'min':>8} {'max':>8} {'OMPL':>8} {'Ipopt':>8} {'check':>8}"
    )
    for row in rows:
        if "median_s" not in row:
            print(f"  {row['scenario']:<20} {row['status']:<14} {row['reason']}")
            continue
        print(
            f"  {row['scenario']:<20} {row['status']:<14} {row['median_s']:8.3f} {row['min_s']:8.3f} "
            f"{row['max_s']:8.3f} {row['seed_median_s']:8.3f} {row['solve_median_s']:8.3f} "
            f"{row['check_median_s']:8.3f}"
        )
    return 0


def _benchmark_plan_family(args: argparse.Namespace, model_paths: list[Path]) -> int:
    """`benchmark plan --family F`: generated scenarios planned in worker processes; prints the
    solved fraction among the connected ones, the planning times and the failures by status."""
    from tubeplan.evaluate.benchmarks import plan_family

    if args.scenarios:
        raise CommandError("benchmark plan --family generates its scenarios: give no scenario files with it")
    if args.count is None or args.count < 1:
        raise CommandError("benchmark plan --family needs --count N (N >= 1)")
    if args.jobs < 1:
        raise CommandError(f"--jobs must be at least 1, got {args.jobs}")
    if args.closed_loop_runs < 0:
        raise CommandError(f"--closed-loop-runs must be at least 0, got {args.closed_loop_runs}")
    if not args.trust_unverified:
        single_threaded_torch()  # the claim check runs here once, before the workers start
    results = []
    for model_path in model_paths:
        if not model_path.exists():
            raise CommandError(f"{model_path}: model file not found")
        result = plan_family(
            args.family,
            args.count,
            args.sigma,
            model_path,
            jobs=args.jobs,
            seed=args.seed,
            closed_loop_runs=args.closed_loop_runs,
            trust_unverified=args.trust_unverified,
            low=args.low,
            high=args.high,
            maze=maze_shapes(args),
            planner=_planner_options(args.planner),
        )
        results.append(result)
        summary = result["summary"]

        def seconds(value) -> str:
            return "-" if value is None else f"{value:.3f}"

        fraction = "-" if summary["solved_fraction"] is None else f"{summary['solved_fraction']:.0%}"
        print(
            f"{args.family} x {args.count} at sigma {args.sigma:g}, {model_path} (--jobs {args.jobs}"
            + (", claim not re-checked: --trust-unverified" if args.trust_unverified else "")
            + "):"
        )
        print(
            f"  connected (inflated free space joins start and goal with room for the tube): "
            f"{summary['connected']}/{summary['scenarios']}; solved {summary['solved']}/{summary['connected']} "
            f"({fraction})"
        )
        print(
            f"  planning (scenario to checked trajectory, solved): median {seconds(summary['planning_median_s'])} s, "
            f"p90 {seconds(summary['planning_p90_s'])} s (CPU: median {seconds(summary['planning_cpu_median_s'])} s, "
            f"p90 {seconds(summary['planning_cpu_p90_s'])} s)"
        )
        print(
            f"  failures: {summary['failures']}, median {seconds(summary['failure_median_s'])} s, max "
            f"{seconds(summary['failure_max_s'])} s (CPU max {seconds(summary['failure_cpu_max_s'])} s)"
        )
        for status, entry in sorted(summary["failures_by_status"].items()):
            print(f"  {status}: {entry['count']} ({entry['connected']} connected)")
            for reason in entry["reasons"]:
                print(f"    {reason}")
        if summary["by_duration"]:
            print("  planning time against the route's final time (solved plans):")
            header = ("final time s", "plans", "median s", "max s", "s per route s", "knots")
            print("    " + " ".join(f"{name:>{width}}" for name, width in zip(header, (14, 6, 9, 7, 14, 6))))
            for entry in summary["by_duration"]:
                upper = entry["final_time_to"]
                span = f"{entry['final_time_from']:g}" + ("+" if upper is None else f"-{upper:g}")
                print(
                    f"    {span:>14} {entry['plans']:>6} {entry['planning_median_s']:>9.3f} "
                    f"{entry['planning_max_s']:>7.3f} {entry['planning_per_route_second_median']:>14.4f} "
                    f"{entry['knots_median']:>6.0f}"
                )
        loop = summary["closed_loop"]
        if loop["plans"]:
            print(
                f"  closed loop: {loop['plans']} solved plans, {loop['runs']} runs: tube exits {loop['tube_exits']}, "
                f"collisions {loop['collisions']}, domain exits {loop['domain_exits']}"
            )
        else:
            print("  closed loop: not flown (--closed-loop-runs 0)")
    if args.out:
        atomic_write_json(Path(args.out), results[0] if len(results) == 1 else results)
        print(f"  wrote {args.out}")
    return 0


def _planner_options(pairs: list[str]) -> dict:
    """``KEY=VALUE`` settings (values read as YAML), checked against the planner's schema."""
    import yaml
    from pydantic import ValidationError

    from tubeplan.scenario import PlannerOptions

    options = {}
    for pair in pairs:
        key, equals, value = pair.partition("=")
        if not equals or not key:
            raise CommandError(f"--planner {pair!r}: expected KEY=VALUE")
        options[key.strip()] = yaml.safe_load(value)
    try:
        PlannerOptions.model_validate(options)
    except ValidationError as error:
        first = error.errors()[0]
        raise CommandError(f"--planner: field '{'.'.join(map(str, first['loc']))}': {first['msg']}") from None
    return options


def _print_tube_table(models: dict) -> None:
    """The verified tubes recorded in each model file, side by side (radius at the model's sigma)."""
    names: list[str] = []
    for model in models.values():
        names += [name for name in model.tubes if name not in names]
    print("verified tube radii recorded in the model files (tubeplan verify MODEL re-checks them):")
    header = f"  {'model':<45} {'method':<7} {'lambda':>6} {'budget':>6}  {'Q not ND':>8}"
    print(header + "".join(f" {name:>9}" for name in names))
    for path, model in models.items():
        record = model.metadata
        verification = record.verification
        budget = float("nan") if record.tube_budget is None else record.tube_budget
        q_share = (
            float("nan")
            if verification is None or verification.q_not_negative_fraction is None
            else verification.q_not_negative_fraction
        )
        row = f"  {path:<45} {record.method:<7} {model.lam:>6.3g} {budget:>6.3g}  {q_share:>8.2%}"
        for name in names:
            tube = record.tubes.get(name)
            row += f" {tube.alpha * model.sigma:>9.4g}" if tube else f" {'-':>9}"
        print(row)
        ccm = None if verification is None else verification.ccm
        if ccm is not None and ccm.tubes:
            own = ccm.tubes.get(budget) or next(iter(ccm.tubes.values()))
            print(f"  {'':<45} its own CCM tube for all states: {own.tube_all_states:.4g}")


def register(commands: argparse._SubParsersAction) -> None:
    bench = commands.add_parser("benchmark", help="print measured speed figures (medians)")
    bench.add_argument(
        "what",
        choices=["controller", "plan", "tubes", "envelope"],
        help="envelope: tube gains, consistent sigma and the nominal's room inside X_cert",
    )
    bench.add_argument("scenarios", nargs="*", help="scenario files for `plan` (default: scenarios/*.yaml)")
    bench.add_argument(
        "--model",
        action="append",
        help="model file (repeat to compare controllers side by side; default: the shipped NN-RCCM-P model)",
    )
    bench.add_argument(
        "--repeats", type=int, help="calls (controller, default 2000) or runs per scenario (plan, default 5)"
    )
    bench.add_argument("--json", action="store_true", help="envelope: print the rows as JSON")
    bench.add_argument(
        "--family",
        choices=["forest", "gap", "corridor", "slalom", "window", "maze"],
        help="plan: generated scenarios of this family instead of files (see --count, --sigma)",
    )
    bench.add_argument("--count", type=int, help="plan --family: number of scenarios")
    bench.add_argument("--sigma", type=float, default=1.0, help="plan --family: disturbance bound (default 1)")
    bench.add_argument("--seed", type=int, default=0, help="plan --family: generator seed (default 0)")
    bench.add_argument("--low", type=float, help="plan --family: lowest difficulty (as `scenarios generate`)")
    bench.add_argument("--high", type=float, help="plan --family: highest difficulty")
    bench.add_argument("--jobs", type=int, default=1, help="plan --family: worker processes (default 1)")
    bench.add_argument(
        "--closed-loop-runs",
        type=int,
        default=1,
        help="plan --family: closed-loop runs per disturbance kind of each solved plan (0 skips)",
    )
    add_maze_arguments(bench, "plan --family maze: ")
    bench.add_argument(
        "--planner",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="plan --family: a planner setting for every scenario (YAML value; repeat for several)",
    )
    bench.add_argument("--out", help="plan --family: write the rows and the summary here (JSON)")
    bench.add_argument(
        "--trust-unverified", action="store_true", help="plan --family: skip the re-check of the model's tube claim"
    )
    bench.set_defaults(handler=cmd_benchmark)

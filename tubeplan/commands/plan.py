"""The planning commands: ``plan``, ``render``, ``batch``, ``scenarios generate``, ``scenarios import``."""

from __future__ import annotations

import argparse
from pathlib import Path

from tubeplan.commands.base import (
    CommandError,
    add_maze_arguments,
    maze_shapes,
    single_threaded_torch,
)
from tubeplan.files import MODELS_DIR, atomic_write_json
from tubeplan.records import ClosedLoopKind, PlanRecord


def cmd_plan(args: argparse.Namespace) -> int:
    from tubeplan.certify.models.model_file import load_model
    from tubeplan.evaluate.plan_run import resolve_model_path, run_plan
    from tubeplan.files import load_scenario
    from tubeplan.plots.plan_figures import save_plan_figures

    scenario_path = Path(args.scenario)
    scenario = load_scenario(scenario_path)
    model_path = resolve_model_path(scenario, scenario_path, args.model)
    model = load_model(model_path, trust_unverified=args.trust_unverified)
    claim = None
    if not args.trust_unverified:
        from tubeplan.evaluate.claims import backed_claims

        single_threaded_torch()
        claim = backed_claims(model, str(model_path))
    record = run_plan(scenario, model, model_path, str(scenario_path), closed_loop=not args.no_closed_loop)
    record.model.claim_check = claim.as_dict() if claim else "skipped (--trust-unverified)"
    out = Path(args.out) if args.out else Path("runs") / scenario.name
    atomic_write_json(out / "plan.json", record.to_data())
    figures = save_plan_figures(record, out)
    print_plan(record, model_path, claim_checked=claim is not None)
    print(f"  wrote {out / 'plan.json'}, {', '.join(figures)}")
    return 0 if record.solved else 1


def print_plan(record: PlanRecord, model_path: Path, claim_checked: bool = True) -> None:
    """The status line and the figures of a plan, one fact per line."""
    timings = record.timings
    certification = record.certification
    certified = "certified" if certification is not None and certification.certified else "not certified"
    reason = f" ({record.reason})" if record.reason else ""
    print(f"{record.scenario.name}: {record.status.value}, {certified}{reason}")
    print(f"  tubes: position {record.tubes.position:.3g} m, input {record.tubes.input:.3g} N (model {model_path})")
    print(
        f"  certificate: {record.model.certificate}"
        + ("" if claim_checked else " (claim not re-checked: --trust-unverified)")
    )
    if certification is not None:
        print(f"  {certification.reason}")
    print(
        f"  planning {timings['planning_total']:.3f} s (OMPL {timings['seed']:.3f}, Ipopt {timings['solve']:.3f}, "
        f"dense check {timings['check']:.3f}" + (f"; CPU {timings['cpu']:.3f} s" if "cpu" in timings else "") + ")"
    )
    horizon = record.horizon
    if horizon:
        print(
            f"  horizon: estimated {horizon['estimated_duration']:.1f} s from the seed path, final time capped at "
            f"{horizon['time_cap']:.1f} s, {horizon['knots']} knots (chosen by {horizon['knots_chosen_by']})"
        )
    if record.nominal is not None:
        smooth = record.smoothness
        cost = "-" if record.nominal.cost is None else f"{record.nominal.cost:.2f}"
        clearance = "none (no obstacles)" if record.min_clearance is None else f"{record.min_clearance:.3f} m"
        print(
            f"  final time {record.nominal.final_time:.2f} s, cost {cost}, clearance {clearance}"
            + (
                f", input rate rms {smooth['input_rate_rms']:.3g} N/s, attitude reversals "
                f"{smooth.get('attitude_reversals', '-')}"
                if smooth
                else ""
            )
        )
    for attempt in record.attempts:
        if attempt.get("status") != "solved" and attempt.get("reason"):
            print(
                f"  attempt (route {attempt.get('route', '-')}, {attempt.get('stage', '-')}): "
                f"{attempt.get('ipopt_status', attempt['status'])}; {attempt['reason']}"
            )
    if record.closed_loop is not None:
        for kind, data in record.closed_loop.kinds.items():
            print(
                f"  closed loop {kind:<11} max position deviation {data.max_position_deviation:.3f} "
                f"(tube {data.position_tube:.3f}), max input deviation {data.max_input_deviation:.3f} "
                f"(tube {data.input_tube:.3f}), exits {data.tube_exits}, "
                f"collisions {data.collisions}, domain exits {data.domain_exits}" + _exits_by_state(data)
            )
    for note in record.domain_notes:
        print(f"  note: {note}")


def _exits_by_state(data: ClosedLoopKind) -> str:
    by_state = {name: count for name, count in data.domain_exits_by_state.items() if count}
    return f" ({', '.join(f'{name} {count}' for name, count in by_state.items())})" if by_state else ""


def cmd_render(args: argparse.Namespace) -> int:
    from pydantic import ValidationError

    from tubeplan.files import read_data_file
    from tubeplan.plots.plan_figures import save_plan_figures

    path = Path(args.plan)
    data = read_data_file(path, "plan", CommandError)
    if not isinstance(data, dict) or "scenario" not in data or "status" not in data:
        raise CommandError(f"{path}: not a tubeplan plan file (no 'scenario' and 'status')")
    try:
        record = PlanRecord.from_data(data)
    except ValidationError as error:
        first = error.errors()[0]
        raise CommandError(f"{path}: field {'.'.join(str(p) for p in first['loc'])!r}: {first['msg']}") from None
    if args.animate:
        from tubeplan.plots.plan_animation import animate_plan

        if args.speed <= 0 or args.fps < 1:
            raise CommandError(f"--speed must be positive and --fps at least 1 (got {args.speed:g}, {args.fps})")
        if record.nominal is None:
            raise CommandError(f"{path}: the plan has no trajectory to animate (status {record.status.value})")
        written, frames, speed = animate_plan(record, Path(args.animate), args.speed, args.fps)
        print(f"wrote {written} ({frames} frames at {args.fps} fps, {speed:g}x real time)")
        return 0
    figures = save_plan_figures(record, Path(args.out) if args.out else path.parent)
    print(f"wrote {', '.join(figures)}")
    return 0


def cmd_batch(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from tubeplan.evaluate.batch import expand_scenarios, run_batch
    from tubeplan.evaluate.plan_run import DEFAULT_MODEL
    from tubeplan.plots.batch_figures import gallery_rows, save_batch_figures

    single_threaded_torch()  # the claim checks run here before the pairs are dispatched
    scenarios = expand_scenarios(args.scenarios)
    if not scenarios:
        raise CommandError(f"no scenario files match {' '.join(args.scenarios)}")
    models = [Path(m) for m in (args.model or [str(MODELS_DIR / DEFAULT_MODEL)])]
    out = Path(args.out)
    bar = tqdm(total=len(scenarios) * len(models), desc="pairs", unit="pair")

    def progress(row, counts):
        bar.set_postfix(solved=counts["solved"], failed=counts["failed"])
        bar.update(1)

    result = run_batch(
        scenarios,
        models,
        out,
        jobs=args.jobs,
        closed_loop_runs=args.closed_loop_runs,
        time_limit=args.time_limit,
        progress=progress,
        engine=args.engine,
        scheduler=args.scheduler,
        trust_unverified=args.trust_unverified,
    )
    bar.close()
    plans = []
    for scenario_name, model_name in gallery_rows(result):
        path = out / "plans" / f"{scenario_name}__{model_name}.json"
        if path.exists():
            plans.append(PlanRecord.from_json(path.read_text()))
    figures = save_batch_figures(result, out, plans)
    print(f"{len(result.rows)} pairs ({len(scenarios)} scenarios x {len(models)} models) in {out}")
    print(f"  {'model':<28} {'solved':>8} {'rate':>6} {'median s':>9} {'p90 s':>7} {'tube exits':>10}")
    for entry in result.summary:
        median = "-" if entry.planning_median_s is None else f"{entry.planning_median_s:.3f}"
        p90 = "-" if entry.planning_p90_s is None else f"{entry.planning_p90_s:.3f}"
        print(
            f"  {entry.model:<28} {entry.solved:>4}/{entry.pairs:<3} {entry.feasibility_rate:>6.0%} "
            f"{median:>9} {p90:>7} {entry.tube_exits:>10}   {entry.statuses}"
        )
    print(
        f"  wrote results.csv, results.json, summary.csv, summary.json, rows.jsonl, "
        f"{', '.join(Path(f).name for f in figures)}"
    )
    return 0


def cmd_generate(args: argparse.Namespace) -> int:
    import yaml

    from tubeplan.files import atomic_write_text
    from tubeplan.planning.generate import generate

    shapes = maze_shapes(args)
    scenarios = generate(args.kind, args.count, args.seed, args.low, args.high, sigma=args.sigma, maze=shapes)
    out = Path(args.out)
    for data in scenarios:
        atomic_write_text(out / f"{data['name']}.yaml", yaml.safe_dump(data, sort_keys=False))
    print(f"wrote {len(scenarios)} {args.kind} scenarios to {out}")
    return 0


def cmd_import(args: argparse.Namespace) -> int:
    """A scenario file that refers to a map: the map read and converted once to check it (its
    extent, start and goal inside it and clear of its obstacles), written atomically."""
    import os

    import yaml

    from tubeplan.files import atomic_write_text, with_map_obstacles
    from tubeplan.scenario import check_geometry, parse_scenario

    map_path, out = Path(args.map), Path(args.out)
    if not map_path.is_file():
        raise CommandError(f"{map_path}: map file not found")
    if out.suffix.lower() not in (".yaml", ".yml"):
        raise CommandError(f"{out}: the scenario is written as .yaml")
    out.parent.mkdir(parents=True, exist_ok=True)  # the map is found relative to it
    relative = os.path.relpath(map_path.resolve(), out.resolve().parent)
    source: dict = {"file": relative, "unknown": args.unknown, "coordinates": args.coordinates}
    data = {
        "name": args.name or map_path.stem,
        "map": source,
        "start": {"position": [float(v) for v in args.start]},
        "goal": {"position": [float(v) for v in args.goal], "tolerance": 0.1},
        "vehicle_radius": args.vehicle_radius,
        "sigma": args.sigma,
        "planner": {"seed": 0},
        "closed_loop": {"runs": 5, "seed": 0},
    }
    if args.model:
        data["model"] = os.path.relpath(Path(args.model).resolve(), out.resolve().parent)
    full = with_map_obstacles(data, out)
    if "workspace" not in data and full.get("workspace"):
        data["workspace"] = full["workspace"]
    scenario = parse_scenario(full, str(out))
    check_geometry(scenario, scenario.vehicle_radius, str(out))  # the ends clear of the map's obstacles
    converted = full["map"]["converted"]
    header = (
        f"# Imported from {map_path} by `tubeplan scenarios import`: {converted['pieces']} obstacle pieces "
        f"({converted['kind']}), converted in {converted['conversion_s']:.3g} s when the file is read.\n"
    )
    atomic_write_text(out, header + yaml.safe_dump(data, sort_keys=False))
    print(
        f"wrote {out}: {converted['pieces']} obstacles from {map_path} ({converted['kind']}"
        + (f", {converted['occupied_cells']:,} blocked cells" if converted["occupied_cells"] is not None else "")
        + f"), converted in {converted['conversion_s']:.3g} s"
    )
    return 0


def register(commands: argparse._SubParsersAction) -> None:
    batch = commands.add_parser("batch", help="plan every scenario with every model (feasibility table)")
    batch.add_argument("scenarios", nargs="+", help="scenario files, folders or globs")
    batch.add_argument("--model", action="append", help="model file (repeat for several; default: the shipped one)")
    batch.add_argument("--jobs", type=int, default=1, help="worker processes")
    batch.add_argument("--out", required=True, help="output folder (a rerun skips the pairs already done)")
    batch.add_argument("--closed-loop-runs", type=int, help="override the runs per disturbance kind")
    batch.add_argument("--time-limit", type=float, default=120.0, help="seconds per pair before it times out")
    batch.add_argument(
        "--engine", choices=["local", "dask"], default="local", help="local process pool (default) or a Dask cluster"
    )
    batch.add_argument("--scheduler", help="address of a running Dask scheduler (default: a local cluster)")
    batch.add_argument(
        "--trust-unverified",
        action="store_true",
        help="use models whose tensors do not match their digest, without re-checking their claims",
    )
    batch.set_defaults(handler=cmd_batch)

    scenarios_cmd = commands.add_parser("scenarios", help="scenario tools")
    scenario_verbs = scenarios_cmd.add_subparsers(dest="verb", metavar="VERB", required=True)
    generate = scenario_verbs.add_parser("generate", help="write generated scenarios of controlled difficulty")
    generate.add_argument("--kind", required=True, choices=["gap", "forest", "corridor", "slalom", "window", "maze"])
    generate.add_argument("--count", type=int, required=True)
    generate.add_argument("--seed", type=int, default=0)
    generate.add_argument(
        "--low",
        type=float,
        help="lowest difficulty value: gap, corridor or window width or "
        "slalom opening (m; the narrowest), or the fewest trees",
    )
    generate.add_argument("--high", type=float)
    generate.add_argument("--sigma", type=float, default=1.0, help="disturbance bound of the scenarios")
    add_maze_arguments(generate, "maze: ")
    generate.add_argument("--out", required=True)
    generate.set_defaults(handler=cmd_generate)
    importer = scenario_verbs.add_parser("import", help="write a scenario file from a map (ROS map_server or GeoJSON)")
    importer.add_argument("map", help="a ROS map YAML (with its PGM/PNG image) or a .geojson file")
    importer.add_argument("--start", nargs=2, type=float, required=True, metavar=("X", "Z"))
    importer.add_argument("--goal", nargs=2, type=float, required=True, metavar=("X", "Z"))
    importer.add_argument("--out", required=True, help="the scenario file to write (.yaml)")
    importer.add_argument("--name", help="scenario name (default: the map's file name)")
    importer.add_argument("--sigma", type=float, default=0.2, help="disturbance bound (default 0.2)")
    importer.add_argument("--vehicle-radius", type=float, default=0.1, help="vehicle radius in m (default 0.1)")
    importer.add_argument("--model", help="model file the scenario is meant for (default: the shipped default)")
    importer.add_argument("--unknown", choices=["occupied", "free"], default="occupied", help="ROS unknown cells")
    importer.add_argument("--coordinates", choices=["metres", "lonlat"], default="metres", help="GeoJSON coordinates")
    importer.set_defaults(handler=cmd_import)

    plan = commands.add_parser("plan", help="plan a PVTOL scenario with tube-tightened constraints and fly it")
    plan.add_argument("scenario")
    plan.add_argument("--model", help="model file (default: the scenario's, else the shipped NN-RCCM-P model)")
    plan.add_argument("--out", help="output folder (default runs/<scenario name>)")
    plan.add_argument("--no-closed-loop", action="store_true", help="skip the closed-loop check")
    plan.add_argument(
        "--trust-unverified",
        action="store_true",
        help="plan with a model whose tensors do not match its digest, without re-checking its "
        "tube claim against its networks",
    )
    plan.set_defaults(handler=cmd_plan)

    render = commands.add_parser("render", help="redraw the figures of a plan file")
    render.add_argument("plan")
    render.add_argument("--out", help="output folder (default: next to the plan file)")
    render.add_argument(
        "--animate", metavar="OUT", help="write an animation (.gif, or .mp4 where ffmpeg is present) instead"
    )
    render.add_argument("--speed", type=float, default=1.0, help="animation: times real time (default 1)")
    render.add_argument("--fps", type=int, default=15, help="animation: frames per second (default 15)")
    render.set_defaults(handler=cmd_render)

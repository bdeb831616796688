"""The commands that check a model: ``verify``, ``refine``, ``export`` (ONNX), ``attack``."""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

from tubeplan.commands.base import (
    CommandError,
    add_falsifier_options,
    falsifier_settings,
    single_threaded_torch,
)
from tubeplan.files import atomic_write_json
from tubeplan.records import TubeRow, VerificationReport, json_safe


def _vector(values) -> str:
    return "[" + ", ".join(f"{v:.3g}" for v in values) + "]"


def print_report(report: VerificationReport | dict, budget: float) -> None:
    """The verification, one fact per line: samples and falsifier, budget 0, the tube table
    (radius and C1 / C2 violation fractions at each budget), sigma_c and Proposition 1."""
    if isinstance(report, dict):
        report = VerificationReport.from_data(report)
    sigma = report.sigma if report.sigma is not None else 1.0
    ccm = report.ccm
    if ccm is not None and ccm.tubes:
        own = ccm.tubes.get(float(budget)) or next(iter(ccm.tubes.values()))
        with_w_ub = "-" if ccm.tube_with_w_ub is None else f"{ccm.tube_with_w_ub:.4g}"
        print(
            f"NN-CCM certificate: CCM condition violated at {ccm.ccm_violation_fraction:.2%}; tube for all "
            f"states sqrt(w_bar / w_lb) eps / lambda = {own.tube_all_states:.4g} (w_bar {own.w_bar:.4g}), "
            f"with w_ub: {with_w_ub}"
        )
    falsifier = report.falsifier
    print(
        f"verification on {report.samples:,} fresh samples ({report.boundary_fraction:.0%} of them on "
        f"faces and corners of the domain; seed {report.seed}, float64), lambda {report.lam:g}, "
        f"sigma {sigma:g}: {report.seconds.get('sampling', float('nan')):.0f} s"
    )
    if falsifier is not None:
        settings = falsifier.settings
        print(
            f"  falsifier: projected {settings['method']} ascent, {settings['iters']} steps, "
            f"{settings['starts']:,} starts on lambda_max(Q), {settings['mu_starts']:,} on mu, "
            f"{settings['output_starts']:,} per output"
            + (
                f", then {len(refined)} round{'s' if len(refined) > 1 else ''} of the mu and output climbs "
                "restarted from the worst points found"
                if (refined := getattr(falsifier, "refine", None))
                else ""
            )
            + f" ({falsifier.points:,} end points): {falsifier.seconds:.0f} s"
        )
    else:
        print("  falsifier: not run (random samples only: a budget-0 row then is a sampling statement)")
    budget0 = report.budget0
    if budget0 is not None and not budget0.certified:
        point = budget0.worst_q_point or {}
        print(
            f"  BUDGET 0: NO TUBE. Q is not negative definite at {budget0.q_failures_random:,} random samples"
            f" and {budget0.q_failures_falsifier:,} falsifier points; worst lambda_max(Q) = "
            f"{budget0.worst_q_eigenvalue:+.4g} at x = {_vector(point.get('x', []))}, "
            f"x* = {_vector(point.get('x_ref', []))}, u* = {_vector(point.get('u_ref', []))}, "
            f"w = {_vector(point.get('w', []))}"
        )
    elif budget0 is not None:
        print(
            f"  budget 0: C1 and C2 hold at every one of {budget0.points:,} points (samples and falsifier "
            f"end points); worst lambda_max(Q) {budget0.worst_q_eigenvalue:+.4g}"
        )
    boundary = report.q_not_negative_fraction_boundary
    checked = report.c3_c4_samples if report.c3_c4_samples is not None else report.samples
    print(
        f"  Q not negative definite at {report.q_not_negative_fraction or 0.0:.3%} of the uniform samples"
        + (f" and {boundary:.3%} of those on faces and corners; " if boundary is not None else "; ")
        + (
            f"C3 violated at {report.c3_violation_fraction:.2%} and max |C4| {report.c4_max_abs:.3g} (on {checked:,})"
            if report.c3_violation_fraction is not None
            else "C3 and C4 not checked"
        )
    )
    if report.gain == "explicit":
        print(
            "  (explicit gain K = Y W^-1: the certificate is C1 and C2; C3 and C4, the conditions under which "
            "a learned controller can realise such a gain, are reported for comparison only)"
        )
    budgets = sorted(set(report.budgets) | {float(budget)})
    header = "".join(f" {('budget 0' if b == 0 else f'{b:.1%} statistical'):>26}" for b in budgets)
    print(f"  {'output':<10}{header}")
    print(f"  {'':<10}" + "".join(f" {'radius (C1 / C2 viol.)':>26}" for _ in budgets))
    for name in report.tubes:
        cells = []
        for b in budgets:
            tube = report.tube(name, b)
            if tube is None:
                cells.append(f" {'-':>26}")
            elif not tube.certified:
                cells.append(f" {'none':>26}")
            else:
                cells.append(
                    f" {tube.alpha * sigma:>9.4g} ({tube.c1_violation or 0.0:.2%} / "
                    f"{tube.c2_violation or 0.0:.2%})".rjust(27)
                )
        print(f"  {name:<10}" + "".join(cells))
    consistency = report.consistent_sigma
    if consistency is not None:
        kind = "budget 0" if consistency.budget == 0 else f"the {consistency.budget or 0.0:.1%} statistical tubes"
        envelope = ", ".join(f"{k} {v:.3g}" for k, v in consistency.envelope_at_sigma.items())
        print(
            f"  consistent sigma (with {kind}): sigma_c = {consistency.sigma_c:.3g}, bound by "
            f"{consistency.binding}; the nominal's room inside X at sigma {sigma:g}: {envelope} "
            "(negative: none)"
        )
    grid = report.lipschitz_grid
    if grid is not None:
        print(
            f"  Proposition 1 (Lipschitz grid, constants estimated on {grid.samples} samples): "
            f"L_C1 ~ {grid.lipschitz_c1:.3g}, worst margin {grid.worst_margin:.3g}: {grid.verdict}"
        )


def print_continuum(continuum) -> None:
    c1 = continuum.c1
    verdict = "CERTIFIED over the continuum" if continuum.certified else "NOT certified over the continuum"
    print(
        f"  RCCM-P cell certificate ({', '.join(continuum.coordinates.get('grid', []))} in cells, the vertices of "
        f"{', '.join(continuum.coordinates.get('vertex', []))}): {verdict}; mu {continuum.mu:.4g}, largest bound of "
        f"lambda_max(C1d) {continuum.c1_bound:+.3g}, lambda_min(W) >= {continuum.w_bound:.3g}; "
        f"{c1.evaluated:,} cell bounds, {c1.uncertified} cells left ({c1.violated} with a violated centre): "
        f"{continuum.seconds:.0f} s"
    )
    for depth in c1.by_depth:
        widths = " x ".join(f"{2 * h:.3g}" for h in depth.get("half_width", []))
        print(
            f"    depth {depth.get('depth')}: cells {widths}: {depth.get('certified', 0):,} of "
            f"{depth.get('evaluated', 0):,} (cell, vertex) bounds certified"
        )
    for name, tube in continuum.tubes.items():
        state = "certified" if continuum.certified and tube.certified else "not certified"
        print(
            f"    {name:<10} tube {tube.radius:.4g} ({state}; sampled b {tube.b_sampled:.4g}, certified b {tube.b:.4g})"
        )


def _continuum_certificate(model, report: dict, args: argparse.Namespace):
    """RCCM-P: the cell certificate over the continuum (None for learned models, the gain form's
    networks, or --no-continuum)."""
    if model.gain is None or getattr(model.metric, "basis", None) is None or getattr(args, "no_continuum", False):
        return None
    from tubeplan.certify.certification.continuum import certify_continuum

    continuum = certify_continuum(model, outputs=list(report["tubes"]), max_depth=getattr(args, "max_depth", 6))
    report["continuum"] = continuum.as_dict()
    return continuum


def _recorded_budget(model) -> float:
    """The violation budget the model's tubes were recorded at (1% for a record without one)."""
    return 0.01 if model.record.tube_budget is None else float(model.record.tube_budget)


def print_combination(model) -> None:
    """Which certificate each output's tube of a model with several comes from, and the sigma_c
    of the combination."""
    sigma = model.sigma
    print(
        f"combined: each output's tube is the smallest of the {len(model.certificates)} certificates' (budget "
        f"{_recorded_budget(model):g})"
    )
    for name, row in model.tubes.items():
        alpha = "none" if not row.certified else f"{row.alpha * sigma:.4g}"
        print(f"  {name:<10} {alpha:>10}  from {row.certificate!r}")
    consistency = model.verification.consistent_sigma if model.verification is not None else None
    if consistency is not None:
        print(
            f"  consistent sigma of the combination: sigma_c = {consistency.sigma_c:.3g}, bound by "
            f"{consistency.binding} (the smallest tubes against the smallest error set)"
        )


def _verify_certificates(args: argparse.Namespace, model, budgets, samples, outputs) -> int:
    """``verify`` of a model with several certificates: each one's own verification, printed in
    turn, then their combination from these verifications (written into the file with --record)."""
    from tubeplan.certify.certification.verify import verify
    from tubeplan.certify.models.model_file import save_model
    from tubeplan.certify.models.values import with_certificates
    from tubeplan.fitting import record_verification

    reports = {}
    for name, view in model.certificates.items():
        report = verify(
            view, samples=samples, seed=args.seed, budgets=budgets, outputs=outputs, falsifier=falsifier_settings(args)
        )
        reports[name] = report
        record_verification(view, report, args.budget)  # in memory; the file only with --record
        if not args.json:
            print(f"certificate {name!r} (its own metric, the shared controller):")
            print_report(report, args.budget)
    combined = with_certificates(next(iter(model.certificates)), model.certificates)
    if args.record:
        save_model(args.model, combined)
    if args.json:
        data = {"certificates": reports, "combined": combined.verification.to_data() if combined.verification else None}
        print(json.dumps(json_safe(data), indent=2, allow_nan=False))
    else:
        print_combination(combined)
    return 0


def cmd_verify(args: argparse.Namespace) -> int:
    from tubeplan.certify.certification.verify import DEFAULT_BUDGETS, verify
    from tubeplan.certify.models.model_file import load_model, save_model

    single_threaded_torch()
    model = load_model(args.model, trust_unverified=args.trust_unverified)
    if args.budget is None:
        args.budget = _recorded_budget(model)
    budgets = tuple(sorted(set(DEFAULT_BUDGETS) | {args.budget}))
    samples = args.samples if args.samples is not None else (100_000 if args.quick else 1_000_000)
    if samples < 1:
        raise CommandError(f"--samples must be positive, got {samples}")
    outputs = args.outputs.split(",") if args.outputs else None
    for name in outputs or []:
        model.system.output(name)  # unknown names fail before any work
    if args.record and outputs is not None:
        raise CommandError("--record verifies every output; drop --outputs")
    if getattr(model, "certificates", None):
        return _verify_certificates(args, model, budgets, samples, outputs)
    report = verify(
        model, samples=samples, seed=args.seed, budgets=budgets, outputs=outputs, falsifier=falsifier_settings(args)
    )
    continuum = _continuum_certificate(model, report, args)
    from tubeplan.fitting import continuum_consistency

    continuum_consistency(model, report, continuum)
    if args.record:
        from tubeplan.fitting import record_verification

        record_verification(model, report, args.budget, continuum)
        save_model(args.model, model)
    if args.json:
        print(json.dumps(json_safe(report), indent=2, allow_nan=False))
    else:
        print_report(report, args.budget)
        if continuum is not None:
            print_continuum(continuum)
        if args.record:
            kind = "the continuum certificate's" if continuum is not None else f"budget {args.budget:g}"
            print(f"  recorded in {args.model} (tubes: {kind}; tensor digest)")
    return 0


def cmd_refine(args: argparse.Namespace) -> int:
    from tubeplan.certify.certification.verify import verify
    from tubeplan.certify.models.model_file import load_model, save_model

    model = load_model(args.model, trust_unverified=args.trust_unverified)
    if several := getattr(model, "certificates", None):
        raise CommandError(
            f"{args.model}: a model with several certificates ({', '.join(several)}); refine each "
            "certificate's own file and combine them again"
        )
    if args.lam is not None:
        if args.lam <= 0:
            raise CommandError(f"--lam must be positive, got {args.lam}")
        model.lam = args.lam
    outputs = [part.strip() for part in args.outputs.split(",") if part.strip()]
    for name in outputs:
        model.system.output(name)  # unknown names fail before any work
    budget = _recorded_budget(model) if args.budget is None else args.budget
    report = verify(
        model,
        samples=args.samples,
        seed=args.seed,
        outputs=outputs,
        budgets=(0.0, budget),
        lambdas=tuple(args.lambdas or ()),
        falsifier=falsifier_settings(args),
    )
    model.record.tubes = model.record.tubes | {
        name: TubeRow.from_data(report["tubes"][name][str(budget)]) for name in outputs
    }
    model.record.refinements = [*model.record.refinements, json_safe(report)]
    save_model(args.out or args.model, model)
    print_report(report, budget)
    if report["lambda_sweep"]:
        print("  lambda sweep (tube radius at the same budget):")
        for lam, values in report["lambda_sweep"].items():
            print(f"    lambda {lam}: " + ", ".join(f"{k} {v * report['sigma']:.4g}" for k, v in values.items()))
    print(f"wrote {args.out or args.model}")
    return 0


def _certificate_argument(text: str) -> tuple[str, str]:
    name, sep, path = text.partition("=")
    if not sep or not name.strip() or not path.strip():
        raise CommandError(f"--certificate {text!r}: expected NAME=MODEL_FILE")
    return name.strip(), path.strip()


def cmd_combine(args: argparse.Namespace) -> int:
    """Several certificates for one controller into one model file (see
    :mod:`tubeplan.certify.certification.several`)."""
    from tubeplan.certify.certification.several import CertificateMismatch
    from tubeplan.certify.models.model_file import LearnedModel, load_model, save_model
    from tubeplan.certify.models.values import with_certificates

    named = [_certificate_argument(text) for text in args.certificate]
    if len({name for name, _ in named}) != len(named):
        raise CommandError("--certificate: each certificate needs a name of its own")
    views = {}
    for name, path in named:
        view = load_model(path)
        if not isinstance(view, LearnedModel) or view.record.method != "nnrccm":
            raise CommandError(
                f"{path}: certificate {name!r}: only learned NN-RCCM models combine (this one is {view.record.method})"
            )
        if view.certificates:
            raise CommandError(f"{path}: certificate {name!r} is itself a model with several certificates")
        views[name] = view
    try:
        model = with_certificates(named[0][0], views)
    except CertificateMismatch as error:
        raise CommandError(f"{', '.join(path for _, path in named)}: {error}") from None
    save_model(args.out, model)
    print_combination(model)
    print(f"wrote {args.out}")
    return 0


def cmd_export(args: argparse.Namespace) -> int:
    """The learned controller as an ONNX graph, checked against the numpy controller before it is written."""
    from tubeplan.certify.models.model_file import load_model
    from tubeplan.certify.models.onnx_export import OPSET, controller_onnx, onnx_parity
    from tubeplan.files import atomic_write_bytes

    single_threaded_torch()
    model = load_model(args.model, trust_unverified=args.trust_unverified)
    try:
        data = controller_onnx(model)
    except ValueError as error:
        raise CommandError(f"{args.model}: {error}") from None
    out = Path(args.onnx)
    if out.is_dir():
        raise CommandError(f"{out}: a folder; --onnx names the file to write")
    parity = onnx_parity(model, data, count=10_000, seed=args.seed)
    # float32 rounding gives about 1e-6 of |u| (certify.models.onnx_export); 1000x that is a broken graph
    limit = 1e-3 * max(1.0, parity["max_abs_u"])
    if not parity["max_abs_difference"] <= limit:
        raise CommandError(
            f"{args.model}: the ONNX graph differs from the numpy controller by "
            f"{parity['max_abs_difference']:.3g} (more than {limit:.3g}); {out} not written"
        )
    try:
        atomic_write_bytes(out, data)
    except OSError as error:
        blocker = next((p for p in reversed(out.parents) if p.exists() and not p.is_dir()), None)
        reason = f"{blocker} is a file, not a folder" if blocker else error.strerror or str(error)
        raise CommandError(f"{out}: cannot write the ONNX file ({reason})") from None
    n, m = model.system.n, model.system.m
    print(
        f"wrote {out} ({len(data):,} bytes): ONNX opset {OPSET}, float32, x (N, {n}), x_ref (N, {n}), "
        f"u_ref (N, {m}) -> u (N, {m}), {model.system.name} controller of {args.model}"
    )
    print(
        f"  parity with the numpy controller (float64) at {parity['count']:,} random states of the domain "
        f"(seed {parity['seed']}): max abs difference {parity['max_abs_difference']:.3g} (max |u| "
        f"{parity['max_abs_u']:.3g})"
    )
    return 0


def cmd_attack(args: argparse.Namespace) -> int:
    from tubeplan.certify.models.model_file import load_model
    from tubeplan.files import read_data_file
    from tubeplan.sim.attack import attack

    single_threaded_torch()
    model = load_model(args.model, trust_unverified=args.trust_unverified)
    nominal: object = args.nominal
    if args.nominal not in ("hover", "sines"):
        path = Path(args.nominal)
        plan = read_data_file(path, "plan", CommandError)
        if not isinstance(plan, dict) or not isinstance(plan.get("nominal"), dict):
            raise CommandError(
                f"{path}: field 'nominal': not a solved plan file (expected hover, sines or a plan.json "
                "with a nominal trajectory)"
            )
        nominal = plan["nominal"]
    for name, value in (("--restarts", args.restarts), ("--iters", args.iters)):
        if value is not None and value < 1:
            raise CommandError(f"{name} must be at least 1, got {value}")
    outputs = [part.strip() for part in args.outputs.split(",") if part.strip()]
    for name in outputs:
        model.system.output(name)
    result = attack(
        model,
        nominal=nominal,
        outputs=outputs,
        horizon=args.horizon,
        dt=args.dt,
        restarts=args.restarts,
        iters=args.iters,
        seed=args.seed,
    )
    data = result.to_data()
    if args.out:
        atomic_write_json(args.out, data)
    exceeded = [w for w in result.worst.values() if w.exceeded]
    if args.json:
        print(json.dumps(data, indent=2))
    else:
        settings = result.settings
        how = (
            f"{settings.restarts} restarts x {settings.iters} steps of gradient ascent through RK4, rounded to "
            "bang-bang"
            if settings.method == "gradient"
            else f"derivative-free search of bang-bang sequences, {settings.budget} runs"
        )
        print(
            f"attack on {args.model} ({result.system}, sigma {settings.sigma:g}): nominal {settings.nominal} "
            f"({settings.nominals}), {settings.horizon:g} s at dt {settings.dt:g}, w piecewise constant on "
            f"{settings.segment:g} s; {how}, plus constant and sinusoidal pushes; "
            f"{result.counts.get('simulated_runs', 0)} runs re-simulated in numpy: {result.seconds['total']:.0f} s"
        )
        print(
            "  tightness three ways: the certified tube, the exact worst case of the controller's hover "
            "linearisation (L1 norm of its impulse response from w) and the worst the attack found; "
            "beside them the hover bound, the smallest tube any metric can certify for this controller "
            "(C1 and C2 at hover alone)"
        )
        print(
            f"  {'output':<10} {'tube':>9} {'hover bound':>12} {'hover linear':>13} {'worst found':>12} {'by':>10} "
            f"{'at t':>6} {'tube/worst':>11} {'worst/linear':>13}"
        )
        for name, worst in result.worst.items():
            tube = "none" if worst.tube_radius is None else f"{worst.tube_radius:.4g}"
            ratio = "-" if worst.tightness is None else f"{worst.tightness:.2f}"
            linear = "-" if worst.linear_peak is None else f"{worst.linear_peak:.4g}"
            bound = "-" if worst.hover_bound is None else f"{worst.hover_bound:.4g}"
            beyond = (
                "-"
                if worst.linear_peak is None or worst.linear_peak == 0 or not math.isfinite(worst.deviation)
                else f"{worst.deviation / worst.linear_peak:.2f}"
            )
            print(
                f"  {name:<10} {tube:>9} {bound:>12} {linear:>13} {worst.deviation:>12.4g} {worst.kind:>10} "
                f"{worst.time:>6.2f} {ratio:>11} {beyond:>13}"
            )
        if args.out:
            print(f"  wrote {args.out}")
        diverged = [w for w in result.worst.values() if w.diverged]
        if diverged:
            first = diverged[0]
            where = (
                f"the state left X at t = {first.left_domain_at:.2f} s, where the certificate says nothing"
                if first.left_domain_at is not None
                else "the state stayed inside X until then"
            )
            print(
                f"  the closed loop diverged under {result.counts.get('diverged', 0)} candidates "
                f"(e.g. {first.kind}: {first.detail}); finite until t = {first.time:.2f} s, and {where}"
            )
    for worst in exceeded:
        print(
            f"tubeplan: TUBE EXCEEDED: {worst.output} deviation {worst.deviation:.4g} > tube {worst.tube_radius:.4g} "
            f"({worst.kind}, {worst.detail}{'; diverged' if worst.diverged else ''})",
            file=sys.stderr,
        )
    return 1 if exceeded else 0


def register(commands: argparse._SubParsersAction) -> None:
    verify = commands.add_parser(
        "verify",
        help="check a model's conditions at budget 0: 10^6 fresh samples "
        "and a gradient falsifier (statistical budget rows beside it)",
    )
    verify.add_argument("model")
    verify.add_argument("--samples", type=int, default=None, help="fresh samples (default 1,000,000; --quick 100,000)")
    verify.add_argument("--seed", type=int, default=2024)
    verify.add_argument(
        "--budget",
        type=float,
        default=None,
        help="the statistical budget recorded with --record (default: the model's, 0.01 or 0 "
        "for rccm); budget 0, 0.1%% and 1%% are always printed",
    )
    verify.add_argument("--outputs", help="comma-separated outputs (default: position, input, each state)")
    verify.add_argument(
        "--quick", action="store_true", help="a fast look: 100,000 samples and 512 falsifier starts of 25 steps"
    )
    add_falsifier_options(verify)
    verify.add_argument(
        "--no-continuum", action="store_true", help="RCCM-P: skip the cell certificate over the continuum"
    )
    verify.add_argument("--max-depth", type=int, default=6, help="RCCM-P: subdivisions of a cell (default 6)")
    verify.add_argument(
        "--record",
        action="store_true",
        help="write this verification, its tubes and the tensor digest into the model file",
    )
    verify.add_argument(
        "--trust-unverified", action="store_true", help="load a file whose tensors do not match its recorded digest"
    )
    verify.add_argument("--json", action="store_true")
    verify.set_defaults(handler=cmd_verify)

    refine = commands.add_parser("refine", help="exact tubes for named outputs with the networks fixed")
    refine.add_argument("model")
    refine.add_argument("--outputs", required=True, help="comma-separated: position, input, a state name, all")
    refine.add_argument("--samples", type=int, default=100_000)
    refine.add_argument("--seed", type=int, default=2024)
    refine.add_argument("--budget", type=float, default=None, help="violation budget (default: the model's)")
    refine.add_argument("--lambdas", type=float, nargs="*", help="also report the tubes at these contraction rates")
    refine.add_argument("--lam", type=float, help="certify at this contraction rate instead of the model's")
    refine.add_argument("--out", help="write the refined model here instead of in place")
    add_falsifier_options(refine)
    refine.add_argument(
        "--trust-unverified", action="store_true", help="load a file whose tensors do not match its recorded digest"
    )
    refine.set_defaults(handler=cmd_refine)

    combine = commands.add_parser(
        "combine",
        help="one controller with several certificates: each output's tube from the metric "
        "that bounds it best (the first certificate is the primary one)",
    )
    combine.add_argument(
        "--certificate",
        action="append",
        required=True,
        metavar="NAME=MODEL",
        help="a verified model of the controller with its own metric (twice or more; the first "
        "is the one trained with the controller)",
    )
    combine.add_argument("--out", required=True, help="the combined model file to write")
    combine.set_defaults(handler=cmd_combine)

    export = commands.add_parser(
        "export",
        help="write a learned model's tracking controller as an ONNX graph "
        "(float32), checked against the numpy controller",
    )
    export.add_argument("model")
    export.add_argument("--onnx", required=True, metavar="OUT.onnx", help="the ONNX file to write")
    export.add_argument("--seed", type=int, default=0, help="seed of the 10^4 parity states (default 0)")
    export.add_argument(
        "--trust-unverified", action="store_true", help="load a file whose tensors do not match its recorded digest"
    )
    export.set_defaults(handler=cmd_export)

    attack_cmd = commands.add_parser("attack", help="the worst-case disturbance in closed loop against the tubes")
    attack_cmd.add_argument("model")
    attack_cmd.add_argument("--nominal", default="hover", help="hover (default), sines or a PLAN.json")
    attack_cmd.add_argument("--outputs", default="position,input", help="comma-separated outputs")
    attack_cmd.add_argument("--restarts", type=int, help="gradient restarts (default 8; RCCM-P search 4)")
    attack_cmd.add_argument("--iters", type=int, help="ascent steps per restart (default 30; RCCM-P 10)")
    attack_cmd.add_argument("--horizon", type=float, help="seconds (default 5; RCCM-P 3; a plan: its length)")
    attack_cmd.add_argument("--dt", type=float, help="RK4 step (default 0.02)")
    attack_cmd.add_argument("--seed", type=int, default=0)
    attack_cmd.add_argument("--json", action="store_true")
    attack_cmd.add_argument("--out", help="write the result (JSON) here")
    attack_cmd.add_argument(
        "--trust-unverified", action="store_true", help="load a file whose tensors do not match its recorded digest"
    )
    attack_cmd.set_defaults(handler=cmd_attack)

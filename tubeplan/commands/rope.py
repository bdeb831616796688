"""``tubeplan rope ...``: the rope's demonstrations, its learned dynamics and the closed loop on
the true rope (issue 15; docs/rope.md)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from tubeplan.commands.base import CommandError
from tubeplan.files import MODELS_DIR, atomic_write_json

DATA_FILE = "rope_demonstrations.npz"


def _write_npz(path: Path, arrays: dict) -> None:
    import io

    from tubeplan.files import atomic_write_bytes

    buffer = io.BytesIO()
    np.savez_compressed(buffer, **arrays)
    atomic_write_bytes(path, buffer.getvalue())


def read_demonstrations(path: Path) -> dict:
    if not path.is_file():
        raise CommandError(f"{path}: demonstrations file not found; `tubeplan rope demonstrations` writes it")
    with np.load(path, allow_pickle=False) as data:
        arrays = {key: data[key] for key in data.files}
    arrays["provenance"] = json.loads(str(arrays["provenance"]))
    return arrays


def cmd_demonstrations(args: argparse.Namespace) -> int:
    from tubeplan.provenance import provenance
    from tubeplan.rope.demonstrations import DemonstrationSettings, generate_demonstrations
    from tubeplan.systems import get_system

    settings = DemonstrationSettings(trajectories=args.trajectories, horizon=args.horizon, seed=args.seed)
    data = generate_demonstrations(get_system("rope_true"), settings)
    out = Path(args.out) if args.out else MODELS_DIR / DATA_FILE
    record = provenance(data["settings"], settings.seed)
    record["generator"] = "tubeplan.rope.demonstrations.generate_demonstrations on rope_true (LQR expert)"
    arrays = {
        "x": data["x"].astype(np.float32),
        "u": data["u"].astype(np.float32),
        "xdot": data["xdot"].astype(np.float32),
        "record_dt": data["record_dt"],
        "provenance": np.array(json.dumps(record)),
    }
    _write_npz(out, arrays)
    trajectories, steps = data["u"].shape[:2]
    print(
        f"wrote {out}: {trajectories} demonstrations x {steps} steps of {settings.record_dt:g} s = "
        f"{trajectories * steps:,} (x, u, xdot) samples, {out.stat().st_size / 1e6:.2f} MB (seed {settings.seed})"
    )
    return 0


def cmd_fit(args: argparse.Namespace) -> int:
    from tubeplan.files import write_tensors
    from tubeplan.provenance import provenance
    from tubeplan.rope.demonstrations import split_trajectories
    from tubeplan.rope.dynamics_fit import (
        FitSettings,
        fit_dynamics,
        flat_parameters,
        model_error_bound,
        prediction_errors,
    )
    from tubeplan.systems import ROPE_DYNAMICS_FILE, get_system
    from tubeplan.systems.learned_dynamics import LearnedRope, layers_to_tensors

    data_path = Path(args.data) if args.data else MODELS_DIR / DATA_FILE
    data = read_demonstrations(data_path)
    for key in ("x", "u", "xdot"):
        data[key] = data[key].astype(np.float64)
    true_rope = get_system("rope_true")
    settings = FitSettings(steps=args.steps, seed=args.seed, hidden=tuple(int(h) for h in args.hidden.split(",")))
    train, held = split_trajectories(data["x"].shape[0], settings.held_out_fraction, settings.seed)
    layers, linear, summary = fit_dynamics(true_rope, data, train, settings)
    unscaled = LearnedRope(layers, np.ones(18), linear)
    errors = prediction_errors(unscaled, data, held)
    held_states = flat_parameters(data, held)[0]
    rng = np.random.default_rng([settings.seed, 2024])
    uniform = true_rope.X.sample(rng, args.uniform_points)
    bound = model_error_bound(true_rope, unscaled, {"held_out": held_states, "uniform_X": uniform})
    report = {
        "data": str(data_path),
        "train_trajectories": train.tolist(),
        "held_out_trajectories": held.tolist(),
        "fit": summary,
        "held_out_errors": errors,
        "model_error_bound": bound,
    }
    out = Path(args.out) if args.out else MODELS_DIR / ROPE_DYNAMICS_FILE
    record = provenance({"fit": summary["settings"], "data": str(data_path)}, settings.seed)
    metadata = {"format": "tubeplan rope dynamics 1", "report": json.dumps(report), "provenance": json.dumps(record)}
    write_tensors(out, layers_to_tensors(layers, linear, np.asarray(bound["disturbance_scale"])), metadata)
    if args.report:
        atomic_write_json(args.report, report)
    print(
        f"fitted on {summary['train_points']:,} samples of {len(train)} demonstrations in "
        f"{summary['seconds']:.0f} s; held out: {len(held)} demonstrations, {errors['held_out_points']:,} samples"
    )
    print(
        f"  one step: rate error {errors['rate_rms']:.3g} rms ({errors['rate_relative']:.1%} of the rates), "
        f"state after {errors['record_dt']:g} s {errors['one_step_state_rms']:.3g} rms, "
        f"free end {1000 * errors['one_step_free_end_rms_m']:.2f} mm rms"
    )
    for horizon, entry in errors["rollouts"].items():
        print(
            f"  open-loop rollout {horizon} s: free end mean {1000 * entry['free_end_mean_m']:.1f} mm, "
            f"at the end {1000 * entry['free_end_final_mean_m']:.1f} mm, "
            f"worst {1000 * entry['free_end_max_m']:.0f} mm"
        )
    for name, entry in bound["sets"].items():
        print(
            f"  model error on {entry['points']:,} {name} points: rms {entry['model_error_rms']:.3g}; lumped bound "
            f"(error + free-end force at 1): max {entry['max']:.3f}, 99.9% {entry['quantile_0.999']:.3f}"
        )
    print(
        f"  rho = {bound['rho']:.3f} (the largest lumped residual on {', '.join(bound['bound_from'])}): "
        "Bw_hat = rho diag(s), ||w|| <= 1"
    )
    print(f"wrote {out}")
    return 0


def cmd_evaluate(args: argparse.Namespace) -> int:
    from tubeplan.certify.models.model_file import load_model
    from tubeplan.provenance import provenance
    from tubeplan.rope.closed_loop import run_rope_experiment

    model = load_model(args.model)
    if model.system.name != "rope":
        raise CommandError(f"{args.model}: a model of {model.system.name}, not of the learned rope")
    report, result = run_rope_experiment(model, runs=args.runs, horizon=args.horizon, dt=args.dt, seed=args.seed)
    report["provenance"] = provenance(report["config"], args.seed)
    summary = report["summary"]
    print(
        f"rope: {args.runs} runs of {args.horizon:g} s on the TRUE rope (rope_true), the model's controller, "
        f"paper disturbance (free-end force up to {summary['force_bound_N']:g} N)"
    )
    print(
        f"  total tracking error, gripper: {summary['tracking_error_mean']:.4f} "
        f"+- {summary['tracking_error_std']:.4f} m; free end: {summary['free_end_error_mean']:.4f} "
        f"+- {summary['free_end_error_std']:.4f} m"
    )
    for name, entry in summary["tubes"].items():
        if entry["radius"] is None:
            print(f"  {name}: no verified tube (none at the model's budget); largest deviation {entry['largest']:.4g}")
            continue
        print(
            f"  {name} tube {entry['radius']:.4g}: {entry['exits']} of {args.runs} runs left it; largest deviation "
            f"{entry['largest']:.4g} ({entry['largest'] / entry['radius']:.2f} of the radius)"
        )
    print(
        f"  runs inside X: {summary['inside_domain_fraction']:.0%}, "
        f"inputs inside U: {summary['inputs_inside_fraction']:.0%}"
    )
    print(
        f"  lumped disturbance along the true runs (model error + force, in units of the bound): largest "
        f"{summary['lumped_disturbance_max']:.3f}, above 1 at "
        f"{summary['lumped_disturbance_over_bound_fraction']:.2%} of the samples, "
        f"in {summary['runs_with_lumped_disturbance_over_bound']} of {args.runs} runs"
    )
    if args.out:
        atomic_write_json(args.out, report)
        print(f"  wrote {args.out}")
    if args.figures:
        from tubeplan.plots.rope_figures import save_rope_figures

        for path in save_rope_figures(result, report, Path(args.figures)):
            print(f"  wrote {path}")
    return 0


def register(commands: argparse._SubParsersAction) -> None:
    rope = commands.add_parser(
        "rope", help="the 10-link rope: demonstrations, learned dynamics, closed loop on the true rope (docs/rope.md)"
    )
    sub = rope.add_subparsers(dest="rope_command", required=True)
    demos = sub.add_parser("demonstrations", help="generate the expert demonstrations on the true rope (npz)")
    demos.add_argument("--out", help=f"default models/{DATA_FILE}")
    demos.add_argument("--trajectories", type=int, default=600)
    demos.add_argument("--horizon", type=float, default=1.0)
    demos.add_argument("--seed", type=int, default=0)
    demos.set_defaults(handler=cmd_demonstrations)
    fit = sub.add_parser("fit", help="fit the learned rope model to the demonstrations, with its error bound")
    fit.add_argument("--data", help=f"default models/{DATA_FILE}")
    fit.add_argument("--out", help="default models/rope_dynamics.safetensors")
    fit.add_argument("--report", help="also write the fit report (JSON) here")
    fit.add_argument("--steps", type=int, default=10000)
    fit.add_argument("--hidden", default="128,128")
    fit.add_argument(
        "--uniform-points",
        type=int,
        default=20000,
        help="uniform samples of X on which the model error is also bounded",
    )
    fit.add_argument("--seed", type=int, default=0)
    fit.set_defaults(handler=cmd_fit)
    evaluate = sub.add_parser(
        "evaluate", help="the paper's tracking protocol on the true rope, with the free end's tube"
    )
    evaluate.add_argument("--model", required=True)
    evaluate.add_argument("--runs", type=int, default=100)
    evaluate.add_argument("--horizon", type=float, default=10.0)
    evaluate.add_argument("--dt", type=float, default=0.01)
    evaluate.add_argument("--seed", type=int, default=0)
    evaluate.add_argument("--out", help="write the report (JSON)")
    evaluate.add_argument("--figures", help="write the free end's tube plot and the frame strip (png) into this folder")
    evaluate.set_defaults(handler=cmd_evaluate)

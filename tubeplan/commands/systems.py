"""The commands about systems: ``systems``, ``fit-ground-effect``, ``simulate``."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from tubeplan.commands.base import (
    CommandError,
)
from tubeplan.files import MODELS_DIR, atomic_write_json
from tubeplan.records import json_safe


def _format_box(box) -> str:
    return "[" + ", ".join(f"{lo:.4g}..{hi:.4g}" for lo, hi in zip(box.low, box.high)) + "]"


def cmd_systems(args: argparse.Namespace) -> int:
    from tubeplan.files import load_system
    from tubeplan.systems import SYSTEM_NAMES

    names = [args.name] if args.name else list(SYSTEM_NAMES)
    summaries = [load_system(name).describe() for name in names]
    if args.json:
        print(json.dumps(summaries, indent=2))
        return 0
    for name, summary in zip(names, summaries):
        system = load_system(name)
        u_eq = summary["equilibrium_input"]
        print(f"{name}: {summary['description']}")
        print(f"  n={system.n} states  {', '.join(system.state_names)}")
        print(f"  m={system.m} inputs  {', '.join(system.input_names)}")
        print(f"  p={system.p} disturbances, ||w|| <= sigma = {system.sigma:g}")
        print(f"  X  = {_format_box(system.X)}")
        print(f"  U  = {_format_box(system.U)}")
        print(f"  X0 = {_format_box(system.X0)}")
        print(f"  Xe0= {_format_box(system.Xe0)}")
        print(
            f"  equilibrium x = {np.round(system.equilibrium_state, 4).tolist()}, "
            f"u = {None if u_eq is None else np.round(u_eq, 4).tolist()}"
        )
        print(f"  outputs: {', '.join(system.outputs)}")
    return 0


def cmd_fit_ground_effect(args: argparse.Namespace) -> int:
    from tubeplan.files import save_ground_effect
    from tubeplan.systems import GROUND_EFFECT_FILE
    from tubeplan.systems.ground_effect import fit_ground_effect

    out = Path(args.out) if args.out else MODELS_DIR / GROUND_EFFECT_FILE
    fit = fit_ground_effect(seed=args.seed, steps=args.steps, samples=args.samples)
    save_ground_effect(out, fit.layers, fit.metadata())
    print(f"wrote {out}: test RMSE {fit.test_rmse:.4g} N, max error {fit.test_max_error:.4g} N")
    return 0


def cmd_simulate(args: argparse.Namespace) -> int:
    from tubeplan.evaluate.tracking import run_tracking_experiment

    model = None
    if args.model:
        from tubeplan.certify.models.model_file import load_model

        model = load_model(args.model)
        if model.system.name != args.system:
            raise CommandError(f"{args.model}: a model of {model.system.name}, not {args.system}")
    report = run_tracking_experiment(
        model=model,
        system_name=args.system,
        controller=args.controller,
        runs=args.runs,
        horizon=args.horizon,
        dt=args.dt,
        disturbance=args.disturbance,
        sigma=args.sigma,
        seed=args.seed,
    )
    if args.out:
        atomic_write_json(args.out, report)
    if args.json:
        print(json.dumps(json_safe(report), indent=2, allow_nan=False))
    else:
        summary = report["summary"]
        print(
            f"{args.system}, controller {report['config']['controller']}, {args.runs} runs of {args.horizon:g} s, "
            f"disturbance {args.disturbance} (sigma {args.sigma:g}), seed {args.seed}"
        )
        print(
            f"  total position tracking error: {summary['tracking_error_mean']:.4f} "
            f"+- {summary['tracking_error_std']:.4f}"
        )
        print(
            f"  max position deviation: median {summary['max_position_deviation_median']:.4f}, "
            f"worst {summary['max_position_deviation_max']:.4f}"
        )
        print(
            f"  runs inside the certified domain X: {summary['inside_domain_fraction']:.0%}, "
            f"inputs inside U: {summary['inputs_inside_fraction']:.0%}"
        )
        for name, radius in summary["tube_radii"].items():
            print(f"  {name} tube {radius:.4g}: {summary['tube_exits'][name]} of {args.runs} runs left it")
        if args.out:
            print(f"  wrote {args.out}")
    return 0


def register(commands: argparse._SubParsersAction) -> None:
    systems = commands.add_parser("systems", help="list the systems with their dimensions and sets")
    systems.add_argument("name", nargs="?", help="show one system only")
    systems.add_argument("--json", action="store_true", help="print JSON")
    systems.set_defaults(handler=cmd_systems)

    fit = commands.add_parser("fit-ground-effect", help="refit the Neural Lander's ground-effect network from a seed")
    fit.add_argument("--seed", type=int, default=0)
    fit.add_argument("--steps", type=int, default=3000)
    fit.add_argument("--samples", type=int, default=20000)
    fit.add_argument("--out", help="output file (default: the shipped models/ file)")
    fit.set_defaults(handler=cmd_fit_ground_effect)

    simulate = commands.add_parser(
        "simulate", help="closed-loop tracking of the paper's reference trajectories under disturbance"
    )
    simulate.add_argument("system")
    simulate.add_argument("--controller", default="lqr", choices=["lqr", "open-loop"])
    simulate.add_argument("--model", help="use this learned model's controller (and check its tubes)")
    simulate.add_argument("--runs", type=int, default=100)
    simulate.add_argument("--horizon", type=float, default=10.0)
    simulate.add_argument("--dt", type=float, default=0.01)
    simulate.add_argument("--disturbance", default="paper", choices=["paper", "constant", "wind", "none"])
    simulate.add_argument("--sigma", type=float, default=1.0)
    simulate.add_argument("--seed", type=int, default=0)
    simulate.add_argument("--json", action="store_true", help="print the full report as JSON")
    simulate.add_argument("--out", help="write the report (JSON) to this file")
    simulate.set_defaults(handler=cmd_simulate)

"""The ``tubeplan`` command.  Files are read and written, and results printed, only here."""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np

import tubeplan
from tubeplan.commands import register_all
from tubeplan.commands.base import CommandError
from tubeplan.files import MODELS_DIR, atomic_write_json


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
        print(f"  equilibrium x = {np.round(system.equilibrium_state, 4).tolist()}, "
              f"u = {None if u_eq is None else np.round(u_eq, 4).tolist()}")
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
        from tubeplan.certify.model_file import load_model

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
        print(json.dumps(report, indent=2))
    else:
        summary = report["summary"]
        print(f"{args.system}, controller {report['config']['controller']}, {args.runs} runs of {args.horizon:g} s, "
              f"disturbance {args.disturbance} (sigma {args.sigma:g}), seed {args.seed}")
        print(f"  total position tracking error: {summary['tracking_error_mean']:.4f} "
              f"+- {summary['tracking_error_std']:.4f}")
        print(f"  max position deviation: median {summary['max_position_deviation_median']:.4f}, "
              f"worst {summary['max_position_deviation_max']:.4f}")
        print(f"  runs inside the certified domain X: {summary['inside_domain_fraction']:.0%}, "
              f"inputs inside U: {summary['inputs_inside_fraction']:.0%}")
        for name, radius in summary["tube_radii"].items():
            print(f"  {name} tube {radius:.4g}: {summary['tube_exits'][name]} of {args.runs} runs left it")
        if args.out:
            print(f"  wrote {args.out}")
    return 0


def _read_train_config(args: argparse.Namespace):
    from pydantic import ValidationError

    from tubeplan.certify.trainer import TrainConfig
    from tubeplan.files import read_data_file

    values: dict = {}
    if args.config:
        path = Path(args.config)
        loaded = read_data_file(path, "config", CommandError) or {}
        if not isinstance(loaded, dict):
            raise CommandError(f"{path}: expected a mapping of settings at the top level")
        values.update(loaded)
    values["system"] = args.system
    for key in ("method", "seed", "epochs", "samples", "objective", "degree", "grid", "lambdas"):
        if getattr(args, key, None) is not None:
            values[key] = getattr(args, key)
    from tubeplan.certify.rccm import RCCMConfig

    schema: type[TrainConfig] | type[RCCMConfig]
    if values.get("method") == "rccm":
        schema = RCCMConfig
        for key in ("epochs", "samples", "objective"):  # options of the learned methods only
            if getattr(args, key, None) is not None:
                raise CommandError(f"--{key} applies to the learned methods, not to --method rccm")
    else:
        schema = TrainConfig
        for key in ("degree", "grid", "lambdas"):
            if getattr(args, key, None) is not None:
                raise CommandError(f"--{key} applies to --method rccm only")
    if args.output:
        values["outputs"] = [part.strip() for part in args.output.split(",") if part.strip()]
    _resolve_model_files(values, Path(args.config).parent if args.config else None)
    try:
        config = schema(**values)
    except ValidationError as error:
        first = error.errors()[0]
        field = ".".join(str(p) for p in first["loc"])
        raise CommandError(f"{args.config or 'arguments'}: field {field!r}: {first['msg']}") from None
    from tubeplan.files import load_system

    try:
        system = load_system(config.system)
        if hasattr(config, "build_system"):
            config.build_system(system)  # unknown outputs, stray weights and bad domains fail before training
        else:
            system.output(config.outputs)
    except ValueError as error:
        raise CommandError(f"{args.config or 'arguments'}: {error}") from None
    return config


def _resolve_model_files(values: dict, config_folder: Path | None) -> dict:
    """The model files a config names (``init_from``, ``teacher``), made absolute where they exist
    relative to the working folder, else to the config (or recipe) file, else to the repository;
    ``values`` is updated in place and returned. ``previous`` (a recipe's stage chaining) stays."""
    from tubeplan.files import PROJECT_ROOT

    bases = [Path.cwd(), *([config_folder] if config_folder is not None else []), PROJECT_ROOT]
    for key in ("init_from", "teacher"):
        named = values.get(key)
        if named and named != "previous" and not Path(named).is_absolute():
            found = next((base / named for base in bases if (base / named).exists()), None)
            if found is not None:
                values[key] = str(found)
    return values


def cmd_train(args: argparse.Namespace) -> int:
    from tubeplan.fitting import VerificationSettings

    if args.recipe:
        return _run_recipe(args)
    if not args.system or not args.out:
        raise CommandError("train needs SYSTEM and --out (or --recipe FILE)")
    config = _read_train_config(args)
    settings = VerificationSettings(samples=args.verify_samples, falsifier=_falsifier_settings(args),
                                    budget=args.budget, continuum=not getattr(args, "no_continuum", False),
                                    max_depth=getattr(args, "max_depth", 6))
    out = Path(args.out)
    _train_stage(config, settings, out, out.with_suffix(".ckpt"), args.resume)
    return 0


def _train_stage(config, settings, out: Path, checkpoint: Path, resume: bool):
    """Fit one config (train or search, choose lambda, verify, record), write the model file,
    print the report; a learned method checkpoints every epoch to ``checkpoint``."""
    import torch
    from tqdm import tqdm

    from tubeplan.certify.checkpoint import load_checkpoint, save_checkpoint
    from tubeplan.certify.model_file import save_model
    from tubeplan.files import load_fit_inputs, load_system
    from tubeplan.fitting import fit
    from tubeplan.provenance import provenance

    record_provenance = provenance(config.model_dump(), config.seed)
    if config.method == "rccm":
        model = fit(config, verification=settings, log=lambda line: print(line, flush=True),
                    provenance=record_provenance, system=load_system(config.system))
    else:
        state = None
        if resume and checkpoint.exists():
            try:
                state = load_checkpoint(checkpoint, config, load_system(config.system))
            except ValueError as error:
                raise CommandError(str(error)) from None
            print(f"resuming from {checkpoint} at epoch {state.epoch}")
        inputs = load_fit_inputs(config, need_init=state is None)
        torch.set_num_threads(max(1, torch.get_num_threads()))
        bar = tqdm(total=config.epochs, desc="epochs", unit="epoch", initial=state.epoch if state else 0)

        def on_epoch(current):
            save_checkpoint(checkpoint, config, current)
            last = current.history[-1]
            bar.set_postfix({k: f"{v:.3g}" for k, v in last.items() if k not in ("epoch",)})
            bar.update(1)
            if current.epoch == config.epochs:
                bar.close()

        model = fit(config, verification=settings, state=state, on_epoch=on_epoch, log=print,
                    provenance=record_provenance, **inputs)
        bar.close()
    save_model(out, model)
    print(f"wrote {out}")
    report = model.record["verification"]
    _print_report(report, model.record["tube_budget"])
    if "continuum" in report:
        from tubeplan.certify.continuum import ContinuumCertificate

        _print_continuum(ContinuumCertificate.from_dict(report["continuum"]))
    return model


def _run_recipe(args: argparse.Namespace) -> int:
    """All stages of a recipe in order (see tubeplan.recipes); --resume reuses the stages whose
    model file exists with the same config, and continues a stage from its checkpoint."""
    import time

    from tubeplan.certify.falsifier import FalsifierSettings
    from tubeplan.certify.model_file import ModelFileError, load_model
    from tubeplan.files import PROJECT_ROOT, read_data_file
    from tubeplan.fitting import VerificationSettings
    from tubeplan.recipes import RecipeError, parse_recipe, stage_configs, stage_verification

    path = Path(args.recipe)
    try:
        recipe = parse_recipe(read_data_file(path, "recipe", CommandError), str(path))
    except RecipeError as error:
        raise CommandError(str(error)) from None
    if args.system and args.system != recipe.system:
        raise CommandError(f"{path}: a recipe for {recipe.system!r}, not {args.system!r}")
    final = Path(args.out) if args.out else (Path(recipe.model) if Path(recipe.model).is_absolute()
                                             else PROJECT_ROOT / recipe.model)
    work = Path(args.stages_dir) if args.stages_dir else Path("runs") / "recipes" / path.stem
    stage_paths = [work / f"{k + 1}-{s.name}.safetensors" for k, s in enumerate(recipe.stages[:-1])] + [final]
    for stage in recipe.stages:
        resolved = _resolve_model_files(stage.settings(), path.parent)
        for key in ("init_from", "teacher"):
            if key in resolved:
                setattr(stage, key, resolved[key])
    try:
        configs = stage_configs(recipe, str(path), stage_paths)
    except RecipeError as error:
        raise CommandError(str(error)) from None
    began = time.perf_counter()
    for index, (stage, config) in enumerate(zip(recipe.stages, configs)):
        out = stage_paths[index]
        label = f"stage {index + 1}/{len(configs)} {stage.name!r}"
        if args.resume and out.exists():
            try:
                done = load_model(out)
            except ModelFileError:
                done = None
            recorded = done.record.get("config", {}) if done is not None else {}
            if done is not None and all(recorded.get(k) == v for k, v in config.model_dump(mode="json").items()):
                print(f"{label}: reusing {out}")
                continue
        verification = stage_verification(recipe, index)
        falsifier = (FalsifierSettings.scaled(verification.falsifier_starts, iters=verification.falsifier_iters)
                     if verification.falsifier_starts else None)
        settings = VerificationSettings(samples=verification.samples, falsifier=falsifier,
                                        budget=verification.budget)
        print(f"{label}: training into {out} (verified on {verification.samples:,} samples"
              f"{', falsifier ' + format(verification.falsifier_starts, ',') + ' starts' if falsifier else ''})",
              flush=True)
        _train_stage(config, settings, out, work / f"{index + 1}-{stage.name}.ckpt", args.resume)
        print(f"{label}: done at {time.perf_counter() - began:.0f} s", flush=True)
    return 0


def _continuum_certificate(model, report: dict, args: argparse.Namespace):
    """RCCM-P: the cell certificate over the continuum (None for learned models or --no-continuum)."""
    if model.gain is None or getattr(args, "no_continuum", False):
        return None
    from tubeplan.certify.continuum import certify_continuum

    continuum = certify_continuum(model, outputs=list(report["tubes"]), max_depth=getattr(args, "max_depth", 6))
    report["continuum"] = continuum.as_dict()
    return continuum


def _falsifier_settings(args: argparse.Namespace):
    """The falsifier of ``verify``, ``train`` and ``refine``: --quick, or --falsifier-starts S
    (0: none) and --falsifier-iters I."""
    from tubeplan.certify.falsifier import FalsifierSettings

    if getattr(args, "quick", False):
        return FalsifierSettings.quick(seed=args.seed if getattr(args, "seed", None) is not None else 0)
    starts = args.falsifier_starts
    if starts is not None and starts < 0:
        raise CommandError(f"--falsifier-starts must be >= 0, got {starts}")
    if args.falsifier_iters is not None and args.falsifier_iters < 0:
        raise CommandError(f"--falsifier-iters must be >= 0, got {args.falsifier_iters}")
    if starts == 0:
        return None
    iters = 50 if args.falsifier_iters is None else args.falsifier_iters
    return FalsifierSettings.scaled(starts or 10_000, iters=iters)


def _add_falsifier_options(parser: argparse.ArgumentParser, default_starts: int | None = None) -> None:
    parser.add_argument("--falsifier-starts", type=int, default=default_starts,
                        help="starts of the gradient falsifier on lambda_max(Q) (a quarter as many on mu, a "
                             "tenth on each output; default 10,000; 0 turns it off)")
    parser.add_argument("--falsifier-iters", type=int, help="ascent steps per start (default 50)")


def _vector(values) -> str:
    return "[" + ", ".join(f"{v:.3g}" for v in values) + "]"


def _print_report(report: dict, budget: float) -> None:
    ccm = report.get("ccm")
    if ccm:
        tube = ccm["tubes"].get(str(budget)) or next(iter(ccm["tubes"].values()))
        print(f"NN-CCM certificate: CCM condition violated at {ccm['ccm_violation_fraction']:.2%}; tube for all "
              f"states sqrt(w_bar / w_lb) eps / lambda = {tube['tube_all_states']:.4g} (w_bar {tube['w_bar']:.4g}), "
              f"with w_ub: {ccm['tube_with_w_ub']:.4g}")
    falsifier = report.get("falsifier")
    seconds = report.get("seconds", {})
    print(f"verification on {report['samples']:,} fresh samples ({report.get('boundary_fraction', 0):.0%} of them on "
          f"faces and corners of the domain; seed {report['seed']}, float64), lambda {report['lam']:g}, "
          f"sigma {report['sigma']:g}: {seconds.get('sampling', float('nan')):.0f} s")
    if falsifier:
        settings = falsifier["settings"]
        print(f"  falsifier: projected {settings['method']} ascent, {settings['iters']} steps, "
              f"{settings['starts']:,} starts on lambda_max(Q), {settings['mu_starts']:,} on mu, "
              f"{settings['output_starts']:,} per output ({falsifier['points']:,} end points): "
              f"{falsifier['seconds']:.0f} s")
    else:
        print("  falsifier: not run (random samples only: a budget-0 row then is a sampling statement)")
    budget0 = report.get("budget0")
    if budget0 and not budget0["certified"]:
        point = budget0["worst_q_point"]
        print(f"  BUDGET 0: NO TUBE. Q is not negative definite at {budget0['q_failures_random']:,} random samples"
              f" and {budget0['q_failures_falsifier']:,} falsifier points; worst lambda_max(Q) = "
              f"{budget0['worst_q_eigenvalue']:+.4g} at x = {_vector(point['x'])}, x* = {_vector(point['x_ref'])}, "
              f"u* = {_vector(point['u_ref'])}, w = {_vector(point['w'])}")
    elif budget0:
        print(f"  budget 0: C1 and C2 hold at every one of {budget0['points']:,} points (samples and falsifier "
              f"end points); worst lambda_max(Q) {budget0['worst_q_eigenvalue']:+.4g}")
    boundary = report.get("q_not_negative_fraction_boundary")
    print(f"  Q not negative definite at {report['q_not_negative_fraction']:.3%} of the uniform samples"
          + (f" and {boundary:.3%} of those on faces and corners; " if boundary is not None else "; ")
          + (f"C3 violated at {report['c3_violation_fraction']:.2%} and max |C4| {report['c4_max_abs']:.3g} "
             f"(on {report.get('c3_c4_samples', report['samples']):,})" if report.get("c3_violation_fraction")
             is not None else "C3 and C4 not checked"))
    if report.get("gain") == "explicit":
        print("  (explicit gain K = Y W^-1: the certificate is C1 and C2; C3 and C4, the conditions under which "
              "a learned controller can realise such a gain, are reported for comparison only)")
    budgets = sorted({float(b) for by_budget in report["tubes"].values() for b in by_budget} | {budget})
    header = "".join(f" {('budget 0' if b == 0 else f'{b:.1%} statistical'):>26}" for b in budgets)
    print(f"  {'output':<10}{header}")
    print(f"  {'':<10}" + "".join(f" {'radius (C1 / C2 viol.)':>26}" for _ in budgets))
    for name, by_budget in report["tubes"].items():
        cells = []
        for b in budgets:
            tube = by_budget.get(str(b))
            if tube is None:
                cells.append(f" {'-':>26}")
            elif not np.isfinite(tube["alpha"]):
                cells.append(f" {'none':>26}")
            else:
                cells.append(f" {tube['alpha'] * report['sigma']:>9.4g} ({tube['c1_violation']:.2%} / "
                             f"{tube['c2_violation']:.2%})".rjust(27))
        print(f"  {name:<10}" + "".join(cells))
    consistency = report.get("consistent_sigma")
    if consistency:
        kind = "budget 0" if consistency["budget"] == 0 else f"the {consistency['budget']:.1%} statistical tubes"
        envelope = ", ".join(f"{k} {v:.3g}" for k, v in consistency["envelope_at_sigma"].items())
        print(f"  consistent sigma (with {kind}): sigma_c = {consistency['sigma_c']:.3g}, bound by "
              f"{consistency['binding']}; the nominal's room inside X at sigma {report['sigma']:g}: {envelope} "
              "(negative: none)")
    grid = report.get("lipschitz_grid")
    if grid:
        print(f"  Proposition 1 (Lipschitz grid, constants estimated on {grid['samples']} samples): "
              f"L_C1 ~ {grid['lipschitz_c1']:.3g}, worst margin {grid['worst_margin']:.3g}: {grid['verdict']}")


def cmd_verify(args: argparse.Namespace) -> int:
    from tubeplan.certify.model_file import load_model, save_model
    from tubeplan.certify.verify import DEFAULT_BUDGETS, verify

    _single_threaded_torch()
    model = load_model(args.model, trust_unverified=args.trust_unverified)
    if args.budget is None:  # the budget the model's tubes were recorded at
        args.budget = float(model.record.get("tube_budget", 0.01))
    budgets = tuple(sorted(set(DEFAULT_BUDGETS) | {args.budget}))
    samples = args.samples if args.samples is not None else (100_000 if args.quick else 1_000_000)
    if samples < 1:
        raise CommandError(f"--samples must be positive, got {samples}")
    outputs = args.outputs.split(",") if args.outputs else None
    for name in outputs or []:
        model.system.output(name)  # unknown names fail before any work
    if args.record and outputs is not None:
        raise CommandError("--record verifies every output; drop --outputs")
    report = verify(model, samples=samples, seed=args.seed, budgets=budgets, outputs=outputs,
                    falsifier=_falsifier_settings(args))
    continuum = _continuum_certificate(model, report, args)
    from tubeplan.fitting import continuum_consistency

    continuum_consistency(model, report, continuum)
    if args.record:
        from tubeplan.fitting import record_verification

        record_verification(model, report, args.budget, continuum)
        save_model(args.model, model)
    if args.json:
        print(json.dumps(report, indent=2))
    else:
        _print_report(report, args.budget)
        if continuum is not None:
            _print_continuum(continuum)
        if args.record:
            kind = "the continuum certificate's" if continuum is not None else f"budget {args.budget:g}"
            print(f"  recorded in {args.model} (tubes: {kind}; tensor digest)")
    return 0


def _print_continuum(continuum) -> None:
    c1 = continuum.c1
    verdict = "CERTIFIED over the continuum" if continuum.certified else "NOT certified over the continuum"
    print(f"  RCCM-P cell certificate ({', '.join(continuum.coordinates.get('grid', []))} in cells, the vertices of "
          f"{', '.join(continuum.coordinates.get('vertex', []))}): {verdict}; mu {continuum.mu:.4g}, largest bound of "
          f"lambda_max(C1d) {continuum.c1_bound:+.3g}, lambda_min(W) >= {continuum.w_bound:.3g}; "
          f"{c1.evaluated:,} cell bounds, {c1.uncertified} cells left ({c1.violated} with a violated centre): "
          f"{continuum.seconds:.0f} s")
    for depth in c1.by_depth:
        widths = " x ".join(f"{2 * h:.3g}" for h in depth.get("half_width", []))
        print(f"    depth {depth.get('depth')}: cells {widths}: {depth.get('certified', 0):,} of "
              f"{depth.get('evaluated', 0):,} (cell, vertex) bounds certified")
    for name, tube in continuum.tubes.items():
        state = "certified" if continuum.certified and tube.certified else "not certified"
        print(f"    {name:<10} tube {tube.radius:.4g} ({state}; sampled b {tube.b_sampled:.4g}, "
              f"certified b {tube.b:.4g})")


def _single_threaded_torch() -> None:
    """The verifier, falsifier and attack work on batches of small matrices: on a shared 2-core
    machine one intra-op thread ran them 3-10x faster than two (thread hand-offs dominate)."""
    import os

    import torch

    if "OMP_NUM_THREADS" not in os.environ:
        torch.set_num_threads(1)


def cmd_attack(args: argparse.Namespace) -> int:
    from tubeplan.certify.model_file import load_model
    from tubeplan.files import read_data_file
    from tubeplan.sim.attack import attack

    _single_threaded_torch()
    model = load_model(args.model, trust_unverified=args.trust_unverified)
    nominal: object = args.nominal
    if args.nominal not in ("hover", "sines"):
        path = Path(args.nominal)
        plan = read_data_file(path, "plan", CommandError)
        if not isinstance(plan, dict) or not isinstance(plan.get("nominal"), dict):
            raise CommandError(f"{path}: field 'nominal': not a solved plan file (expected hover, sines or a plan.json "
                               "with a nominal trajectory)")
        nominal = plan["nominal"]
    for name, value in (("--restarts", args.restarts), ("--iters", args.iters)):
        if value is not None and value < 1:
            raise CommandError(f"{name} must be at least 1, got {value}")
    outputs = [part.strip() for part in args.outputs.split(",") if part.strip()]
    for name in outputs:
        model.system.output(name)
    result = attack(model, nominal=nominal, outputs=outputs, horizon=args.horizon, dt=args.dt,
                    restarts=args.restarts, iters=args.iters, seed=args.seed)
    data = result.as_dict()
    if args.out:
        atomic_write_json(args.out, data)
    exceeded = [w for w in result.worst.values() if w.exceeded]
    if args.json:
        print(json.dumps(data, indent=2))
    else:
        settings = result.settings
        how = (f"{settings.restarts} restarts x {settings.iters} steps of gradient ascent through RK4, rounded to "
               "bang-bang" if settings.method == "gradient" else
               f"derivative-free search of bang-bang sequences, {settings.budget} runs")
        print(f"attack on {args.model} ({result.system}, sigma {settings.sigma:g}): nominal {settings.nominal} "
              f"({settings.nominals}), {settings.horizon:g} s at dt {settings.dt:g}, w piecewise constant on "
              f"{settings.segment:g} s; {how}, plus constant and sinusoidal pushes; "
              f"{result.counts.get('simulated_runs', 0)} runs re-simulated in numpy: {result.seconds['total']:.0f} s")
        print(f"  {'output':<10} {'worst found':>12} {'by':>10} {'at t':>6} {'tube':>9} {'tube/worst':>11}")
        for name, worst in result.worst.items():
            tube = "none" if worst.tube_radius is None else f"{worst.tube_radius:.4g}"
            ratio = "-" if worst.tightness is None else f"{worst.tightness:.2f}"
            print(f"  {name:<10} {worst.deviation:>12.4g} {worst.kind:>10} {worst.time:>6.2f} {tube:>9} {ratio:>11}")
        if args.out:
            print(f"  wrote {args.out}")
    for worst in exceeded:
        print(f"tubeplan: TUBE EXCEEDED: {worst.output} deviation {worst.deviation:.4g} > tube {worst.tube_radius:.4g} "
              f"({worst.kind}, {worst.detail})", file=sys.stderr)
    return 1 if exceeded else 0


def cmd_refine(args: argparse.Namespace) -> int:
    from tubeplan.certify.model_file import load_model, save_model
    from tubeplan.certify.verify import verify

    model = load_model(args.model, trust_unverified=args.trust_unverified)
    if args.lam is not None:
        if args.lam <= 0:
            raise CommandError(f"--lam must be positive, got {args.lam}")
        model.lam = args.lam
    outputs = [part.strip() for part in args.outputs.split(",") if part.strip()]
    for name in outputs:
        model.system.output(name)  # unknown names fail before any work
    budget = float(model.record.get("tube_budget", 0.01)) if args.budget is None else args.budget
    report = verify(model, samples=args.samples, seed=args.seed, outputs=outputs,
                    budgets=(0.0, budget), lambdas=tuple(args.lambdas or ()), falsifier=_falsifier_settings(args))
    tubes = dict(model.record.get("tubes", {}))
    tubes.update({name: report["tubes"][name][str(budget)] for name in outputs})
    model.record["tubes"] = tubes
    model.record.setdefault("refinements", []).append(report)
    save_model(args.out or args.model, model)
    _print_report(report, budget)
    if report["lambda_sweep"]:
        print("  lambda sweep (tube radius at the same budget):")
        for lam, values in report["lambda_sweep"].items():
            print(f"    lambda {lam}: " + ", ".join(f"{k} {v * report['sigma']:.4g}" for k, v in values.items()))
    print(f"wrote {args.out or args.model}")
    return 0


def cmd_export(args: argparse.Namespace) -> int:
    """The learned controller as an ONNX graph, checked against the numpy controller before it is written."""
    from tubeplan.certify.model_file import load_model
    from tubeplan.certify.onnx_export import OPSET, controller_onnx, onnx_parity
    from tubeplan.files import atomic_write_bytes

    _single_threaded_torch()
    model = load_model(args.model, trust_unverified=args.trust_unverified)
    try:
        data = controller_onnx(model)
    except ValueError as error:
        raise CommandError(f"{args.model}: {error}") from None
    out = Path(args.onnx)
    if out.is_dir():
        raise CommandError(f"{out}: a folder; --onnx names the file to write")
    parity = onnx_parity(model, data, count=10_000, seed=args.seed)
    # float32 rounding gives about 1e-6 of |u| (docs in tubeplan.certify.onnx_export); 1000x that is a broken graph
    limit = 1e-3 * max(1.0, parity["max_abs_u"])
    if not parity["max_abs_difference"] <= limit:
        raise CommandError(f"{args.model}: the ONNX graph differs from the numpy controller by "
                           f"{parity['max_abs_difference']:.3g} (more than {limit:.3g}); {out} not written")
    try:
        atomic_write_bytes(out, data)
    except OSError as error:
        blocker = next((p for p in reversed(out.parents) if p.exists() and not p.is_dir()), None)
        reason = f"{blocker} is a file, not a folder" if blocker else error.strerror or str(error)
        raise CommandError(f"{out}: cannot write the ONNX file ({reason})") from None
    n, m = model.system.n, model.system.m
    print(f"wrote {out} ({len(data):,} bytes): ONNX opset {OPSET}, float32, x (N, {n}), x_ref (N, {n}), "
          f"u_ref (N, {m}) -> u (N, {m}), {model.system.name} controller of {args.model}")
    print(f"  parity with the numpy controller (float64) at {parity['count']:,} random states of the domain "
          f"(seed {parity['seed']}): max abs difference {parity['max_abs_difference']:.3g} (max |u| "
          f"{parity['max_abs_u']:.3g})")
    return 0


def cmd_benchmark(args: argparse.Namespace) -> int:
    from tubeplan.certify.model_file import load_model
    from tubeplan.evaluate import benchmarks
    from tubeplan.evaluate.plan_run import DEFAULT_MODEL

    model_paths = [Path(m) for m in (args.model or [str(MODELS_DIR / DEFAULT_MODEL)])]
    if args.what == "plan" and args.family:
        return _benchmark_plan_family(args, model_paths)
    models = {str(path): load_model(path) for path in model_paths}
    if args.what == "controller":
        repeats = args.repeats if args.repeats is not None else 2000
        result = benchmarks.controller_cost(models, repeats=repeats)
        print(f"controller cost per call, one state per call along a tracking run, {result['calls']} calls, "
              "the controllers taking turns in blocks:")
        names = [k for k in result if k != "calls"]
        base = result[names[0]]["median_s"]
        for name in names:
            r = result[name]
            if "unavailable" in r:  # e.g. the onnx row without onnxruntime
                print(f"  {name:<45} {r['unavailable']}")
                continue
            print(f"  {name:<45} median {r['median_s'] * 1e6:10.1f} us   p10 {r['p10_s'] * 1e6:10.1f}   "
                  f"p90 {r['p90_s'] * 1e6:10.1f}   x{r['median_s'] / base:.1f} of the first"
                  + (f", x{r['numpy_ratio']:.2f} of its numpy" if "numpy_ratio" in r else ""))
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
            print(json.dumps([row.to_json() for row in envelope_rows], indent=2))
        else:
            print("tube gains per unit sigma (budget 0 where certified), consistent sigma and the nominal's "
                  "envelope inside X_cert (from each model's recorded verification):")
            print(envelope_table(envelope_rows, states))
        return 0
    model_path = model_paths[0]
    model = models[str(model_path)]
    args.repeats = args.repeats if args.repeats is not None else 5
    paths = [Path(p) for p in args.scenarios] or sorted(Path("scenarios").glob("*.yaml"))
    rows = benchmarks.planning_time(paths, model, model_path, repeats=args.repeats)
    print(f"scenario file to solved trajectory, {args.repeats} runs each ({model_path}):")
    print(f"  {'scenario':<20} {'status':<14} {'median':>8} {'min':>8} {'max':>8} {'OMPL':>8} {'Ipopt':>8} "
          f"{'check':>8}")
    for row in rows:
        if "median_s" not in row:
            print(f"  {row['scenario']:<20} {row['status']:<14} {row['reason']}")
            continue
        print(f"  {row['scenario']:<20} {row['status']:<14} {row['median_s']:8.3f} {row['min_s']:8.3f} "
              f"{row['max_s']:8.3f} {row['seed_median_s']:8.3f} {row['solve_median_s']:8.3f} "
              f"{row['check_median_s']:8.3f}")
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
        _single_threaded_torch()  # the claim check runs here once, before the workers start
    results = []
    for model_path in model_paths:
        if not model_path.exists():
            raise CommandError(f"{model_path}: model file not found")
        result = plan_family(args.family, args.count, args.sigma, model_path, jobs=args.jobs, seed=args.seed,
                             closed_loop_runs=args.closed_loop_runs, trust_unverified=args.trust_unverified,
                             low=args.low, high=args.high)
        results.append(result)
        summary = result["summary"]

        def seconds(value) -> str:
            return "-" if value is None else f"{value:.3f}"

        fraction = "-" if summary["solved_fraction"] is None else f"{summary['solved_fraction']:.0%}"
        print(f"{args.family} x {args.count} at sigma {args.sigma:g}, {model_path} (--jobs {args.jobs}"
              + (", claim not re-checked: --trust-unverified" if args.trust_unverified else "") + "):")
        print(f"  connected (inflated free space joins start and goal with room for the tube): "
              f"{summary['connected']}/{summary['scenarios']}; solved {summary['solved']}/{summary['connected']} "
              f"({fraction})")
        print(f"  planning (scenario to checked trajectory, solved): median {seconds(summary['planning_median_s'])} s, "
              f"p90 {seconds(summary['planning_p90_s'])} s (CPU: median {seconds(summary['planning_cpu_median_s'])} s, "
              f"p90 {seconds(summary['planning_cpu_p90_s'])} s)")
        print(f"  failures: {summary['failures']}, median {seconds(summary['failure_median_s'])} s, max "
              f"{seconds(summary['failure_max_s'])} s (CPU max {seconds(summary['failure_cpu_max_s'])} s)")
        for status, entry in sorted(summary["failures_by_status"].items()):
            print(f"  {status}: {entry['count']} ({entry['connected']} connected)")
            for reason in entry["reasons"]:
                print(f"    {reason}")
        loop = summary["closed_loop"]
        if loop["plans"]:
            print(f"  closed loop: {loop['plans']} solved plans, {loop['runs']} runs: tube exits {loop['tube_exits']}, "
                  f"collisions {loop['collisions']}, domain exits {loop['domain_exits']}")
        else:
            print("  closed loop: not flown (--closed-loop-runs 0)")
    if args.out:
        atomic_write_json(Path(args.out), results[0] if len(results) == 1 else results)
        print(f"  wrote {args.out}")
    return 0


def _print_tube_table(models: dict) -> None:
    """The verified tubes recorded in each model file, side by side (radius at the model's sigma)."""
    names: list[str] = []
    for model in models.values():
        names += [name for name in model.tubes if name not in names]
    print("verified tube radii recorded in the model files (tubeplan verify MODEL re-checks them):")
    header = f"  {'model':<45} {'method':<7} {'lambda':>6} {'budget':>6}  {'Q not ND':>8}"
    print(header + "".join(f" {name:>9}" for name in names))
    for path, model in models.items():
        config = model.record.get("config", {})
        verification = model.record.get("verification", {})
        row = (f"  {path:<45} {config.get('method', '?'):<7} {model.lam:>6.3g} "
               f"{model.record.get('tube_budget', float('nan')):>6.3g}  "
               f"{verification.get('q_not_negative_fraction', float('nan')):>8.2%}")
        for name in names:
            tube = model.tubes.get(name)
            row += f" {tube['alpha'] * model.sigma:>9.4g}" if tube else f" {'-':>9}"
        print(row)
        ccm = verification.get("ccm")
        if ccm:
            budget = str(model.record.get("tube_budget"))
            tube = ccm["tubes"].get(budget) or next(iter(ccm["tubes"].values()))
            print(f"  {'':<45} its own CCM tube for all states: {tube['tube_all_states']:.4g}")


def cmd_batch(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from tubeplan.evaluate.batch import expand_scenarios, run_batch
    from tubeplan.evaluate.plan_run import DEFAULT_MODEL
    from tubeplan.plots.batch_figures import save_batch_figures

    _single_threaded_torch()  # the claim checks run here before the pairs are dispatched
    scenarios = expand_scenarios(args.scenarios)
    if not scenarios:
        raise CommandError(f"no scenario files match {' '.join(args.scenarios)}")
    models = [Path(m) for m in (args.model or [str(MODELS_DIR / DEFAULT_MODEL)])]
    out = Path(args.out)
    bar = tqdm(total=len(scenarios) * len(models), desc="pairs", unit="pair")

    def progress(row, counts):
        bar.set_postfix(solved=counts["solved"], failed=counts["failed"])
        bar.update(1)

    rows, summary = run_batch(scenarios, models, out, jobs=args.jobs, closed_loop_runs=args.closed_loop_runs,
                              time_limit=args.time_limit, progress=progress, engine=args.engine,
                              scheduler=args.scheduler, trust_unverified=args.trust_unverified)
    bar.close()
    figures = save_batch_figures(rows, out)
    print(f"{len(rows)} pairs ({len(scenarios)} scenarios x {len(models)} models) in {out}")
    print(f"  {'model':<28} {'solved':>8} {'rate':>6} {'median s':>9} {'p90 s':>7} {'tube exits':>10}")
    for entry in summary:
        median = "-" if entry["planning_median_s"] is None else f"{entry['planning_median_s']:.3f}"
        p90 = "-" if entry["planning_p90_s"] is None else f"{entry['planning_p90_s']:.3f}"
        print(f"  {entry['model']:<28} {entry['solved']:>4}/{entry['pairs']:<3} {entry['feasibility_rate']:>6.0%} "
              f"{median:>9} {p90:>7} {entry['tube_exits']:>10}   {entry['statuses']}")
    print(f"  wrote results.csv, results.json, summary.csv, summary.json, rows.jsonl, "
          f"{', '.join(Path(f).name for f in figures)}")
    return 0


def cmd_generate(args: argparse.Namespace) -> int:
    import yaml

    from tubeplan.files import atomic_write_text
    from tubeplan.planning.generate import generate

    scenarios = generate(args.kind, args.count, args.seed, args.low, args.high, sigma=args.sigma)
    out = Path(args.out)
    for data in scenarios:
        atomic_write_text(out / f"{data['name']}.yaml", yaml.safe_dump(data, sort_keys=False))
    print(f"wrote {len(scenarios)} {args.kind} scenarios to {out}")
    return 0


def cmd_plan(args: argparse.Namespace) -> int:
    from tubeplan.certify.model_file import load_model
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

        _single_threaded_torch()
        claim = backed_claims(model, str(model_path))
    record = run_plan(scenario, model, model_path, str(scenario_path), closed_loop=not args.no_closed_loop)
    record["model"]["claim_check"] = claim.as_dict() if claim else "skipped (--trust-unverified)"
    out = Path(args.out) if args.out else Path("runs") / scenario.name
    atomic_write_json(out / "plan.json", record)
    figures = save_plan_figures(record, out)
    timings = record["timings"]
    certified = "certified" if record["certification"]["certified"] else "not certified"
    print(f"{scenario.name}: {record['status']}, {certified}" + (f" ({record['reason']})" if record["reason"] else ""))
    print(f"  tubes: position {record['tubes']['position']:.3g} m, input {record['tubes']['input']:.3g} N "
          f"(model {model_path})")
    print(f"  certificate: {record['model']['certificate']}"
          + ("" if claim else " (claim not re-checked: --trust-unverified)"))
    print(f"  {record['certification']['reason']}")
    print(f"  planning {timings['planning_total']:.3f} s (OMPL {timings['seed']:.3f}, Ipopt {timings['solve']:.3f}, "
          f"dense check {timings['check']:.3f}" + (f"; CPU {timings['cpu']:.3f} s" if "cpu" in timings else "") + ")")
    horizon = record.get("horizon") or {}
    if horizon:
        print(f"  horizon: estimated {horizon['estimated_duration']:.1f} s from the seed path, final time capped at "
              f"{horizon['time_cap']:.1f} s, {horizon['knots']} knots (chosen by {horizon['knots_chosen_by']})")
    if record["nominal"]:
        smooth = record.get("smoothness") or {}
        print(f"  final time {record['nominal']['final_time']:.2f} s, cost {record['nominal']['cost']:.2f}, "
              f"clearance {record['min_clearance']:.3f} m"
              + (f", input rate rms {smooth['input_rate_rms']:.3g} N/s, attitude reversals "
                 f"{smooth.get('attitude_reversals', '-')}" if smooth else ""))
    for attempt in record["attempts"]:
        if attempt.get("status") != "solved" and attempt.get("reason"):
            print(f"  attempt (route {attempt.get('route', '-')}, {attempt.get('stage', '-')}): "
                  f"{attempt.get('ipopt_status', attempt['status'])}; {attempt['reason']}")
    loop = record.get("closed_loop")
    if loop:
        for kind, data in loop["kinds"].items():
            print(f"  closed loop {kind:<11} max position deviation {data['max_position_deviation']:.3f} "
                  f"(tube {data['position_tube']:.3f}), max input deviation {data['max_input_deviation']:.3f} "
                  f"(tube {data['input_tube']:.3f}), exits {data['position_tube_exits'] + data['input_tube_exits']}, "
                  f"collisions {data['collisions']}, domain exits {data['domain_exits']}"
                  + _exits_by_state(data))
    for note in record["domain_notes"]:
        print(f"  note: {note}")
    print(f"  wrote {out / 'plan.json'}, {', '.join(figures)}")
    return 0 if record["status"] == "solved" else 1


def _exits_by_state(data: dict) -> str:
    by_state = {name: count for name, count in data.get("domain_exits_by_state", {}).items() if count}
    return f" ({', '.join(f'{name} {count}' for name, count in by_state.items())})" if by_state else ""


def cmd_render(args: argparse.Namespace) -> int:
    from tubeplan.files import read_data_file
    from tubeplan.plots.plan_figures import save_plan_figures

    path = Path(args.plan)
    record = read_data_file(path, "plan", CommandError)
    if not isinstance(record, dict) or "scenario" not in record or "status" not in record:
        raise CommandError(f"{path}: not a tubeplan plan file (no 'scenario' and 'status')")
    figures = save_plan_figures(record, Path(args.out) if args.out else path.parent)
    print(f"wrote {', '.join(figures)}")
    return 0


def cmd_models_readme(args: argparse.Namespace) -> int:
    """models/README.md from models/README.template.md, each model file's record (its header only)
    and the recipes; --check: exit 1 when the file on disk differs from what would be written."""
    import difflib

    from tubeplan.evaluate.model_table import TEMPLATE_NAME, load_recipes, load_records, models_readme
    from tubeplan.files import PROJECT_ROOT, atomic_write_text

    models = Path(args.models) if args.models else MODELS_DIR
    recipes = Path(args.recipes) if args.recipes else PROJECT_ROOT / "recipes"
    template = models / TEMPLATE_NAME
    if not template.is_file():
        raise CommandError(f"{template}: template file not found")
    text = models_readme(load_records(models), load_recipes(recipes), template.read_text())
    readme = models / "README.md"
    current = readme.read_text() if readme.is_file() else ""
    if args.check:
        if current == text:
            print(f"{readme}: up to date")
            return 0
        changed = sum(1 for line in difflib.unified_diff(current.splitlines(), text.splitlines(), lineterm="", n=0)
                      if line[:1] in "+-" and line[:3] not in ("+++", "---"))
        print(f"{readme}: differs from the generated file ({changed} lines); run `tubeplan models-readme`")
        return 1
    atomic_write_text(readme, text)
    print(f"wrote {readme}" + ("" if current != text else " (unchanged)"))
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="tubeplan",
        description="Tube-certified motion planning with learned robust contraction metrics.",
    )
    parser.add_argument("--version", action="version", version=f"tubeplan {tubeplan.__version__}")
    commands = parser.add_subparsers(dest="command", metavar="COMMAND")

    systems = commands.add_parser("systems", help="list the systems with their dimensions and sets")
    systems.add_argument("name", nargs="?", help="show one system only")
    systems.add_argument("--json", action="store_true", help="print JSON")
    systems.set_defaults(handler=cmd_systems)

    fit = commands.add_parser(
        "fit-ground-effect", help="refit the Neural Lander's ground-effect network from a seed"
    )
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

    train = commands.add_parser("train", help="train an NN-RCCM controller and metric (or search an RCCM-P "
                                                 "metric by SDP), then verify it")
    train.add_argument("system", nargs="?", help="the system (not needed with --recipe)")
    train.add_argument("--recipe", help="a recipe file: every stage of one model in order (see tubeplan.recipes)")
    train.add_argument("--stages-dir", help="--recipe: where intermediate stages go (default runs/recipes/NAME)")
    train.add_argument("--method", choices=["nnrccm", "nnccm", "rccm"], default=None,
                       help="nnrccm (default), the NN-CCM baseline, or the SDP-searched RCCM-P baseline")
    train.add_argument("--output", help="training output z, e.g. position or position,input")
    train.add_argument("--objective", choices=["eigen", "tail", "paper", "distill"], default=None)
    train.add_argument("--config", help="YAML file of training settings (TrainConfig fields)")
    train.add_argument("--seed", type=int)
    train.add_argument("--epochs", type=int)
    train.add_argument("--samples", type=int)
    train.add_argument("--degree", type=int, help="rccm: total degree of W and Y")
    train.add_argument("--grid", type=int, help="rccm: grid points per metric state")
    train.add_argument("--lambdas", type=float, nargs="+", help="rccm: contraction rates of the line search")
    train.add_argument("--verify-samples", type=int, default=1_000_000)
    train.add_argument("--budget", type=float, default=None,
                       help="violation budget of the recorded tubes (default 0.01; 0 for rccm, whose grid "
                            "certificate must hold at every fresh sample)")
    _add_falsifier_options(train)
    train.add_argument("--no-continuum", action="store_true",
                       help="rccm: skip the cell certificate over the continuum")
    train.add_argument("--max-depth", type=int, default=6, help="rccm: subdivisions of a cell (default 6)")
    train.add_argument("--resume", action="store_true", help="continue from OUT's checkpoint (--recipe: and reuse "
                                                             "the stages already written with the same config)")
    train.add_argument("--out", help="the model file to write (--recipe: default the recipe's model)")
    train.set_defaults(handler=cmd_train)

    verify = commands.add_parser("verify", help="check a model's conditions at budget 0: 10^6 fresh samples "
                                                "and a gradient falsifier (statistical budget rows beside it)")
    verify.add_argument("model")
    verify.add_argument("--samples", type=int, default=None, help="fresh samples (default 1,000,000; --quick 100,000)")
    verify.add_argument("--seed", type=int, default=2024)
    verify.add_argument("--budget", type=float, default=None,
                        help="the statistical budget recorded with --record (default: the model's, 0.01 or 0 "
                             "for rccm); budget 0, 0.1% and 1% are always printed")
    verify.add_argument("--outputs", help="comma-separated outputs (default: position, input, each state)")
    verify.add_argument("--quick", action="store_true",
                        help="a fast look: 100,000 samples and 512 falsifier starts of 25 steps")
    _add_falsifier_options(verify)
    verify.add_argument("--no-continuum", action="store_true",
                        help="RCCM-P: skip the cell certificate over the continuum")
    verify.add_argument("--max-depth", type=int, default=6, help="RCCM-P: subdivisions of a cell (default 6)")
    verify.add_argument("--record", action="store_true",
                        help="write this verification, its tubes and the tensor digest into the model file")
    verify.add_argument("--trust-unverified", action="store_true",
                        help="load a file whose tensors do not match its recorded digest")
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
    _add_falsifier_options(refine)
    refine.add_argument("--trust-unverified", action="store_true",
                        help="load a file whose tensors do not match its recorded digest")
    refine.set_defaults(handler=cmd_refine)

    export = commands.add_parser("export", help="write a learned model's tracking controller as an ONNX graph "
                                                "(float32), checked against the numpy controller")
    export.add_argument("model")
    export.add_argument("--onnx", required=True, metavar="OUT.onnx", help="the ONNX file to write")
    export.add_argument("--seed", type=int, default=0, help="seed of the 10^4 parity states (default 0)")
    export.add_argument("--trust-unverified", action="store_true",
                        help="load a file whose tensors do not match its recorded digest")
    export.set_defaults(handler=cmd_export)

    bench = commands.add_parser("benchmark", help="print measured speed figures (medians)")
    bench.add_argument("what", choices=["controller", "plan", "tubes", "envelope"],
                       help="envelope: tube gains, consistent sigma and the nominal's room inside X_cert")
    bench.add_argument("scenarios", nargs="*", help="scenario files for `plan` (default: scenarios/*.yaml)")
    bench.add_argument("--model", action="append",
                       help="model file (repeat to compare controllers side by side; default: the shipped "
                            "NN-RCCM-P model)")
    bench.add_argument("--repeats", type=int, help="calls (controller, default 2000) or runs per scenario "
                                                    "(plan, default 5)")
    bench.add_argument("--json", action="store_true", help="envelope: print the rows as JSON")
    bench.add_argument("--family", choices=["forest", "gap", "corridor", "slalom", "window"],
                       help="plan: generated scenarios of this family instead of files (see --count, --sigma)")
    bench.add_argument("--count", type=int, help="plan --family: number of scenarios")
    bench.add_argument("--sigma", type=float, default=1.0, help="plan --family: disturbance bound (default 1)")
    bench.add_argument("--seed", type=int, default=0, help="plan --family: generator seed (default 0)")
    bench.add_argument("--low", type=float, help="plan --family: lowest difficulty (as `scenarios generate`)")
    bench.add_argument("--high", type=float, help="plan --family: highest difficulty")
    bench.add_argument("--jobs", type=int, default=1, help="plan --family: worker processes (default 1)")
    bench.add_argument("--closed-loop-runs", type=int, default=1,
                       help="plan --family: closed-loop runs per disturbance kind of each solved plan (0 skips)")
    bench.add_argument("--out", help="plan --family: write the rows and the summary here (JSON)")
    bench.add_argument("--trust-unverified", action="store_true",
                       help="plan --family: skip the re-check of the model's tube claim")
    bench.set_defaults(handler=cmd_benchmark)

    batch = commands.add_parser("batch", help="plan every scenario with every model (feasibility table)")
    batch.add_argument("scenarios", nargs="+", help="scenario files, folders or globs")
    batch.add_argument("--model", action="append", help="model file (repeat for several; default: the shipped one)")
    batch.add_argument("--jobs", type=int, default=1, help="worker processes")
    batch.add_argument("--out", required=True, help="output folder (a rerun skips the pairs already done)")
    batch.add_argument("--closed-loop-runs", type=int, help="override the runs per disturbance kind")
    batch.add_argument("--time-limit", type=float, default=120.0, help="seconds per pair before it times out")
    batch.add_argument("--engine", choices=["local", "dask"], default="local",
                       help="local process pool (default) or a Dask cluster")
    batch.add_argument("--scheduler", help="address of a running Dask scheduler (default: a local cluster)")
    batch.add_argument("--trust-unverified", action="store_true",
                       help="use models whose tensors do not match their digest, without re-checking their claims")
    batch.set_defaults(handler=cmd_batch)

    scenarios_cmd = commands.add_parser("scenarios", help="scenario tools")
    scenario_verbs = scenarios_cmd.add_subparsers(dest="verb", metavar="VERB", required=True)
    generate = scenario_verbs.add_parser("generate", help="write generated scenarios of controlled difficulty")
    generate.add_argument("--kind", required=True, choices=["gap", "forest", "corridor", "slalom", "window"])
    generate.add_argument("--count", type=int, required=True)
    generate.add_argument("--seed", type=int, default=0)
    generate.add_argument("--low", type=float, help="lowest difficulty value: gap, corridor or window width or "
                                                   "slalom opening (m; the narrowest), or the fewest trees")
    generate.add_argument("--high", type=float)
    generate.add_argument("--sigma", type=float, default=1.0, help="disturbance bound of the scenarios")
    generate.add_argument("--out", required=True)
    generate.set_defaults(handler=cmd_generate)

    plan = commands.add_parser("plan", help="plan a PVTOL scenario with tube-tightened constraints and fly it")
    plan.add_argument("scenario")
    plan.add_argument("--model", help="model file (default: the scenario's, else the shipped NN-RCCM-P model)")
    plan.add_argument("--out", help="output folder (default runs/<scenario name>)")
    plan.add_argument("--no-closed-loop", action="store_true", help="skip the closed-loop check")
    plan.add_argument("--trust-unverified", action="store_true",
                      help="plan with a model whose tensors do not match its digest, without re-checking its "
                           "tube claim against its networks")
    plan.set_defaults(handler=cmd_plan)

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
    attack_cmd.add_argument("--trust-unverified", action="store_true",
                            help="load a file whose tensors do not match its recorded digest")
    attack_cmd.set_defaults(handler=cmd_attack)

    render = commands.add_parser("render", help="redraw the figures of a plan file")
    render.add_argument("plan")
    render.add_argument("--out", help="output folder (default: next to the plan file)")
    render.set_defaults(handler=cmd_render)

    readme = commands.add_parser("models-readme", help="write models/README.md: its template with the tube "
                                                       "tables from every model file's record and the recipes")
    readme.add_argument("--check", action="store_true", help="write nothing; exit 1 if models/README.md is stale")
    readme.add_argument("--models", help="the models folder (default: the shipped models/)")
    readme.add_argument("--recipes", help="the recipes folder (default: the repository's recipes/)")
    readme.set_defaults(handler=cmd_models_readme)
    register_all(commands)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "handler", None):
        parser.print_help()
        return 0
    try:
        return args.handler(args)
    except (CommandError, ValueError, KeyError, FileNotFoundError, RuntimeError) as error:
        message = str(error).strip() or type(error).__name__
        print(f"tubeplan: error: {message}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("tubeplan: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())

"""``tubeplan train``: one config or a recipe of stages; fit, verify, write the model file."""

from __future__ import annotations

import argparse
from pathlib import Path

from tubeplan.commands.base import (
    CommandError,
    add_falsifier_options,
    falsifier_settings,
)
from tubeplan.commands.verify import print_continuum, print_report


def _read_train_config(args: argparse.Namespace):
    from pydantic import ValidationError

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
    from tubeplan.certify.methods import get_method

    try:
        method = get_method(values.get("method"))
    except ValueError as error:
        raise CommandError(f"field 'method': {error}") from None
    schema = method.config_class()
    if not method.learned:
        for key in ("epochs", "samples", "objective"):  # options of the learned methods only
            if getattr(args, key, None) is not None:
                raise CommandError(f"--{key} applies to the learned methods, not to --method {method.name}")
    else:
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
    relative to the working folder, else to the config (or recipe) file, else to the repository
    (an earlier name of a shipped model counts as the file of its name now: the path itself is
    kept, and the loader opens the renamed file); ``values`` is updated in place and returned.
    ``previous`` (a recipe's stage chaining) stays."""
    from tubeplan.files import PROJECT_ROOT
    from tubeplan.model_names import resolve_model_path

    bases = [Path.cwd(), *([config_folder] if config_folder is not None else []), PROJECT_ROOT]
    for key in ("init_from", "teacher"):
        named = values.get(key)
        if named and named != "previous" and not Path(named).is_absolute():
            found = next((base / named for base in bases if resolve_model_path(base / named).exists()), None)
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
    settings = VerificationSettings(
        samples=args.verify_samples,
        falsifier=falsifier_settings(args),
        budget=args.budget,
        continuum=not getattr(args, "no_continuum", False),
        max_depth=getattr(args, "max_depth", 6),
    )
    out = Path(args.out)
    _train_stage(config, settings, out, out.with_suffix(".ckpt"), args.resume)
    return 0


def _train_stage(config, settings, out: Path, checkpoint: Path, resume: bool):
    """Fit one config (train or search, choose lambda, verify, record), write the model file,
    print the report; a learned method checkpoints every epoch to ``checkpoint``."""
    import torch
    from tqdm import tqdm

    from tubeplan.certify.methods import get_method
    from tubeplan.certify.models.model_file import load_fit_inputs, save_model
    from tubeplan.files import load_checkpoint, load_system, save_checkpoint
    from tubeplan.fitting import fit
    from tubeplan.provenance import provenance

    record_provenance = provenance(config.model_dump(), config.seed)
    method = get_method(config.method)
    if not method.learned:
        model = fit(
            config,
            verification=settings,
            log=lambda line: print(line, flush=True),
            provenance=record_provenance,
            system=load_system(config.system),
        )
    elif not method.checkpoints:  # the gain form: its teacher or its starting model, no checkpoints
        from tubeplan.certify.methods import method_of_record
        from tubeplan.certify.models.model_file import load_model

        init = load_model(config.init_from) if config.init_from else None
        teacher = load_model(config.teacher) if config.teacher and not config.init_from else None
        if init is not None and method_of_record(init.record) is not method:
            raise CommandError(f"{config.init_from}: not a model of method {method.name}")
        model = fit(
            config,
            verification=settings,
            log=lambda line: print(line, flush=True),
            provenance=record_provenance,
            system=load_system(config.system),
            init=init,
            teacher=teacher,
        )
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

        model = fit(
            config,
            verification=settings,
            state=state,
            on_epoch=on_epoch,
            log=print,
            provenance=record_provenance,
            **inputs,
        )
        bar.close()
    save_model(out, model)
    print(f"wrote {out}")
    report = model.verification
    if report is not None:
        print_report(report, model.metadata.tube_budget or 0.0)
        if report.continuum is not None:
            from tubeplan.certify.certification.continuum import ContinuumCertificate

            print_continuum(ContinuumCertificate.from_dict(report.continuum.to_data()))
    return model


def _run_recipe(args: argparse.Namespace) -> int:
    """All stages of a recipe in order (see tubeplan.recipes); --resume reuses the stages whose
    model file exists with the same config, and continues a stage from its checkpoint."""
    import time

    from tubeplan.certify.certification.falsifier import FalsifierSettings
    from tubeplan.certify.models.model_file import ModelFileError, load_model
    from tubeplan.files import PROJECT_ROOT, read_data_file
    from tubeplan.fitting import VerificationSettings
    from tubeplan.model_names import resolve_model_path
    from tubeplan.recipes import RecipeError, parse_recipe, stage_configs, stage_verification

    path = resolve_model_path(args.recipe)  # a recipe is named as its model: earlier names still work
    try:
        recipe = parse_recipe(read_data_file(path, "recipe", CommandError), str(path))
    except RecipeError as error:
        raise CommandError(str(error)) from None
    if args.system and args.system != recipe.system:
        raise CommandError(f"{path}: a recipe for {recipe.system!r}, not {args.system!r}")
    if recipe.combines:
        return _run_certificates(args, path, recipe)
    if args.from_scratch:
        from tubeplan.evaluate.model_table import load_recipes
        from tubeplan.recipes import from_scratch

        try:
            recipe = from_scratch(recipe, str(path), load_recipes(path.parent, path.parent.parent), PROJECT_ROOT)
        except RecipeError as error:
            raise CommandError(str(error)) from None
    final = (
        Path(args.out)
        if args.out
        else (Path(recipe.model) if Path(recipe.model).is_absolute() else PROJECT_ROOT / recipe.model)
    )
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
    if args.dry_run:
        print(f"{path}: {len(configs)} stage{'s' if len(configs) != 1 else ''} for {recipe.system}")
        for index, (stage, config) in enumerate(zip(recipe.stages, configs)):
            check = stage_verification(recipe, index)
            start = getattr(config, "init_from", None) or "nothing"
            print(
                f"  {index + 1:>2}. {stage.name}: from {start} into {stage_paths[index]} "
                f"({getattr(config, 'epochs', '-')} epochs; verified on {check.samples:,} samples, "
                f"{check.falsifier_starts:,} falsifier starts)"
            )
        return 0
    began = time.perf_counter()
    for index, (stage, config) in enumerate(zip(recipe.stages, configs)):
        out = stage_paths[index]
        label = f"stage {index + 1}/{len(configs)} {stage.name!r}"
        if args.resume and out.exists():
            try:
                done = load_model(out)
            except ModelFileError:
                done = None
            recorded = done.record.config if done is not None else {}
            if done is not None and all(recorded.get(k) == v for k, v in config.model_dump(mode="json").items()):
                print(f"{label}: reusing {out}")
                continue
        verification = stage_verification(recipe, index)
        falsifier = (
            FalsifierSettings.scaled(verification.falsifier_starts, iters=verification.falsifier_iters)
            if verification.falsifier_starts
            else None
        )
        settings = VerificationSettings(samples=verification.samples, falsifier=falsifier, budget=verification.budget)
        print(
            f"{label}: training into {out} (verified on {verification.samples:,} samples"
            f"{', falsifier ' + format(verification.falsifier_starts, ',') + ' starts' if falsifier else ''})",
            flush=True,
        )
        _train_stage(config, settings, out, work / f"{index + 1}-{stage.name}.ckpt", args.resume)
        print(f"{label}: done at {time.perf_counter() - began:.0f} s", flush=True)
    return 0


def _run_certificates(args: argparse.Namespace, path: Path, recipe) -> int:
    """A recipe of several certificates: each certificate's recipe run as a recipe of its own, in
    the order named, into the model file it names (with this command's --resume, --from-scratch
    and --dry-run; --stages-dir holds their intermediate stages), each certificate then verified
    with this recipe's ``verify`` and the tubes intersected into its model, written only once all
    of them are verified (see tubeplan.recipes)."""
    import copy

    from tubeplan.certify.certification.falsifier import FalsifierSettings
    from tubeplan.certify.certification.several import CertificateMismatch
    from tubeplan.certify.certification.verify import DEFAULT_BUDGETS, verify
    from tubeplan.certify.models.model_file import LearnedModel, load_model, save_model
    from tubeplan.certify.models.values import with_certificates
    from tubeplan.commands.verify import print_combination
    from tubeplan.files import PROJECT_ROOT, read_data_file
    from tubeplan.fitting import record_verification
    from tubeplan.recipes import RecipeError, certificate_recipe_path, parse_recipe

    final = (
        Path(args.out)
        if args.out
        else (Path(recipe.model) if Path(recipe.model).is_absolute() else PROJECT_ROOT / recipe.model)
    )
    made: dict[str, Path] = {}
    ran: set[str] = set()
    for name, named in recipe.certificates.items():
        source = certificate_recipe_path(path, named, PROJECT_ROOT)
        where = f"{path}: field 'certificates.{name}'"
        if not source.exists():
            raise CommandError(f"{where}: no recipe file {named}")
        try:
            own = parse_recipe(read_data_file(source, "recipe", CommandError), str(source))
        except RecipeError as error:
            raise CommandError(f"{where}: {error}") from None
        if own.combines:
            raise CommandError(f"{where}: {named} combines certificates itself; a certificate's recipe has stages")
        if own.system != recipe.system:
            raise CommandError(f"{where}: {named} is a recipe for {own.system!r}, not {recipe.system!r}")
        # a certificate is written where its own recipe says: the others may start from it there
        made[name] = Path(own.model) if Path(own.model).is_absolute() else PROJECT_ROOT / own.model
        print(f"certificate {name!r}: {source}", flush=True)
        chain = [str(source.resolve())]
        if args.from_scratch:  # the chain the certificates share runs once, into its own files
            from tubeplan.evaluate.model_table import load_recipes
            from tubeplan.recipes import makers

            try:
                found = makers(own, str(source), load_recipes(source.parent, source.parent.parent), PROJECT_ROOT)
            except RecipeError as error:
                raise CommandError(str(error)) from None
            chain = [str((source.parent.parent / maker).resolve()) for maker, _ in found] + chain
        for step in chain:
            if step in ran:
                continue
            ran.add(step)
            inner = copy.copy(args)
            inner.recipe, inner.out, inner.from_scratch = step, None, False
            inner.stages_dir = str(Path(args.stages_dir) / Path(step).stem) if args.stages_dir else None
            code = _run_recipe(inner)
            if code:
                return code
    check = recipe.combined_verification()
    if args.dry_run:
        print(
            f"{path}: then each of {', '.join(recipe.certificates)} verified on {check.samples:,} samples, "
            f"{check.falsifier_starts:,} falsifier starts, and combined into {final}"
        )
        return 0
    falsifier = None
    if check.falsifier_starts:
        falsifier = FalsifierSettings.scaled(check.falsifier_starts, iters=check.falsifier_iters)
    budget = 0.0 if check.budget is None else check.budget
    views = {}
    for name, file in made.items():
        view = load_model(file)
        if not isinstance(view, LearnedModel) or view.record.method != "nnrccm" or view.certificates:
            raise CommandError(f"{file}: certificate {name!r}: only learned NN-RCCM models of one metric combine")
        print(
            f"certificate {name!r}: verifying on {check.samples:,} samples"
            f"{', falsifier ' + format(check.falsifier_starts, ',') + ' starts' if falsifier else ''}",
            flush=True,
        )
        report = verify(
            view,
            samples=check.samples,
            budgets=tuple(sorted(set(DEFAULT_BUDGETS) | {budget})),
            falsifier=falsifier,
        )
        record_verification(view, report, budget)
        print_report(report, budget)
        views[name] = view
    try:
        model = with_certificates(next(iter(views)), views)
    except CertificateMismatch as error:
        raise CommandError(f"{path}: {error}") from None
    save_model(final, model)
    print_combination(model)
    print(f"wrote {final}")
    return 0


def register(commands: argparse._SubParsersAction) -> None:
    train = commands.add_parser(
        "train", help="train an NN-RCCM controller and metric (or search an RCCM-P metric by SDP), then verify it"
    )
    train.add_argument("system", nargs="?", help="the system (not needed with --recipe)")
    train.add_argument("--recipe", help="a recipe file: every stage of one model in order (see tubeplan.recipes)")
    train.add_argument("--stages-dir", help="--recipe: where intermediate stages go (default runs/recipes/NAME)")
    train.add_argument(
        "--method",
        choices=["nnrccm", "nnccm", "rccm"],
        default=None,
        help="nnrccm (default), the NN-CCM baseline, or the SDP-searched RCCM-P baseline",
    )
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
    train.add_argument(
        "--budget",
        type=float,
        default=None,
        help="violation budget of the recorded tubes (default 0.01; 0 for rccm, whose grid "
        "certificate must hold at every fresh sample)",
    )
    add_falsifier_options(train)
    train.add_argument("--no-continuum", action="store_true", help="rccm: skip the cell certificate over the continuum")
    train.add_argument("--max-depth", type=int, default=6, help="rccm: subdivisions of a cell (default 6)")
    train.add_argument(
        "--resume",
        action="store_true",
        help="continue from OUT's checkpoint (--recipe: and reuse the stages already written with the same config)",
    )
    train.add_argument("--out", help="the model file to write (--recipe: default the recipe's model)")
    train.add_argument(
        "--from-scratch",
        action="store_true",
        help="--recipe: first run the recipes that make its starting model (recursively), so one command "
        "trains the whole chain from nothing; their stages go to the stages folder, not models/",
    )
    train.add_argument(
        "--dry-run", action="store_true", help="--recipe: list the stages (and where each starts and writes), then stop"
    )
    train.set_defaults(handler=cmd_train)

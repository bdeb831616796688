"""``tubeplan reproduce --out DIR [--quick] [--systems ...]``: the paper's evaluation regenerated
from tubeplan (Table 2, the tracking-error curves, the tube-size and input-tube figures, the
controller execution time, the violation fractions, the motion-planning figure, the claims not
reproduced) with the paper's figures beside ours, into DIR with ``REPORT.md``.

``--quick`` evaluates the model files in ``models/`` (discovered from each file's record);
without it every recipe in ``recipes/`` is retrained into ``DIR/models`` first (subprocesses of
``tubeplan train --recipe``, chained so that a recipe that starts from another's model starts
from the retrained one) and those are evaluated.  The experiments are
:mod:`tubeplan.paper`; the figures :mod:`tubeplan.plots.reproduce_figures`; this
module reads and writes the files and prints.  File schemas: ``docs/reproduce.md``.
"""

from __future__ import annotations

import argparse
import csv
import io
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from tubeplan.commands.base import CommandError, single_threaded_torch
from tubeplan.records import json_safe

SECTIONS = ("table2", "feedback", "tubes", "timing", "violations", "planning")
PLANNING_SCENARIO = "scenarios/zhao2022_nnrccm.yaml"
"""The published PVTOL scenario (Zhao et al. 2022) at sigma = 1, naming the plannable NN-RCCM-P
model (z = positions and inputs, the paper's planning design)."""

QUICK: dict[str, int | None] = {"geodesic_runs": 5, "sweep_samples": 5000, "timing_calls": 600, "planning_runs": 2}
FULL: dict[str, int | None] = {
    "geodesic_runs": 100,
    "sweep_samples": 100_000,
    "timing_calls": 2000,
    "planning_runs": None,
}


def _write_csv(path: Path, header: tuple[str, ...] | list[str], rows: list[list[Any]]) -> None:
    from tubeplan.files import atomic_write_text

    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(header)
    writer.writerows(["" if v is None else v for v in row] for row in rows)
    atomic_write_text(path, buffer.getvalue())


def _write_table(out: Path, stem: str, record) -> None:
    """``stem``.json and ``stem``.csv of a record with ``to_json``, ``CSV_COLUMNS`` and ``csv_rows``."""
    from tubeplan.files import atomic_write_json

    atomic_write_json(out / f"{stem}.json", record.to_data())
    _write_csv(out / f"{stem}.csv", type(record).CSV_COLUMNS, record.csv_rows())


def _write_figure(path: Path, draw, *records, notes: list[str] | None = None) -> None:
    """``draw(*records)`` saved as a PNG; a figure that fails to draw is a note, not the end of the run
    (its JSON and CSV are written already)."""
    from tubeplan.files import atomic_write_bytes

    try:
        figure = draw(*records)
        buffer = io.BytesIO()
        figure.savefig(buffer, format="png", dpi=110)
    except Exception as error:  # noqa: BLE001 - the data files stand without the picture
        message = f"{path.name} not drawn: {type(error).__name__}: {error}"
        _say(f"  {message}")
        if notes is not None:
            notes.append(message)
        return
    atomic_write_bytes(path, buffer.getvalue())


def _say(message: str) -> None:
    print(message, flush=True)


def _discover(models_dir: Path, systems: list[str]):
    """The model entries of ``models_dir`` (each file's record: system and method) and the records."""
    from tubeplan.evaluate.model_table import read_record
    from tubeplan.paper import model_entry
    from tubeplan.records import ModelRecord

    entries, records = [], {}
    for path in sorted(models_dir.glob("*.safetensors")):
        try:
            record = read_record(path)
        except Exception as error:  # noqa: BLE001 - an unreadable file is skipped and reported
            _say(f"  skipped {path}: {error}")
            continue
        if not record or not record.get("system"):
            continue
        typed = ModelRecord.from_data(record)
        entry = model_entry(path.stem, str(path), typed)
        if entry is None or entry.system not in systems:
            continue
        entries.append(entry)
        records[path.stem] = typed
    return entries, records


def _load(entry, cache: dict[str, Any]):
    """The model of ``entry`` (loaded once), or the reason it cannot be."""
    from tubeplan.certify.models.model_file import load_model

    if entry.name not in cache:
        try:
            cache[entry.name] = load_model(entry.path)
        except Exception as error:  # noqa: BLE001 - a row with its reason, not the end of the run
            cache[entry.name] = f"cannot load {entry.path}: {error}"
    return cache[entry.name]


def retrain_recipe(data: dict[str, Any], models_dir: Path, produced: set[str]) -> dict[str, Any]:
    """A recipe (parsed YAML) rewritten for the full run: its model written into ``models_dir``, and
    every stage's ``init_from`` / ``teacher`` naming a model another recipe makes (a file name in
    ``produced``) pointed at the retrained one in ``models_dir``.  Returns a new mapping."""
    import copy

    data = copy.deepcopy(data)
    data["model"] = str((models_dir / Path(str(data["model"])).name).resolve())
    for stage in data.get("stages", []):
        for key in ("init_from", "teacher"):
            value = stage.get(key)
            if value and value != "previous" and Path(str(value)).name in produced:
                stage[key] = str((models_dir / Path(str(value)).name).resolve())
    return data


def _retrain(
    out: Path, systems: list[str], recipes: dict[str, Any], root: Path, only: list[str] | None = None
) -> dict[str, Any]:
    """Every recipe of ``systems`` (or the ones named in ``only``) retrained into out/models (in
    dependency order), each a ``tubeplan train --recipe`` subprocess logged to out/logs; returns per
    recipe its return code, seconds and log."""
    import yaml

    from tubeplan.files import atomic_write_text
    from tubeplan.paper import recipe_order

    models_dir, recipe_dir, logs = out / "models", out / "recipes", out / "logs"
    for folder in (models_dir, recipe_dir, logs):
        folder.mkdir(parents=True, exist_ok=True)
    produced = {Path(r.model).name for r in recipes.values()}
    results: dict[str, Any] = {}
    for name in recipe_order(recipes):
        recipe = recipes[name]
        if recipe.system not in systems or (only and name not in only):
            continue
        data = retrain_recipe(yaml.safe_load((root / "recipes" / f"{name}.yaml").read_text()), models_dir, produced)
        target = Path(data["model"])
        path = recipe_dir / f"{name}.yaml"
        atomic_write_text(path, yaml.safe_dump(data, sort_keys=False))
        log = logs / f"train_{name}.log"
        command = [
            sys.executable,
            "-m",
            "tubeplan",
            "train",
            "--recipe",
            str(path),
            "--out",
            str(target),
            "--stages-dir",
            str(out / "stages" / name),
            "--resume",
        ]
        stages = recipe.parts_label()
        _say(f"  training {name} ({stages}): {' '.join(command[1:])} > {log}")
        began = time.perf_counter()
        with open(log, "w") as handle:
            code = subprocess.run(command, stdout=handle, stderr=subprocess.STDOUT, cwd=root).returncode
        results[name] = {
            "returncode": code,
            "seconds": time.perf_counter() - began,
            "log": str(log),
            "model": str(target),
        }
        _say(f"    {'done' if code == 0 else f'FAILED (exit {code})'} in {results[name]['seconds']:.0f} s")
    return results


@dataclass
class ReproduceRun:
    """What the sections of one reproduction share: its settings, the models, and what each
    section has produced (the later sections and the claims read the earlier ones)."""

    args: argparse.Namespace
    out: Path
    systems: list[str]
    models_dir: Path
    entries: list[Any]
    records: dict[str, Any]
    primary: dict[tuple[str, str], Any]
    invocation: str
    geodesic_runs: int
    sweep_samples: int
    timing_calls: int
    planning_runs: int | None
    cache: dict[str, Any] = field(default_factory=dict)
    figure_files: list[Any] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    seconds: dict[str, float] = field(default_factory=dict)
    table: Any = None
    feedback: Any = None
    tubes: Any = None
    timings: list[Any] = field(default_factory=list)
    violations: list[Any] = field(default_factory=list)
    planning: Any = None
    geodesic_per_run: list[float] = field(default_factory=list)
    slow_geodesic: list[str] = field(default_factory=list)
    """RCCM-P models whose 100 runs do not fit --quick."""


def _table2(run: ReproduceRun) -> None:
    """Table 2 and the tracking-error curves."""
    from tubeplan import paper as rp
    from tubeplan.plots import reproduce_figures as figures

    args, out, systems, entries, primary = run.args, run.out, run.systems, run.entries, run.primary
    cache, figure_files, notes, seconds, invocation = (
        run.cache,
        run.figure_files,
        run.notes,
        run.seconds,
        run.invocation,
    )
    geodesic_runs, geodesic_per_run, slow_geodesic = run.geodesic_runs, run.geodesic_per_run, run.slow_geodesic
    models_dir = run.models_dir
    started = time.perf_counter()
    rows = []
    references: dict[tuple, Any] = {}  # drawn once per system, domain, runs and seed
    for system in systems:
        for method in rp.METHODS:
            entry = primary.get((system, method))
            if entry is None:
                rows.append(
                    rp.table2_row(
                        system, method, reason=rp.missing_reason(system, method, str(models_dir)), seed=args.seed
                    )
                )
                continue
            others = [e for e in entries if e.system == system and e.method == method and e is not entry]
            for candidate in [entry, *others]:
                model = _load(candidate, cache)
                is_primary = candidate is entry
                runs, note = args.runs, None
                if candidate.method == "rccm" and not isinstance(model, str):
                    # decided by the controller's kind, never by a measured time, so that the
                    # report is the same on a busy machine: a geodesic that solves an NLP at every
                    # control step flies --geodesic-runs; a closed-form one (a constant metric) all
                    closed_form = bool(getattr(model.numpy_controller(), "closed_form", False))
                    fits = args.quick and args.geodesic_runs is None and closed_form
                    if not fits:
                        slow_geodesic.append(candidate.name)
                        runs = geodesic_runs
                        how = "its controller solves a geodesic NLP at every control step"
                        if args.quick and not is_primary:
                            rows.append(
                                rp.table2_row(
                                    system,
                                    method,
                                    entry=candidate,
                                    primary=False,
                                    seed=args.seed,
                                    reason=f"not run in --quick ({how}; the full run runs it)",
                                )
                            )
                            continue
                        if runs < args.runs:
                            why = "--quick; the full run uses" if args.quick else "--geodesic-runs; the default is"
                            note = f"{runs} runs, not {args.runs}: {how} ({why} {args.runs})"
                if isinstance(model, str):
                    rows.append(
                        rp.table2_row(system, method, entry=candidate, primary=is_primary, reason=model, seed=args.seed)
                    )
                    continue
                key = rp.references_key(model.system, runs, args.seed)
                if key not in references:
                    references[key] = rp.paper_references(model.system, runs, seed=args.seed)
                row = rp.table2_row(
                    system,
                    method,
                    model,
                    candidate,
                    runs=runs,
                    seed=args.seed,
                    primary=is_primary,
                    note=note,
                    references=references[key],
                )
                rows.append(row)
                if candidate.name in slow_geodesic and row.seconds and row.runs:
                    geodesic_per_run.append(row.seconds / row.runs)
                shown = (
                    "none (" + str(row.reason) + ")"
                    if row.mean is None
                    else f"{row.mean:.4f} +- {row.std:.4f} ({row.runs} runs, {row.seconds:.0f} s)"
                )
                _say(f"  table 2: {system} {row.label} {candidate.name}: {shown}")
    table = rp.Table2(rows=rp.choose_cells(rows), seed=args.seed, horizon=10.0, dt=0.01, sigma=1.0)
    primary = rp.cell_models(entries, table)  # the later sections name the cell's chosen model
    _write_table(out, "table2", table)
    _write_csv(
        out / "tracking_error.csv",
        ("system", "method", "model", "t", "mean", "std"),
        [
            [r.system, r.method, r.model, t, m, s]
            for r in rows
            if r.primary and r.curve
            for t, m, s in zip(r.curve.t, r.curve.mean, r.curve.std)
        ],
    )
    _write_figure(out / "tracking_error.png", figures.tracking_error_figure, table, notes=notes)
    figure_files += [
        rp.FigureFile(
            "Table 2: total position tracking error",
            ["table2.json", "table2.csv"],
            f"{invocation} (one cell: tubeplan simulate SYSTEM --model MODEL --runs {args.runs} --seed {args.seed})",
            "Table 2 (all cells, beside ours)",
        ),
        rp.FigureFile(
            "tracking-error curves (log scale, mean +- one std)",
            ["tracking_error.png", "tracking_error.csv", "table2.json"],
            invocation,
            "Fig. 2 (curves, no published numbers; Table 2 in the legend)",
        ),
    ]
    seconds["table2"] = time.perf_counter() - started
    _say(rp.table2_text(table))
    run.table, run.primary = table, primary


def _feedback(run: ReproduceRun) -> None:
    """Linear feedback on the same protocol: can a feedback inside U reach the paper's figures?"""
    from tubeplan import paper as rp
    from tubeplan.plots import reproduce_figures as figures

    args, out, systems, figure_files = run.args, run.out, run.systems, run.figure_files
    notes, seconds, invocation = run.notes, run.seconds, run.invocation
    table = run.table
    from tubeplan.files import load_system
    from tubeplan.paper import feedback as fb

    started = time.perf_counter()
    feedback_rows, feedback_failures = [], []
    for system in systems:
        if system not in rp.PAPER_TABLE2:
            continue
        sets = fb.frontier_sets(system)
        try:
            plant = load_system(system, sets=sets)
            references = rp.paper_references(plant, args.runs, seed=args.seed)
            if isinstance(references, Exception):
                raise references
            system_rows = fb.feedback_rows(plant, references, seed=args.seed)
        except Exception as error:  # noqa: BLE001 - a system without rows is a failure with its reason
            feedback_failures.append({"system": system, "reason": f"{type(error).__name__}: {error}"})
            continue
        feedback_rows += system_rows
        best = fb.FeedbackFrontier(system_rows, args.seed).best_inside_u(system)
        _say(
            f"  feedback: {system} ({sets} sets): {len(system_rows)} LQR rows; best inside U "
            + (f"{best.mean:.4f} (|K| {best.gain:.3g})" if best is not None and best.mean is not None else "none")
        )
    feedback = fb.FeedbackFrontier(feedback_rows, args.seed, feedback_failures)
    _write_table(out, "feedback", feedback)
    _write_figure(out / "feedback.png", figures.feedback_figure, feedback, table, notes=notes)
    figure_files.append(
        rp.FigureFile(
            "linear feedback on the same protocol: tracking error against inputs outside U",
            ["feedback.png", "feedback.json", "feedback.csv"],
            f"{invocation} (LQR gains of the equilibrium, unclipped and clipped to U, {args.runs} runs)",
            "Table 2 (is the paper's figure reachable inside U?)",
        )
    )
    seconds["feedback"] = time.perf_counter() - started
    run.feedback = feedback


def _tubes(run: ReproduceRun) -> None:
    """Tube sizes over lambda."""
    from tubeplan import paper as rp
    from tubeplan.plots import reproduce_figures as figures

    args, out, systems, primary, cache = run.args, run.out, run.systems, run.primary, run.cache
    figure_files, notes, seconds, invocation = run.figure_files, run.notes, run.seconds, run.invocation
    sweep_samples = run.sweep_samples
    started = time.perf_counter()
    sweeps, failures = [], []
    for (system, method), entry in sorted(
        primary.items(), key=lambda item: (systems.index(item[0][0]), rp.METHODS.index(item[0][1]))
    ):
        model = _load(entry, cache)
        if isinstance(model, str):
            failures.append({"system": system, "method": method, "model": entry.name, "reason": model})
            continue
        try:
            found = rp.tube_sweep(model, entry, samples=sweep_samples, seed=args.seed + 2024)
        except Exception as error:  # noqa: BLE001 - a row with its reason
            failures.append(
                {
                    "system": system,
                    "method": method,
                    "model": entry.name,
                    "reason": f"{type(error).__name__}: {error}",
                }
            )
            continue
        sweeps += found
        for s in found:
            _say(
                f"  tubes: {entry.name} {s.quantity}: recorded {rp.fmt(s.recorded_radius)} ({s.recorded_basis}); "
                f"over lambda {rp.plus_minus(s.mean, s.std)} at {len(s.available)} of {len(s.lambdas)} rates"
            )
    tubes = rp.TubeFigure(sweeps=sweeps, failures=failures)
    _write_table(out, "tubes", tubes)
    _write_figure(out / "tube_position.png", figures.tube_figure, tubes, "position", notes=notes)
    _write_figure(out / "tube_input.png", figures.tube_figure, tubes, "input", notes=notes)
    refine = f"tubeplan refine MODEL --outputs position,input --lambdas {' '.join(map(str, rp.DEFAULT_LAMBDAS))}"
    figure_files += [
        rp.FigureFile(
            "tube sizes over lambda in [0.5, 2.0] (position; NN-CCM: all states)",
            ["tube_position.png", "tubes.json", "tubes.csv"],
            f"{invocation} (per model, as: {refine})",
            "Fig. 3 (bars, no published numbers)",
        ),
        rp.FigureFile(
            "input tubes over lambda in [0.5, 2.0]",
            ["tube_input.png", "tubes.json", "tubes.csv"],
            f"{invocation} (per model, as: {refine})",
            "Fig. 4 (bars, no published numbers)",
        ),
    ]
    seconds["tubes"] = time.perf_counter() - started
    run.tubes = tubes


def _no_timing(system: str, reason: str):
    """The timing row of a system whose two controllers could not be timed, with the reason."""
    from tubeplan import paper as rp

    return rp.ControllerTiming(system=system, calls=0, rows=[], ratio_numpy=None, ratio_torch=None, reason=reason)


def _timing(run: ReproduceRun) -> None:
    """Controller execution time."""
    from tubeplan import paper as rp
    from tubeplan.files import atomic_write_json
    from tubeplan.plots import reproduce_figures as figures

    out, systems, primary, cache = run.out, run.systems, run.primary, run.cache
    figure_files, notes, seconds, invocation = run.figure_files, run.notes, run.seconds, run.invocation
    timings, timing_calls = run.timings, run.timing_calls
    started = time.perf_counter()
    for system in systems:
        nn, geodesic = primary.get((system, "nnrccm")), primary.get((system, "rccm"))
        if nn is None or geodesic is None:
            continue
        nn_model, rccm_model = _load(nn, cache), _load(geodesic, cache)
        if isinstance(nn_model, str) or isinstance(rccm_model, str):
            timings.append(_no_timing(system, nn_model if isinstance(nn_model, str) else str(rccm_model)))
            continue
        try:
            timing = rp.controller_timing(nn_model, nn, rccm_model, geodesic, repeats=timing_calls)
        except Exception as error:  # noqa: BLE001 - a row with its reason
            timings.append(_no_timing(system, f"{type(error).__name__}: {error}"))
            _say(f"  controller time, {system}: failed ({type(error).__name__}: {error})")
            continue
        timings.append(timing)
        _say(
            f"  controller time, {system}: "
            + ", ".join(f"{r.label} {1e3 * r.median_s:.3g} ms" for r in timing.rows if r.median_s is not None)
            + f"; ratio {rp.fmt(timing.ratio_torch)}x (torch), {rp.fmt(timing.ratio_numpy)}x (numpy); paper 50x"
        )
    atomic_write_json(out / "controller_time.json", [t.to_data() for t in timings])
    _write_csv(
        out / "controller_time.csv", rp.ControllerTiming.CSV_COLUMNS, [row for t in timings for row in t.csv_rows()]
    )
    _write_figure(out / "controller_time.png", figures.controller_time_figure, timings, notes=notes)
    models = " ".join(
        f"--model {e.path}" for s in systems for e in (primary.get((s, "nnrccm")), primary.get((s, "rccm"))) if e
    )
    figure_files.append(
        rp.FigureFile(
            "controller execution time (side by side, one run)",
            ["controller_time.png", "controller_time.json", "controller_time.csv"],
            f"{invocation} (as: tubeplan benchmark controller {models} --repeats {timing_calls})",
            "Fig. 5: about 50x",
        )
    )
    seconds["timing"] = time.perf_counter() - started


def _violations(run: ReproduceRun) -> None:
    """Violations and the budget-0 status (recorded: no computing)."""
    from tubeplan import paper as rp
    from tubeplan.files import atomic_write_json
    from tubeplan.plots import reproduce_figures as figures

    out, systems, entries, records = run.out, run.systems, run.entries, run.records
    primary, figure_files, notes, invocation = run.primary, run.figure_files, run.notes, run.invocation
    violations = [rp.violation_record(e, records[e.name]) for e in entries]
    atomic_write_json(out / "violations.json", [v.to_data() for v in violations])
    _write_csv(out / "violations.csv", rp.ViolationRecord.CSV_COLUMNS, [v.csv_row() for v in violations])
    drawn = sorted(
        (v for v in violations if primary.get((v.system, v.method)) and primary[(v.system, v.method)].name == v.model),
        key=lambda v: (systems.index(v.system), rp.METHODS.index(v.method)),
    )
    _write_figure(out / "violations.png", figures.violation_figure, drawn, notes=notes)
    figure_files.append(
        rp.FigureFile(
            "violation fractions of C1..C4 (training history, test verification) and budget-0 status",
            ["violations.png", "violations.json", "violations.csv"],
            f"{invocation} (from each model's record, as: tubeplan verify MODEL --record)",
            "Fig. 6 (bars, no published numbers)",
        )
    )
    run.violations = violations


def _planning(run: ReproduceRun) -> None:
    """Motion planning: the published PVTOL scenario at sigma = 1."""
    from tubeplan import paper as rp
    from tubeplan.files import PROJECT_ROOT, atomic_write_json, load_scenario
    from tubeplan.plots import reproduce_figures as figures

    out, entries, records, primary, cache = run.out, run.entries, run.records, run.primary, run.cache
    figure_files, notes, seconds, invocation = run.figure_files, run.notes, run.seconds, run.invocation
    planning_runs = run.planning_runs
    started = time.perf_counter()
    scenario_path = PROJECT_ROOT / PLANNING_SCENARIO
    scenario = load_scenario(scenario_path)
    if planning_runs is not None:
        scenario = scenario.model_copy(
            update={"closed_loop": scenario.closed_loop.model_copy(update={"runs": planning_runs})}
        )
    rows_p = []
    ccm = rp.planning_ccm_entry(entries, records, primary.get(("pvtol", "nnccm")))
    if ccm is not None:
        rows_p.append(rp.ccm_planning_row(scenario, PLANNING_SCENARIO, ccm, records[ccm.name]))
        model = _load(ccm, cache)
        if not isinstance(model, str):
            ccm_row = rp.planning_row(scenario, PLANNING_SCENARIO, model, ccm)
            ccm_row.label = "NN-CCM (tubeplan's RCCM verifier on its networks)"
            rows_p.append(ccm_row)
    planner_name = Path(scenario.model or "pvtol_nnrccm_position_input.safetensors").stem
    nn = next((e for e in entries if e.name == planner_name), None) or primary.get(("pvtol", "nnrccm"))
    if nn is not None:
        model = _load(nn, cache)
        if isinstance(model, str):
            rows_p.append(
                rp.PlanningRow(
                    label=nn.label,
                    model=nn.name,
                    tube_kind="-",
                    position_tube=None,
                    status="failed",
                    reason=model,
                    certificate=nn.certificate,
                )
            )
        else:
            rows_p.append(rp.planning_row(scenario, PLANNING_SCENARIO, model, nn))
    planning = rp.PlanningFigure(
        scenario_file=PLANNING_SCENARIO,
        scenario=scenario.model_dump(mode="json"),
        sigma=float(scenario.sigma),
        rows=rows_p,
    )
    plan_files = []
    for prow in rows_p:
        if prow.plan is not None:
            name = f"plan_{prow.model}.json"
            atomic_write_json(out / name, json_safe(prow.plan))
            plan_files.append(name)
        _say(f"  planning: {prow.label}: {prow.status}" + (f" ({prow.reason})" if prow.reason else ""))
    data = planning.to_data()
    for item in data["rows"]:
        item["plan"] = f"plan_{item['model']}.json" if item["plan"] is not None else None
    atomic_write_json(out / "motion_planning.json", data)
    _write_figure(out / "motion_planning.png", figures.motion_planning_figure, planning, notes=notes)
    figure_files.append(
        rp.FigureFile(
            "motion planning: the published PVTOL scenario at sigma = 1",
            ["motion_planning.png", "motion_planning.json", *plan_files],
            f"{invocation} (as: tubeplan plan {PLANNING_SCENARIO} "
            "[--model models/pvtol_nnccm_position.safetensors])"
            + (f"; {planning_runs} closed-loop runs per disturbance kind" if planning_runs is not None else ""),
            "Fig. 7: NN-CCM's goal unsafe, NN-RCCM-P plans and flies",
        )
    )
    seconds["planning"] = time.perf_counter() - started
    run.planning = planning


SECTION_STEPS = (
    ("table2", _table2),
    ("feedback", _feedback),
    ("tubes", _tubes),
    ("timing", _timing),
    ("violations", _violations),
    ("planning", _planning),
)
"""The report's sections in order (``--skip`` names them); each reads what the earlier ones left in
the :class:`ReproduceRun` and adds its own."""


def cmd_reproduce(args: argparse.Namespace) -> int:
    """The reproduction with numpy's BLAS on one thread: its tables must not depend on the machine,
    and OpenBLAS's results move in the last bit with its thread count (a tracking curve's std was
    0.003134610143928729 with two threads and 0.0031346101439287295 with one)."""
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=1, user_api="blas"):
        return _reproduce(args)


def _reproduce(args: argparse.Namespace) -> int:
    from tubeplan import paper as rp
    from tubeplan.evaluate.model_table import load_recipes
    from tubeplan.files import PROJECT_ROOT, atomic_write_json, atomic_write_text
    from tubeplan.provenance import provenance
    from tubeplan.systems import SYSTEM_NAMES

    began = time.perf_counter()
    seconds: dict[str, float] = {}
    single_threaded_torch()
    systems = list(args.systems or SYSTEM_NAMES)
    unknown = [s for s in systems if s not in SYSTEM_NAMES]
    if unknown:
        raise CommandError(f"--systems: unknown system(s) {', '.join(unknown)}; known: {', '.join(SYSTEM_NAMES)}")
    if args.runs < 1:
        raise CommandError(f"--runs must be at least 1, got {args.runs}")
    mode = "quick" if args.quick else "full"
    defaults = QUICK if args.quick else FULL
    geodesic_runs = args.geodesic_runs if args.geodesic_runs is not None else min(args.runs, defaults["geodesic_runs"])
    sweep_samples = int(args.sweep_samples or defaults["sweep_samples"] or 0)
    timing_calls = int(args.timing_calls or defaults["timing_calls"] or 0)
    planning_runs = args.planning_runs if args.planning_runs is not None else defaults["planning_runs"]
    skip = set(args.skip or ())
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    recipes = rp.recipes_by_name(load_recipes(PROJECT_ROOT / "recipes", PROJECT_ROOT))
    notes: list[str] = []
    training: dict[str, Any] = {}
    if args.models_dir:
        models_dir = Path(args.models_dir)
    elif args.quick:
        models_dir = PROJECT_ROOT / "models"
    else:
        models_dir = out / "models"
    shipped_entries, shipped_records = _discover(PROJECT_ROOT / "models", systems)
    if args.estimate or not args.quick:
        estimate = rp.full_run_estimate(
            {n: r for n, r in recipes.items() if r.system in systems},
            shipped_records,
            geodesic_rows=sum(1 for e in shipped_entries if e.method == "rccm"),
            geodesic_seconds_per_run=args.geodesic_seconds_per_run,
        )
        _say(
            f"full run, an estimate: about {rp.minutes_text(estimate.total_s)} (training from documented or recorded "
            f"times, verification from the recorded seconds; unknown for {', '.join(estimate.unknown) or 'none'})"
        )
        if args.estimate:
            atomic_write_json(out / "full_run_estimate.json", estimate.to_data())
            for r in estimate.recipes:
                _say(
                    f"  {r.recipe:<28} training {rp.minutes_text(r.training_s):>10}  verification "
                    f"{rp.minutes_text(r.verification_s):>10}  ({r.basis})"
                )
            _say(f"wrote {out / 'full_run_estimate.json'}")
            return 0
    if not args.quick and not args.models_dir:
        which = f"the recipes {', '.join(args.recipes)}" if args.recipes else f"every recipe of {', '.join(systems)}"
        _say(f"retraining {which} into {models_dir} (the full run)")
        unknown_recipes = sorted(set(args.recipes or ()) - set(recipes))
        if unknown_recipes:
            raise CommandError(f"--recipes: no recipe named {', '.join(unknown_recipes)} in recipes/")
        training = _retrain(out, systems, recipes, PROJECT_ROOT, args.recipes)
        atomic_write_json(out / "training.json", training)
        failed = [n for n, t in training.items() if t["returncode"] != 0]
        if failed:
            notes.append(f"retraining failed for {', '.join(failed)} (logs in {out / 'logs'}); their rows say so")
        seconds["training"] = time.perf_counter() - began
    entries, records = _discover(models_dir, systems)
    if not args.systems:
        systems = rp.reported_systems(systems, entries)
    primary = rp.primary_models(entries)
    cache: dict[str, Any] = {}
    figure_files: list[rp.FigureFile] = []
    invocation = f"tubeplan reproduce --out {out}{' --quick' if args.quick else ''}" + (
        f" --systems {' '.join(args.systems)}" if args.systems else ""
    )
    files = f"{len(entries)} model file{'s' if len(entries) != 1 else ''}"
    _say(f"tubeplan reproduce ({mode}): {files} of {', '.join(systems)} in {models_dir}")
    for entry in entries:
        _say(f"  {entry.name}: {entry.system} {entry.label} (z = {', '.join(entry.outputs)}; {entry.certificate})")

    run = ReproduceRun(
        args=args,
        out=out,
        systems=systems,
        models_dir=models_dir,
        entries=entries,
        records=records,
        primary=primary,
        invocation=invocation,
        geodesic_runs=geodesic_runs,
        sweep_samples=sweep_samples,
        timing_calls=timing_calls,
        planning_runs=planning_runs,
        cache=cache,
        figure_files=figure_files,
        notes=notes,
        seconds=seconds,
    )
    for name, step in SECTION_STEPS:
        if name not in skip and (name != "planning" or "pvtol" in systems):
            step(run)
    table, feedback, tubes, timings = run.table, run.feedback, run.tubes, run.timings
    violations, planning = run.violations, run.planning
    geodesic_per_run, slow_geodesic = run.geodesic_per_run, run.slow_geodesic

    claims = rp.unreproduced_claims(
        table, tubes, timings, violations, entries, planning=planning, records=records, feedback=feedback
    )
    atomic_write_json(out / "claims.json", [c.to_data() for c in claims])
    estimate = rp.full_run_estimate(
        {n: r for n, r in recipes.items() if r.system in systems},
        shipped_records,
        geodesic_rows=(
            len(slow_geodesic) if "table2" not in skip else sum(1 for e in shipped_entries if e.method == "rccm")
        ),
        geodesic_seconds_per_run=(sum(geodesic_per_run) / len(geodesic_per_run) if geodesic_per_run else None),
        measured={name: float(t["seconds"]) for name, t in training.items()},
    )
    atomic_write_json(out / "full_run_estimate.json", estimate.to_data())
    figure_files += [
        rp.FigureFile(
            "claims of the paper, measured", ["claims.json"], invocation, "the paper's text and its public code"
        ),
        rp.FigureFile(
            "full-run time estimate", ["full_run_estimate.json"], f"tubeplan reproduce --out {out} --estimate", "-"
        ),
    ]
    if training:
        figure_files.append(rp.FigureFile("retraining (full run)", ["training.json", "logs/"], invocation, "-"))
    if args.quick:
        notes.append(
            f"--quick: the shipped model files of {models_dir} (every model each file's record names a "
            f"system and method for); RCCM-P rows with {geodesic_runs} runs"
        )
    seconds["total"] = time.perf_counter() - began
    report = rp.ReproduceReport(
        mode=mode,
        systems=systems,
        seed=args.seed,
        models_dir=str(models_dir),
        entries=entries,
        table2=table,
        feedback=feedback,
        tubes=tubes,
        timing=timings,
        violations=violations,
        planning=planning,
        claims=claims,
        estimate=estimate,
        figures=figure_files,
        seconds=seconds,
        notes=notes,
        provenance=provenance(
            {
                "mode": mode,
                "systems": systems,
                "runs": args.runs,
                "geodesic_runs": geodesic_runs,
                "sweep_samples": sweep_samples,
                "timing_calls": timing_calls,
                "planning_runs": planning_runs,
                "skip": sorted(skip),
            },
            args.seed,
        ),
    )
    atomic_write_json(out / "report.json", report.to_data())
    atomic_write_text(out / "REPORT.md", rp.render_report(report))
    not_reproduced = [c for c in claims if c.verdict == "not reproduced"]
    _say(f"claims not reproduced: {len(not_reproduced)} of {len(claims)} (REPORT.md lists each with its reason)")
    _say(f"full run, an estimate: about {rp.minutes_text(estimate.total_s)}")
    _say(f"wrote {out / 'REPORT.md'} and {len(figure_files)} tables and figures in {seconds['total']:.0f} s")
    return 0


def register(commands: argparse._SubParsersAction) -> None:
    parser = commands.add_parser("reproduce", help="regenerate the paper's evaluation (Table 2, figures, REPORT.md)")
    parser.add_argument("--out", required=True, help="folder to write REPORT.md, the figures, JSON and CSV into")
    parser.add_argument(
        "--quick",
        action="store_true",
        help="evaluate the shipped models in models/ (default: retrain every recipe into OUT/models)",
    )
    parser.add_argument("--systems", nargs="+", help="only these systems (default: all)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the tracking runs (the paper's protocol)")
    parser.add_argument("--runs", type=int, default=100, help="tracking runs per model (default 100, the paper's)")
    parser.add_argument(
        "--geodesic-runs", type=int, help="runs for RCCM-P's geodesic controller (default 5 with --quick, else --runs)"
    )
    parser.add_argument(
        "--sweep-samples",
        type=int,
        help="fresh samples per model for the lambda sweep (default 5,000 with --quick, else 100,000)",
    )
    parser.add_argument("--timing-calls", type=int, help="controller calls per controller (default 600 / 2000)")
    parser.add_argument(
        "--planning-runs",
        type=int,
        help="closed-loop runs per disturbance kind of the planning figure (default 2 with --quick, "
        "else the scenario's)",
    )
    parser.add_argument(
        "--recipes",
        nargs="+",
        metavar="NAME",
        help="full run: retrain only these recipes (names in recipes/, e.g. pvtol_rccm_position_input)",
    )
    parser.add_argument("--models-dir", help="evaluate the model files of this folder instead (no retraining)")
    parser.add_argument("--skip", nargs="+", choices=SECTIONS, help="leave these parts out")
    parser.add_argument("--estimate", action="store_true", help="print the full run's estimated time and exit")
    parser.add_argument("--geodesic-seconds-per-run", type=float, default=18.0, help=argparse.SUPPRESS)
    parser.set_defaults(handler=cmd_reproduce)

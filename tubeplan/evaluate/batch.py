"""Batch feasibility evaluation: every scenario against every model, in worker processes.

Each (scenario, model) pair is isolated: a bad file, a solver crash or a time-out becomes a
row with its status and reason.  Completed rows are appended to ``rows.jsonl`` in the output
folder as they arrive, so a rerun with the same folder skips the pairs already done.

Row columns (CSV and JSON): scenario, scenario_file, model, model_file, status, reason,
kind, difficulty (from generated scenarios), expect, seed_s, solve_s, check_s, planning_s
(stage timings in seconds), final_time, cost, min_clearance (nominal path to the true
obstacles, m), position_tube, input_tube (radii used), max_position_deviation,
max_input_deviation (closed loop, worst over all runs), tube_exits, collisions, domain_exits
(counts of closed-loop runs), closed_loop_runs, proof (what proves an ``infeasible`` row:
empty, start, goal, separated, narrow or time), knots (of the solved or last route), solves (Ipopt
solves over all routes and stages).
"""

from __future__ import annotations

import csv
import functools
import glob
import io
import json
import signal
import statistics
import threading
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor, as_completed
from multiprocessing import get_context
from pathlib import Path
from typing import Any

import numpy as np

from tubeplan.files import atomic_write_json, atomic_write_text
from tubeplan.records import BatchResult, json_safe

COLUMNS = [
    "scenario",
    "scenario_file",
    "model",
    "model_file",
    "status",
    "reason",
    "kind",
    "difficulty",
    "expect",
    "seed_s",
    "solve_s",
    "check_s",
    "planning_s",
    "final_time",
    "cost",
    "min_clearance",
    "position_tube",
    "input_tube",
    "max_position_deviation",
    "max_input_deviation",
    "tube_exits",
    "collisions",
    "domain_exits",
    "closed_loop_runs",
    "proof",
    "knots",
    "solves",
]


def expand_scenarios(items: list[str]) -> list[Path]:
    """Files, folders (their *.yaml) and glob patterns, sorted and without duplicates."""
    paths: list[Path] = []
    for item in items:
        path = Path(item)
        if path.is_dir():
            paths.extend(sorted(path.glob("*.yaml")) + sorted(path.glob("*.yml")))
        elif any(ch in item for ch in "*?["):
            paths.extend(Path(p) for p in sorted(glob.glob(item)))
        else:
            paths.append(path)  # a missing file becomes a row with its reason
    unique = list(dict.fromkeys(p.resolve() for p in paths))
    return sorted(unique)


class _Timeout(Exception):
    pass


def _alarm(signum, frame):  # pragma: no cover - runs in workers
    raise _Timeout()


@functools.lru_cache(maxsize=8)
def cached_model(path: str, trust_unverified: bool = False):
    """The model, its tube claim re-checked against its networks (cached per digest on disk)
    unless ``trust_unverified``."""
    from tubeplan.certify.models.model_file import load_model
    from tubeplan.evaluate.claims import backed_claims

    model = load_model(path, trust_unverified=trust_unverified)
    if not trust_unverified:
        backed_claims(model, path)
    return model


def _empty_row(scenario: Path, model: Path) -> dict[str, Any]:
    row: dict[str, Any] = {column: None for column in COLUMNS}
    row.update(scenario=scenario.stem, scenario_file=str(scenario), model=model.stem, model_file=str(model))
    return row


def run_pair(
    scenario_file: str,
    model_file: str,
    closed_loop_runs: int | None,
    time_limit: float,
    plans_dir: str | None = None,
    trust_unverified: bool = False,
) -> dict[str, Any]:
    """Plan one pair and summarise it as a row; never raises.  With ``plans_dir`` the full plan
    record is kept there as <scenario>__<model>.json.  A model whose tube claim its networks
    do not back gives the row status ``claim_not_backed``."""
    import torch

    from tubeplan.certify.models.model_file import ModelFileError
    from tubeplan.evaluate.claims import ClaimNotBacked
    from tubeplan.evaluate.plan_run import run_plan
    from tubeplan.files import load_scenario
    from tubeplan.scenario import ScenarioError

    torch.set_num_threads(1)
    scenario_path, model_path = Path(scenario_file), Path(model_file)
    row = _empty_row(scenario_path, model_path)
    # The alarm needs the main thread (true in pool workers); elsewhere (a Dask worker thread)
    # the Ipopt and OMPL time limits still bound each pair.
    use_alarm = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGALRM, _alarm) if use_alarm else None
    if use_alarm:
        signal.setitimer(signal.ITIMER_REAL, time_limit)
    try:
        scenario = load_scenario(scenario_path)
        row["expect"] = scenario.expect
        if scenario.generator is not None:
            row["kind"], row["difficulty"] = scenario.generator.kind, scenario.generator.difficulty
        if closed_loop_runs is not None:
            scenario = scenario.model_copy(
                update={"closed_loop": scenario.closed_loop.model_copy(update={"runs": closed_loop_runs})}
            )
        model = cached_model(str(model_path), trust_unverified)
        record = run_plan(scenario, model, model_path, str(scenario_path))
    except _Timeout:
        row.update(status="timeout", reason=f"no result within {time_limit:g} s")
        return row
    except ClaimNotBacked as error:
        row.update(status="claim_not_backed", reason=str(error))
        return row
    except (ScenarioError, ModelFileError, FileNotFoundError) as error:
        row.update(status="invalid_input", reason=str(error))
        return row
    except Exception as error:  # a crash in one pair must not end the batch
        row.update(status="crashed", reason=f"{type(error).__name__}: {error}")
        return row
    finally:
        if use_alarm:
            signal.setitimer(signal.ITIMER_REAL, 0)
            signal.signal(signal.SIGALRM, previous)
    if plans_dir is not None:
        atomic_write_json(Path(plans_dir) / f"{row['scenario']}__{row['model']}.json", record.to_data())
    timings = record.timings
    row.update(
        status=record.status.value,
        reason=record.reason,
        seed_s=timings.get("seed"),
        solve_s=timings.get("solve"),
        check_s=timings.get("check"),
        planning_s=timings.get("planning_total"),
        min_clearance=record.min_clearance,
        position_tube=record.tubes.position,
        input_tube=record.tubes.input,
        proof=record.proof,
        knots=record.horizon.get("knots"),
        solves=len(record.attempts),
    )
    if record.nominal is not None:
        row.update(final_time=record.nominal.final_time, cost=record.nominal.cost)
    loop = record.closed_loop
    if loop is not None and loop.kinds:
        kinds = loop.kinds.values()
        row.update(
            max_position_deviation=max(k.max_position_deviation for k in kinds),
            max_input_deviation=max(k.max_input_deviation for k in kinds),
            tube_exits=sum(max(k.position_tube_exits, k.input_tube_exits) for k in kinds),
            collisions=loop.collisions,
            domain_exits=loop.domain_exits,
            closed_loop_runs=loop.runs_per_kind * len(loop.kinds),
        )
    return row


def _read_done(path: Path) -> dict[tuple[str, str], dict[str, Any]]:
    done: dict[tuple[str, str], dict[str, Any]] = {}
    if path.exists():
        for line in path.read_text().splitlines():
            try:
                row = json.loads(line)
                done[(row["scenario_file"], row["model_file"])] = row
            except (json.JSONDecodeError, KeyError):
                continue  # a line cut by an interrupted run is simply redone
    return done


def summarise(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per model: pairs, solved, feasibility rate, median and 90th-percentile planning time
    (solved pairs), closed-loop tube exits, collisions and failures by status."""
    summary = []
    for model in sorted({row["model"] for row in rows}):
        mine = [row for row in rows if row["model"] == model]
        solved = [row for row in mine if row["status"] == "solved"]
        times = [row["planning_s"] for row in solved if row["planning_s"] is not None]
        statuses: dict[str, int] = {}
        for row in mine:
            statuses[row["status"]] = statuses.get(row["status"], 0) + 1
        summary.append(
            {
                "model": model,
                "pairs": len(mine),
                "solved": len(solved),
                "feasibility_rate": len(solved) / len(mine) if mine else 0.0,
                "planning_median_s": statistics.median(times) if times else None,
                "planning_p90_s": float(np.quantile(times, 0.9)) if times else None,
                "tube_exits": sum(row["tube_exits"] or 0 for row in solved),
                "collisions": sum(row["collisions"] or 0 for row in solved),
                "statuses": statuses,
            }
        )
    return summary


def _csv(rows: list[dict[str, Any]], columns: list[str]) -> str:
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=columns, extrasaction="ignore")
    writer.writeheader()
    for row in rows:
        writer.writerow({k: ("" if row.get(k) is None else row[k]) for k in columns})
    return buffer.getvalue()


def run_batch(
    scenarios: list[Path],
    models: list[Path],
    out: Path,
    jobs: int = 1,
    closed_loop_runs: int | None = None,
    time_limit: float = 120.0,
    progress: Callable[[dict[str, Any], dict[str, int]], None] | None = None,
    engine: str = "local",
    scheduler: str | None = None,
    trust_unverified: bool = False,
) -> BatchResult:
    """Run every pair not yet in ``out/rows.jsonl``; write results.csv/json and summary.csv/json
    and return them as one record.

    ``engine`` "local" uses a process pool of ``jobs`` workers; "dask" submits the pairs to a
    Dask cluster: the one at ``scheduler`` (an address such as tcp://host:8786, for several
    machines that share the scenario and model paths) or a local cluster of ``jobs`` workers.
    """
    if engine not in ("local", "dask"):
        raise ValueError(f"unknown batch engine {engine!r}; known: local, dask")
    out.mkdir(parents=True, exist_ok=True)
    journal = out / "rows.jsonl"
    done = _read_done(journal)
    pairs = [(str(s), str(m.resolve())) for s in scenarios for m in models]
    todo = [pair for pair in pairs if pair not in done]
    counts = {
        "solved": sum(1 for p in pairs if p in done and done[p]["status"] == "solved"),
        "failed": sum(1 for p in pairs if p in done and done[p]["status"] != "solved"),
        "skipped": len(pairs) - len(todo),
    }

    def record(row: dict[str, Any]) -> None:
        done[(row["scenario_file"], row["model_file"])] = row
        with journal.open("a") as stream:
            stream.write(json.dumps(json_safe(row), allow_nan=False) + "\n")
            stream.flush()
        counts["solved" if row["status"] == "solved" else "failed"] += 1
        if progress:
            progress(row, counts)

    plans_dir = str(out / "plans")
    if todo and not trust_unverified:
        warm_claim_cache(sorted({m for _, m in todo}))
    arguments = (closed_loop_runs, time_limit, plans_dir, trust_unverified)
    if todo and engine == "dask":
        _run_on_dask(todo, jobs, scheduler, arguments, record)
    elif todo and jobs <= 1:
        for scenario, model in todo:
            record(run_pair(scenario, model, *arguments))
    elif todo:
        with ProcessPoolExecutor(max_workers=jobs, mp_context=get_context("spawn")) as pool:
            futures = {pool.submit(run_pair, s, m, *arguments): (s, m) for s, m in todo}
            for future in as_completed(futures):
                scenario, model = futures[future]
                try:
                    row = future.result()
                except Exception as error:  # the worker process itself died
                    row = _empty_row(Path(scenario), Path(model))
                    row.update(status="crashed", reason=f"worker failed: {type(error).__name__}: {error}")
                record(row)
    rows = sorted((done[pair] for pair in pairs), key=lambda r: (r["scenario_file"], r["model_file"]))
    summary = summarise(rows)
    result = BatchResult.from_data({"columns": COLUMNS, "rows": rows, "summary": summary})
    atomic_write_json(out / "results.json", result.to_data())
    atomic_write_text(out / "results.csv", _csv(rows, COLUMNS))
    atomic_write_json(out / "summary.json", summary)
    summary_columns = [
        "model",
        "pairs",
        "solved",
        "feasibility_rate",
        "planning_median_s",
        "planning_p90_s",
        "tube_exits",
        "collisions",
    ]
    atomic_write_text(out / "summary.csv", _csv(summary, summary_columns))
    return result


def warm_claim_cache(model_files: list[str]) -> None:
    """Check each model's claim once here, so that the workers read the result from the cache
    instead of all computing it at once; any failure is left for the pairs to report as rows."""
    for model_file in model_files:
        try:
            cached_model(model_file)
        except Exception:  # noqa: BLE001 - reported per pair by run_pair
            pass


def _run_on_dask(todo, jobs: int, scheduler: str | None, arguments: tuple, record) -> None:
    try:
        from dask.distributed import Client, LocalCluster
        from dask.distributed import as_completed as dask_completed
    except ImportError:
        raise ValueError("the dask engine needs dask[distributed]: pip install 'tubeplan[distributed]'") from None
    cluster = (
        None
        if scheduler
        else LocalCluster(n_workers=max(1, jobs), threads_per_worker=1, processes=True, dashboard_address=None)
    )
    try:
        with Client(scheduler or cluster) as client:
            futures = {client.submit(run_pair, s, m, *arguments, pure=False): (s, m) for s, m in todo}
            for future in dask_completed(futures):
                scenario, model = futures[future]
                try:
                    row = future.result()
                except Exception as error:  # the worker died or the task could not run
                    row = _empty_row(Path(scenario), Path(model))
                    row.update(status="crashed", reason=f"worker failed: {type(error).__name__}: {error}")
                record(row)
    finally:
        if cluster is not None:
            cluster.close()

"""The outputs a refactoring must not change, from one checkout, written to a folder to diff.

    .venv/bin/python scripts/snapshot_outputs.py SOURCE OUT [--models GLOB] [--scenarios GLOB]
    diff -r OUT_BEFORE OUT_AFTER

SOURCE is a checkout of tubeplan (for example a ``git worktree`` of the commit before the change);
its package is imported in place of the installed one. For every shipped model, ``tubeplan
verify`` on 20,000 samples and a short falsifier (the same code paths as the full verification,
at a size that runs in seconds); for every shipped scenario, ``tubeplan plan`` with its closed
loop, keeping plan.json. Wall-clock seconds are the only thing removed from either: they are the
one part that may differ between two runs of the same code.
"""

from __future__ import annotations

import argparse
import json
import re
import subprocess
import sys
from pathlib import Path

SECONDS = re.compile(r"\b\d+(\.\d+)? ?(s|ms)\b")
RUNNER = (
    "import sys; sys.meta_path[:] = [f for f in sys.meta_path if 'editable' not in repr(f)]; "
    "sys.path.insert(0, {source!r}); from tubeplan.cli import main; sys.exit(main(sys.argv[1:]))"
)
TIMING_KEYS = {"seconds", "solve_seconds", "wall_seconds", "elapsed", "planning_seconds", "closed_loop_seconds"}


def tubeplan(source: Path, *args: str) -> subprocess.CompletedProcess[str]:
    code = RUNNER.format(source=str(source.resolve()))
    return subprocess.run([sys.executable, "-c", code, *args], capture_output=True, text=True, cwd=source)


def normalised(text: str, source: Path) -> str:
    """``text`` without wall-clock seconds and with the checkout's path spelled ``<source>``."""
    return SECONDS.sub("<s>", text.replace(str(source.resolve()), "<source>"))


def without_timings(value):
    """``value`` (parsed JSON) with every wall-clock field set to null."""
    if isinstance(value, dict):
        timing = TIMING_KEYS
        return {k: (None if k in timing or k.endswith("_seconds") else without_timings(v)) for k, v in value.items()}
    if isinstance(value, list):
        return [without_timings(v) for v in value]
    return value


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("source", type=Path)
    parser.add_argument("out", type=Path)
    parser.add_argument("--models", default="*.safetensors")
    parser.add_argument("--scenarios", default="*.yaml")
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    for model in sorted((args.source / "models").glob(args.models)):
        if model.stem in ("rope_dynamics", "neural_lander_ground_effect"):
            continue  # a learned dynamics model, not a certificate
        done = tubeplan(
            args.source,
            "verify",
            str(model.relative_to(args.source)),
            "--samples",
            "20000",
            "--falsifier-starts",
            "200",
            "--falsifier-iters",
            "10",
            "--no-continuum",
        )
        text = normalised(done.stdout + done.stderr, args.source) + f"\nexit {done.returncode}\n"
        (args.out / f"verify_{model.stem}.txt").write_text(text)
        print(f"verify {model.stem}: exit {done.returncode}", flush=True)
    for scenario in sorted((args.source / "scenarios").glob(args.scenarios)):
        folder = args.out / f"plan_{scenario.stem}"
        done = tubeplan(args.source, "plan", str(scenario.relative_to(args.source)), "--out", str(folder.resolve()))
        (args.out / f"plan_{scenario.stem}.txt").write_text(
            normalised(done.stdout + done.stderr, args.source) + f"\nexit {done.returncode}\n"
        )
        plan = folder / "plan.json"
        if plan.exists():
            data = without_timings(json.loads(normalised(plan.read_text(), args.source).replace("<s>", "")))
            (args.out / f"plan_{scenario.stem}.json").write_text(json.dumps(data, indent=1, sort_keys=True))
        for stray in folder.glob("*"):
            stray.unlink()
        folder.rmdir()
        print(f"plan {scenario.stem}: exit {done.returncode}", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

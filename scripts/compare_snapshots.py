"""Compare two folders written by scripts/snapshot_outputs.py, file by file, byte for byte, after
spelling every earlier model name as its name now (tubeplan/model_names.py), so a snapshot taken
before the models were renamed compares with one taken after.

    .venv/bin/python scripts/compare_snapshots.py BEFORE AFTER     # exit 1 on any difference
"""

from __future__ import annotations

import difflib
import json
import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from tubeplan.model_names import ALIASES  # noqa: E402

NAMES = re.compile(
    r"(?<![A-Za-z0-9_])(" + "|".join(sorted(map(re.escape, ALIASES), key=len, reverse=True)) + r")(?![A-Za-z0-9_])"
)


def current(text: str) -> str:
    return NAMES.sub(lambda match: ALIASES[match.group(1)], text)


VOLATILE_KEYS = {"provenance", "timings", "conversion_s"}
"""What two runs of the same code differ in: when, where and from which commit they ran, and how
long each part took."""
PHASE_TIMES = re.compile(r"\((OMPL|seed)[^)]*\)")
OUT_PATHS = re.compile(r"/\S+/runs/identity/(before|after)/")


def comparable(name: str, text: str) -> str:
    """``text`` with its volatile parts removed: wall-clock phase times and output paths in a
    printout, the provenance and timing fields of a plan.json."""
    if name.endswith(".json"):
        return json.dumps(_without(json.loads(text)), indent=1, sort_keys=True)
    return OUT_PATHS.sub("<out>/", PHASE_TIMES.sub("(<times>)", text))


def _without(value):
    if isinstance(value, dict):
        return {k: _without(v) for k, v in value.items() if k not in VOLATILE_KEYS}
    if isinstance(value, list):
        return [_without(v) for v in value]
    return value


def current_file_name(name: str) -> str:
    """``verify_<model>.txt`` / ``plan_<scenario>.json`` with the model's name now."""
    kind, _, rest = name.partition("_")
    stem, dot, suffix = rest.rpartition(".")
    return f"{kind}_{ALIASES.get(stem, stem)}{dot}{suffix}"


def main() -> int:
    before, after = Path(sys.argv[1]), Path(sys.argv[2])
    left = {current_file_name(p.name): p for p in before.iterdir() if p.is_file()}
    right = {p.name: p for p in after.iterdir() if p.is_file()}
    differ = 0
    for name in sorted(set(left) | set(right)):
        if name not in left or name not in right:
            print(f"{name}: only in {'the before' if name in left else 'the after'} snapshot")
            differ += 1
            continue
        old, new = comparable(name, current(left[name].read_text())), comparable(name, right[name].read_text())
        if old == new:
            print(f"{name}: identical")
            continue
        differ += 1
        print(f"{name}: DIFFERENT")
        for line in list(difflib.unified_diff(old.splitlines(), new.splitlines(), lineterm="", n=0))[:12]:
            print(f"    {line}")
    print(f"{len(set(left) | set(right)) - differ} identical, {differ} different")
    return 1 if differ else 0


if __name__ == "__main__":
    raise SystemExit(main())

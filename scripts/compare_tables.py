"""Compare the CSV tables of two `tubeplan reproduce` folders row by row, with every earlier model
name spelled as its name now (tubeplan/model_names.py) and the rows sorted (renamed models sort
in another order), so a run before the models were renamed compares with one after.

    .venv/bin/python scripts/compare_tables.py BEFORE AFTER [TABLE ...]    # exit 1 on a difference
"""

from __future__ import annotations

import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from scripts.compare_snapshots import current  # noqa: E402

TABLES = ("table2.csv", "tubes.csv", "violations.csv", "feedback.csv", "tracking_error.csv")


MODELS_FOLDER = re.compile(r"/\S*/models\b")


def rows(path: Path) -> tuple[str, list[str]]:
    """The header and the sorted rows, with the names now and the models folder's path (where
    the checkout lies) spelled ``<models>``."""
    header, *body = MODELS_FOLDER.sub("<models>", current(path.read_text())).splitlines()
    return header, sorted(body)


def main() -> int:
    before, after = Path(sys.argv[1]), Path(sys.argv[2])
    differ = 0
    for name in sys.argv[3:] or TABLES:
        (head_a, rows_a), (head_b, rows_b) = rows(before / name), rows(after / name)
        same = head_a == head_b and rows_a == rows_b
        differ += not same
        extra = "" if same else f" ({len(set(rows_a) ^ set(rows_b))} rows differ)"
        print(f"{name}: {len(rows_b)} rows, {'identical' if same else 'DIFFERENT'}{extra}")
        if not same:
            for row in sorted(set(rows_a) - set(rows_b))[:5]:
                print(f"    - {row[:160]}")
            for row in sorted(set(rows_b) - set(rows_a))[:5]:
                print(f"    + {row[:160]}")
    return 1 if differ else 0


if __name__ == "__main__":
    raise SystemExit(main())

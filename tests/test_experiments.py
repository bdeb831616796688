"""The research probes under experiments/ run (a smoke test); their figures are not pinned here."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PROBES = sorted((ROOT / "experiments").glob("*.py"))


def _run(*arguments: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, *arguments], capture_output=True, text=True, timeout=300, cwd=ROOT)


@pytest.mark.parametrize("probe", PROBES, ids=[p.name for p in PROBES])
def test_each_probe_prints_its_usage(probe):
    done = _run(str(probe))
    assert done.returncode in (0, 2), done.stderr
    assert "experiments/" in done.stdout + done.stderr  # its usage names how to run it


@pytest.mark.slow
def test_a_rope_probe_runs_to_the_end():
    done = _run("experiments/rope_certificate_probes.py", "modes")
    assert done.returncode == 0, done.stderr
    assert "slowest closed-loop decay" in done.stdout

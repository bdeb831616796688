#!/usr/bin/env python
"""Budget-0 tubes of one model's networks verified on narrower certified domains (issue 12,
docs/verification.md): where does the budget-0 maximum sit?

    .venv/bin/python experiments/certified_domain_probe.py MODEL '{}' '{"vz": [-0.9, 0.9]}' ...

Each JSON argument narrows (or widens) the model's recorded ``certified_domain`` (state -> [low,
high]); an ``error_box`` entry in it replaces the named states' half-widths of the recorded error
set as well (``'{"phidot": [-1.85, 1.85], "error_box": {"phidot": 1.39}}'``). Each is verified
on 200,000 fresh samples (seed 2024) and a 2,000-start falsifier of 30 steps (with its restart
round), so the figures are a probe, not the model's claim (``tubeplan verify`` is).
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from tubeplan.certify.certification.falsifier import FalsifierSettings  # noqa: E402
from tubeplan.certify.certification.verify import verify  # noqa: E402
from tubeplan.certify.models.model_file import load_model  # noqa: E402


def main(argv: list[str]) -> int:
    if len(argv) < 2:
        print(__doc__)
        return 2
    path, domains = argv[0], argv[1:]
    for spec in domains:
        model = load_model(path)
        domain = dict(model.record.config.get("certified_domain") or {})
        change = json.loads(spec)
        error_change = change.pop("error_box", None)
        domain.update(change)
        model.system = model.system.with_domain(domain)
        if error_change:
            recorded = model.record.config.get("error_box", 1.0)
            error = dict(recorded) if isinstance(recorded, dict) else {}
            if not isinstance(recorded, dict):  # one half-width for every state
                error = {name: float(recorded) for name in model.system.state_names}
            model.record.config["error_box"] = error | error_change
        began = time.perf_counter()
        falsifier = FalsifierSettings(starts=2000, mu_starts=500, output_starts=200, iters=30)
        report = verify(model, samples=200_000, falsifier=falsifier)
        tubes = {name: round(rows["0.0"]["alpha"], 4) for name, rows in report["tubes"].items()}
        print(
            f"{spec}: worst lambda_max(Q) {report['falsifier']['worst_q_eigenvalue']:.4f}; budget 0 {tubes}; "
            f"sigma_c {report['consistent_sigma'].get('sigma_c')} ({time.perf_counter() - began:.0f} s)",
            flush=True,
        )
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))

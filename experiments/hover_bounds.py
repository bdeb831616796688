#!/usr/bin/env python
"""Each output's certified tube beside the smallest tube any metric can certify for the model's
controller (the conditions at hover alone) and the exact worst case of its hover linearisation
(docs/verification.md, "The hover bound"); per unit sigma.

    .venv/bin/python experiments/hover_bounds.py MODEL [MODEL ...]
"""

from __future__ import annotations

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from tubeplan.certify.certification.hover import hover_certificate_bounds  # noqa: E402
from tubeplan.certify.models.model_file import load_model  # noqa: E402
from tubeplan.sim.attack import AttackTarget, hover_gain  # noqa: E402
from tubeplan.systems.linear import hover_peaks  # noqa: E402

OUTPUTS = ("position", "input", "phi", "vx", "vz", "phidot")


def main(argv: list[str]) -> int:
    if not argv:
        print(__doc__)
        return 2
    print("| model | output | certified tube | hover bound | hover linear (L1) | tube / bound |")
    print("|---|---|---:|---:|---:|---:|")
    for path in argv:
        model = load_model(path)
        gain = hover_gain(AttackTarget.from_model(model))
        names = [o for o in OUTPUTS if o in model.system.state_names or o in ("position", "input")]
        outputs = {o: (model.system.output(o).C, model.system.output(o).D) for o in names}
        bounds = hover_certificate_bounds(model.system, gain, outputs)
        peaks = hover_peaks(model.system, gain, outputs)
        for name in names:
            tube = model.tubes[name].alpha if name in model.tubes else None
            bound, peak = bounds[name], peaks[name]
            ratio = "-" if tube is None or bound is None or bound.alpha == 0 else f"{tube / bound.alpha:.2f}"
            tube_text = "none" if tube is None else f"{tube:.3g}"
            bound_text = "-" if bound is None else f"{bound.alpha:.3g}"
            peak_text = "-" if peak is None else f"{peak:.3g}"
            print(f"| `{Path(path).stem}` | {name} | {tube_text} | {bound_text} | {peak_text} | {ratio} |")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))

"""Is the tube a model file claims backed by the networks in it?

A record's ``tubes`` are plain numbers: anyone can edit them.  Before a tube is planned with,
:func:`check_claims` re-derives it from the weights on fresh samples (a share on the faces and
corners of the domain) and a short falsifier run, and compares:

- at a positive budget B (a statistical claim), the fractions of fresh samples that violate
  C1 and C2 at the claimed (alpha, scale) must stay within B plus three binomial standard
  errors;
- at budget 0 (a certificate), no fresh sample and no falsifier point may violate them.

The check is a few seconds; callers cache its result per tensor digest.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from tubeplan.certify.certification.falsifier import FalsifierSettings, falsify
from tubeplan.certify.certification.tubes import Requirements, certified_tube

QUICK_SAMPLES = 20_000
QUICK_FALSIFIER = FalsifierSettings(starts=256, mu_starts=128, output_starts=32, iters=20, seed=4099)


@dataclass(frozen=True)
class ClaimCheck:
    """One output's claim against what the quick check finds.

    claimed_alpha, budget: the record's tube; c1_violation, c2_violation: fractions of the check's
    points that violate C1, C2 at the claimed values; allowed: the largest fraction consistent with
    the claim; backed_alpha: the tube the check's points support at that budget."""

    output: str
    claimed_alpha: float
    budget: float
    c1_violation: float
    c2_violation: float
    allowed: float
    backed_alpha: float

    @property
    def backed(self) -> bool:
        return bool(self.c1_violation <= self.allowed and self.c2_violation <= self.allowed)

    def describe(self, sigma: float) -> str:
        """One line: the claim, what the check finds, and what the networks support."""
        kind = "budget 0" if self.budget == 0 else f"budget {self.budget:g} (statistical)"
        return (
            f"{self.output} tube {self.claimed_alpha * sigma:.4g} at {kind}: C1 fails at "
            f"{self.c1_violation:.2%} and C2 at {self.c2_violation:.2%} of the check's points "
            f"(allowed {self.allowed:.2%}); the networks back {self.backed_alpha * sigma:.4g}"
        )


@dataclass(frozen=True)
class ClaimReport:
    """The checks of every claimed output, with the digest they were computed for."""

    tensors_sha256: str | None
    samples: int
    falsifier_points: int
    falsifier_q_failures: int
    checks: tuple[ClaimCheck, ...]
    seconds: float

    @property
    def backed(self) -> bool:
        return bool(all(check.backed for check in self.checks))

    def failures(self) -> list[ClaimCheck]:
        return [check for check in self.checks if not check.backed]

    def as_dict(self) -> dict[str, Any]:
        data = asdict(self)
        data["checks"] = [asdict(c) | {"backed": c.backed} for c in self.checks]
        data["backed"] = self.backed
        return data

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> ClaimReport:
        fields = {k for k in ClaimCheck.__dataclass_fields__}
        checks = tuple(ClaimCheck(**{k: v for k, v in c.items() if k in fields}) for c in data["checks"])
        return cls(
            data["tensors_sha256"],
            int(data["samples"]),
            int(data["falsifier_points"]),
            int(data["falsifier_q_failures"]),
            checks,
            float(data["seconds"]),
        )


def allowed_fraction(budget: float, samples: int) -> float:
    """The largest violation fraction consistent with a budget-B claim on ``samples`` points:
    B plus three binomial standard errors and three samples' worth (0 at budget 0)."""
    if budget <= 0:
        return 0.0
    return float(budget + 3 * np.sqrt(budget * (1 - budget) / samples) + 3 / samples)


def _violations(req: Requirements, output: str, alpha: float, scale: float) -> tuple[float, float]:
    """Fractions violating C1 (Q not negative definite, or c mu_i > alpha) and C2 (b_i / c > alpha)
    with the metric scaled by c = ``scale``."""
    slack = 1 + 1e-9
    c1 = ~req.q_negative | (scale * req.mu > alpha * slack)
    c2 = req.b[output] / scale > alpha * slack
    return float(np.mean(c1)), float(np.mean(c2))


def check_claims(
    model,
    outputs: list[str],
    samples: int = QUICK_SAMPLES,
    falsifier: FalsifierSettings = QUICK_FALSIFIER,
    seed: int = 4099,
) -> ClaimReport:
    """Check the model's recorded tubes for ``outputs`` against its networks (see the module
    docstring).  Outputs without a recorded tube are not checked (the planner refuses them)."""
    from tubeplan.certify.certification.verify import draw_verification_samples, requirements_in_chunks

    began = time.perf_counter()
    budget = float(model.record.tube_budget or 0.0)
    claimed = {name: model.tubes[name] for name in outputs if name in model.tubes}
    names = list(claimed)
    fresh, uniform = draw_verification_samples(model, samples, seed)
    by_lam, _, _, _ = requirements_in_chunks(model, fresh, (model.lam,), names)
    req = by_lam[model.lam]
    objectives = ["q"] + (["mu", *(f"b:{name}" for name in names)] if budget == 0 else [])
    found = falsify(model, objectives, falsifier, pool=fresh, pool_requirements=req)
    point_req, _, _, _ = requirements_in_chunks(model, found.points(), (model.lam,), names)
    # A statistical claim is judged on uniform samples (a share of the domain's volume); a
    # certificate on every point, faces, corners and falsifier end points included.
    judged = req.subset(uniform) if budget > 0 else Requirements.concatenate([req, point_req[model.lam]])
    checks = []
    for name in names:
        alpha = float(claimed[name].alpha)
        backed = certified_tube(judged, name, budget)
        scale = claimed[name].scale
        if scale is None or not np.isfinite(scale) or scale <= 0:
            scale = backed.scale if np.isfinite(backed.scale) else 1.0
        c1, c2 = _violations(judged, name, alpha, float(scale))
        checks.append(ClaimCheck(name, alpha, budget, c1, c2, allowed_fraction(budget, len(judged)), backed.alpha))
    return ClaimReport(
        model.tensors_sha256, samples, len(found.points()), found.q_failures, tuple(checks), time.perf_counter() - began
    )

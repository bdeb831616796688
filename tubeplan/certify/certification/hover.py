"""The smallest tube any RCCM certificate can give a controller, from the conditions at hover alone.

A certificate claimed over a domain that contains the equilibrium must satisfy C1 and C2 at the pair
x = x* = the equilibrium with w = 0. There the state does not move, so Mdot = 0 whatever the metric,
and the conditions read, for the hover linearisation (A, B, Bw) and the controller's gain K there,

    C1:  [[Acl^T M + M Acl + lambda M, M Bw], [Bw^T M, -mu I]] <= 0,       Acl = A + B K
    C2:  [[lambda M, 0, Ccl^T], [0, (alpha - mu) I, 0], [Ccl, 0, alpha I]] >= 0,   Ccl = C + D K

(C2 is DESIGN's form after a Schur complement). The smallest alpha over every M > 0 and mu, for each
rate lambda, is one small SDP; its minimum over lambda is a lower bound on the certified tube gain of
that output for EVERY metric, constant or state-dependent, and every rate: no metric trained or
solved for the output can certify less. Beside the exact worst case of the same linearisation (the L1
norm of its impulse response, :func:`tubeplan.systems.linear.peak_gain`) it says how much of a tube is
the invariant-ellipsoid argument itself and how much is the rest of the domain.

Core module: no files, no printing.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np

from tubeplan.systems.base import ControlAffineSystem
from tubeplan.systems.linear import linearise


@dataclass(frozen=True)
class HoverBound:
    """The smallest alpha the conditions admit at hover for one output, and the rate that gives it."""

    alpha: float
    lam: float


def _alpha_at_rate(closed: np.ndarray, channel: np.ndarray, output: np.ndarray, lam: float) -> float:
    """min alpha over M > 0 and mu of C1 and C2 at one point and rate ``lam`` (inf if infeasible)."""
    import cvxpy as cp

    n, p = channel.shape
    q = output.shape[0]
    M = cp.Variable((n, n), symmetric=True)
    mu = cp.Variable(nonneg=True)
    alpha = cp.Variable(nonneg=True)
    c1 = cp.bmat([[closed.T @ M + M @ closed + lam * M, M @ channel], [channel.T @ M, -mu * np.eye(p)]])
    c2 = cp.bmat(
        [
            [lam * M, np.zeros((n, p)), output.T],
            [np.zeros((p, n)), (alpha - mu) * np.eye(p), np.zeros((p, q))],
            [output, np.zeros((q, p)), alpha * np.eye(q)],
        ]
    )
    constraints = [M >> 1e-9 * np.eye(n), 0.5 * (c1 + c1.T) << 0, 0.5 * (c2 + c2.T) >> 0]
    problem = cp.Problem(cp.Minimize(alpha), constraints)
    try:
        with warnings.catch_warnings():  # "optimal_inaccurate" is kept: a bound to the solver's accuracy
            warnings.simplefilter("ignore", UserWarning)
            problem.solve(solver=cp.CLARABEL)
    except cp.SolverError:
        return math.inf
    if problem.status not in ("optimal", "optimal_inaccurate") or alpha.value is None:
        return math.inf
    return float(alpha.value)


def certificate_bound(
    closed: np.ndarray, channel: np.ndarray, rows: np.ndarray, rates: int = 24, refine: int = 12
) -> HoverBound | None:
    """The smallest alpha C1 and C2 admit at one point for the loop e' = ``closed`` (n, n) e +
    ``channel`` (n, p) w and output ``rows`` (q, n) e, over every M > 0, mu and rate: a log grid
    of ``rates`` rates below twice the loop's slowest decay (C1 needs closed + lambda/2 I Hurwitz),
    then ``refine`` golden-section steps about the best. None where the loop is unstable. For
    e' = -a e + w, z = e it is 1/a at lambda = a: the exact peak gain."""
    decay = float(-np.linalg.eigvals(closed).real.max())
    if decay <= 0:
        return None
    top = 2.0 * decay
    grid = top * np.logspace(-3, 0, rates + 1)[:-1]
    values = [_alpha_at_rate(closed, channel, rows, float(lam)) for lam in grid]
    best = int(np.argmin(values))
    found = (float(grid[best]), float(values[best]))
    a = float(grid[best - 1]) if best > 0 else 0.5 * float(grid[0])
    b = float(grid[best + 1]) if best + 1 < len(grid) else top
    golden = (math.sqrt(5) - 1) / 2
    for _ in range(refine):
        left, right = b - golden * (b - a), a + golden * (b - a)
        f_left, f_right = _alpha_at_rate(closed, channel, rows, left), _alpha_at_rate(closed, channel, rows, right)
        for lam, value in ((left, f_left), (right, f_right)):
            if value < found[1]:
                found = (lam, value)
        if f_left <= f_right:
            b = right
        else:
            a = left
    if not math.isfinite(found[1]):
        return None
    return HoverBound(alpha=found[1], lam=found[0])


def hover_certificate_bounds(
    system: ControlAffineSystem, gain: np.ndarray, outputs: dict[str, tuple[np.ndarray, np.ndarray]]
) -> dict[str, HoverBound | None]:
    """Per output (name -> (C (q, n), D (q, m))): :func:`certificate_bound` of ``system``
    linearised at its equilibrium under u - u* = ``gain`` (m, n) (x - x*), the smallest tube gain
    any metric can certify for that controller (None where the loop is unstable there)."""
    A, B, Bw = linearise(system)
    closed = A + B @ gain
    return {
        name: certificate_bound(closed, Bw, np.asarray(C, dtype=float) + np.asarray(D, dtype=float) @ gain)
        for name, (C, D) in outputs.items()
    }

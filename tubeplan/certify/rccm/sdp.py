"""RCCM-P baseline: a robust control contraction metric found by convex optimisation (Zhao et al.
2022), the paper's third row.

The dual metric W(x) and Y(x) = K(x) W(x) are polynomials in the metric states: the unactuated
states that the dynamics depend on (PVTOL: phi and vx).  For a fixed contraction rate lambda the
two RCCM inequalities in dual variables (docs/design.md section 4) are linear in the coefficients and
in (mu, alpha):

    C1d = [[A W + B Y + (A W + B Y)^T - Wdot + lambda W, Bw], [Bw^T, -mu I]]  <= 0
    C2d = [[lambda W, (C W + D Y)^T], [C W + D Y, alpha I]]                   >= 0,  alpha >= mu

(C2d is the Schur form of C2; its (alpha - mu) I block is the scalar alpha >= mu.)  They are
enforced on a grid over the states where C1d is not affine (PVTOL: phi and vx, which W depends
on; Quadrotor with a constant W: the attitude phi, theta) times the vertices of the box of the
dynamics states and disturbances in which it is affine (PVTOL: vz, phidot, w): along each of
those the vertices cover the box exactly.  Which is which is found numerically when the problem
is built (:func:`classify_coordinates`); the result is checked off the grid by the verifier.
alpha is minimised by an SDP (cvxpy with Clarabel or SCS), for each lambda of a line search.
The tube of output z is alpha sigma.
"""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass, field

import numpy as np

from tubeplan.certify.rccm.polynomial import PolynomialBasis
from tubeplan.certify.rccm.problem import (
    Coordinates,
    DualProblemData,
    GridPoints,
    RCCMConfig,
    SDPResult,
    build_problem,
    check_structure,
    classify_coordinates,
    grid_points,
    make_basis,
    metric_states,
)
from tubeplan.systems.base import ControlAffineSystem

__all__ = [
    "Coordinates",
    "DualProblemData",
    "GridPoints",
    "RCCMConfig",
    "SDPResult",
    "SearchResult",
    "build_problem",
    "check_structure",
    "classify_coordinates",
    "grid_points",
    "make_basis",
    "metric_states",
    "search_metric",
    "solve_sdp",
]


def solve_sdp(system: ControlAffineSystem, config: RCCMConfig, lam: float) -> SDPResult:
    """Minimise alpha subject to C1d <= -margin I, C2d >= 0, alpha >= mu, W >= w_min I on the grid."""
    import cvxpy as cp

    start = time.perf_counter()
    data = build_problem(system, config, lam)
    theta = cp.Variable(data.dim)
    n, p, k = data.n, data.p, data.k
    constraints = []
    size1 = n + p
    eye1 = np.eye(size1)
    for lin, const in zip(data.c1_linear, data.c1_constant):
        S = cp.reshape(lin @ theta + const, (size1, size1), order="C")
        constraints.append(0.5 * (S + S.T) + config.margin * eye1 << 0)
    size2 = n + k
    for lin in data.c2_linear:
        S = cp.reshape(lin @ theta, (size2, size2), order="C")
        constraints.append(0.5 * (S + S.T) >> 0)
    for lin in data.w_linear:
        S = cp.reshape(lin @ theta, (n, n), order="C")
        constraints.append(0.5 * (S + S.T) >> config.w_min * np.eye(n))
    constraints.append(theta[-1] >= theta[-2])
    constraints.append(theta[-2] >= 0)
    problem = cp.Problem(cp.Minimize(theta[-1]), constraints)
    try:
        with warnings.catch_warnings():  # an inaccurate solve is reported by its status, then verified
            warnings.simplefilter("ignore", UserWarning)
            problem.solve(solver=config.solver)
    except cp.error.SolverError as error:
        return SDPResult(lam, f"solver_error: {error}", float("inf"), float("inf"), time.perf_counter() - start)
    seconds = time.perf_counter() - start
    if theta.value is None or problem.status not in ("optimal", "optimal_inaccurate"):
        return SDPResult(lam, str(problem.status), float("inf"), float("inf"), seconds)
    W, Y, mu, alpha = data.unpack(np.asarray(theta.value))
    return SDPResult(lam, str(problem.status), alpha, mu, seconds, W, Y)


@dataclass
class SearchResult:
    """The line search over lambda: every solve, and the best one."""

    basis: PolynomialBasis
    best: SDPResult
    solves: list[SDPResult] = field(default_factory=list)
    coordinates: dict[str, list[str]] = field(default_factory=dict)
    """Which states were gridded, which taken at their vertices (see :class:`Coordinates`)."""


def search_metric(
    config: RCCMConfig, on_solve=None, system: ControlAffineSystem | None = None, on_round=None
) -> SearchResult:
    """Solve the SDP at every lambda of ``config.lambdas`` and keep the smallest alpha
    (``system``: the instance to use, default ``get_system(config.system)``, restricted to
    ``config.certified_domain``; ``on_round``: called with each cutting-plane round's entry)."""
    system = config.build_system(system)
    check_structure(system)
    sigma = system.sigma if config.sigma is None else config.sigma
    if config.scheme == "cutting_plane":
        return _search_cutting_plane(system, config, sigma, on_solve, on_round)
    coordinates = classify_coordinates(system, make_basis(system, config.degree), sigma, config.lambdas[0])
    solves = []
    for lam in config.lambdas:
        result = solve_sdp(system, config, lam)
        solves.append(result)
        if on_solve is not None:
            on_solve(result)
    feasible = [s for s in solves if s.W_coefficients is not None]
    if not feasible:
        raise RuntimeError("no lambda gave a feasible SDP: " + "; ".join(f"{s.lam:g}: {s.status}" for s in solves))
    best = min(feasible, key=lambda s: s.alpha)
    return SearchResult(make_basis(system, config.degree), best, solves, coordinates.describe(system))


def _search_cutting_plane(
    system: ControlAffineSystem, config: RCCMConfig, sigma: float, on_solve, on_round
) -> SearchResult:
    """The line search with the cutting-plane scheme: the cut set found at one lambda starts the next."""
    from tubeplan.certify.rccm.cutting import cutting_coordinates, initial_cuts, solve_cutting_plane

    basis = make_basis(system, config.degree)
    coordinates = cutting_coordinates(system, basis, sigma, config.lambdas[0])
    cuts = initial_cuts(system, config, basis, sigma, coordinates)
    solves = []
    for lam in config.lambdas:
        result, cuts = solve_cutting_plane(system, config, lam, sigma, basis, coordinates, cuts, on_round)
        solves.append(result)
        if on_solve is not None:
            on_solve(result)
    feasible = [s for s in solves if s.W_coefficients is not None]
    if not feasible:
        raise RuntimeError("no lambda gave a feasible SDP: " + "; ".join(f"{s.lam:g}: {s.status}" for s in solves))
    best = min(feasible, key=lambda s: s.alpha)
    return SearchResult(basis, best, solves, coordinates.describe(system))

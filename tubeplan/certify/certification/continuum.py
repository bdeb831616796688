"""Continuum certificate of an RCCM-P model: the dual inequalities on whole cells, not on grid points.

The SDP of :mod:`tubeplan.certify.rccm.sdp` imposes, for the fixed contraction rate lambda,

    C1d(x, w) = [[S, Bw], [Bw^T, -mu I]] <= 0,  S = A W + B Y + (A W + B Y)^T - Wdot + lambda W,
    C2d(x)    = [[lambda W, G^T], [G, alpha I]] >= 0,  G = C W + D Y,     W > 0,

on a grid of the gridded states (PVTOL: phi, vx) times the vertices of the others (vz, phidot, w).
Here they are bounded over every cell of the gridded box.  C1d is multi-affine in the vertex
coordinates, so its largest eigenvalue over their box is attained at a vertex; over a cell of
the gridded coordinates the bound is the centred (mean-value) form

    C(x) = C(x_c) + sum_k dC/dg_k(x_c) d_k + R,   R_ij in sum_k ([dC_ij/dg_k](cell) - dC_ij/dg_k(x_c)) [-h_k, h_k]

with [dC/dg_k](cell) an interval enclosure of the derivative over the cell (second derivatives of
the dynamics and of the polynomials, by :class:`~tubeplan.certify.certification.intervals.Jet2`).  The affine
part's largest eigenvalue is convex in d, so its maximum is at a corner of the cell, and
||R||_2 <= ||E||_2 with E >= 0 the entrywise radius.  Cells that are not certified are split
into 2^G, up to a depth; cells whose centre already violates the inequality are counterexamples
and are not split.

Tubes: with the metric scale free, C1d(mu) <= 0 and C2d(b) >= 0 over the continuum certify
alpha_z = sqrt(mu b) for output z (tubes.py: W -> W / c multiplies mu by c and b by 1 / c).
"""

from __future__ import annotations

import itertools
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, cast

import numpy as np

from tubeplan.certify.certification.intervals import (
    JET_OPS,
    Interval,
    Jet2,
    Number,
    as_jet,
    bounds,
    einsum_const,
    expand,
    stack_jets,
    swap_last,
)
from tubeplan.certify.rccm.polynomial import PolynomialBasis
from tubeplan.certify.rccm.sdp import classify_coordinates
from tubeplan.records import figure
from tubeplan.systems.base import ControlAffineSystem, OutputMap

ROUNDING_SLACK = 1e-10
"""Relative slack added to every bound: the interval arithmetic rounds to nearest, and this is
far above the accumulated rounding error of these few dozen float64 operations."""

DEFAULT_EPS = (0.005, 0.01, 0.02, 0.05, 0.1, 0.2, 0.5)
"""Relative increments of the sampled requirement tried for mu and for each b, in order."""


class ContinuumError(ValueError):
    """A model or system whose structure the continuum certificate cannot handle."""


# ---- the problem ---------------------------------------------------------------------------------
@dataclass(frozen=True)
class ContinuumProblem:
    """The fixed data of the certificate.

    grid: state indices of the cells' coordinates; vertex: state indices taken at both ends of
    X; w_vertex: disturbance indices taken at +-sigma; jet_states: the states the jets
    differentiate with respect to (the dynamics states and the metric states); B: the constant
    input matrix (n, m); W_coefficients (K, n, n), Y_coefficients (K, m, n).
    """

    system: ControlAffineSystem
    basis: PolynomialBasis
    W_coefficients: np.ndarray
    Y_coefficients: np.ndarray
    lam: float
    sigma: float
    w_min: float
    B: np.ndarray
    grid: tuple[int, ...]
    vertex: tuple[int, ...]
    w_vertex: tuple[int, ...]
    jet_states: tuple[int, ...]

    @property
    def grid_low(self) -> np.ndarray:
        return self.system.X.low[list(self.grid)]

    @property
    def grid_high(self) -> np.ndarray:
        return self.system.X.high[list(self.grid)]

    @property
    def vertices(self) -> np.ndarray:
        """(V, len(vertex) + len(w_vertex)): every corner of the vertex states' and the
        disturbance's box."""
        X = self.system.X
        axes = [(X.low[i], X.high[i]) for i in self.vertex] + [(-self.sigma, self.sigma) for _ in self.w_vertex]
        return np.array(list(itertools.product(*axes)), dtype=float).reshape(-1, len(axes))

    def describe(self) -> dict[str, list[str]]:
        names = self.system.state_names
        return {
            "grid": [names[i] for i in self.grid],
            "vertex": [names[i] for i in self.vertex] + [f"w{j}" for j in self.w_vertex],
        }


def build_continuum_problem(
    system: ControlAffineSystem,
    basis: PolynomialBasis,
    W_coefficients: np.ndarray,
    Y_coefficients: np.ndarray,
    lam: float,
    sigma: float,
    w_min: float = 0.0,
) -> ContinuumProblem:
    """Check the structure (constant B, metric states unactuated) and classify the coordinates."""
    if not system.input_matrix_is_constant:
        raise ContinuumError(f"{system.name}: the continuum certificate needs a constant input matrix B")
    actuated = set(system.actuated_states)
    if actuated & set(basis.states):
        names = [system.state_names[i] for i in sorted(actuated & set(basis.states))]
        raise ContinuumError(f"{system.name}: W depends on actuated states {names}; Wdot would involve u")
    W_coefficients = np.asarray(W_coefficients, dtype=float)
    Y_coefficients = np.asarray(Y_coefficients, dtype=float)
    n, m = system.n, system.m
    if W_coefficients.shape != (basis.size, n, n) or Y_coefficients.shape != (basis.size, m, n):
        raise ContinuumError(
            f"{system.name}: coefficient shapes {W_coefficients.shape}, {Y_coefficients.shape} "
            f"do not match a basis of {basis.size} monomials"
        )
    coordinates = classify_coordinates(system, basis, sigma, lam)
    B = np.asarray(system.B(system.X.center), dtype=float)
    jet_states = tuple(sorted(set(system.dynamics_states) | set(basis.states)))
    return ContinuumProblem(
        system,
        basis,
        W_coefficients,
        Y_coefficients,
        float(lam),
        float(sigma),
        float(w_min),
        B,
        coordinates.grid,
        coordinates.vertex,
        coordinates.w_vertex,
        jet_states,
    )


def continuum_problem(model: Any) -> ContinuumProblem:
    """The problem of an RCCM-P model (:class:`tubeplan.certify.models.model_file.RCCMModel`)."""
    metric = getattr(model, "metric", None)
    basis = getattr(metric, "basis", None)
    if metric is None or not isinstance(basis, PolynomialBasis) or model.record.config.get("method", "rccm") != "rccm":
        raise ContinuumError(
            f"the continuum certificate applies to RCCM-P models (polynomial W and Y); got {type(model).__name__}"
        )
    return build_continuum_problem(
        model.system,
        basis,
        metric.W_coefficients.numpy(),
        metric.Y_coefficients.numpy(),
        model.lam,
        model.sigma,
        model.w_lb,
    )


# ---- evaluation of the inequalities' data (points: float arrays; cells: Intervals) ----------------
def _state_jets(
    problem: ContinuumProblem, grid_values: Sequence[Number], vertex_x: np.ndarray, interval: bool
) -> tuple[list[Any], int]:
    """Components for the system's one definition: jets in the jet states (grid values, vertex
    values or the centre of X), plain centre values elsewhere; the batch size N."""
    system = problem.system
    N = vertex_x.shape[0]
    values: dict[int, Number] = {}
    for i in problem.jet_states:
        if i in problem.grid:
            values[i] = grid_values[problem.grid.index(i)]
        elif i in problem.vertex:
            values[i] = vertex_x[:, problem.vertex.index(i)]
        else:
            values[i] = np.full(N, system.X.center[i])
        if interval and not isinstance(values[i], Interval):
            values[i] = Interval(values[i])
    jets = Jet2.variables([values[i] for i in problem.jet_states])
    components: list[Any] = []
    for i in range(system.n):
        if i in problem.jet_states:
            components.append(jets[problem.jet_states.index(i)])
        else:
            centre = np.full(N, system.X.center[i])
            components.append(Jet2.constant(Interval(centre) if interval else centre, len(jets)))
    return components, N


def _metric_jets(problem: ContinuumProblem, components: list[Any]) -> tuple[Jet2, Jet2]:
    """W and Y as jets: values (N, n, n), (N, m, n) with gradients and Hessians in the jet states."""
    basis = problem.basis
    scaled = [(components[i] - c) * (1.0 / h) for i, c, h in zip(basis.states, basis.centre, basis.half_width)]
    monomials = []
    for row in basis.exponents:
        term = None
        for s, e in zip(scaled, row):
            if e == 0:
                continue
            factor = s ** int(e)
            term = factor if term is None else term * factor
        monomials.append(term if term is not None else scaled[0] ** 0)
    m = stack_jets(monomials, axis=-1)  # value (N, K), grad (N, K, d), hess (N, K, d, d)

    def combine(coefficients: np.ndarray) -> Jet2:
        return Jet2(
            einsum_const("nk,kij->nij", m.value, coefficients),
            einsum_const("nka,kij->nija", m.grad, coefficients),
            einsum_const("nkab,kij->nijab", m.hess, coefficients),
        )

    return combine(problem.W_coefficients), combine(problem.Y_coefficients)


@dataclass(frozen=True)
class C1Parts:
    """S (N, n, n) and Bw (N, n, p) and, when asked, their derivatives along the grid
    coordinates dS (N, G, n, n), dBw (N, G, n, p); float arrays at points, Intervals over cells."""

    S: Number
    Bw: Number
    dS: Number | None = None
    dBw: Number | None = None


def _embed_columns(problem: ContinuumProblem) -> np.ndarray:
    """(d, n) 0/1 matrix mapping jet-state columns to state columns."""
    E = np.zeros((len(problem.jet_states), problem.system.n))
    for a, i in enumerate(problem.jet_states):
        E[a, i] = 1.0
    return E


def c1_parts(
    problem: ContinuumProblem,
    grid_values: Sequence[Number],
    vertex_x: np.ndarray,
    w: np.ndarray,
    derivatives: bool = True,
) -> C1Parts:
    """The blocks of C1d: grid_values one (N,) array or Interval per grid coordinate, vertex_x
    (N, len(vertex)), w (N, p) (exact)."""
    system = problem.system
    n, p = system.n, system.p
    interval = any(isinstance(v, Interval) for v in grid_values)
    components, N = _state_jets(problem, grid_values, vertex_x, interval)
    d = len(problem.jet_states)
    shape = (N,)
    f = [as_jet(e, d, shape, interval) for e in system._f(components, JET_OPS)]
    Bw_rows = [[as_jet(e, d, shape, interval) for e in row] for row in system._Bw(components, JET_OPS)]
    xdot = []
    for i in range(n):
        rate = f[i]
        for j in range(p):
            rate = rate + Bw_rows[i][j] * w[:, j]
        xdot.append(rate)
    xdot_jet = stack_jets(xdot, axis=-1)  # value (N, n), grad (N, n, d), hess (N, n, d, d)
    Bw_jet = stack_jets([stack_jets(row, axis=-1) for row in Bw_rows], axis=-2)  # (N, n, p)
    E = _embed_columns(problem)
    A = einsum_const("nia,aj->nij", xdot_jet.grad, E)
    W, Y = _metric_jets(problem, components)
    T = A @ W.value + einsum_const("nij,ai->naj", Y.value, problem.B)  # A W + B Y
    # Wdot = sum_a dW/dx_a xdot_a over the jet states; dW vanishes off the metric states.
    xdot_jets = einsum_const("ni,ai->na", xdot_jet.value, E)  # (N, d)
    Wdot = (W.grad * expand(expand(xdot_jets, 1), 1)).sum(axis=-1)
    S = T + swap_last(T) - Wdot + W.value * problem.lam
    if not derivatives:
        return C1Parts(S, Bw_jet.value)
    g = [problem.jet_states.index(i) for i in problem.grid]
    # k: grid direction; the derivative of each factor along it.
    dA = einsum_const("nkia,aj->nkij", _pick(xdot_jet.hess, g, axis=-1, move_to=1), E)  # (N, G, n, n)
    dW = _pick(W.grad, g, axis=-1, move_to=1)  # (N, G, n, n)
    dY = _pick(Y.grad, g, axis=-1, move_to=1)
    d2W = _pick(W.hess, g, axis=-1, move_to=1)  # (N, G, n, n, d)
    A_jet_rows = einsum_const("nij,ai->naj", A, E)  # (N, d, n): d xdot_a / dx
    dxdot_jets = _pick(A_jet_rows, list(problem.grid), axis=-1, move_to=1)  # (N, G, d)
    dT = dA @ expand(W.value, 1) + expand(A, 1) @ dW + einsum_const("nkij,ai->nkaj", dY, problem.B)
    dWdot = (d2W * expand(expand(expand(xdot_jets, 1), 2), 2)).sum(axis=-1) + (
        expand(W.grad, 1) * expand(expand(dxdot_jets, 2), 2)
    ).sum(axis=-1)
    dS = dT + swap_last(dT) - dWdot + dW * problem.lam
    dBw = _pick(Bw_jet.grad, g, axis=-1, move_to=1)
    return C1Parts(S, Bw_jet.value, dS, dBw)


def _pick(a: Number, index: list[int], axis: int, move_to: int) -> Number:
    """Select ``index`` along ``axis`` and move that axis to ``move_to``."""
    lo, hi = bounds(a)
    pick = lambda x: np.moveaxis(np.take(x, index, axis=axis), axis, move_to)  # noqa: E731
    return Interval(pick(lo), pick(hi)) if isinstance(a, Interval) else pick(lo)


def _at_points(a: Number | None) -> np.ndarray:
    """``a`` evaluated at points: a float array (an Interval or a missing part raises)."""
    if not isinstance(a, np.ndarray):
        raise TypeError(f"expected a float array (values at points), got {type(a).__name__}")
    return a


def _over_cells(a: Number | None) -> Interval:
    """``a`` enclosed over cells: an Interval (anything else raises)."""
    if not isinstance(a, Interval):
        raise TypeError(f"expected an Interval (an enclosure over cells), got {type(a).__name__}")
    return a


def _assemble_c1(S: Number, Bw: Number, mu: float | None) -> Number:
    """[[S, Bw], [Bw^T, -mu I]] over batch axes (mu None: a derivative, whose corner block is 0)."""
    lo_S, hi_S = bounds(S)
    lo_B, hi_B = bounds(Bw)
    p = lo_B.shape[-1]
    corner_shape = (*lo_S.shape[:-2], p, p)
    corner = np.zeros(corner_shape) if mu is None else np.broadcast_to(-mu * np.eye(p), corner_shape)

    def block(s, b, bt):
        return np.concatenate([np.concatenate([s, b], axis=-1), np.concatenate([bt, corner], axis=-1)], axis=-2)

    lo = block(lo_S, lo_B, np.swapaxes(lo_B, -1, -2))
    if isinstance(S, Interval) or isinstance(Bw, Interval):
        return Interval(lo, block(hi_S, hi_B, np.swapaxes(hi_B, -1, -2)))
    return lo


def c1_matrix_points(problem: ContinuumProblem, x: np.ndarray, w: np.ndarray, mu: float) -> np.ndarray:
    """C1d at points: x (N, n), w (N, p) -> (N, n + p, n + p)."""
    x = np.asarray(x, dtype=float)
    parts = c1_parts(
        problem, [x[:, i] for i in problem.grid], x[:, list(problem.vertex)], np.asarray(w, float), derivatives=False
    )
    return _at_points(_assemble_c1(parts.S, parts.Bw, mu))


def metric_points(problem: ContinuumProblem, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """W (N, n, n) and Y (N, m, n) at points x (N, n)."""
    x = np.asarray(x, dtype=float)
    components, _ = _state_jets(problem, [x[:, i] for i in problem.grid], x[:, list(problem.vertex)], False)
    W, Y = _metric_jets(problem, components)
    return _at_points(W.value), _at_points(Y.value)


def c2_matrix_from_metric(W: Number, Y: Number, output: OutputMap, lam: float, alpha: float | None) -> Number:
    """[[lambda W, G^T], [G, alpha I]], G = C W + D Y, over batch axes (alpha None: a
    derivative, whose corner block is 0)."""
    G = einsum_const("...ij,ki->...kj", W, output.C) + einsum_const("...ij,ki->...kj", Y, output.D)
    k = output.C.shape[0]
    lo_W, hi_W = bounds(W * lam)
    lo_G, hi_G = bounds(G)
    batch = lo_W.shape[:-2]
    corner = np.zeros((*batch, k, k)) if alpha is None else np.broadcast_to(alpha * np.eye(k), (*batch, k, k))

    def block(w, g):
        return np.concatenate(
            [np.concatenate([w, np.swapaxes(g, -1, -2)], axis=-1), np.concatenate([g, corner], axis=-1)], axis=-2
        )

    lo = block(lo_W, lo_G)
    if isinstance(G, Interval) or isinstance(W, Interval):
        return Interval(lo, block(hi_W, hi_G))
    return lo


def output_requirement_points(problem: ContinuumProblem, x: np.ndarray, output: OutputMap) -> np.ndarray:
    """b_z(x) = lambda_max(G W^-1 G^T) / lambda at points (N, n) -> (N,)."""
    W, Y = metric_points(problem, x)
    G = np.einsum("ki,nij->nkj", output.C, W) + np.einsum("ki,nij->nkj", output.D, Y)
    inner = G @ np.linalg.solve(W, np.swapaxes(G, -1, -2))
    return np.linalg.eigvalsh(0.5 * (inner + np.swapaxes(inner, -1, -2)))[..., -1] / problem.lam


def mu_requirement_points(problem: ContinuumProblem, x: np.ndarray, w: np.ndarray) -> np.ndarray:
    """mu(x, w) = lambda_max(Bw^T (-S)^-1 Bw) where S < 0 (the dual form of the primal mu_i),
    inf elsewhere; (N, n), (N, p) -> (N,)."""
    x = np.asarray(x, dtype=float)
    parts = c1_parts(
        problem, [x[:, i] for i in problem.grid], x[:, list(problem.vertex)], np.asarray(w, float), derivatives=False
    )
    S_x, Bw = _at_points(parts.S), _at_points(parts.Bw)
    S = 0.5 * (S_x + np.swapaxes(S_x, -1, -2))
    negative = np.linalg.eigvalsh(S)[..., -1] < 0
    safe = np.where(negative[:, None, None], S, -np.eye(S.shape[-1]))
    inner = np.swapaxes(Bw, -1, -2) @ np.linalg.solve(-safe, Bw)
    mu = np.linalg.eigvalsh(0.5 * (inner + np.swapaxes(inner, -1, -2)))[..., -1]
    return np.where(negative, mu, np.inf)


# ---- the mean-value bound on a batch of cells -----------------------------------------------------
def _corner_signs(G: int) -> np.ndarray:
    return np.array(list(itertools.product((-1.0, 1.0), repeat=G))).reshape(-1, G)


def _mean_value_bound(
    centre: np.ndarray, derivative: np.ndarray, enclosure: Interval, half: np.ndarray, largest: bool
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Upper bound of lambda_max (largest) or lower bound of lambda_min over cells.

    centre (N, s, s): the matrix at the cell centre; derivative (N, G, s, s) there; enclosure:
    Interval (N, G, s, s) of the derivative over the cell; half (N, G) the half-widths.
    Returns (bound, extreme eigenvalue of the affine part over the corners, ||E||_2), each (N,).
    """
    radius = np.maximum(np.abs(enclosure.lo - derivative), np.abs(enclosure.hi - derivative))
    E = np.einsum("nk,nkij->nij", half, radius)
    E = np.maximum(E, np.swapaxes(E, -1, -2))  # symmetric data; guard against asymmetric rounding
    plain, affine, remainder = _corner_bound(centre, derivative, E, half, largest)
    # The inequalities are badly scaled (eigenvalues from -1e2 to -1e-2): a remainder that is
    # small against the matrix swamps its smallest eigenvalue.  The congruence T^T C T with
    # T = V |Lambda|^-1/2 from the centre keeps the sign of C and brings every direction to unit
    # scale, so the remainder only has to be small against each direction's own eigenvalue.
    values, vectors = np.linalg.eigh(0.5 * (centre + np.swapaxes(centre, -1, -2)))
    magnitude = np.maximum(np.abs(values), 1e-12 * np.abs(values).max(axis=-1, keepdims=True) + 1e-300)
    T = vectors / np.sqrt(magnitude)[:, None, :]
    T_abs = np.abs(T)
    scaled, _, _ = _corner_bound(
        np.einsum("nai,nab,nbj->nij", T, centre, T),
        np.einsum("nai,nkab,nbj->nkij", T, derivative, T),
        np.einsum("nai,nab,nbj->nij", T_abs, E, T_abs),
        half,
        largest,
    )
    # Back to C: T^T C T <= beta I gives C <= beta (T T^T)^-1, with ||T||^2 = 1 / min|lambda| and
    # ||T^-1||^2 = max|lambda|; likewise from below.
    small, large = magnitude.min(axis=-1), magnitude.max(axis=-1)
    if largest:
        converted = np.where(scaled < 0, scaled * small, scaled * large)
        return np.minimum(plain, converted), affine, remainder
    converted = np.where(scaled > 0, scaled * small, scaled * large)
    return np.maximum(plain, converted), affine, remainder


def _corner_bound(
    centre: np.ndarray, derivative: np.ndarray, E: np.ndarray, half: np.ndarray, largest: bool
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The extreme eigenvalue of the affine part over the corners, moved by ||E||_2 and the
    rounding slack; (N,) each: bound, affine part, ||E||_2."""
    remainder = np.linalg.norm(E, ord=2, axis=(-2, -1))
    signs = _corner_signs(half.shape[1])
    corners = centre[:, None] + np.einsum("ck,nk,nkij->ncij", signs, half, derivative)
    corners = 0.5 * (corners + np.swapaxes(corners, -1, -2))
    eigenvalues = np.linalg.eigvalsh(corners)
    scale = np.abs(centre).max(axis=(-2, -1)) + np.einsum("nk,nkij->n", half, np.abs(derivative)) + remainder + 1e-300
    slack = ROUNDING_SLACK * scale
    if largest:
        affine = eigenvalues[..., -1].max(axis=1)
        return affine + remainder + slack, affine, remainder
    affine = eigenvalues[..., 0].min(axis=1)
    return affine - remainder - slack, affine, remainder


@dataclass(frozen=True)
class CellBounds:
    """Per cell (N,): the certified bound (an upper bound of lambda_max for C1d, a lower bound of
    lambda_min for C2d and W), the eigenvalue at the cell centre (a true value), the affine
    part's extreme eigenvalue over the corners and the remainder's norm bound."""

    bound: np.ndarray
    centre_value: np.ndarray
    affine: np.ndarray
    remainder: np.ndarray


def _cell_arrays(problem: ContinuumProblem, lows, highs) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    lows = np.atleast_2d(np.asarray(lows, dtype=float))
    highs = np.atleast_2d(np.asarray(highs, dtype=float))
    if lows.shape != highs.shape or lows.shape[1] != len(problem.grid) or np.any(lows > highs):
        raise ValueError(f"cells must be (N, {len(problem.grid)}) arrays with lows <= highs")
    return lows, highs, 0.5 * (lows + highs), 0.5 * (highs - lows)


def cell_bound_c1(
    problem: ContinuumProblem, lows: np.ndarray, highs: np.ndarray, vertex_values: np.ndarray, mu: float
) -> CellBounds:
    """Upper bound of lambda_max(C1d) over each cell: lows, highs (N, G) in the grid states'
    units, vertex_values (N, len(vertex) + len(w_vertex)) (a row of ``problem.vertices``)."""
    lows, highs, centre, half = _cell_arrays(problem, lows, highs)
    vertex_values = np.atleast_2d(np.asarray(vertex_values, dtype=float))
    nv = len(problem.vertex)
    vertex_x = vertex_values[:, :nv]
    w = np.zeros((len(lows), problem.system.p))
    w[:, list(problem.w_vertex)] = vertex_values[:, nv:]
    at_centre = c1_parts(problem, list(centre.T), vertex_x, w)
    over_cell = c1_parts(problem, [Interval(lo, hi) for lo, hi in zip(lows.T, highs.T)], vertex_x, w)
    C = _at_points(_assemble_c1(at_centre.S, at_centre.Bw, mu))
    dC = _at_points(_assemble_c1(_at_points(at_centre.dS), _at_points(at_centre.dBw), None))
    dC_cell = _over_cells(_assemble_c1(_over_cells(over_cell.dS), _over_cells(over_cell.dBw), None))
    bound, affine, remainder = _mean_value_bound(C, dC, dC_cell, half, largest=True)
    centre_value = np.linalg.eigvalsh(0.5 * (C + np.swapaxes(C, -1, -2)))[..., -1]
    return CellBounds(bound, centre_value, affine, remainder)


def _metric_parts(problem: ContinuumProblem, grid_values: Sequence[Number]) -> tuple[Number, Number, Number, Number]:
    """W (N, n, n), dW (N, G, n, n), Y (N, m, n), dY (N, G, m, n) along the grid coordinates."""
    N = np.shape(bounds(grid_values[0])[0])[0]
    interval = any(isinstance(v, Interval) for v in grid_values)
    vertex_x = np.tile(problem.system.X.center[list(problem.vertex)], (N, 1))
    components, _ = _state_jets(problem, grid_values, vertex_x, interval)
    W, Y = _metric_jets(problem, components)
    g = [problem.jet_states.index(i) for i in problem.grid]
    return W.value, _pick(W.grad, g, axis=-1, move_to=1), Y.value, _pick(Y.grad, g, axis=-1, move_to=1)


def cell_bound_c2(
    problem: ContinuumProblem, lows: np.ndarray, highs: np.ndarray, output: OutputMap, alpha: float
) -> CellBounds:
    """Lower bound of lambda_min(C2d(alpha)) over each cell (N, G)."""
    lows, highs, centre, half = _cell_arrays(problem, lows, highs)
    W_c, dW_c, Y_c, dY_c = _metric_parts(problem, list(centre.T))
    _, dW_i, _, dY_i = _metric_parts(problem, [Interval(lo, hi) for lo, hi in zip(lows.T, highs.T)])
    C = _at_points(c2_matrix_from_metric(W_c, Y_c, output, problem.lam, alpha))
    dC = _at_points(c2_matrix_from_metric(dW_c, dY_c, output, problem.lam, None))
    dC_cell = _over_cells(c2_matrix_from_metric(dW_i, dY_i, output, problem.lam, None))
    bound, affine, remainder = _mean_value_bound(C, dC, dC_cell, half, largest=False)
    return CellBounds(bound, np.linalg.eigvalsh(C)[..., 0], affine, remainder)


def cell_bound_w(problem: ContinuumProblem, lows: np.ndarray, highs: np.ndarray) -> CellBounds:
    """Lower bound of lambda_min(W) over each cell (N, G)."""
    lows, highs, centre, half = _cell_arrays(problem, lows, highs)
    W_c, dW_c, _, _ = _metric_parts(problem, list(centre.T))
    _, dW_i, _, _ = _metric_parts(problem, [Interval(lo, hi) for lo, hi in zip(lows.T, highs.T)])
    W_c, dW_c, dW_i = _at_points(W_c), _at_points(dW_c), _over_cells(dW_i)
    bound, affine, remainder = _mean_value_bound(W_c, dW_c, dW_i, half, largest=False)
    return CellBounds(bound, np.linalg.eigvalsh(W_c)[..., 0], affine, remainder)


# ---- results -------------------------------------------------------------------------------------
@dataclass(frozen=True)
class CellRecord:
    """One cell that was not certified: its box in the grid states' units, the vertex values
    (C1d only), the bound, the true eigenvalue at its centre (a counterexample when it already
    violates the inequality) and its depth."""

    low: list[float]
    high: list[float]
    vertex: list[float]
    bound: float
    centre_value: float
    depth: int
    violated: bool

    def as_dict(self) -> dict[str, Any]:
        return {
            "low": list(self.low),
            "high": list(self.high),
            "vertex": list(self.vertex),
            "bound": self.bound,
            "centre_value": self.centre_value,
            "depth": self.depth,
            "violated": self.violated,
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> CellRecord:
        return cls(
            list(data["low"]),
            list(data["high"]),
            list(data["vertex"]),
            figure(data["bound"]),
            figure(data["centre_value"]),
            int(data["depth"]),
            bool(data["violated"]),
        )


@dataclass(frozen=True)
class ConditionReport:
    """The refinement of one inequality over the continuum.

    name: "C1", "W" or "C2:<output>"; parameter: mu (C1), alpha = b (C2), 0 (W); bound: the
    worst certified bound over all leaves (C1: the largest upper bound of lambda_max, negative
    when certified; C2, W: the smallest lower bound of lambda_min); by_depth: per depth, the
    leaves certified there and the cells' half-widths; evaluated: cell bounds computed (a cell
    times a vertex for C1); uncertified, violated: leaves left (violated: the centre already
    fails); worst: some of them, worst first.
    """

    name: str
    parameter: float
    certified: bool
    bound: float
    by_depth: list[dict[str, Any]]
    evaluated: int
    uncertified: int
    violated: int
    worst: list[CellRecord]
    seconds: float
    truncated: bool = False
    worst_centre: float = float("nan")
    """The worst true value at the centre of a leaf left uncertified (C1: the largest
    lambda_max found; > 0 is a counterexample); -inf (C1) or inf when none is left."""

    def as_dict(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "worst_centre": self.worst_centre,
            "parameter": self.parameter,
            "certified": self.certified,
            "bound": self.bound,
            "by_depth": [dict(d) for d in self.by_depth],
            "evaluated": self.evaluated,
            "uncertified": self.uncertified,
            "violated": self.violated,
            "worst": [c.as_dict() for c in self.worst],
            "seconds": self.seconds,
            "truncated": self.truncated,
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> ConditionReport:
        return cls(
            data["name"],
            figure(data["parameter"]),
            bool(data["certified"]),
            figure(data["bound"]),
            [dict(d) for d in data["by_depth"]],
            int(data["evaluated"]),
            int(data["uncertified"]),
            int(data["violated"]),
            [CellRecord.from_dict(c) for c in data["worst"]],
            float(data["seconds"]),
            bool(data.get("truncated", False)),
            figure(data.get("worst_centre", float("nan")), -math.inf if data["name"] == "C1" else math.inf),
        )


@dataclass(frozen=True)
class OutputTube:
    """The tube of one output under the continuum certificate: b (C2d(b) >= 0 certified over the
    continuum when ``certified``), b_sampled (the largest b_z on the dense sample), alpha =
    sqrt(mu b), radius = alpha sigma."""

    output: str
    b: float
    b_sampled: float
    alpha: float
    radius: float
    certified: bool
    report: ConditionReport

    def as_dict(self) -> dict[str, Any]:
        return {
            "output": self.output,
            "b": self.b,
            "b_sampled": self.b_sampled,
            "alpha": self.alpha,
            "radius": self.radius,
            "certified": self.certified,
            "report": self.report.as_dict(),
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> OutputTube:
        return cls(
            data["output"],
            figure(data["b"]),
            figure(data["b_sampled"]),
            figure(data["alpha"]),
            figure(data["radius"]),
            bool(data["certified"]),
            ConditionReport.from_dict(data["report"]),
        )


@dataclass(frozen=True)
class ContinuumCertificate:
    """Result of :func:`certify_continuum`.

    certified: C1d(mu) <= 0, W > 0 and every output's C2d(b) >= 0 hold on the whole box (grid
    states over X, vertex states at X's ends, ||w||_inf <= sigma); mu: the certified (or last
    tried) multiplier; mu_sampled: the largest requirement on the dense sample (inf where S is
    not negative definite there); c1_bound: the largest upper bound of lambda_max(C1d) over the
    continuum; w_bound: the smallest lower bound of lambda_min(W); tubes: per output.
    """

    certified: bool
    mu: float
    mu_sampled: float
    lam: float
    sigma: float
    c1: ConditionReport
    w: ConditionReport
    tubes: dict[str, OutputTube]
    c1_bound: float
    w_bound: float
    coordinates: dict[str, list[str]]
    seconds: float
    settings: dict[str, Any] = field(default_factory=dict)
    mu_tried: list[dict[str, Any]] = field(default_factory=list)

    def claimed_tubes(self, q_not_negative: float = 0.0) -> dict[str, dict[str, Any]]:
        """The tubes a model record claims under this certificate, in the verifier's tube format:
        alpha = sqrt(mu b) at the metric scale c = sqrt(b / mu) (so c mu = b / c = alpha), and an
        infinite alpha for an output the certificate does not prove."""
        tubes = {}
        for name, tube in self.tubes.items():
            proven = self.certified and tube.certified
            alpha = float(tube.alpha) if proven else float("inf")
            tubes[name] = {
                "output": name,
                "lam": self.lam,
                "alpha": alpha,
                "mu": alpha,
                "scale": float(np.sqrt(tube.b / self.mu)) if proven else float("nan"),
                "c1_violation": 0.0,
                "c2_violation": 0.0,
                "q_not_negative": q_not_negative,
                "statistical": False,
                "basis": "continuum: cell bounds over the whole domain",
            }
        return tubes

    def as_dict(self) -> dict[str, Any]:
        return {
            "certified": self.certified,
            "mu": self.mu,
            "mu_sampled": self.mu_sampled,
            "lam": self.lam,
            "sigma": self.sigma,
            "c1": self.c1.as_dict(),
            "w": self.w.as_dict(),
            "tubes": {k: v.as_dict() for k, v in self.tubes.items()},
            "c1_bound": self.c1_bound,
            "w_bound": self.w_bound,
            "coordinates": {k: list(v) for k, v in self.coordinates.items()},
            "seconds": self.seconds,
            "settings": dict(self.settings),
            "mu_tried": [dict(t) for t in self.mu_tried],
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> ContinuumCertificate:
        return cls(
            bool(data["certified"]),
            figure(data["mu"]),
            figure(data["mu_sampled"]),
            float(data["lam"]),
            float(data["sigma"]),
            ConditionReport.from_dict(data["c1"]),
            ConditionReport.from_dict(data["w"]),
            {k: OutputTube.from_dict(v) for k, v in data["tubes"].items()},
            figure(data["c1_bound"]),
            figure(data["w_bound"]),
            {k: list(v) for k, v in data["coordinates"].items()},
            float(data["seconds"]),
            dict(data.get("settings", {})),
            [dict(t) for t in data.get("mu_tried", [])],
        )


# ---- refinement ----------------------------------------------------------------------------------
Evaluator = Callable[[np.ndarray, np.ndarray, np.ndarray], CellBounds]
"""(lows (N, G), highs (N, G), vertex ids (N,)) -> bounds."""


def partition_cells(problem: ContinuumProblem, cells: int | Sequence[int]) -> tuple[np.ndarray, np.ndarray]:
    """The uniform partition of the gridded box: ``cells`` per coordinate (or one count each)."""
    G = len(problem.grid)
    # casts: numpy types np.isscalar as a TypeGuard (to numpy/complex/str scalars), which narrows
    # neither branch to int or Sequence[int]
    counts = [int(cast(int, cells))] * G if np.isscalar(cells) else [int(c) for c in cast(Sequence[int], cells)]
    if len(counts) != G or min(counts) < 1:
        raise ValueError(f"initial_cells: {G} positive counts expected, got {cells}")
    edges = [np.linspace(lo, hi, c + 1) for lo, hi, c in zip(problem.grid_low, problem.grid_high, counts)]
    index = np.array(list(itertools.product(*(range(c) for c in counts)))).reshape(-1, G)
    lows = np.stack([edges[k][index[:, k]] for k in range(G)], axis=1)
    highs = np.stack([edges[k][index[:, k] + 1] for k in range(G)], axis=1)
    return lows, highs


def _split(lows: np.ndarray, highs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Every cell into its 2^G halves: (N, G) -> (N 2^G, G), children of a cell contiguous."""
    mid = 0.5 * (lows + highs)
    signs = _corner_signs(lows.shape[1]) > 0  # True: upper half
    new_lows = np.where(signs[None], mid[:, None], lows[:, None]).reshape(-1, lows.shape[1])
    new_highs = np.where(signs[None], highs[:, None], mid[:, None]).reshape(-1, lows.shape[1])
    return new_lows, new_highs


def refine(
    evaluate: Evaluator,
    lows: np.ndarray,
    highs: np.ndarray,
    vertex_ids: np.ndarray,
    *,
    largest: bool,
    max_depth: int,
    name: str,
    parameter: float,
    vertex_table: np.ndarray | None = None,
    stop_at_violation: bool = False,
    max_evaluations: int = 2_000_000,
    keep: int = 50,
    chunk: int = 2048,
) -> ConditionReport:
    """Bound every (cell, vertex) item; split those not certified (bound >= 0 for ``largest``,
    <= 0 otherwise) into 2^G, up to ``max_depth``; items whose centre violates are not split."""
    start = time.perf_counter()
    sign = 1.0 if largest else -1.0  # work with "upper bound must be < 0" throughout
    worst_bound = -np.inf
    by_depth, left = [], []
    evaluated = 0
    truncated = False
    for depth in range(max_depth + 1):
        if len(lows) == 0:
            break
        if evaluated + len(lows) > max_evaluations:
            truncated = True
            left.append((lows, highs, vertex_ids, np.full(len(lows), np.inf), np.full(len(lows), -np.inf), depth))
            break
        bound = np.empty(len(lows))
        centre = np.empty(len(lows))
        for s in range(0, len(lows), chunk):
            part = evaluate(lows[s : s + chunk], highs[s : s + chunk], vertex_ids[s : s + chunk])
            bound[s : s + chunk] = sign * part.bound
            centre[s : s + chunk] = sign * part.centre_value
        evaluated += len(lows)
        good = bound < 0
        if np.any(good):
            worst_bound = max(worst_bound, float(bound[good].max()))
        by_depth.append(
            {
                "depth": depth,
                "evaluated": int(len(lows)),
                "certified": int(good.sum()),
                "half_width": (0.5 * (highs[0] - lows[0])).tolist(),
            }
        )
        violated = (~good) & (centre >= 0)
        if np.any(violated) or depth == max_depth:
            stay = violated if depth < max_depth else ~good
            left.append((lows[stay], highs[stay], vertex_ids[stay], bound[stay], centre[stay], depth))
        if np.any(violated) and stop_at_violation and depth < max_depth:
            open_ = (~good) & ~violated
            if np.any(open_):
                left.append((lows[open_], highs[open_], vertex_ids[open_], bound[open_], centre[open_], depth))
            truncated = True
            break
        split = (~good) & ~violated
        if depth == max_depth or not np.any(split):
            break
        lows, highs = _split(lows[split], highs[split])
        vertex_ids = np.repeat(vertex_ids[split], 2 ** lows.shape[1])
    records = []
    counts = [0, 0]
    for l_lo, l_hi, l_v, l_b, l_c, l_d in left:
        counts[0] += len(l_lo)
        counts[1] += int(np.sum(l_c >= 0))
        for i in range(len(l_lo)):
            records.append((float(l_b[i]), l_lo[i], l_hi[i], int(l_v[i]), float(l_c[i]), l_d))
    # Counterexamples first (largest true violation at the centre), then the loosest bounds.
    records.sort(key=lambda r: (-(r[4] >= 0), -r[4] if r[4] >= 0 else -r[0]))
    worst = [
        CellRecord(
            lo.tolist(),
            hi.tolist(),
            [] if vertex_table is None else vertex_table[v].tolist(),
            sign * b,
            sign * c,
            d,
            c >= 0,
        )
        for b, lo, hi, v, c, d in records[:keep]
    ]
    certified = counts[0] == 0 and not truncated
    worst_centre = max((r[4] for r in records), default=-np.inf)
    overall = worst_bound if certified else max(worst_bound, max((r[0] for r in records), default=np.inf))
    return ConditionReport(
        name,
        float(parameter),
        bool(certified),
        float(sign * overall),
        by_depth,
        int(evaluated),
        int(counts[0]),
        int(counts[1]),
        worst,
        time.perf_counter() - start,
        truncated,
        float(sign * worst_centre),
    )


# ---- the certificate -----------------------------------------------------------------------------
def dense_grid(problem: ContinuumProblem, points: int) -> np.ndarray:
    """(points^G, n): a grid over the gridded box, other states at the centre of X."""
    axes = [np.linspace(lo, hi, points) for lo, hi in zip(problem.grid_low, problem.grid_high)]
    mesh = np.meshgrid(*axes, indexing="ij")
    x = np.tile(problem.system.X.center, (mesh[0].size, 1))
    for column, values in zip(problem.grid, mesh):
        x[:, column] = values.ravel()
    return x


def sampled_mu(problem: ContinuumProblem, points: int, chunk: int = 8192) -> tuple[float, list[float]]:
    """The largest mu(x, w) over a dense grid times every vertex (inf where S is not negative
    definite), with the point (grid states' values and the vertex) where it is reached."""
    base = dense_grid(problem, points)
    nv = len(problem.vertex)
    best, where = -np.inf, []
    for vertex in problem.vertices:
        x = base.copy()
        x[:, list(problem.vertex)] = vertex[:nv]
        w = np.zeros((len(x), problem.system.p))
        w[:, list(problem.w_vertex)] = vertex[nv:]
        for s in range(0, len(x), chunk):
            mu = mu_requirement_points(problem, x[s : s + chunk], w[s : s + chunk])
            i = int(np.argmax(mu))
            if mu[i] > best:
                best, where = float(mu[i]), x[s + i, list(problem.grid)].tolist() + vertex.tolist()
    return best, where


def certify_c1(
    problem: ContinuumProblem,
    mu: float,
    cells: int | Sequence[int] = 16,
    max_depth: int = 6,
    stop_at_violation: bool = False,
    max_evaluations: int = 2_000_000,
) -> ConditionReport:
    """C1d(mu) <= 0 over every cell times every vertex."""
    lows, highs = partition_cells(problem, cells)
    table = problem.vertices
    V = len(table)
    lows, highs = np.repeat(lows, V, axis=0), np.repeat(highs, V, axis=0)
    ids = np.tile(np.arange(V), len(lows) // V)
    evaluate = lambda lo, hi, v: cell_bound_c1(problem, lo, hi, table[v], mu)  # noqa: E731
    return refine(
        evaluate,
        lows,
        highs,
        ids,
        largest=True,
        max_depth=max_depth,
        name="C1",
        parameter=mu,
        vertex_table=table,
        stop_at_violation=stop_at_violation,
        max_evaluations=max_evaluations,
    )


def certify_c2(
    problem: ContinuumProblem,
    output: OutputMap,
    alpha: float,
    cells: int | Sequence[int] = 16,
    max_depth: int = 6,
    stop_at_violation: bool = False,
) -> ConditionReport:
    """C2d(alpha) >= 0 over every cell."""
    lows, highs = partition_cells(problem, cells)
    evaluate = lambda lo, hi, v: cell_bound_c2(problem, lo, hi, output, alpha)  # noqa: E731
    return refine(
        evaluate,
        lows,
        highs,
        np.zeros(len(lows), int),
        largest=False,
        max_depth=max_depth,
        name=f"C2:{output.name}",
        parameter=alpha,
        stop_at_violation=stop_at_violation,
    )


def certify_w(problem: ContinuumProblem, cells: int | Sequence[int] = 16, max_depth: int = 6) -> ConditionReport:
    """W > 0 over every cell."""
    lows, highs = partition_cells(problem, cells)
    evaluate = lambda lo, hi, v: cell_bound_w(problem, lo, hi)  # noqa: E731
    return refine(
        evaluate, lows, highs, np.zeros(len(lows), int), largest=False, max_depth=max_depth, name="W", parameter=0.0
    )


def certify_continuum(
    model: Any,
    outputs: list[str] | None = None,
    initial_cells: int | tuple = 16,
    max_depth: int = 6,
    mu: float | None = None,
    sample_points: int = 121,
    eps: Sequence[float] = DEFAULT_EPS,
    max_evaluations: int = 500_000,
) -> ContinuumCertificate:
    """Certify an RCCM-P model over the continuum and the tubes it backs there.

    mu: the C1d multiplier to certify; by default (1 + eps) times the largest requirement on a
    dense sample (``sample_points`` per grid coordinate, times every vertex), the smallest eps of
    ``eps`` that certifies; where the sample already has S not negative definite, the SDP's
    recorded mu is tried alone (to report where it fails).  For each output (default position,
    input and every state) b = (1 + eps) max b_z on the sample likewise; alpha = sqrt(mu b).
    """
    start = time.perf_counter()
    problem = continuum_problem(model)
    system = problem.system
    outputs = list(outputs) if outputs is not None else ["position", "input", *system.state_names]
    cells = initial_cells
    mu_sampled, mu_where = sampled_mu(problem, sample_points)
    tried: list[dict[str, Any]] = []
    if mu is not None:
        candidates = [float(mu)]
    elif np.isfinite(mu_sampled):
        candidates = [mu_sampled * (1.0 + e) for e in eps]
    else:
        recorded = (model.record.sdp or {}).get("grid_mu")
        candidates = [float(recorded) if recorded is not None else 1.0]
    c1 = None
    # A sample where S is not negative definite already refutes C1d for every mu: the run then
    # only locates the violations (it stops at the first depth that shows one).
    refuted = mu is None and not np.isfinite(mu_sampled)
    for index, candidate in enumerate(candidates):
        last = index == len(candidates) - 1
        c1 = certify_c1(
            problem, candidate, cells, max_depth, stop_at_violation=refuted or not last, max_evaluations=max_evaluations
        )
        tried.append(
            {
                "mu": candidate,
                "certified": c1.certified,
                "bound": c1.bound,
                "evaluated": c1.evaluated,
                "seconds": c1.seconds,
            }
        )
        if c1.certified:
            break
    assert c1 is not None
    mu_c = c1.parameter
    w_report = certify_w(problem, cells, max_depth)
    base = dense_grid(problem, sample_points)
    tubes: dict[str, OutputTube] = {}
    for name in outputs:
        output = system.output(name)
        b_sampled = float(output_requirement_points(problem, base, output).max())
        report = None
        for index, e in enumerate(eps):
            report = certify_c2(
                problem, output, b_sampled * (1.0 + e), cells, max_depth, stop_at_violation=index < len(eps) - 1
            )
            if report.certified:
                break
        assert report is not None
        b = report.parameter
        alpha = float(np.sqrt(mu_c * b))
        tubes[name] = OutputTube(
            name,
            b,
            b_sampled,
            alpha,
            alpha * problem.sigma,
            report.certified and c1.certified and w_report.certified,
            report,
        )
    certified = c1.certified and w_report.certified and all(t.report.certified for t in tubes.values())
    # casts: np.isscalar's TypeGuard narrows neither branch (see partition_cells)
    settings = {
        "initial_cells": list(cast(tuple, initial_cells))
        if not np.isscalar(initial_cells)
        else int(cast(int, initial_cells)),
        "max_depth": max_depth,
        "sample_points": sample_points,
        "eps": list(eps),
        "mu_given": mu,
        "mu_sampled_at": mu_where,
        "rounding_slack": ROUNDING_SLACK,
        "max_evaluations": max_evaluations,
    }
    return ContinuumCertificate(
        bool(certified),
        float(mu_c),
        float(mu_sampled),
        problem.lam,
        problem.sigma,
        c1,
        w_report,
        tubes,
        float(c1.bound),
        float(w_report.bound),
        problem.describe(),
        time.perf_counter() - start,
        settings,
        tried,
    )

"""RCCM-P's problem data: the configuration, the polynomial basis of W and Y, the grid and the
vertices the inequalities are enforced on, and the coefficient arrays of C1d and C2d that the SDP
(:mod:`tubeplan.certify.rccm.sdp`) and the cutting-plane scheme (:mod:`tubeplan.certify.rccm.cutting`)
both build on. The method is described in :mod:`tubeplan.certify.rccm.sdp`.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from tubeplan.certify.rccm.polynomial import PolynomialBasis
from tubeplan.systems import get_system
from tubeplan.systems.base import ControlAffineSystem


class RCCMConfig(BaseModel):
    """Settings of the SDP metric search; the defaults reproduce the figures of docs/design.md section 9."""

    model_config = ConfigDict(extra="forbid")

    system: str = "pvtol"
    method: Literal["rccm"] = "rccm"
    outputs: list[str] = Field(default_factory=lambda: ["position", "input"], min_length=1)
    """Output z whose gain alpha is minimised (stacked): ``position,input`` gives a plannable
    design; ``position`` alone buys a smaller position tube with unbounded gains."""
    output_weights: dict[str, float] = Field(default_factory=dict)
    """Weights of the stacked outputs' rows (default 1), as for the learned methods: weighted
    state rows (vz, phidot, ...) bound the tubes of the states the planner constrains."""
    degree: int = Field(4, ge=0, le=8)
    """Total degree of W and Y in the metric states."""
    grid: int = Field(9, ge=2, le=60)
    """Grid points per metric state (end points included) where C1d is imposed."""
    c2_grid: int | None = Field(None, ge=2, le=100)
    """Grid points per metric state where C2d and W >= w_min I are imposed (default: ``grid``).
    They are cheap (no vertices) and have no margin, and their requirement peaks between grid
    points, so a finer grid costs little and removes most of the off-grid excess."""
    lambdas: list[float] = Field(default_factory=lambda: [1.2], min_length=1)
    """Contraction rates of the line search; the one with the smallest alpha is kept."""
    sigma: float | None = Field(None, ge=0)
    """Disturbance bound (default: the system's)."""
    w_min: float = Field(1e-3, gt=0)
    """W >= w_min I at the grid points (strict positivity)."""
    margin: float = Field(0.0, ge=0)
    """C1d <= -margin I at the grid points."""
    solver: Literal["CLARABEL", "SCS"] = "CLARABEL"
    seed: int = 0
    """The dense scheme does not use it (deterministic); the cutting-plane scheme seeds its
    check samples with it. Recorded for the model file's provenance."""
    scheme: Literal["grid", "cutting_plane"] = "grid"
    """``grid``: C1d on the full grid times every vertex, dense maps, cvxpy (the PVTOL models).
    ``cutting_plane``: :mod:`tubeplan.certify.rccm.cutting` (metric states of a degree-1 basis at
    their vertices, a coarse grid of ``grid`` points, then rounds that add the worst off-grid
    violations found by dense sampling; sparse data, Clarabel directly; ``solver`` is ignored)."""
    cut_rounds: int = Field(10, ge=0, le=200)
    """cutting_plane: rounds of check-and-add after the first solve (the last one only checks)."""
    cut_samples: int = Field(2000, ge=1)
    """cutting_plane: random points of the gridded box per check, each at every vertex."""
    cut_add: int = Field(200, ge=1)
    """cutting_plane: at most this many of the worst violating points join the SDP per round."""
    certified_domain: dict[str, tuple[float, float]] | None = None
    """X replaced on the named states (the certified domain, as for the learned methods; the
    model file records it and ``load_model`` restores it)."""
    continuum: bool = True
    """Run the cell certificate over the continuum after training (``tubeplan.fit``); off where its
    dense grids of the gridded coordinates are out of reach (five gridded coordinates)."""

    def build_system(self, system: ControlAffineSystem | None = None) -> ControlAffineSystem:
        """The system over the certified domain (default ``get_system(self.system)``)."""
        system = get_system(self.system) if system is None else system
        if system.name != self.system:
            raise ValueError(f"the config is for {self.system!r}, the system given is {system.name!r}")
        return system.with_domain({k: list(v) for k, v in (self.certified_domain or {}).items()})


def metric_states(system: ControlAffineSystem) -> tuple[int, ...]:
    """The unactuated states that the dynamics depend on (PVTOL: phi, vx)."""
    actuated = set(system.actuated_states)
    return tuple(i for i in system.dynamics_states if i not in actuated)


def check_structure(system: ControlAffineSystem) -> None:
    """The dual inequalities are linear in (W, Y) and free of u only when B is constant and W
    depends on unactuated states (then d_b W = 0 and Wdot does not involve u)."""
    if not system.input_matrix_is_constant:
        raise NotImplementedError(f"{system.name}: the RCCM SDP here needs a constant input matrix B")
    if not metric_states(system):
        raise NotImplementedError(f"{system.name}: no unactuated state enters the dynamics; nothing to grid")


def make_basis(system: ControlAffineSystem, degree: int) -> PolynomialBasis:
    states = metric_states(system)
    return PolynomialBasis(
        states,
        tuple(float(system.X.center[i]) for i in states),
        tuple(float(system.X.half_width[i]) for i in states),
        degree,
    )


def symmetric_basis(n: int) -> np.ndarray:
    """(n (n + 1) / 2, n, n) unit symmetric matrices."""
    out = []
    for i in range(n):
        for j in range(i, n):
            e = np.zeros((n, n))
            e[i, j] = e[j, i] = 1.0
            out.append(e)
    return np.array(out)


@dataclass(frozen=True)
class GridPoints:
    """The points where the inequalities are imposed: x (P, n) and w (P, p) for C1d (grid x
    vertices), x_grid (G, n) for C2d and W > 0."""

    x: np.ndarray
    w: np.ndarray
    x_grid: np.ndarray


@dataclass(frozen=True)
class Coordinates:
    """How each coordinate of (x, w) is covered: ``grid`` (states where C1d is not affine: a
    grid of ``grid`` points each), ``vertex`` (C1d affine in each: both ends of the box, exact),
    ``unused`` (C1d does not depend on them: the centre).  Indices into x; ``w_vertex`` and
    ``w_unused`` index the disturbance."""

    grid: tuple[int, ...]
    vertex: tuple[int, ...]
    w_vertex: tuple[int, ...]
    w_unused: tuple[int, ...] = ()

    def describe(self, system: ControlAffineSystem) -> dict[str, list[str]]:
        names = system.state_names
        return {
            "grid": [names[i] for i in self.grid],
            "vertex": [names[i] for i in self.vertex] + [f"w{j}" for j in self.w_vertex],
            "unused": [f"w{j}" for j in self.w_unused],
        }


def coordinate_defects(
    system: ControlAffineSystem, basis: PolynomialBasis, sigma: float, lam: float, trials: int = 8, seed: int = 0
) -> dict[tuple[str, int], tuple[float, float]]:
    """Per coordinate ("x", i) of the dynamics states and ("w", j) of the disturbance: the largest
    relative deviation of C1d's data from affinity along it (~1e-15 when affine) and its largest
    relative change (0 when C1d does not depend on it), at random points."""
    rng = np.random.default_rng(seed)
    keys = [("x", i) for i in system.dynamics_states] + [("w", j) for j in range(system.p)]
    result = {key: (0.0, 0.0) for key in keys}
    for _ in range(trials):
        x = system.X.sample(rng, 1)[0]
        w = rng.uniform(-sigma, sigma, system.p)
        for key in keys:
            triple = []
            for value in (-1.0, 0.0, 1.0):
                xi, wi = x.copy(), w.copy()
                if key[0] == "x":
                    xi[key[1]] = system.X.center[key[1]] + value * system.X.half_width[key[1]]
                else:
                    wi[key[1]] = value * sigma
                lin, const, _ = c1_data(system, basis, GridPoints(xi[None], wi[None], xi[None]), lam)
                triple.append(np.concatenate([lin[0].ravel(), const[0]]))
            lo, mid, hi = triple
            scale = max(np.abs(lo).max(), np.abs(hi).max(), 1e-12)
            defect = float(np.abs(mid - 0.5 * (lo + hi)).max() / scale)
            change = float(np.abs(hi - lo).max() / scale)
            old = result[key]
            result[key] = (max(old[0], defect), max(old[1], change))
    return result


def classify_coordinates(
    system: ControlAffineSystem, basis: PolynomialBasis, sigma: float, lam: float, tol: float = 1e-9
) -> Coordinates:
    """Grid the states where C1d is not affine (and those W depends on), take the vertices of the
    others it depends on, and the centre of those it does not."""
    defects = coordinate_defects(system, basis, sigma, lam)
    w_vertex: list[int]
    w_unused: list[int]
    grid, vertex, w_vertex, w_unused = [], [], [], []
    for (kind, index), (defect, change) in defects.items():
        if kind == "x":
            if defect > tol or (index in basis.states and basis.degree > 0):
                grid.append(index)
            elif change > tol:
                vertex.append(index)
        else:
            (w_vertex if change > tol or defect > tol else w_unused).append(index)
    if any(defects[("w", j)][0] > tol for j in range(system.p)):
        raise NotImplementedError(f"{system.name}: the dual C1 is not affine in the disturbance")
    return Coordinates(tuple(grid), tuple(vertex), tuple(w_vertex), tuple(w_unused))


def grid_points(system: ControlAffineSystem, grid: int, sigma: float, coordinates: Coordinates) -> GridPoints:
    """C1d points: the grid over ``coordinates.grid`` times the vertices of the vertex states and
    of the disturbance box; C2d and W > 0 points: the grid alone."""
    gridded = list(coordinates.grid)
    axes = [np.linspace(system.X.low[i], system.X.high[i], grid) for i in gridded]
    base = np.tile(system.X.center, (grid ** len(gridded), 1))
    for column, values in zip(gridded, (a.ravel() for a in np.meshgrid(*axes, indexing="ij"))):
        base[:, column] = values
    vertex = list(coordinates.vertex)
    corners = list(
        itertools.product(
            *([system.X.low[i], system.X.high[i]] for i in vertex), *([-sigma, sigma] for _ in coordinates.w_vertex)
        )
    )
    xs, ws = [], []
    for corner in corners:
        x = base.copy()
        x[:, vertex] = corner[: len(vertex)]
        w = np.zeros((len(base), system.p))
        w[:, list(coordinates.w_vertex)] = corner[len(vertex) :]
        xs.append(x)
        ws.append(w)
    return GridPoints(np.concatenate(xs), np.concatenate(ws), base)


@dataclass
class DualProblemData:
    """The inequalities as affine maps of theta = [W coefficients, Y coefficients, mu, alpha]:
    C1d(point) = reshape(c1_linear[point] @ theta + c1_constant[point]) and likewise C2d."""

    basis: PolynomialBasis
    n: int
    m: int
    p: int
    k: int
    c1_linear: np.ndarray  # (P, (n + p)^2, dim)
    c1_constant: np.ndarray  # (P, (n + p)^2)
    c2_linear: np.ndarray  # (G, (n + k)^2, dim)
    w_linear: np.ndarray  # (G, n^2, dim)
    dim: int

    def unpack(self, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray, float, float]:
        """theta -> W coefficients (K, n, n), Y coefficients (K, m, n), mu, alpha."""
        K, n, m = self.basis.size, self.n, self.m
        sym = symmetric_basis(n)
        nw = K * len(sym)
        W = np.einsum("ks,sij->kij", theta[:nw].reshape(K, len(sym)), sym)
        Y = theta[nw : nw + K * m * n].reshape(K, m, n)
        return W, Y, float(theta[-2]), float(theta[-1])


def c1_data(system, basis, points: GridPoints, lam: float):
    n, m, p = system.n, system.m, system.p
    K = basis.size
    sym = symmetric_basis(n)
    ny = m * n
    dim = K * len(sym) + K * ny + 2
    funcs = system.casadi_functions
    u0 = np.zeros(m)
    P = len(points.x)
    A = np.array([np.asarray(funcs["A"](x, u0, w)) for x, w in zip(points.x, points.w)])
    B = np.asarray(system.B(points.x[0]))
    Bw = system.Bw(points.x)  # (P, n, p)
    xdot = system.xdot(points.x, np.tile(u0, (P, 1)), points.w)  # metric states: free of u
    mvals = basis.values(points.x)  # (P, K)
    mdot = np.einsum("pkd,pd->pk", basis.gradient(points.x), xdot[:, list(basis.states)])
    AE = np.einsum("pij,sjk->psik", A, sym)
    T = AE + AE.transpose(0, 1, 3, 2) + lam * sym[None]  # (P, S, n, n)
    w_part = mvals[:, :, None, None, None] * T[:, None] - mdot[:, :, None, None, None] * sym[None, None]
    unit_y = np.eye(ny).reshape(ny, m, n)
    BE = np.einsum("ij,sjk->sik", B, unit_y)  # (ny, n, n)
    y_part = mvals[:, :, None, None, None] * (BE + BE.transpose(0, 2, 1))[None, None]
    size = n + p
    linear = np.zeros((P, size, size, dim))
    linear[:, :n, :n, : K * len(sym)] = w_part.reshape(P, K * len(sym), n, n).transpose(0, 2, 3, 1)
    linear[:, :n, :n, K * len(sym) : K * len(sym) + K * ny] = y_part.reshape(P, K * ny, n, n).transpose(0, 2, 3, 1)
    linear[:, n:, n:, -2] = -np.eye(p)
    constant = np.zeros((P, size, size))
    constant[:, :n, n:] = Bw
    constant[:, n:, :n] = Bw.transpose(0, 2, 1)
    return linear.reshape(P, size * size, dim), constant.reshape(P, size * size), dim


def c2_data(system, basis, x_grid, output, lam, dim):
    n, m = system.n, system.m
    K = basis.size
    sym = symmetric_basis(n)
    ny = m * n
    k = output.C.shape[0]
    G = len(x_grid)
    mvals = basis.values(x_grid)
    size = n + k
    linear = np.zeros((G, size, size, dim))
    # W part: top-left lambda W, bottom-left C W
    top = lam * mvals[:, :, None, None, None] * sym[None, None]  # (G, K, S, n, n)
    bottom = mvals[:, :, None, None, None] * np.einsum("ij,sjk->sik", output.C, sym)[None, None]
    nw = K * len(sym)
    linear[:, :n, :n, :nw] = top.reshape(G, nw, n, n).transpose(0, 2, 3, 1)
    lower = bottom.reshape(G, nw, k, n).transpose(0, 2, 3, 1)
    linear[:, n:, :n, :nw] = lower
    linear[:, :n, n:, :nw] = lower.transpose(0, 2, 1, 3)
    unit_y = np.eye(ny).reshape(ny, m, n)
    dy = mvals[:, :, None, None, None] * np.einsum("ij,sjk->sik", output.D, unit_y)[None, None]  # (G, K, ny, k, n)
    lower_y = dy.reshape(G, K * ny, k, n).transpose(0, 2, 3, 1)
    linear[:, n:, :n, nw : nw + K * ny] = lower_y
    linear[:, :n, n:, nw : nw + K * ny] = lower_y.transpose(0, 2, 1, 3)
    linear[:, n:, n:, -1] = np.eye(k)
    w_linear = np.zeros((G, n, n, dim))
    w_linear[..., :nw] = (mvals[:, :, None, None, None] * sym[None, None]).reshape(G, nw, n, n).transpose(0, 2, 3, 1)
    return linear.reshape(G, size * size, dim), w_linear.reshape(G, n * n, dim), k


MAX_PROBLEM_BYTES = 4 * 2**30
"""The largest coefficient array the SDP builder allocates (float64) before it refuses."""


def check_problem_size(system: ControlAffineSystem, basis: PolynomialBasis, points: int, config: RCCMConfig) -> None:
    n, m, p = system.n, system.m, system.p
    symmetric = n * (n + 1) // 2
    dim = basis.size * (symmetric + m * n) + 2
    largest = max(points * (n + p) ** 2 * dim, points * symmetric * n * n) * 8
    if largest > MAX_PROBLEM_BYTES:
        raise ValueError(
            f"{system.name}: the gridded SDP would need about {largest / 2**30:.0f} GiB "
            f"({points:,} inequality points of size {n + p}, {dim:,} unknowns); "
            f"lower --grid (now {config.grid}) or --degree (now {config.degree}), "
            "or use scheme: cutting_plane"
        )


def build_problem(system: ControlAffineSystem, config: RCCMConfig, lam: float) -> DualProblemData:
    check_structure(system)
    sigma = system.sigma if config.sigma is None else config.sigma
    basis = make_basis(system, config.degree)
    coordinates = classify_coordinates(system, basis, sigma, lam)
    points = grid_points(system, config.grid, sigma, coordinates)
    check_problem_size(system, basis, len(points.x), config)
    c1_linear, c1_constant, dim = c1_data(system, basis, points, lam)
    output = system.output(config.outputs, config.output_weights)
    c2_points = (
        points.x_grid if config.c2_grid is None else grid_points(system, config.c2_grid, sigma, coordinates).x_grid
    )
    c2_linear, w_linear, k = c2_data(system, basis, c2_points, output, lam, dim)
    return DualProblemData(basis, system.n, system.m, system.p, k, c1_linear, c1_constant, c2_linear, w_linear, dim)


@dataclass
class SDPResult:
    """One solve at one lambda."""

    lam: float
    status: str
    alpha: float
    mu: float
    seconds: float
    W_coefficients: np.ndarray | None = None
    Y_coefficients: np.ndarray | None = None
    rounds: list[dict] = field(default_factory=list)
    """cutting_plane: one entry per round (points, alpha, worst violation found, points added)."""

    def summary(self) -> dict:
        out = {"lam": self.lam, "status": self.status, "alpha": self.alpha, "mu": self.mu, "seconds": self.seconds}
        if self.rounds:
            out["rounds"] = self.rounds
        return out

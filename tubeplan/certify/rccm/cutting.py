"""The RCCM-P SDP by sampled cutting planes (``RCCMConfig.scheme = "cutting_plane"``).

The dense scheme of :mod:`tubeplan.certify.rccm.sdp` imposes C1d on a full grid of the gridded
coordinates times every vertex, and stores each inequality's affine map densely: for the
Quadrotor (W, Y of degree 4 in vx, vy, vz; C1d gridded in vx, vy, vz, phi, theta at 9 points and
taken at the 16 vertices of (f, w)) that is 944,784 inequalities of size 13 over 3,327 unknowns,
about 4 TB.  This scheme makes it tractable in three ways:

- Fewer gridded coordinates.  With W and Y of degree <= 1 the dual C1d is affine along a metric
  state whenever the dynamics do not depend on it through anything else (Quadrotor: W(v) affine,
  dW/dv constant, vdot free of v), and W and C2d are affine in it too, so those metric states are
  taken at their vertices instead of gridded: the largest eigenvalue of a multi-affine matrix
  over a box is attained at a vertex, and the smallest one at a vertex too.  Which coordinates are
  affine is found numerically as in :func:`~tubeplan.certify.rccm.sdp.classify_coordinates`.
- Sampled cutting planes.  The SDP is solved on a coarse grid (``grid`` points per gridded
  coordinate times every vertex); then C1d is evaluated directly (not through the SDP's maps) at
  ``cut_samples`` fresh random points of the gridded box (a quarter of their coordinates on a
  face) times every vertex, and the ``cut_add`` worst points where lambda_max(C1d) > -margin / 2
  join the SDP; likewise W >= w_min / 2 and C2d >= 0 where the metric states are gridded.  The
  rounds repeat until a check finds no violation or ``cut_rounds`` is reached.  The inequalities
  kept are a subset of the true ones, so the solve is a relaxation whose answer is only as good
  as the off-grid verification that follows (the project's verifier, with the falsifier).
- Sparse conic data, solved by Clarabel directly.  Each inequality's map is sparse (it couples a
  matrix entry with the few W and Y entries that A and B touch); the problem is handed to Clarabel
  as one sparse matrix in its scaled upper-triangular PSD format, without cvxpy's per-constraint
  canonicalisation.

The data of every inequality come from the same builders as the dense scheme
(:func:`~tubeplan.certify.rccm.sdp.c1_data`, :func:`~tubeplan.certify.rccm.sdp.c2_data`), so on the same
points the two schemes solve the same problem (tests/test_rccm_cutting.py checks the alpha).
Nothing here prints: progress goes to the ``on_round`` callback as plain data.
"""

from __future__ import annotations

import itertools
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from tubeplan.certify.rccm.polynomial import PolynomialBasis
from tubeplan.systems.base import ControlAffineSystem

if TYPE_CHECKING:
    from tubeplan.certify.rccm.problem import Coordinates, RCCMConfig, SDPResult

SQRT2 = float(np.sqrt(2.0))


# ---- which coordinates are gridded ----------------------------------------------------------------
def cutting_coordinates(
    system: ControlAffineSystem, basis: PolynomialBasis, sigma: float, lam: float, tol: float = 1e-9
) -> Coordinates:
    """As :func:`~tubeplan.certify.rccm.sdp.classify_coordinates`, except that with a basis of degree
    <= 1 a metric state along which C1d is affine is a vertex coordinate (W and C2d are affine in
    it as well), not a gridded one."""
    from tubeplan.certify.rccm.problem import Coordinates, classify_coordinates, coordinate_defects

    coordinates = classify_coordinates(system, basis, sigma, lam, tol)
    if basis.degree > 1:
        return coordinates
    defects = coordinate_defects(system, basis, sigma, lam)
    grid, vertex = [], list(coordinates.vertex)
    for index in coordinates.grid:
        defect, change = defects[("x", index)]
        if index in basis.states and defect <= tol:
            if change > tol or basis.degree == 1:
                vertex.append(index)
        else:
            grid.append(index)
    return Coordinates(tuple(grid), tuple(sorted(vertex)), coordinates.w_vertex, coordinates.w_unused)


def metric_states_are_vertices(basis: PolynomialBasis, coordinates: Coordinates) -> bool:
    return basis.degree <= 1 and not (set(basis.states) & set(coordinates.grid))


def vertex_table(system: ControlAffineSystem, coordinates: Coordinates, sigma: float) -> np.ndarray:
    """(V, len(vertex) + len(w_vertex)): every corner of the vertex states' box and of the disturbance box."""
    return np.array(
        list(
            itertools.product(
                *([system.X.low[i], system.X.high[i]] for i in coordinates.vertex),
                *([-sigma, sigma] for _ in coordinates.w_vertex),
            )
        ),
        dtype=float,
    ).reshape(-1, len(coordinates.vertex) + len(coordinates.w_vertex))


def expand_vertices(
    system: ControlAffineSystem, coordinates: Coordinates, base: np.ndarray, vertices: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Every base state (B, n) at every vertex (V, .): x (B V, n) and w (B V, p), base-major."""
    nv = len(coordinates.vertex)
    x = np.repeat(base, len(vertices), axis=0)
    w = np.zeros((len(x), system.p))
    corner = np.tile(vertices, (len(base), 1))
    x[:, list(coordinates.vertex)] = corner[:, :nv]
    w[:, list(coordinates.w_vertex)] = corner[:, nv:]
    return x, w


def metric_points(
    system: ControlAffineSystem, basis: PolynomialBasis, coordinates: Coordinates, points: int
) -> np.ndarray:
    """Where W >= w_min I and C2d are imposed (they depend on the metric states only): the
    vertices of the metric states' box when they are vertex coordinates (exact), else a grid of
    ``points`` per metric state; the other states at the centre of X."""
    states = list(basis.states)
    count = 2 if metric_states_are_vertices(basis, coordinates) else points
    axes = [np.linspace(system.X.low[i], system.X.high[i], count) for i in states]
    mesh = np.meshgrid(*axes, indexing="ij") if states else []
    size = mesh[0].size if states else 1
    x = np.tile(system.X.center, (size, 1))
    for column, values in zip(states, mesh):
        x[:, column] = values.ravel()
    return x


# ---- direct evaluation of the inequalities ----------------------------------------------------------
def _jacobians(system: ControlAffineSystem, x: np.ndarray, w: np.ndarray) -> np.ndarray:
    """A(x, 0, w) at points: (P, n, n), by one mapped CasADi call."""
    P, n = x.shape
    mapped = system.casadi_functions["A"].map(P)
    flat = np.asarray(mapped(x.T, np.zeros((system.m, P)), w.T))  # (n, P n)
    return flat.reshape(n, P, n).transpose(1, 0, 2)


def c1_matrices(
    system: ControlAffineSystem,
    basis: PolynomialBasis,
    W_coefficients: np.ndarray,
    Y_coefficients: np.ndarray,
    mu: float,
    lam: float,
    x: np.ndarray,
    w: np.ndarray,
) -> np.ndarray:
    """C1d(x, w) = [[A W + B Y + (A W + B Y)^T - Wdot + lambda W, Bw], [Bw^T, -mu I]] at points,
    evaluated from the coefficients (not through the SDP's affine maps): (P, n + p, n + p)."""
    n, p = system.n, system.p
    P = len(x)
    A = _jacobians(system, x, w)
    B = np.asarray(system.B(x[0]))
    Bw = system.Bw(x)
    xdot = system.xdot(x, np.zeros((P, system.m)), w)  # the metric states' rates are free of u
    values = basis.values(x)
    rates = np.einsum("pkd,pd->pk", basis.gradient(x), xdot[:, list(basis.states)])
    W = np.einsum("pk,kij->pij", values, W_coefficients)
    Y = np.einsum("pk,kij->pij", values, Y_coefficients)
    Wdot = np.einsum("pk,kij->pij", rates, W_coefficients)
    top = A @ W + np.einsum("ij,pjk->pik", B, Y)
    out = np.zeros((P, n + p, n + p))
    out[:, :n, :n] = top + top.transpose(0, 2, 1) - Wdot + lam * W
    out[:, :n, n:] = Bw
    out[:, n:, :n] = Bw.transpose(0, 2, 1)
    out[:, n:, n:] = -mu * np.eye(p)
    return out


def c1_largest_eigenvalues(
    system, basis, W_coefficients, Y_coefficients, mu, lam, x, w, chunk: int = 16384
) -> np.ndarray:
    """lambda_max(C1d) at points (P,), in chunks."""
    out = []
    for s in range(0, len(x), chunk):
        C = c1_matrices(system, basis, W_coefficients, Y_coefficients, mu, lam, x[s : s + chunk], w[s : s + chunk])
        out.append(np.linalg.eigvalsh(C)[..., -1])
    return np.concatenate(out) if out else np.zeros(0)


def metric_smallest_eigenvalues(
    basis: PolynomialBasis,
    W_coefficients: np.ndarray,
    Y_coefficients: np.ndarray,
    C: np.ndarray,
    D: np.ndarray,
    lam: float,
    alpha: float,
    x: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """lambda_min(W) and lambda_min(C2d) at points x (P, n), C2d = [[lambda W, G^T], [G, alpha I]], G = C W + D Y."""
    values = basis.values(x)
    W = np.einsum("pk,kij->pij", values, W_coefficients)
    Y = np.einsum("pk,kij->pij", values, Y_coefficients)
    G = np.einsum("ki,pij->pkj", C, W) + np.einsum("ki,pij->pkj", D, Y)
    k, n = C.shape[0], W.shape[-1]
    block = np.zeros((len(x), n + k, n + k))
    block[:, :n, :n] = lam * W
    block[:, n:, :n] = G
    block[:, :n, n:] = G.transpose(0, 2, 1)
    block[:, n:, n:] = alpha * np.eye(k)
    return np.linalg.eigvalsh(W)[..., 0], np.linalg.eigvalsh(block)[..., 0]


# ---- sparse conic data ------------------------------------------------------------------------------
def _triangle(size: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Clarabel's PSDTriangleConeT order (upper triangle, column by column): the flat indices of
    (i, j) and (j, i) in a row-major size x size matrix, and the scale (1 on the diagonal, sqrt 2 off it)."""
    pairs = [(i, j) for j in range(size) for i in range(j + 1)]
    upper = np.array([i * size + j for i, j in pairs])
    lower = np.array([j * size + i for i, j in pairs])
    scale = np.array([1.0 if i == j else SQRT2 for i, j in pairs])
    return upper, lower, scale


def triangle_rows(linear: np.ndarray, size: int):
    """(P, size^2, dim) dense affine maps -> sparse (P t, dim) rows of the symmetrised, scaled
    triangles (t = size (size + 1) / 2)."""
    from scipy import sparse

    upper, lower, scale = _triangle(size)
    rows = 0.5 * (linear[:, upper] + linear[:, lower]) * scale[None, :, None]
    return sparse.csr_matrix(rows.reshape(-1, linear.shape[-1]))


def triangle_vector(matrices: np.ndarray, size: int) -> np.ndarray:
    """(P, size^2) -> (P t,) the same triangles of constant parts."""
    upper, lower, scale = _triangle(size)
    return (0.5 * (matrices[:, upper] + matrices[:, lower]) * scale[None, :]).ravel()


@dataclass
class ConicBlocks:
    """The accumulated inequalities of one lambda as Clarabel rows: s = b - A theta in the cones."""

    A: list[Any] = field(default_factory=list)
    b: list[np.ndarray] = field(default_factory=list)
    sizes: list[int] = field(default_factory=list)
    """The PSD cone size of each inequality, in row order."""

    def add(self, A, b: np.ndarray, size: int, count: int) -> None:
        self.A.append(A)
        self.b.append(b)
        self.sizes.extend([size] * count)


def c1_blocks(
    system, basis, x: np.ndarray, w: np.ndarray, lam: float, margin: float, into: ConicBlocks, chunk: int = 64
) -> None:
    """C1d + margin I <= 0 at the points: A = tri(L), b = -tri(c) - margin tri(I)."""
    from tubeplan.certify.rccm.problem import GridPoints, c1_data

    size = system.n + system.p
    eye = triangle_vector(np.eye(size).reshape(1, -1), size)
    for s in range(0, len(x), chunk):
        part = GridPoints(x[s : s + chunk], w[s : s + chunk], x[s : s + chunk])
        linear, constant, _ = c1_data(system, basis, part, lam)
        count = len(part.x)
        b = -triangle_vector(constant, size) - margin * np.tile(eye, count)
        into.add(triangle_rows(linear, size), b, size, count)


def metric_blocks(
    system, basis, output, x: np.ndarray, lam: float, dim: int, w_min: float, into: ConicBlocks, chunk: int = 256
) -> None:
    """C2d >= 0 and W >= w_min I at the points: A = -tri(L), b = 0 and -w_min tri(I)."""
    from tubeplan.certify.rccm.problem import c2_data

    n = system.n
    k = output.C.shape[0]
    eye = triangle_vector(np.eye(n).reshape(1, -1), n)
    for s in range(0, len(x), chunk):
        part = x[s : s + chunk]
        c2_linear, w_linear, _ = c2_data(system, basis, part, output, lam, dim)
        count = len(part)
        into.add(-triangle_rows(c2_linear, n + k), np.zeros(count * (n + k) * (n + k + 1) // 2), n + k, count)
        into.add(-triangle_rows(w_linear, n), -w_min * np.tile(eye, count), n, count)


def solve_blocks(blocks: ConicBlocks, dim: int) -> tuple[str, np.ndarray | None, float]:
    """Minimise alpha = theta[-1] subject to the blocks and alpha >= mu >= 0, by Clarabel."""
    import clarabel
    from scipy import sparse

    start = time.perf_counter()
    linear = sparse.csr_matrix(([1.0, -1.0, -1.0], ([0, 0, 1], [dim - 2, dim - 1, dim - 2])), shape=(2, dim))
    A = sparse.vstack([linear, *blocks.A]).tocsc()
    b = np.concatenate([np.zeros(2), *blocks.b])
    cones: list[Any] = [clarabel.NonnegativeConeT(2)]
    cones.extend(clarabel.PSDTriangleConeT(size) for size in blocks.sizes)
    q = np.zeros(dim)
    q[-1] = 1.0
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    # faer's supernodal factorisation: about 5 times faster than QDLDL here (dense 13 x 13 cone
    # blocks coupling every unknown), one thread (the machines are shared)
    settings.direct_solve_method = "faer"
    settings.max_threads = 1
    solution = clarabel.DefaultSolver(sparse.csc_matrix((dim, dim)), q, A, b, cones, settings).solve()
    status = str(solution.status)
    named = {"Solved": "optimal", "AlmostSolved": "optimal_inaccurate"}.get(status, status.lower())
    theta = np.asarray(solution.x, dtype=float) if named.startswith("optimal") else None
    return named, theta, time.perf_counter() - start


# ---- the rounds ---------------------------------------------------------------------------------------
@dataclass
class CutSet:
    """The points the SDP imposes its inequalities at, shared by the lambdas of a line search
    (any point of the domain is a valid cut): C1d at (x, w), W and C2d at x_metric."""

    x: np.ndarray
    w: np.ndarray
    x_metric: np.ndarray


def initial_cuts(
    system: ControlAffineSystem, config: RCCMConfig, basis: PolynomialBasis, sigma: float, coordinates: Coordinates
) -> CutSet:
    from tubeplan.certify.rccm.problem import grid_points

    points = grid_points(system, config.grid, sigma, coordinates)
    metric = metric_points(system, basis, coordinates, config.c2_grid or config.grid)
    return CutSet(points.x, points.w, metric)


def _draw_gridded(
    system: ControlAffineSystem, states: list[int], count: int, rng: np.random.Generator, face_share: float = 0.25
) -> np.ndarray:
    """``count`` states uniform in X on ``states`` (others at the centre), each coordinate on one
    of its two faces with probability ``face_share``."""
    x = np.tile(system.X.center, (count, 1))
    if not states:
        return x
    low, high = system.X.low[states], system.X.high[states]
    values = rng.uniform(low, high, (count, len(states)))
    face = rng.random((count, len(states))) < face_share
    ends = np.where(rng.random((count, len(states))) < 0.5, low, high)
    x[:, states] = np.where(face, ends, values)
    return x


def _worst(values: np.ndarray, threshold: float, limit: int) -> np.ndarray:
    """Indices of the at most ``limit`` largest values above ``threshold``, largest first."""
    over = np.flatnonzero(values > threshold)
    return over[np.argsort(-values[over])][:limit]


def solve_cutting_plane(
    system: ControlAffineSystem,
    config: RCCMConfig,
    lam: float,
    sigma: float,
    basis: PolynomialBasis,
    coordinates: Coordinates,
    cuts: CutSet,
    on_round: Callable[[dict[str, Any]], None] | None = None,
) -> tuple[SDPResult, CutSet]:
    """Rounds of solve, check and add at one lambda, from ``cuts``; returns the last solve (with
    its rounds in ``SDPResult.rounds``) and the grown cut set."""
    from tubeplan.certify.rccm.problem import SDPResult, symmetric_basis

    start = time.perf_counter()
    n, m = system.n, system.m
    dim = basis.size * (len(symmetric_basis(n)) + m * n) + 2
    output = system.output(config.outputs, config.output_weights)
    gridded = list(coordinates.grid)
    vertices = vertex_table(system, coordinates, sigma)
    check_metric = not metric_states_are_vertices(basis, coordinates)
    blocks = ConicBlocks()
    c1_blocks(system, basis, cuts.x, cuts.w, lam, config.margin, blocks)
    metric_blocks(system, basis, output, cuts.x_metric, lam, dim, config.w_min, blocks)
    rounds: list[dict[str, Any]] = []
    threshold = -0.5 * config.margin
    result = SDPResult(lam, "not solved", float("inf"), float("inf"), 0.0)
    for index in range(config.cut_rounds + 1):
        status, theta, seconds = solve_blocks(blocks, dim)
        entry: dict[str, Any] = {
            "lam": lam,
            "round": index,
            "c1_points": int(len(cuts.x)),
            "metric_points": int(len(cuts.x_metric)),
            "status": status,
            "solve_seconds": seconds,
        }
        if theta is None:
            rounds.append(entry)
            if on_round is not None:
                on_round(entry)
            result = SDPResult(lam, status, float("inf"), float("inf"), time.perf_counter() - start)
            break
        from tubeplan.certify.rccm.problem import DualProblemData

        unpack = DualProblemData(basis, n, m, system.p, 0, np.zeros(0), np.zeros(0), np.zeros(0), np.zeros(0), dim)
        W, Y, mu, alpha = unpack.unpack(theta)
        result = SDPResult(lam, status, alpha, mu, time.perf_counter() - start, W, Y)
        rng = np.random.default_rng([config.seed, 4099, index, int(round(lam * 1e6))])
        base = _draw_gridded(system, gridded, config.cut_samples, rng)
        x, w = expand_vertices(system, coordinates, base, vertices)
        top = c1_largest_eigenvalues(system, basis, W, Y, mu, lam, x, w)
        chosen = _worst(top, threshold, config.cut_add)
        entry.update(
            alpha=alpha,
            mu=mu,
            checked=int(len(x)),
            worst_c1=float(top.max()),
            c1_violations=int(np.sum(top > threshold)),
            c1_added=int(len(chosen)),
        )
        new_metric = np.zeros((0, n))
        if check_metric:
            metric_base = _draw_gridded(system, list(basis.states), config.cut_samples, rng)
            w_min, c2_min = metric_smallest_eigenvalues(basis, W, Y, output.C, output.D, lam, alpha, metric_base)
            scale = max(alpha, 1e-12)
            badness = np.maximum(0.5 * config.w_min - w_min, -c2_min / scale - 1e-9)
            picked = _worst(badness, 0.0, config.cut_add)
            new_metric = metric_base[picked]
            entry.update(worst_w=float(w_min.min()), worst_c2=float(c2_min.min()), metric_added=int(len(picked)))
        entry["seconds"] = time.perf_counter() - start
        done = len(chosen) == 0 and len(new_metric) == 0
        entry["converged"] = done
        rounds.append(entry)
        if on_round is not None:
            on_round(entry)
        if done or index == config.cut_rounds:
            break
        if len(chosen):
            cuts = CutSet(np.concatenate([cuts.x, x[chosen]]), np.concatenate([cuts.w, w[chosen]]), cuts.x_metric)
            c1_blocks(system, basis, x[chosen], w[chosen], lam, config.margin, blocks)
        if len(new_metric):
            cuts = CutSet(cuts.x, cuts.w, np.concatenate([cuts.x_metric, new_metric]))
            metric_blocks(system, basis, output, new_metric, lam, dim, config.w_min, blocks)
    result.rounds = rounds
    result.seconds = time.perf_counter() - start
    return result, cuts

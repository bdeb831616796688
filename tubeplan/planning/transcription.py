"""The trajectory optimisation problem for a planar vehicle, as one CasADi/Ipopt NLP.

Free final time, N multiple-shooting intervals of length h_k = (T_ref / N) s_k with RK4 substeps
and a piecewise-constant input; the time scales s_k are chained equal (one per interval keeps
the KKT matrix banded).  Decision vector: the knot states X (n, N+1), the inputs U (m, N), the
time scales, and for each convex polygon the dual multipliers of its distance constraint at each
point it is imposed at.  Cost::

    sum_k (||u_k - u_hover||^2 + time_weight) h_k  +  rate_weight sum_k ||u_k - u_{k-1}||^2 / h
        +  attitude_rate_weight sum_k (omega_k^2 + omega_{k+1}^2) h_k / 2

with u_{-1} = u_N = u_hover (the vehicle hovers before and after) and omega the attitude rate
(from the planning adapter).  The rate terms are the integrals of the squared input rate and
attitude rate: they remove the roll-left, roll-right climbing that the effort and time terms
alone leave (with the vz tube of the learned model at sigma = 1 a tilt lets the body-frame vx
add to the climb rate, so a time-optimal nominal rocks, and the effort term is blind to it:
the differential thrust that rolls PVTOL is tiny).

The derivatives are assembled from small per-term functions (:mod:`tubeplan.planning.local_nlp`).

Constraints: the dynamics; the start state; the goal position within its tolerance and the
goal's other states; positions (knots and inner RK4 substeps) inside the workspace and clear of
the obstacles, each by the inflation (tube + vehicle radius) plus a clearance margin (none at
the fixed end points); inputs inside U shrunk by the input tube; dynamics states inside X
shrunk by their tubes.  The inflation and the margin enter only the constraint bounds, so one
built problem is re-solved, warm-started, for a growing tube (continuation) or a larger margin.

Every constraint row and bounded variable carries a label (which obstacle, which state or input
bound, the final-time cap, the dynamics, the goal), so a failed solve reports which constraints
bind at Ipopt's last iterate.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any, cast

import casadi as ca
import numpy as np

from tubeplan.planning.adapter import PlanningAdapter
from tubeplan.planning.corridors import BOX_FACE, Corridor
from tubeplan.planning.local_nlp import LocalNLP
from tubeplan.scenario import Circle, ConvexPolygon, Scenario
from tubeplan.systems.base import ControlAffineSystem

IPOPT_OPTIONS: dict[str, Any] = {
    "print_level": 0,
    "sb": "yes",
    "linear_solver": "mumps",
    "mu_strategy": "adaptive",
    "tol": 1e-6,
    "constr_viol_tol": 1e-6,
    "acceptable_tol": 1e-4,
    "acceptable_constr_viol_tol": 1e-6,
    "acceptable_iter": 5,
    "max_iter": 1000,
    "bound_push": 1e-4,
    "bound_frac": 1e-4,
}
"""Ipopt options, chosen on purpose:

- ``linear_solver mumps``: the sparse solver the casadi wheel ships (``ma27``/``ma57`` need the
  HSL library, absent here; ``spral`` is linked too but was not faster on these problems).
- ``mu_strategy adaptive``: the obstacle constraints make many inequalities active at once; the
  adaptive barrier update needs markedly fewer iterations here than the monotone default.
- ``tol 1e-6`` with ``constr_viol_tol 1e-6``: the constraints must hold (the dense check
  afterwards asks for 1e-4 m of the clearance), the optimality need not be tighter than the
  cost's meaning; ``acceptable_*`` accepts a point after 5 iterations at 1e-4 optimality with the
  same 1e-6 feasibility (it is checked densely anyway).
- ``bound_push 1e-4``, ``bound_frac 1e-4`` (default 1e-2): the initial guess is flown inside the
  bounds already (the LQR rollout), and the default push of 1% of each bound's range moves a
  slow climb's velocities, at their bounds, off the route; on the slalom, window and forest
  families this cut the iterations by a quarter and solved more.
- ``max_iter``: set per solve (150 cold, 80 warm: see ``tubeplan.planning.trajectory``).
- ``max_cpu_time``: set per solve to what is left of the plan's CPU-time budget (CPU time, not
  wall clock, so that a plan's outcome does not depend on how busy the machine is), with
  ``max_wall_time`` as a looser backstop.
- warm solves (continuation, a larger margin) add ``warm_start_init_point yes`` with the previous
  multipliers, ``mu_init 1e-4`` and small bound pushes (1e-6), so Ipopt starts at the previous
  solution instead of pushing it back into the interior and re-walking the barrier path.
"""

WARM_OPTIONS: dict[str, Any] = {
    "warm_start_init_point": "yes",
    "warm_start_bound_push": 1e-6,
    "warm_start_slack_bound_push": 1e-6,
    "warm_start_mult_bound_push": 1e-6,
    "mu_init": 1e-4,
}

SUCCESS = ("Solve_Succeeded", "Solved_To_Acceptable_Level")


def rk4_step_function(system: ControlAffineSystem, substeps: int, position: tuple[int, int] = (0, 1)) -> ca.Function:
    """(x, u, h) -> (x after h, positions (2, substeps - 1) at the inner substeps)."""
    x = ca.SX.sym("x", system.n)
    u = ca.SX.sym("u", system.m)
    h = ca.SX.sym("h")
    xdot = system.casadi_functions["xdot"]
    zero_w = ca.DM.zeros(system.p)
    step = h / substeps
    state = x
    inner = []
    rows = list(position)
    for index in range(substeps):
        k1 = xdot(state, u, zero_w)
        k2 = xdot(state + step / 2 * k1, u, zero_w)
        k3 = xdot(state + step / 2 * k2, u, zero_w)
        k4 = xdot(state + step * k3, u, zero_w)
        state = state + step / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        if index < substeps - 1:
            inner.append(ca.vertcat(state[rows[0]], state[rows[1]]))
    inner_positions = ca.horzcat(*inner) if inner else ca.SX.zeros(2, 0)
    return ca.Function("rk4_interval", [x, u, h], [state, inner_positions])


def constrained_points(
    system: ControlAffineSystem,
    adapter: PlanningAdapter,
    substeps: int,
    X: np.ndarray,
    U: np.ndarray,
    final_time: float,
) -> np.ndarray:
    """The positions the obstacle constraints act on (count, 2): the knots 1..N, then the inner
    RK4 substeps of each interval in order."""
    knots = np.asarray(X)[1:, list(adapter.position)]
    if substeps <= 1:
        return knots
    inner = rk4_step_function(system, substeps, adapter.position).map(len(U))
    h = final_time / len(U)
    _, positions = inner(np.asarray(X)[:-1].T, np.asarray(U).T, np.full((1, len(U)), h))
    positions = np.asarray(positions).reshape(2, len(U), substeps - 1)  # per interval, its substeps
    return np.concatenate([knots, positions.transpose(1, 2, 0).reshape(-1, 2)])


@dataclass
class SolveOutcome:
    """One Ipopt solve: its status, the iterate it ended at, and what bound it (on failure)."""

    success: bool
    return_status: str
    iterations: int
    seconds: float
    w: np.ndarray
    lam_g: np.ndarray
    lam_x: np.ndarray
    objective: float
    binding: list[dict[str, Any]] = field(default_factory=list)


@dataclass(frozen=True)
class Weights:
    """Cost weights: final time (per s), input rate (per (N/s)^2 s), attitude rate (per (rad/s)^2 s)."""

    time: float
    rate: float
    attitude_rate: float = 0.0


class PlanNLP:
    """The NLP for one knot count and one set of constrained obstacles (see the module doc)."""

    @property
    def obstacle_indices(self) -> list[int]:
        return sorted(self.obstacle_points)

    def __init__(
        self,
        system: ControlAffineSystem,
        adapter: PlanningAdapter,
        scenario: Scenario,
        knots: int,
        substeps: int,
        obstacle_points: dict[int, np.ndarray],
        u_low: np.ndarray,
        u_high: np.ndarray,
        x_low: np.ndarray,
        x_high: np.ndarray,
        weights: Weights,
        time_ref: float,
        time_cap: float,
        time_min: float = 0.1,
        corridors: list[Corridor] | None = None,
        corridor_pairs: np.ndarray | None = None,
    ):
        self.system, self.adapter, self.scenario = system, adapter, scenario
        self.corridors = corridors
        """With corridors, each constrained point keeps inside the corridors ``corridor_pairs``
        (P, 2) of (point, corridor) give it (a few linear rows each) instead of clear of each
        obstacle near it."""
        self.knots, self.substeps = knots, substeps
        # obstacle index -> the constrained points (indices, see ``constrained_points``) it is imposed at
        self.obstacle_points = {
            int(i): np.asarray(points, dtype=int) for i, points in obstacle_points.items() if len(points)
        }
        self.time_ref, self.time_cap = float(time_ref), float(time_cap)
        n, m, N = system.n, system.m, knots
        self.n, self.m = n, m
        self.start = endpoint_state(scenario.start, adapter, system)
        self.goal = endpoint_state(scenario.goal, adapter, system)
        u_hover = system.equilibrium_input()
        self.u_hover = u_hover
        self.labels: list[str] = []

        # The NLP is a sum of local terms (tubeplan.planning.local_nlp): one interval's dynamics,
        # one point's obstacle, one interval's cost; their derivatives are taken once per kind of
        # term and assembled, so the solver builds in tens of milliseconds for a few hundred
        # knots and each Ipopt iteration evaluates expanded SX code.
        circles = [i for i in self.obstacle_points if isinstance(scenario.obstacles[i], Circle)]
        polygons = [i for i in self.obstacle_points if not isinstance(scenario.obstacles[i], Circle)]
        inner_count = substeps - 1
        count = N + N * inner_count  # constrained points: knots 1..N, then the inner substeps
        self.point_count = count
        halfplanes = {}
        for index in polygons:
            obstacle = scenario.obstacles[index]
            polygon = (
                obstacle
                if isinstance(obstacle, ConvexPolygon)
                else ConvexPolygon(vertices=list(np.asarray(obstacle.geometry().exterior.coords)[:-1].tolist()))
            )
            halfplanes[index] = polygon.halfplanes()
        lam_count = sum(halfplanes[i][0].shape[0] * len(self.obstacle_points[i]) for i in polygons)
        size = n * (N + 1) + m * N + N + lam_count
        self._x_slice = slice(0, n * (N + 1))
        self._u_slice = slice(n * (N + 1), n * (N + 1) + m * N)
        # one time scale per interval, chained equal: the final time then couples only
        # neighbouring intervals, and the KKT matrix stays banded (a single T variable would be a
        # dense row and column, and MUMPS' time per iteration would grow with N^2)
        self._s_slice = slice(n * (N + 1) + m * N, n * (N + 1) + m * N + N)
        self._lam_slice = slice(self._s_slice.stop, size)
        scale = self.time_ref / N  # interval length per unit time scale
        k = np.arange(N)
        x_at = self._x_slice.start + np.arange(N + 1)[:, None] * n + np.arange(n)[None, :]  # (N+1, n)
        u_at = self._u_slice.start + k[:, None] * m + np.arange(m)[None, :]  # (N, m)
        s_at = self._s_slice.start + k  # (N,)
        px, pz = adapter.position
        nlp = LocalNLP(size)

        kinds: list[np.ndarray] = []
        groups: list[np.ndarray] = []
        points_of_row: list[np.ndarray] = []
        radii: list[np.ndarray] = []
        lows: list[np.ndarray] = []
        highs: list[np.ndarray] = []
        obstacles_of_row: list[np.ndarray] = []

        def label(text: str) -> int:
            self.labels.append(text)
            return len(self.labels) - 1

        def rows_meta(count_: int, kind, group, point, low, high, radius=0.0, obstacle=-1) -> None:
            """Per-row data of the rows just added (row order: instance after instance)."""
            kinds.append(np.broadcast_to(np.asarray(kind, dtype=object), (count_,)).copy())
            for store, value in (
                (groups, group),
                (points_of_row, point),
                (radii, radius),
                (lows, low),
                (highs, high),
                (obstacles_of_row, obstacle),
            ):
                store.append(np.broadcast_to(np.asarray(value, dtype=float), (count_,)).copy())

        no_data = ca.SX.sym("d", 0)
        z = ca.SX.sym("z", n + m + 1)  # one interval's x_k, u_k and time scale
        interval = rk4_step_function(system, substeps, adapter.position)
        next_state, inner = interval(z[:n], z[n : n + m], scale * z[n + m])
        z_at = np.concatenate([x_at[:-1], u_at, s_at[:, None]], axis=1)  # (N, n + m + 1)

        # dynamics: x_k+1 - F(x_k, u_k, h_k)
        x_next = ca.SX.sym("x_next", n)
        dynamics = ca.Function("dynamics", [ca.vertcat(z, x_next), no_data], [x_next - next_state])
        nlp.constraint(dynamics, np.concatenate([z_at, x_at[1:]], axis=1))
        rows_meta(N * n, "equality", label("dynamics (multiple-shooting defects)"), -1, 0.0, 0.0)
        if N > 1:
            pair = ca.SX.sym("s", 2)
            nlp.constraint(
                ca.Function("equal_intervals", [pair, no_data], [pair[1] - pair[0]]),
                np.stack([s_at[:-1], s_at[1:]], axis=1),
            )
            rows_meta(N - 1, "equality", label("equal knot intervals"), -1, 0.0, 0.0)

        # the position of each constrained point, as a function of a term's local variables:
        # a knot's (px, pz), or an interval's z for an inner substep
        position = ca.SX.sym("p", 2)
        knot_position_at = np.stack([x_at[1:, px], x_at[1:, pz]], axis=1)  # points 0..N-1
        inner_position = [inner[:, j] for j in range(inner_count)]

        def point_terms(points: np.ndarray):
            """(local-variable symbol, position expression, index rows) per group of points:
            knots, then the inner substep j of their intervals."""
            points = np.asarray(points, dtype=int)
            out = []
            knots_ = points[points < N]
            if len(knots_):
                out.append((position, position, knot_position_at[knots_], knots_))
            for j in range(inner_count):
                chosen = points[(points >= N) & ((points - N) % inner_count == j)]
                if len(chosen):
                    out.append((z, inner_position[j], z_at[(chosen - N) // inner_count], chosen))
            return out

        # the point of each constrained row of the workspace: every point, its x then its z
        self._point_is_goal = np.arange(count) == N - 1
        ws = scenario.workspace
        workspace = label("workspace edge")
        for variables, where, indices, chosen in point_terms(np.arange(count)):
            nlp.constraint(ca.Function("workspace", [variables, no_data], [where]), indices)
            rows_meta(
                2 * len(chosen),
                np.tile(["workspace x", "workspace z"], len(chosen)),
                workspace,
                np.repeat(chosen, 2),
                np.tile([ws.x[0], ws.z[0]], len(chosen)),
                np.tile([ws.x[1], ws.z[1]], len(chosen)),
            )
        goal_position = self.goal[[px, pz]]
        nlp.constraint(
            ca.Function("goal", [position, no_data], [ca.sumsqr(position - goal_position)]), knot_position_at[N - 1 : N]
        )
        rows_meta(
            1,
            "goal",
            label(f"goal position within {scenario.goal.tolerance:g} m"),
            -1,
            -np.inf,
            scenario.goal.tolerance**2,
        )

        # circles: squared distance from the centre, per (circle, point) pair
        centre = ca.SX.sym("c", 2)
        for index in circles:
            obstacle = scenario.obstacles[index]
            assert isinstance(obstacle, Circle)  # ``circles`` holds only the Circle indices (above)
            group = label(_describe_obstacle(index, obstacle))
            for variables, where, indices, chosen in point_terms(self.obstacle_points[index]):
                fun = ca.Function("circle", [variables, centre], [ca.sumsqr(where - centre)])
                nlp.constraint(fun, indices, np.tile(obstacle.center, (len(chosen), 1)))
                rows_meta(len(chosen), "circle", group, chosen, 0.0, np.inf, obstacle.radius, index)
        # corridors: each (point, corridor) pair's faces, one linear row each
        # (normal . p <= offset - clearance)
        self.corridor_pairs = None if corridor_pairs is None else np.asarray(corridor_pairs, dtype=int).reshape(-1, 2)
        if corridors is not None and self.corridor_pairs is not None:
            normal = ca.SX.sym("n", 2)
            obstacle_labels: dict[int, int] = {}
            pair_points, pair_corridors = self.corridor_pairs[:, 0], self.corridor_pairs[:, 1]
            for variables, where, indices, chosen in point_terms(np.unique(pair_points)):
                row_of = {int(point): r for r, point in enumerate(chosen)}
                selected = np.isin(pair_points, chosen)
                faces = [corridors[int(c)] for c in pair_corridors[selected]]
                sizes = np.array([len(c.offsets) for c in faces])
                owners = np.concatenate([c.obstacles for c in faces])
                for owner in np.unique(owners):
                    if int(owner) not in obstacle_labels:
                        obstacle_labels[int(owner)] = label(
                            "corridor bounds (the box around a seed segment)"
                            if owner == BOX_FACE
                            else _describe_obstacle(int(owner), scenario.obstacles[int(owner)])
                        )
                rows = np.array([row_of[int(point)] for point in pair_points[selected]])
                nlp.constraint(
                    ca.Function("corridor", [variables, normal], [ca.dot(normal, where)]),
                    np.repeat(indices[rows], sizes, axis=0),
                    np.concatenate([c.normals for c in faces]),
                )
                rows_meta(
                    int(sizes.sum()),
                    "corridor",
                    np.array([obstacle_labels[int(o)] for o in owners]),
                    np.repeat(pair_points[selected], sizes),
                    -np.inf,
                    np.inf,
                    np.concatenate([c.offsets for c in faces]),
                    owners,
                )

        # polygons: distance(p, polygon) >= d  <=  exists l >= 0: (A p - b)^T l >= d, ||A^T l|| <= 1
        self._dual_groups = []  # (offset in lam, faces, A (pairs, faces, 2), b (pairs, faces), points)
        lam_keys: list[tuple[int, int, int]] = []  # (obstacle, point, face) of each multiplier variable
        offset = 0
        for index in polygons:
            A, b = halfplanes[index]
            faces = A.shape[0]
            where_all = self.obstacle_points[index]
            lam_at = self._lam_slice.start + offset + np.arange(len(where_all) * faces).reshape(-1, faces)
            self._dual_groups.append(
                (
                    offset,
                    faces,
                    np.repeat(A[None], len(where_all), axis=0),
                    np.repeat(b[None], len(where_all), axis=0),
                    where_all,
                )
            )
            lam_keys += [(int(index), int(j), face) for j in where_all for face in range(faces)]
            offset += faces * len(where_all)
            row_of = {int(j): r for r, j in enumerate(where_all)}
            group = label(_describe_obstacle(index, scenario.obstacles[index]))
            dual_lam = ca.SX.sym("l", faces)
            for variables, where, indices, chosen in point_terms(where_all):
                fun = ca.Function(
                    "polygon",
                    [ca.vertcat(variables, dual_lam), no_data],
                    [
                        ca.vertcat(
                            ca.dot(dual_lam, ca.mtimes(ca.DM(A), where) - ca.DM(b)),
                            ca.sumsqr(ca.mtimes(ca.DM(A.T), dual_lam)),
                        )
                    ],
                )
                lam_rows = lam_at[[row_of[int(j)] for j in chosen]]
                nlp.constraint(fun, np.concatenate([indices, lam_rows], axis=1))
                rows_meta(
                    2 * len(chosen),
                    np.tile(["polygon", "dual norm"], len(chosen)),
                    group,
                    np.repeat(chosen, 2),
                    np.tile([0.0, -np.inf], len(chosen)),
                    np.tile([np.inf, 1.0], len(chosen)),
                    0.0,
                    index,
                )

        # cost: effort and time per interval, input rate per change (hover before and after),
        # attitude rate per interval (trapezoid)
        us = ca.SX.sym("us", m + 1)  # u_k and its time scale
        h = scale * us[m]
        nlp.objective(
            ca.Function("effort_time", [us, no_data], [h * (ca.sumsqr(us[:m] - u_hover) + weights.time)]),
            np.concatenate([u_at, s_at[:, None]], axis=1),
        )
        if weights.rate > 0:
            change = ca.SX.sym("change", 2 * m + 1)  # u_k-1, u_k and a time scale
            rate = weights.rate * ca.sumsqr(change[m : 2 * m] - change[:m]) / (scale * change[2 * m])
            nlp.objective(
                ca.Function("rate", [change, no_data], [rate]),
                np.concatenate([u_at[:-1], u_at[1:], s_at[1:, None]], axis=1),
            )
            hover = ca.SX.sym("hover", m)
            nlp.objective(
                ca.Function("rate_ends", [us, hover], [weights.rate * ca.sumsqr(us[:m] - hover) / (scale * us[m])]),
                np.concatenate([u_at[[0, N - 1]], s_at[[0, N - 1], None]], axis=1),
                np.tile(u_hover, (2, 1)),
            )
        if adapter.attitude_rate is not None and weights.attitude_rate > 0:
            omega = ca.SX.sym("omega", 3)  # the rate at both knots and the time scale
            r = adapter.attitude_rate
            attitude = weights.attitude_rate * 0.5 * (omega[0] ** 2 + omega[1] ** 2) * scale * omega[2]
            nlp.objective(
                ca.Function("attitude_rate", [omega, no_data], [attitude]),
                np.stack([x_at[:-1, r], x_at[1:, r], s_at], axis=1),
            )

        built = nlp.build()
        f, g = built["f"], built["g"]
        if not isinstance(f, ca.MX) or not isinstance(g, ca.MX):
            raise TypeError("LocalNLP.build must return MX expressions for f and g")
        self.w, self.f, self.g = nlp.w, f, g
        self._derivatives: dict[str, ca.Function] = {}
        for name in ("grad_f", "jac_g", "hess_lag"):
            derivative = built[name]
            if not isinstance(derivative, ca.Function):
                raise TypeError(f"LocalNLP.build must return a casadi Function for {name!r}")
            self._derivatives[name] = derivative
        self._g_kind = np.concatenate(kinds)
        self._g_labels = np.concatenate(groups).astype(int)
        self._g_point = np.concatenate(points_of_row).astype(int)
        self._g_obstacle = np.concatenate(obstacles_of_row).astype(int)
        self._lam_keys = lam_keys
        self._g_radius = np.concatenate(radii)
        self.g_lb_base = np.concatenate(lows)
        self.g_ub_base = np.concatenate(highs)
        self._g_function = ca.Function("g", [self.w], [self.g])
        assert len(self._g_kind) == self.g.numel()

        # variable bounds, with a label per entry for the binding report
        size = self.w.numel()
        lbx, ubx = np.full(size, -np.inf), np.full(size, np.inf)
        self._x_labels = np.full(size, -1)
        X_low = np.tile(np.where(np.isfinite(x_low), x_low, -np.inf)[:, None], (1, N + 1))
        X_high = np.tile(np.where(np.isfinite(x_high), x_high, np.inf)[:, None], (1, N + 1))
        X_low[:, 0] = X_high[:, 0] = self.start
        goal_rows = [i for i in range(n) if i not in adapter.position]
        X_low[goal_rows, N] = X_high[goal_rows, N] = self.goal[goal_rows]
        lbx[self._x_slice], ubx[self._x_slice] = X_low.T.ravel(), X_high.T.ravel()
        state_labels = np.array(
            [
                label(f"state {name} in [{lo:.3g}, {hi:.3g}] (X shrunk by its tube)") if np.isfinite(lo) else -1
                for name, lo, hi in zip(system.state_names, x_low, x_high)
            ]
        )
        self._x_labels[self._x_slice] = np.tile(state_labels, N + 1)
        # the fixed end states are not "bounds that bind": they are the problem's data
        fixed = np.zeros((N + 1, n), dtype=bool)
        fixed[0, :] = True
        fixed[N, goal_rows] = True
        self._x_labels[self._x_slice][fixed.ravel()] = -1
        lbx[self._u_slice] = np.tile(u_low, N)
        ubx[self._u_slice] = np.tile(u_high, N)
        input_labels = [
            label(f"input {name} in [{lo:.3g}, {hi:.3g}] (U shrunk by the input tube)")
            for name, lo, hi in zip(system.input_names, u_low, u_high)
        ]
        self._x_labels[self._u_slice] = np.tile(input_labels, N)
        lbx[self._s_slice] = time_min / self.time_ref
        ubx[self._s_slice] = self.time_cap / self.time_ref
        self._x_labels[self._s_slice] = label(f"final time <= {self.time_cap:.4g} s (max_time)")
        lbx[self._lam_slice] = 0.0
        self.lbx, self.ubx = lbx, ubx
        self._solvers: dict[tuple[bool, float], ca.Function] = {}

    # ---- packing ------------------------------------------------------------------------
    def pack(self, X: np.ndarray, U: np.ndarray, final_time: float, lam: np.ndarray | None = None) -> np.ndarray:
        """Decision vector from knot states (N+1, n), inputs (N, m) and the final time."""
        w = np.zeros(self.w.numel())
        w[self._x_slice] = np.asarray(X, dtype=float).ravel()
        w[self._u_slice] = np.asarray(U, dtype=float).ravel()
        w[self._s_slice] = final_time / self.time_ref
        if lam is not None:
            w[self._lam_slice] = lam
        return w

    def unpack(self, w: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
        """(X (N+1, n), U (N, m), final time) of a decision vector."""
        X = np.asarray(w[self._x_slice]).reshape(self.knots + 1, self.n)
        U = np.asarray(w[self._u_slice]).reshape(self.knots, self.m)
        return X, U, float(np.mean(w[self._s_slice]) * self.time_ref)

    def dual_guess(self, points: np.ndarray) -> np.ndarray:
        """Polygon multipliers for positions ``points`` (count, 2) in the constrained order: the
        unit outward normal of the face each point is furthest outside of (feasible for the norm
        constraint, and exact for a point beyond a face)."""
        lam = np.zeros(self._lam_slice.stop - self._lam_slice.start)
        for offset, faces, A_all, b_all, pair_point in self._dual_groups:
            signed = np.einsum("kfd,kd->kf", A_all, points[pair_point]) - b_all
            guess = np.zeros((len(pair_point), faces))
            guess[np.arange(len(pair_point)), np.argmax(signed, axis=1)] = 1.0
            lam[offset : offset + guess.size] = guess.ravel()  # column-major of (faces, pairs)
        return lam

    def constrained_points(self, X: np.ndarray, U: np.ndarray, final_time: float) -> np.ndarray:
        """The positions the obstacle constraints act on, in their order (count, 2)."""
        return constrained_points(self.system, self.adapter, self.substeps, X, U, final_time)

    def _row_keys(self) -> list[tuple]:
        """A key per constraint row that names it across NLPs of the same knots: (kind,
        obstacle, point, ordinal among rows with the same kind, obstacle and point)."""
        seen: dict[tuple, int] = {}
        keys = []
        for kind, obstacle, point in zip(self._g_kind, self._g_obstacle, self._g_point):
            head = (kind, int(obstacle), int(point))
            seen[head] = seen.get(head, -1) + 1
            keys.append(head + (seen[head],))
        return keys

    def transfer(self, other: PlanNLP, outcome: SolveOutcome) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(w, lam_g, lam_x) for this NLP from ``other``'s solve (same knots, another set of
        obstacle pairs): states, inputs, time scales and the multipliers of the rows and dual
        variables both have; zero multipliers (and the face guess for new dual variables) for the
        rest, so a warm start keeps what the last solve learned."""
        if other.knots != self.knots:
            raise ValueError("transfer needs the same knot count")
        X, U, final_time = other.unpack(outcome.w)
        w = self.pack(X, U, final_time, self.dual_guess(self.constrained_points(X, U, final_time)))
        lam_x = np.zeros_like(w)
        head = self._lam_slice.start
        lam_x[:head] = outcome.lam_x[:head]
        old = {key: i for i, key in enumerate(other._lam_keys)}
        for i, key in enumerate(self._lam_keys):
            if key in old:
                w[head + i] = outcome.w[other._lam_slice.start + old[key]]
                lam_x[head + i] = outcome.lam_x[other._lam_slice.start + old[key]]
        rows = {key: i for i, key in enumerate(other._row_keys())}
        lam_g = np.zeros(self.g.numel())
        for i, key in enumerate(self._row_keys()):
            if key in rows:
                lam_g[i] = outcome.lam_g[rows[key]]
        return w, lam_g, lam_x

    # ---- bounds and solving ---------------------------------------------------------------
    def constraint_bounds(self, inflation: float, margin: float) -> tuple[np.ndarray, np.ndarray]:
        """lbg, ubg for obstacles and the workspace kept ``inflation + margin`` away (no margin
        at the goal knot)."""
        lbg, ubg = self.g_lb_base.copy(), self.g_ub_base.copy()
        kinds, points = self._g_kind, self._g_point
        clearance = np.where(self._point_is_goal, inflation, inflation + margin)
        ws = self.scenario.workspace
        for kind, (low, high) in (("workspace x", ws.x), ("workspace z", ws.z)):
            rows = np.flatnonzero(kinds == kind)
            lbg[rows], ubg[rows] = low + clearance[points[rows]], high - clearance[points[rows]]
        rows = np.flatnonzero(kinds == "circle")
        lbg[rows] = (self._g_radius[rows] + clearance[points[rows]]) ** 2
        rows = np.flatnonzero(kinds == "polygon")
        lbg[rows] = clearance[points[rows]]
        rows = np.flatnonzero(kinds == "corridor")
        ubg[rows] = self._g_radius[rows] - clearance[points[rows]]
        return lbg, ubg

    def _solver(self, warm: bool, cpu_time: float, max_iter: int, wall_time: float) -> ca.Function:
        options = dict(IPOPT_OPTIONS) | {
            "max_cpu_time": max(float(cpu_time), 0.05),
            "max_wall_time": max(float(wall_time), 0.05),
            "max_iter": int(max_iter),
        }
        if warm:
            options |= WARM_OPTIONS
        # casadi's stubs type nlpsol's problem as a dict of SX; its API takes MX expressions as well
        problem = cast(dict[str, ca.SX], {"x": self.w, "f": self.f, "g": self.g})
        return ca.nlpsol(
            "plan",
            "ipopt",
            problem,
            {"print_time": False, "error_on_fail": False, "ipopt": options, **self._derivatives},
        )

    def solve(
        self,
        w0: np.ndarray,
        inflation: float,
        margin: float,
        cpu_time: float,
        max_iter: int = 1000,
        lam_g0: np.ndarray | None = None,
        lam_x0: np.ndarray | None = None,
        wall_time: float | None = None,
    ) -> SolveOutcome:
        """One Ipopt solve from ``w0`` (warm-started with multipliers when given), stopped after
        ``max_iter`` iterations or ``cpu_time`` CPU seconds (or ``wall_time`` wall seconds,
        default four times ``cpu_time``)."""
        warm = lam_g0 is not None
        lbg, ubg = self.constraint_bounds(inflation, margin)
        started = time.perf_counter()
        solver = self._solver(warm, cpu_time, max_iter, 4.0 * cpu_time if wall_time is None else wall_time)
        arguments = {"x0": w0, "lbx": self.lbx, "ubx": self.ubx, "lbg": lbg, "ubg": ubg}
        if lam_g0 is not None:  # warm
            if lam_x0 is None:
                raise ValueError("a warm start needs both lam_g0 and lam_x0")
            arguments |= {"lam_g0": lam_g0, "lam_x0": lam_x0}
        result = solver(**arguments)
        stats = solver.stats()
        seconds = time.perf_counter() - started
        status = str(stats.get("return_status", "unknown"))
        w = np.asarray(result["x"]).ravel()
        outcome = SolveOutcome(
            status in SUCCESS,
            status,
            int(stats.get("iter_count", -1)),
            seconds,
            w,
            np.asarray(result["lam_g"]).ravel(),
            np.asarray(result["lam_x"]).ravel(),
            float(result["f"]),
        )
        if not outcome.success:
            g = np.asarray(self._g_function(w)).ravel()
            outcome.binding = self.binding(w, g, lbg, ubg, outcome.lam_g, outcome.lam_x)
        return outcome

    # ---- diagnosis ----------------------------------------------------------------------
    def binding(
        self,
        w: np.ndarray,
        g: np.ndarray,
        lbg: np.ndarray,
        ubg: np.ndarray,
        lam_g: np.ndarray,
        lam_x: np.ndarray,
        top: int = 3,
    ) -> list[dict[str, Any]]:
        """The constraints that bind at ``w``: the most violated groups (metres for obstacles and
        the workspace, the bound's units otherwise), or, when nothing is violated (a time or
        iteration limit), the groups with the largest multipliers."""
        kinds = self._g_kind
        violation = np.maximum(lbg - g, g - ubg)
        circle = kinds == "circle"
        # squared distances: report metres short of the required clearance
        violation[circle] = np.sqrt(np.maximum(lbg[circle], 0)) - np.sqrt(np.maximum(g[circle], 0))
        groups = self._g_labels
        worst: dict[int, float] = {}
        for group, value in zip(groups, violation):
            if value > worst.get(group, -np.inf):
                worst[group] = float(value)
        x_violation = np.maximum(self.lbx - w, w - self.ubx)
        for group, value in zip(self._x_labels, x_violation):
            if group >= 0 and value > worst.get(group, -np.inf):
                worst[group] = float(value)
        # the final time at its cap binds whether or not anything else is violated: it is the
        # usual reason a slow climb fails, and the fix (a larger max_time) is the user's
        at_cap = []
        final_time = float(np.mean(w[self._s_slice]) * self.time_ref)
        if final_time >= self.time_cap * (1 - 5e-3):  # an interior point stops just inside its bound
            at_cap = [{"constraint": self.labels[int(self._x_labels[self._s_slice.start])], "at_bound": final_time}]
        violated = sorted(((v, g_) for g_, v in worst.items() if v > 1e-5), reverse=True)
        if violated:
            return at_cap + [{"constraint": self.labels[g_], "violation": v} for v, g_ in violated[:top]]
        # nothing violated: the active constraints with the largest multipliers
        strength: dict[int, float] = {}
        for group, value in zip(groups, np.abs(lam_g)):
            strength[group] = max(strength.get(group, 0.0), float(value))
        for group, value in zip(self._x_labels, np.abs(lam_x)):
            if group >= 0:
                strength[group] = max(strength.get(group, 0.0), float(value))
        dynamics = int(self._g_labels[0]) if len(self._g_labels) else -1
        active = sorted(((v, g_) for g_, v in strength.items() if v > 1e-6 and g_ != dynamics), reverse=True)
        cap_label = int(self._x_labels[self._s_slice.start])
        return at_cap + [
            {"constraint": self.labels[g_], "multiplier": v}
            for v, g_ in active[:top]
            if not (at_cap and g_ == cap_label)
        ]


def endpoint_state(endpoint, adapter: PlanningAdapter, system: ControlAffineSystem) -> np.ndarray:
    """The full state of a scenario end point: its ``state`` if given, else the system's
    equilibrium moved to its position (hover there)."""
    if endpoint.state is not None:
        state = np.asarray(endpoint.state, dtype=float)
        if state.shape != (system.n,):
            raise ValueError(f"an end point's state has {state.size} entries; {system.name} has {system.n} states")
        return state
    return adapter.hover_state(endpoint.position, system.equilibrium_state)


def _describe_obstacle(index: int, obstacle) -> str:
    if isinstance(obstacle, Circle):
        return (
            f"obstacle {index} (circle at ({obstacle.center[0]:.3g}, {obstacle.center[1]:.3g}), "
            f"radius {obstacle.radius:.3g})"
        )
    bounds = obstacle.geometry().bounds
    return (
        f"obstacle {index} ({obstacle.type} in [{bounds[0]:.3g}, {bounds[2]:.3g}] x [{bounds[1]:.3g}, {bounds[3]:.3g}])"
    )


def describe_binding(binding: list[dict[str, Any]]) -> str:
    """A phrase for a failure reason: 'binding: A (short by 0.12), B (multiplier 3.4)'."""
    if not binding:
        return ""
    parts = []
    for item in binding:
        if "at_bound" in item:
            parts.append(f"{item['constraint']} (at the cap)")
        elif "violation" in item:
            parts.append(f"{item['constraint']} (violated by {item['violation']:.3g})")
        else:
            parts.append(f"{item['constraint']} (active, multiplier {item['multiplier']:.3g})")
    return "binding: " + "; ".join(parts)


__all__ = [
    "IPOPT_OPTIONS",
    "PlanNLP",
    "SolveOutcome",
    "WARM_OPTIONS",
    "Weights",
    "describe_binding",
    "constrained_points",
    "endpoint_state",
    "rk4_step_function",
]

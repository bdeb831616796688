"""Tube-tightened trajectory optimisation for PVTOL with CasADi Opti and Ipopt.

Free final time T, N multiple-shooting intervals with RK4 substeps and a piecewise-constant
input, cost  sum_k ||u_k - u_hover||^2 h + time_weight T.  Constraints: the dynamics; the
start state; the goal position within its tolerance and the goal attitude and velocities;
positions in the workspace and clear of every obstacle inflated by the position tube plus
the vehicle radius (circles as squared distances, boxes and convex polygons in the dual
(OBCA) form); u in U shrunk by the input tube; the nominal state in X shrunk by the
per-state tubes wherever the tube leaves room.  A solution is then checked densely between
the knots, and the solve is retried with another seed and more knots when it fails.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np
import shapely

from tubeplan.planning.scenario import Circle, ConvexPolygon, Scenario
from tubeplan.planning.seed import resample, seed_path
from tubeplan.systems.base import ControlAffineSystem


@dataclass(frozen=True)
class PlanningTubes:
    """Tube radii used to tighten the plan (radius = alpha * sigma of the scenario)."""

    position: float
    input: float
    states: dict[str, float]
    """Per-state radii, by state name."""


@dataclass
class PlanResult:
    """Outcome of planning: status ``solved`` or a failure status with a readable reason."""

    status: str
    reason: str
    t: np.ndarray | None = None  # (N+1,)
    x: np.ndarray | None = None  # (N+1, n)
    u: np.ndarray | None = None  # (N, m), constant on [t_k, t_k+1)
    final_time: float | None = None
    cost: float | None = None
    substeps: int = 1
    seed_points: np.ndarray | None = None
    timings: dict[str, float] = field(default_factory=dict)
    attempts: list[dict[str, Any]] = field(default_factory=list)
    min_clearance: float | None = None
    """Smallest distance of the dense nominal path to the true obstacles (m)."""
    domain_notes: list[str] = field(default_factory=list)
    """States whose tube is too large to keep the actual state provably inside X."""
    bounds: dict[str, Any] = field(default_factory=dict)
    """The tightened bounds that were imposed (inputs, states, workspace)."""

    @property
    def solved(self) -> bool:
        return self.status == "solved"


def _rk4_step_function(system: ControlAffineSystem, substeps: int) -> ca.Function:
    """(x, u, h) -> (x after h, positions (2, substeps - 1) at the inner substeps)."""
    x = ca.SX.sym("x", system.n)
    u = ca.SX.sym("u", system.m)
    h = ca.SX.sym("h")
    xdot = system.casadi_functions["xdot"]
    zero_w = ca.DM.zeros(system.p)
    step = h / substeps
    state = x
    inner = []
    for index in range(substeps):
        k1 = xdot(state, u, zero_w)
        k2 = xdot(state + step / 2 * k1, u, zero_w)
        k3 = xdot(state + step / 2 * k2, u, zero_w)
        k4 = xdot(state + step * k3, u, zero_w)
        state = state + step / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        if index < substeps - 1:
            inner.append(state[:2])
    inner_positions = ca.horzcat(*inner) if inner else ca.SX.zeros(2, 0)
    return ca.Function("rk4_interval", [x, u, h], [state, inner_positions])


def dense_states(system: ControlAffineSystem, x_knots: np.ndarray, u: np.ndarray, final_time: float,
                 substeps_per_interval: int) -> np.ndarray:
    """The plan between its knots: from each knot state x_k, integrate u_k over its interval
    with fine RK4 steps (as multiple shooting does), (N * substeps + 1, n).

    Restarting at each knot matters: PVTOL is open-loop unstable, so one long integration
    from x_0 would drift away from the planned knots.
    """
    inner = _rk4_step_function(system, 1)
    h = final_time / u.shape[0]
    fine = h / substeps_per_interval
    states = [np.asarray(x_knots[0], dtype=float)]
    for k in range(u.shape[0]):
        state = np.asarray(x_knots[k], dtype=float)
        for _ in range(substeps_per_interval - 1):
            state = np.asarray(inner(state, u[k], fine)[0]).ravel()
            states.append(state)
        states.append(np.asarray(x_knots[k + 1], dtype=float))
    return np.array(states)


def tightened_bounds(system: ControlAffineSystem, tubes: PlanningTubes, fallback_fraction: float = 0.1
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, list[str]]:
    """u bounds shrunk by the input tube; bounds on the dynamics states shrunk by their tubes
    where the tube leaves room, else shrunk by ``fallback_fraction`` of the half-width (room for
    the controller, not a certificate) with a note."""
    u_low = system.U.low + tubes.input
    u_high = system.U.high - tubes.input
    x_low = np.full(system.n, -np.inf)
    x_high = np.full(system.n, np.inf)
    notes = []
    for i in system.dynamics_states:
        name = system.state_names[i]
        radius = tubes.states.get(name, np.inf)
        half = 0.5 * (system.X.high[i] - system.X.low[i])
        if radius < half:
            x_low[i], x_high[i] = system.X.low[i] + radius, system.X.high[i] - radius
        else:
            margin = fallback_fraction * half
            x_low[i], x_high[i] = system.X.low[i] + margin, system.X.high[i] - margin
            notes.append(f"{name}: tube radius {radius:.3g} is not below the half-width {half:.3g} of X, so "
                         f"staying inside the certified domain is not certified for {name}; the nominal keeps "
                         f"{margin:.3g} inside X and the closed-loop runs check it")
    return u_low, u_high, x_low, x_high, notes


def plan_trajectory(system: ControlAffineSystem, scenario: Scenario, tubes: PlanningTubes) -> PlanResult:
    """Seed with OMPL, solve with Ipopt, check densely; retries on failure."""
    options = scenario.planner
    inflation = tubes.position + scenario.vehicle_radius
    u_low, u_high, x_low, x_high, notes = tightened_bounds(system, tubes, options.domain_fallback)
    bounds = {"u_low": u_low.tolist(), "u_high": u_high.tolist(),
              "x_low": [None if not np.isfinite(v) else float(v) for v in x_low],
              "x_high": [None if not np.isfinite(v) else float(v) for v in x_high],
              "inflation": inflation}
    if np.any(u_low >= u_high):
        return PlanResult("tube_too_large", f"the input tube radius {tubes.input:.3g} leaves no room inside U "
                          f"(half-width {0.5 * float(np.min(system.U.high - system.U.low)):.3g})",
                          domain_notes=notes, bounds=bounds, timings={"seed": 0.0, "solve": 0.0, "check": 0.0})
    workspace = scenario.workspace.geometry()
    inner = workspace.buffer(-inflation, join_style="mitre")
    obstacles = scenario.obstacle_union()
    free = inner.difference(obstacles.buffer(inflation, quad_segs=32)) if not obstacles.is_empty else inner
    bounds["free_area"] = float(free.area)

    timings = {"seed": 0.0, "solve": 0.0, "check": 0.0}
    attempts: list[dict[str, Any]] = []
    knots = options.knots
    margin = options.clearance_margin
    last: PlanResult | None = None
    for attempt in range(options.retries + 1):
        seed_value = options.seed + attempt
        started = time.perf_counter()
        seed = seed_path(scenario.start.position, scenario.goal.position, free, options.ompl_planner,
                         options.ompl_time, seed_value)
        timings["seed"] += time.perf_counter() - started
        if seed.points is None:
            status = "infeasible" if seed.proven_infeasible else "no_seed_path"
            attempts.append({"seed": seed_value, "knots": knots, "status": status, "reason": seed.reason})
            last = PlanResult(status, seed.reason)
            if seed.proven_infeasible:
                break  # another seed cannot help
            continue
        started = time.perf_counter()
        solution = _solve(system, scenario, seed.points, knots, u_low, u_high, x_low, x_high, inflation, margin)
        timings["solve"] += time.perf_counter() - started
        if solution.status != "solved":
            attempts.append({"seed": seed_value, "knots": knots, "status": solution.status, "reason": solution.reason})
            last = solution
            knots = int(round(knots * 1.5))
            continue
        started = time.perf_counter()
        dense = dense_states(system, solution.x, solution.u, solution.final_time, 10 * options.substeps)
        positions = dense[:, :2]
        points = shapely.points(positions)
        clearance = float(np.min(shapely.distance(obstacles, points))) if not obstacles.is_empty else float("inf")
        inside = bool(np.all(shapely.contains_xy(workspace.buffer(-inflation + 1e-6, join_style="mitre"),
                                                 positions[:, 0], positions[:, 1])))
        timings["check"] += time.perf_counter() - started
        solution.min_clearance = clearance
        solution.seed_points = seed.points
        if clearance < inflation - 1e-4 or not inside:
            reason = (f"the nominal path comes within {clearance:.3g} of an obstacle between knots "
                      f"(needs {inflation:.3g})" if inside else "the nominal path leaves the workspace between knots")
            attempts.append({"seed": seed_value, "knots": knots, "status": "collision_between_knots", "reason": reason,
                             "clearance_margin": margin})
            last = PlanResult("collision_between_knots", reason)
            # the corner cut is known now: retry with a margin that covers it (and some)
            margin = margin + 1.5 * max(inflation - clearance, 0.0) + 0.01
            continue
        attempts.append({"seed": seed_value, "knots": knots, "status": "solved", "reason": ""})
        solution.attempts, solution.timings, solution.domain_notes, solution.bounds = attempts, timings, notes, bounds
        return solution
    assert last is not None
    last.attempts, last.timings, last.domain_notes, last.bounds = attempts, timings, notes, bounds
    last.reason = last.reason + f" (after {len(attempts)} attempt{'s' if len(attempts) > 1 else ''})"
    return last


def _solve(system, scenario: Scenario, seed_points, knots, u_low, u_high, x_low, x_high, inflation,
           margin: float) -> PlanResult:
    options = scenario.planner
    n, m, N = system.n, system.m, knots
    u_hover = system.equilibrium_input()
    start = scenario.start.full_state()
    goal = scenario.goal.full_state()

    # Seed: positions along the path at cruise speed, level attitude, hover thrust.
    path = resample(seed_points, N + 1)
    length = float(np.sum(np.linalg.norm(np.diff(seed_points, axis=0), axis=1)))
    # At level attitude the body velocities are the inertial ones: time the seed so that it
    # respects the tightened vx and vz bounds (with a little slack) as well as the cruise speed.
    steps = np.abs(np.diff(path, axis=0))
    speed_limits = 0.8 * np.array([x_high[3] if np.isfinite(x_high[3]) else np.inf,
                                   x_high[4] if np.isfinite(x_high[4]) else np.inf])
    T_bounds = float(np.sum(np.max(steps / np.maximum(speed_limits, 1e-6), axis=1)))
    T_guess = float(np.clip(max(length / options.cruise_speed, T_bounds), 0.5, options.max_time))
    velocity = np.gradient(path, T_guess / N, axis=0)
    X_guess = np.zeros((N + 1, n))
    X_guess[:, :2] = path
    finite = np.isfinite(x_low)
    X_guess[:, 3:5] = velocity
    X_guess[:, finite] = np.clip(X_guess[:, finite], x_low[finite], x_high[finite])
    X_guess[0], X_guess[-1, 2:] = start, goal[2:]

    opti = ca.Opti()
    X = opti.variable(n, N + 1)
    U = opti.variable(m, N)
    T = opti.variable()
    h = T / N
    step = _rk4_step_function(system, options.substeps).map(N)
    next_states, inner_positions = step(X[:, :-1], U, ca.repmat(h, 1, N))
    opti.subject_to(X[:, 1:] == next_states)
    # Obstacle constraints hold at the knots and at the inner RK4 substeps, with a small extra
    # clearance that absorbs the corner cutting left between them (checked densely afterwards).
    positions = ca.horzcat(X[:2, :], inner_positions) if options.substeps > 1 else X[:2, :]
    count = positions.shape[1]
    ws = scenario.workspace
    opti.subject_to(opti.bounded(ws.x[0] + inflation + margin, positions[0, :], ws.x[1] - inflation - margin))
    opti.subject_to(opti.bounded(ws.z[0] + inflation + margin, positions[1, :], ws.z[1] - inflation - margin))
    opti.subject_to(X[:, 0] == start)
    opti.subject_to(ca.sumsqr(X[:2, N] - goal[:2]) <= scenario.goal.tolerance**2)
    opti.subject_to(X[2:, N] == goal[2:])
    opti.subject_to(opti.bounded(0.1, T, options.max_time))
    for j in range(m):
        opti.subject_to(opti.bounded(u_low[j], U[j, :], u_high[j]))
    for i in np.flatnonzero(finite):
        opti.subject_to(opti.bounded(x_low[i], X[int(i), :], x_high[i]))

    duals = []
    for obstacle in scenario.obstacles:
        if isinstance(obstacle, Circle):
            cx, cz = obstacle.center
            opti.subject_to((positions[0, :] - cx) ** 2 + (positions[1, :] - cz) ** 2
                            >= (obstacle.radius + inflation + margin) ** 2)
            continue
        polygon = obstacle if isinstance(obstacle, ConvexPolygon) else ConvexPolygon(
            vertices=list(np.asarray(obstacle.geometry().exterior.coords)[:-1].tolist()))
        A, b = polygon.halfplanes()
        lam = opti.variable(A.shape[0], count)
        duals.append((lam, A, b))
        opti.subject_to(ca.vec(lam) >= 0)
        # distance(p, polygon) >= d  <=  exists lam >= 0: (A p - b)^T lam >= d, ||A^T lam|| <= 1
        opti.subject_to(ca.sum1(lam * (ca.mtimes(ca.DM(A), positions) - ca.repmat(ca.DM(b), 1, count)))
                        >= inflation + margin)
        opti.subject_to(ca.sum1(ca.mtimes(ca.DM(A.T), lam) ** 2) <= 1)

    effort = ca.sumsqr(U - ca.repmat(ca.DM(u_hover), 1, N)) * h
    opti.minimize(effort + options.time_weight * T)

    opti.set_initial(X, X_guess.T)
    opti.set_initial(U, np.tile(u_hover[:, None], (1, N)))
    opti.set_initial(T, T_guess)
    for lam, A, b in duals:
        # a feasible-ish start: the outward normal of the nearest face at each seed point
        seed_positions = np.concatenate([path, np.repeat(0.5 * (path[:-1] + path[1:]), options.substeps - 1, axis=0)])
        signed = seed_positions @ A.T - b
        guess = np.zeros((A.shape[0], count))
        guess[np.argmax(signed, axis=1), np.arange(count)] = 1.0
        opti.set_initial(lam, guess)
    opti.solver("ipopt", {"print_time": False, "error_on_fail": False, "expand": False},
                {"print_level": 0, "sb": "yes", "max_iter": options.ipopt_max_iter,
                 "max_cpu_time": float(options.ipopt_time), "tol": 1e-7})
    try:
        solution = opti.solve()
    except RuntimeError:  # raised when Ipopt ends without a usable iterate
        stats = opti.stats()
        return PlanResult("solver_failed", f"Ipopt: {stats.get('return_status', 'failed')} "
                                           f"after {stats.get('iter_count', '?')} iterations")
    stats = opti.stats()
    if not stats.get("success", False):
        return PlanResult("solver_failed", f"Ipopt: {stats.get('return_status', 'unknown failure')} "
                                           f"after {stats.get('iter_count', '?')} iterations")
    x = np.asarray(solution.value(X)).T
    u = np.asarray(solution.value(U)).T.reshape(N, m)
    final_time = float(solution.value(T))
    return PlanResult("solved", "", t=np.linspace(0, final_time, N + 1), x=x, u=u, final_time=final_time,
                      cost=float(solution.value(opti.f)), substeps=options.substeps)


__all__ = ["PlanResult", "PlanningTubes", "dense_states", "plan_trajectory", "tightened_bounds"]

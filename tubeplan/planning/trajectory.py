"""Tube-tightened trajectory planning for a planar vehicle: the strategy around the NLP.

1. Bounds: U shrunk by the input tube, the dynamics states of X shrunk by their tubes
   (:func:`tightened_bounds`); an input tube wider than U is ``tube_too_large``.
2. Proofs before any search (:mod:`tubeplan.planning.freespace`): no free space, an end whose
   tube does not fit, start and goal separated by the inflated obstacles, or a gap narrower than
   the inflated vehicle plus the clearance margin are ``infeasible``, with the reason.
3. Seeds (:func:`tubeplan.planning.seed.seed_paths`): OMPL paths of different homotopy in the
   free space with the margin, shortest first.
4. Per route: the duration is estimated from the path and the tightened speed bounds
   (:mod:`tubeplan.planning.horizon`); it sets the knot count (a knot per ``knot_interval``
   seconds) and, unless the scenario caps it, the final-time cap.  The initial guess is the path
   flown by an LQR tracker (:mod:`tubeplan.planning.guess`): dynamically consistent.  Ipopt
   solves at the certified tube; if that fails, a continuation solves with the tube shrunk to
   half and grows it back to the certified one, each step warm-started from the last.
5. A solution is checked densely between the knots; a corner cut raises the margin and re-solves
   warm; an obstacle left out of the NLP (only those near the route are in it) is added.
6. Everything runs under the plan's ``time_limit`` of CPU time (a wall-clock backstop of
   WALL_BACKSTOP times it stops a starved run); a failure reports the binding
   constraints of its certified-tube solve (which obstacle, which state or input bound, the
   final-time cap), and every solve's own in ``attempts``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import shapely

from tubeplan.planning.adapter import PlanningAdapter, planning_adapter
from tubeplan.planning.corridors import Corridor, CorridorError, corridor_pairs, safe_corridors
from tubeplan.planning.freespace import analyse_free_space, free_region
from tubeplan.planning.guess import timed_reference, tracking_rollout
from tubeplan.planning.horizon import choose_knots, speed_profile, time_cap
from tubeplan.planning.seed import SeedPath, grid_route, seed_paths
from tubeplan.planning.transcription import (
    PlanNLP,
    SolveOutcome,
    Weights,
    constrained_points,
    describe_binding,
    endpoint_state,
    rk4_step_function,
)
from tubeplan.records import PlanStatus
from tubeplan.scenario import MAX_KNOTS, Circle, Scenario
from tubeplan.systems.base import ControlAffineSystem

KNOTS_BY_DURATION = (20, 100)
"""Knot counts chosen by duration stay in this range (below 20 a short hop is under-resolved;
above 100 Ipopt's iterations cost more than the finer grid buys: a 160 s slalom gets 1.6 s
intervals, with RK4 substeps of 0.8 s whose knot mismatch stays below 1e-4; ``planner.knots``
overrides)."""
CONTINUATION = (0.5, 0.75, 1.0)
"""Inflation fractions of the continuation after a failed solve at the certified tube."""
FIRST_ITERATIONS, STEP_ITERATIONS = 150, 80
"""Ipopt iteration limits of a cold solve and of a warm-started step (continuation, margin): a
solve that has not converged by then rarely does, and the budget is better spent on the
continuation or the next route.  Iterations, not seconds, so that the same scenario gives the
same plan on a busier machine (the plan's ``time_limit`` is the backstop)."""
OBSTACLE_REACH = 1.5
"""An obstacle is imposed only at the points whose guess lies within the inflation plus this (m) of
it (the dense check imposes it at every point if the solution then comes near it elsewhere)."""
SLIDE_WINDOW = 0.2
"""An obstacle near a guess point is also imposed at the points within this fraction of the knots
before and after it: the optimum reaches a place earlier or later than the guess did."""
CIRCLE_PAIRS = 3000
"""Circles are imposed at every constrained point while that is at most this many rows."""
MARGIN_RETRIES = 2
"""Warm re-solves with a larger clearance margin after a corner cut between knots."""
DENSE_FACTOR = 10
"""Dense-check integration steps per RK4 substep."""
WALL_BACKSTOP = 4.0
"""The wall-clock limit of a plan, in multiples of its CPU-time ``time_limit``: the budget is CPU
time so that the same scenario plans the same way on a machine shared with other jobs (a
wall-clock budget failed plans there that solve in a third of it on an idle machine); the
backstop still ends a run that gets no processor."""
DEEP_CUT = 0.03
"""A corner cut between knots deeper than this (m) adds an RK4 substep (obstacles are imposed at
the inner steps too) instead of raising the clearance margin."""
KNOT_MISMATCH, MAX_SUBSTEPS = 0.01, 4
"""Largest distance (m) between a knot and the flight finely integrated from the knot before it
(the jump of the dense nominal at that knot); above it the interval gets another RK4 substep,
up to MAX_SUBSTEPS.  One substep keeps it below 4 mm on the benchmark families (1.6 s intervals
of a slow slalom) at a third of the cost of two."""
LARGE_MAP = (2500.0, 50)
"""A map is large when its workspace covers more than this many m^2 or it has more than this many
obstacles: its seed comes from the grid search and its obstacles enter as corridors (``auto``)."""
LONG_ROUTE = 120.0
"""A route estimated longer than this (s) takes corridors (``auto``): the obstacle-by-obstacle
form grows with the walls passed times the points (at 81 s the published scenario's sigma = 1
route still plans faster obstacle by obstacle: 0.30 s against 0.42 s)."""
FEW_OBSTACLES = 12
"""A scene with at most this many obstacles and a route of at most LONG_ROUTE seconds takes the
obstacle-by-obstacle form (``auto``): it imposes each obstacle exactly, not through the corridor
of one seed route, and found shorter flights on the shipped scenes (cluttered: 11.5 s against
15.5 s); with more obstacles it grows with them (a 22 m maze of 24 walls ran out of its budget)."""
NEAR_SHARE = 0.6
"""Share of the remaining budget the obstacle-by-obstacle form gets under ``auto`` before the
corridors take over along the same route."""
KNOTS_IN_CORRIDORS = 20
"""Fewest knots of a corridor plan (its knot count follows the duration without an upper cap)."""
CORRIDOR_REACH = 4.0
"""How far (m) beyond its seed segment a corridor may extend."""
BASE_TIME_LIMIT, ROUTE_TIME_RATE, BUDGET_FREE_ROUTE = 2.5, 0.03, 60.0
"""The default planning budget (CPU s): BASE_TIME_LIMIT, plus ROUTE_TIME_RATE per second by which
the route's estimated duration exceeds BUDGET_FREE_ROUTE."""
SEED_CUSHION = 0.05
"""Extra clearance (m) the seed routes keep beyond the margin where the free space allows it."""


def is_large_map(scenario: Scenario) -> bool:
    """Whether the scenario is a map rather than a small scene (see LARGE_MAP)."""
    ws = scenario.workspace
    area = (ws.x[1] - ws.x[0]) * (ws.z[1] - ws.z[0])
    return area > LARGE_MAP[0] or len(scenario.obstacles) > LARGE_MAP[1]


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

    status: PlanStatus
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
    proof: str | None = None
    """For ``infeasible``: what proves it (see :class:`tubeplan.planning.freespace.FreeSpace`)."""
    horizon: dict[str, Any] = field(default_factory=dict)
    """Estimated duration, final-time cap and knot count of the solved (or last) route."""
    smoothness: dict[str, float] = field(default_factory=dict)
    """Of a solved plan: RMS and largest input rate, attitude reversals (see :func:`smoothness`)."""

    @property
    def solved(self) -> bool:
        return self.status == PlanStatus.SOLVED


def dense_states(
    system: ControlAffineSystem, x_knots: np.ndarray, u: np.ndarray, final_time: float, substeps_per_interval: int
) -> np.ndarray:
    """The plan between its knots: from each knot state x_k, integrate u_k over its interval
    with fine RK4 steps (as multiple shooting does), (N * substeps + 1, n).

    Restarting at each knot matters: PVTOL is open-loop unstable, so one long integration
    from x_0 would drift away from the planned knots.
    """
    x_knots, u = np.asarray(x_knots, dtype=float), np.asarray(u, dtype=float)
    intervals, n = u.shape[0], system.n
    h = final_time / intervals
    if substeps_per_interval > 1:
        # all intervals in one mapped call: the inner states of each interval, in order
        inner = _fine_states_function(system, substeps_per_interval).map(intervals)
        between = np.asarray(inner(x_knots[:-1].T, u.T, np.full((1, intervals), h)))
        between = between.reshape(n, intervals, substeps_per_interval).transpose(1, 2, 0)[:, :-1]
    else:
        between = np.zeros((intervals, 0, n))
    states = np.concatenate([x_knots[:-1, None, :], between], axis=1).reshape(-1, n)
    return np.concatenate([states, x_knots[-1:]])


def _fine_states_function(system: ControlAffineSystem, steps: int):
    """(x, u, h) -> the states after 1..steps RK4 steps of h / steps (n, steps)."""
    import casadi as ca

    x, u, h = ca.SX.sym("x", system.n), ca.SX.sym("u", system.m), ca.SX.sym("h")
    step = rk4_step_function(system, 1)
    state, inner = x, []
    for _ in range(steps):
        state = step(state, u, h / steps)[0]
        inner.append(state)
    return ca.Function("fine_states", [x, u, h], [ca.horzcat(*inner)])


def knot_mismatch(
    system: ControlAffineSystem, x_knots: np.ndarray, u: np.ndarray, final_time: float, steps_per_interval: int
) -> np.ndarray:
    """|x(t_k+1) - x_k+1| (N, n) where x(t_k+1) integrates u_k from x_k with fine RK4 steps: how far
    the optimiser's coarser RK4 (its substeps) lands from the finely integrated flight; the
    dense nominal jumps by this much at each knot."""
    x_knots, u = np.asarray(x_knots, dtype=float), np.asarray(u, dtype=float)
    intervals = u.shape[0]
    fine = _fine_states_function(system, steps_per_interval).map(intervals)
    ends = np.asarray(fine(x_knots[:-1].T, u.T, np.full((1, intervals), final_time / intervals)))
    ends = ends.reshape(system.n, intervals, steps_per_interval)[:, :, -1].T
    return np.abs(ends - x_knots[1:])


def tightened_bounds(
    system: ControlAffineSystem, tubes: PlanningTubes, fallback_fraction: float = 0.1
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
            notes.append(
                f"{name}: tube radius {radius:.3g} is not below the half-width {half:.3g} of X, so "
                f"staying inside the certified domain is not certified for {name}; the nominal keeps "
                f"{margin:.3g} inside X and the closed-loop runs check it"
            )
    return u_low, u_high, x_low, x_high, notes


def smoothness(
    adapter: PlanningAdapter, x: np.ndarray, u: np.ndarray, final_time: float, u_hover: np.ndarray
) -> dict[str, float]:
    """How a nominal flies: RMS and largest input rate (N/s, from hover at both ends), and how
    often the attitude changes sign by more than 0.01 rad (a roll left, then right)."""
    h = final_time / u.shape[0]
    padded = np.concatenate([u_hover[None], u, u_hover[None]])
    rate = np.diff(padded, axis=0) / h
    out = {
        "input_rate_rms": float(np.sqrt(np.mean(np.sum(rate**2, axis=1)))),
        "input_rate_max": float(np.max(np.abs(rate))),
    }
    if adapter.attitude is not None:
        attitude = x[:, adapter.attitude]
        signs = np.sign(attitude[np.abs(attitude) > 0.01])
        out["attitude_reversals"] = int(np.sum(signs[1:] != signs[:-1]))
    return out


def _acceleration(
    system: ControlAffineSystem, adapter: PlanningAdapter, u_high: np.ndarray, x_high: np.ndarray
) -> float:
    """A sustainable acceleration in the plane (m/s^2) for the duration estimate: the smaller of
    tilting to half the attitude bound at hover thrust and half the thrust margin at level
    attitude, halved again for the time the attitude takes to change."""
    u_hover = system.equilibrium_input()
    x = np.array(system.equilibrium_state, dtype=float)
    candidates = []

    def planar(state: np.ndarray, inputs: np.ndarray) -> float:
        xdot = np.asarray(system.xdot(state, inputs), dtype=float)
        body = xdot[list(adapter.body_velocity)]
        if adapter.attitude is None:
            return float(np.linalg.norm(body))
        phi = state[adapter.attitude]
        c, s = np.cos(phi), np.sin(phi)
        return float(np.linalg.norm([c * body[0] - s * body[1], s * body[0] + c * body[1]]))

    if adapter.attitude is not None and np.isfinite(x_high[adapter.attitude]):
        tilted = x.copy()
        tilted[adapter.attitude] = 0.5 * x_high[adapter.attitude]
        candidates.append(planar(tilted, u_hover))
    candidates.append(planar(x, u_hover + 0.5 * (u_high - u_hover)))
    usable = [value for value in candidates if value > 1e-6]
    return 0.5 * min(usable) if usable else 1.0


def _velocity_bounds(adapter: PlanningAdapter, x_low: np.ndarray, x_high: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    rows = list(adapter.body_velocity)
    return np.where(np.isfinite(x_low[rows]), x_low[rows], -np.inf), np.where(
        np.isfinite(x_high[rows]), x_high[rows], np.inf
    )


def _shortest_flight_time(
    scenario: Scenario, adapter: PlanningAdapter, x_low: np.ndarray, x_high: np.ndarray
) -> float | None:
    """A lower bound on the final time: the straight distance to the goal's tolerance disc at the
    largest speed any attitude gives the tightened body-velocity box (its corner's norm: the
    rotation keeps the norm); None when a velocity is unbounded."""
    low, high = _velocity_bounds(adapter, x_low, x_high)
    corner = np.maximum(np.abs(low), np.abs(high))
    if not np.all(np.isfinite(corner)):
        return None
    distance = float(np.hypot(*np.subtract(scenario.goal.position, scenario.start.position)))
    return max(distance - scenario.goal.tolerance, 0.0) / max(float(np.hypot(*corner)), 1e-12)


@dataclass
class _Context:
    """What every attempt of one plan shares."""

    system: ControlAffineSystem
    adapter: PlanningAdapter
    scenario: Scenario
    inflation: float
    u_low: np.ndarray
    u_high: np.ndarray
    x_low: np.ndarray
    x_high: np.ndarray
    deadline: float
    """End of the CPU-time budget (``time.process_time``)."""
    wall_deadline: float
    """End of the wall-clock backstop (``time.perf_counter``)."""
    timings: dict[str, float]
    obstacle_geometries: list[Any] = field(default_factory=list)
    """The scenario's obstacles as shapely polygons, in order."""
    obstacle_tree: Any = None
    """An R-tree (shapely STRtree) of ``obstacle_geometries``; None without obstacles."""
    started_cpu: float = 0.0
    started_wall: float = 0.0
    share_deadline: float | None = None
    """An earlier end (``time.process_time``) for one attempt that leaves the rest to a fallback."""

    def budget_for_route(self, estimate: float) -> float:
        """The plan's CPU budget (s) once a route of ``estimate`` seconds is known: the scenario's
        ``time_limit``, else the default that grows with the route; the deadlines follow it."""
        if self.scenario.planner.time_limit is not None:
            return self.scenario.planner.time_limit
        budget = BASE_TIME_LIMIT + ROUTE_TIME_RATE * max(0.0, estimate - BUDGET_FREE_ROUTE)
        self.deadline = max(self.deadline, self.started_cpu + budget)
        self.wall_deadline = max(self.wall_deadline, self.started_wall + WALL_BACKSTOP * budget)
        return budget

    def remaining(self) -> float:
        """CPU seconds left (none once the wall-clock backstop has passed)."""
        if time.perf_counter() >= self.wall_deadline:
            return 0.0
        end = self.deadline if self.share_deadline is None else min(self.deadline, self.share_deadline)
        return end - time.process_time()

    def remaining_wall(self) -> float:
        return self.wall_deadline - time.perf_counter()


def plan_trajectory(system: ControlAffineSystem, scenario: Scenario, tubes: PlanningTubes) -> PlanResult:
    """Prove infeasibility or seed with OMPL, solve with Ipopt, check densely (module doc)."""
    started, started_cpu = time.perf_counter(), time.process_time()
    options = scenario.planner
    adapter = planning_adapter(system)
    inflation = tubes.position + scenario.vehicle_radius
    margin = options.clearance_margin
    u_low, u_high, x_low, x_high, notes = tightened_bounds(system, tubes, options.domain_fallback)
    bounds = {
        "u_low": u_low.tolist(),
        "u_high": u_high.tolist(),
        "x_low": [None if not np.isfinite(v) else float(v) for v in x_low],
        "x_high": [None if not np.isfinite(v) else float(v) for v in x_high],
        "inflation": inflation,
        "clearance_margin": margin,
    }
    timings = {"seed": 0.0, "solve": 0.0, "check": 0.0}

    def finish(result: PlanResult, attempts: list[dict[str, Any]]) -> PlanResult:
        timings["cpu"] = time.process_time() - started_cpu
        result.attempts, result.timings, result.domain_notes, result.bounds = attempts, timings, notes, bounds
        return result

    if np.any(u_low >= u_high):
        return finish(
            PlanResult(
                PlanStatus.TUBE_TOO_LARGE,
                f"the input tube radius {tubes.input:.3g} leaves no room inside U "
                f"(half-width {0.5 * float(np.min(system.U.high - system.U.low)):.3g})",
            ),
            [],
        )
    clock = time.perf_counter()
    space = analyse_free_space(scenario, inflation, margin)
    timings["seed"] += time.perf_counter() - clock
    bounds["free_area"] = float(space.free.area)
    if not space.connected:
        return finish(PlanResult(PlanStatus.INFEASIBLE, space.reason, proof=space.proof), [])
    fastest = _shortest_flight_time(scenario, adapter, x_low, x_high)
    if options.max_time is not None and fastest is not None and fastest > options.max_time:
        low, high = _velocity_bounds(adapter, x_low, x_high)
        speed = float(np.hypot(*np.maximum(np.abs(low), np.abs(high))))
        return finish(
            PlanResult(
                PlanStatus.INFEASIBLE,
                f"even straight to the goal at {speed:.3g} m/s, the largest speed the tightened "
                f"body-velocity bounds allow, the flight takes {fastest:.3g} s: more than max_time "
                f"{options.max_time:g} s",
                proof="time",
            ),
            [],
        )

    context = _Context(
        system,
        adapter,
        scenario,
        inflation,
        u_low,
        u_high,
        x_low,
        x_high,
        started_cpu + (options.time_limit or BASE_TIME_LIMIT),
        started + WALL_BACKSTOP * (options.time_limit or BASE_TIME_LIMIT),
        timings,
        started_cpu=started_cpu,
        started_wall=started,
    )
    context.obstacle_geometries = [obstacle.geometry() for obstacle in scenario.obstacles]
    context.obstacle_tree = shapely.STRtree(context.obstacle_geometries) if scenario.obstacles else None
    clock = time.perf_counter()
    # seeds keep a little more than the margin where the passages stay wide with it (a cushion
    # that leaves a passage a hair wide would only slow OMPL down), so the guess starts strictly
    # inside the constraints
    start, goal = scenario.start.position, scenario.goal.position
    region = space.free_margin
    if analyse_free_space(scenario, inflation, margin + 3 * SEED_CUSHION).connected:
        region = free_region(scenario, inflation + margin + SEED_CUSHION)
    count = options.retries + 1
    search = options.seed_search
    if search == "auto":
        search = "grid" if is_large_map(scenario) else "ompl"
    routes: list[SeedPath] = []
    if search == "ompl":
        ompl_time = min(options.ompl_time, max(context.remaining() / count, 0.01))  # OMPL shares the budget
        routes = seed_paths(start, goal, region, (options.ompl_planner,), ompl_time, options.seed, count=count)
    if search == "grid" or (options.seed_search == "auto" and not any(r.points is not None for r in routes)):
        found = [route for route in routes if route.points is not None]
        routes = [grid_route(start, goal, region, options.grid_resolution), *found]
    timings["seed"] += time.perf_counter() - clock
    attempts: list[dict[str, Any]] = []
    routes_found = [route for route in routes if route.points is not None]
    if not routes_found:
        reason = routes[0].reason if routes else "OMPL found no path"
        return finish(PlanResult(PlanStatus.NO_SEED_PATH, reason), [{"status": "no_seed_path", "reason": reason}])
    last: PlanResult | None = None
    tried = 0
    for number, route in enumerate(routes_found):
        if context.remaining() <= 0.05:
            break
        tried += 1
        fallback = options.obstacle_constraints == "auto"
        result = _plan_route(context, route, number, attempts, share_near=fallback)
        context.share_deadline = None
        if (
            fallback
            and not result.solved
            and result.horizon.get("obstacles_as") == "near obstacles"
            and context.remaining() > 0.1
        ):
            # the obstacle-by-obstacle form failed along this route: its corridors are a smaller,
            # linear problem (on the families they solve every scenario the other form does)
            result = _plan_route(context, route, number, attempts, mode="corridors")
        result.seed_points = route.points
        if result.solved:
            return finish(result, attempts)
        last = result
    if last is None:
        last = PlanResult(PlanStatus.SOLVER_FAILED, "no time was left for the optimiser")
        last.seed_points = routes_found[0].points
    suffix = f"after {tried} route{'s' if tried > 1 else ''}, {len(attempts)} solve{'s' if len(attempts) > 1 else ''}"
    if context.remaining() <= 0.05:
        budget = context.deadline - started_cpu
        suffix = f"planning time limit {budget:.3g} s (CPU) reached {suffix}"
    last.reason += f" ({suffix})"
    return finish(last, attempts)


def _plan_route(
    context: _Context,
    route: SeedPath,
    number: int,
    attempts: list[dict[str, Any]],
    mode: str | None = None,
    share_near: bool = False,
) -> PlanResult:
    """Solve along one seed route: horizon, guess, solve (with continuation), dense check.
    ``mode`` overrides the scenario's ``obstacle_constraints``; with ``share_near`` the
    obstacle-by-obstacle form gets NEAR_SHARE of the remaining budget (the caller clears it)."""
    system, adapter, scenario = context.system, context.adapter, context.scenario
    options = scenario.planner
    route_points = route.points
    if route_points is None:
        raise ValueError(f"seed route {number} has no points ({route.reason or 'no reason given'})")
    v_low, v_high = _velocity_bounds(adapter, context.x_low, context.x_high)
    acceleration = _acceleration(system, adapter, context.u_high, context.x_high)
    arc, times = speed_profile(route_points, v_low, v_high, options.cruise_speed, acceleration)
    estimate = max(float(times[-1]), 0.5)
    context.budget_for_route(estimate)
    mode = mode or options.obstacle_constraints
    if mode == "auto":
        small = len(scenario.obstacles) <= FEW_OBSTACLES and estimate <= LONG_ROUTE
        mode = "near" if small and not is_large_map(scenario) and scenario.map is None else "corridors"
    corridors: list[Corridor] | None = None
    if mode == "corridors":
        try:
            ws = scenario.workspace
            corridors = safe_corridors(
                route_points,
                context.obstacle_geometries,
                (ws.x[0], ws.z[0], ws.x[1], ws.z[1]),
                context.inflation + options.clearance_margin + CORRIDOR_REACH,
            )
        except CorridorError as error:
            return PlanResult(PlanStatus.SOLVER_FAILED, f"no safe corridor along the seed route: {error}")
        knots = options.knots or choose_knots(estimate, options.knot_interval, KNOTS_IN_CORRIDORS, MAX_KNOTS)
        # inside a convex corridor the chord between two points stays clear: no corner substeps
        substeps = options.substeps
    else:
        knots = options.knots or choose_knots(estimate, options.knot_interval, *KNOTS_BY_DURATION)
        if share_near:
            # near obstacles first, on part of the budget: the rest is the corridors' if it fails
            context.share_deadline = time.process_time() + NEAR_SHARE * context.remaining()
        substeps = _substeps_for_corners(
            scenario,
            context.inflation,
            options.clearance_margin,
            options.substeps,
            float(np.median(np.diff(arc) / np.maximum(np.diff(times), 1e-9))),
            estimate / knots,
        )
    cap = time_cap(estimate, options.max_time)
    guess_time = min(estimate, 0.9 * cap)
    horizon = {
        "estimated_duration": estimate,
        "time_cap": cap,
        "knots": knots,
        "knots_chosen_by": "scenario"
        if options.knots
        else f"duration: a knot per {options.knot_interval:g} s, "
        + (
            f"at least {KNOTS_IN_CORRIDORS}"
            if corridors is not None
            else f"within {KNOTS_BY_DURATION[0]}..{KNOTS_BY_DURATION[1]}"
        ),
        "obstacles_as": "corridors" if corridors is not None else "near obstacles",
        "corridors": 0 if corridors is None else len(corridors),
    }
    knot_segment: np.ndarray | None = None
    if corridors is not None:
        # each knot's corridor: that of the seed segment the guess reaches at the knot's time
        lengths = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(route_points, axis=0), axis=1))])
        reached = np.interp(np.arange(1, knots + 1) * times[-1] / knots, times, arc)
        knot_segment = np.clip(np.searchsorted(lengths, reached, side="right") - 1, 0, len(corridors) - 1)
    margin = options.clearance_margin
    start = endpoint_state(scenario.start, adapter, system)
    reach = context.inflation + margin + OBSTACLE_REACH
    weights = Weights(options.time_weight, options.rate_weight, options.attitude_rate_weight)

    def prepare(
        count: int,
        X: np.ndarray,
        U: np.ndarray,
        final_time: float,
        extra: dict[int, np.ndarray] | None = None,
        substeps: int = substeps,
    ) -> tuple[PlanNLP, np.ndarray]:
        """The NLP on ``count`` knots with the obstacles near the guess (X, U) imposed (and
        ``extra`` pairs), and the guess packed with its dual multipliers."""
        points = constrained_points(system, adapter, substeps, X, U, final_time)
        pairs_in_corridors = None
        if corridors is not None and knot_segment is not None:
            pairs: dict[int, np.ndarray] = {}
            pairs_in_corridors = corridor_pairs(knot_segment, substeps, len(corridors) - 1)
        else:
            pairs = _near_points(scenario, points, point_times(count, substeps), reach, max(3.0, SLIDE_WINDOW * count))
        for index, where in (extra or {}).items():
            pairs[index] = np.union1d(pairs.get(index, np.zeros(0, dtype=int)), where)
        nlp = PlanNLP(
            system,
            adapter,
            scenario,
            count,
            substeps,
            pairs,
            context.u_low,
            context.u_high,
            context.x_low,
            context.x_high,
            weights,
            time_ref=guess_time,
            time_cap=cap,
            corridors=corridors,
            corridor_pairs=pairs_in_corridors,
        )
        return nlp, nlp.pack(X, U, final_time, nlp.dual_guess(points))

    def rollout(count: int) -> tuple[np.ndarray, np.ndarray]:
        positions, velocities = timed_reference(arc, times, route_points, np.linspace(0.0, guess_time, count + 1))
        return tracking_rollout(
            system, adapter, start, positions, velocities, guess_time / count, substeps, context.u_low, context.u_high
        )

    def record(outcome: SolveOutcome, stage: str, inflation: float, margin_used: float, nlp: PlanNLP) -> None:
        attempts.append(
            {
                "route": number,
                "planner": route.planner,
                "seed": route.seed,
                "route_length": route.length,
                **horizon,
                "solve_knots": nlp.knots,
                "stage": stage,
                "inflation": inflation,
                "clearance_margin": margin_used,
                "ipopt_status": outcome.return_status,
                "iterations": outcome.iterations,
                "seconds": outcome.seconds,
                "status": "solved" if outcome.success else "solver_failed",
                "reason": "" if outcome.success else describe_binding(outcome.binding),
                "binding": outcome.binding,
            }
        )

    def solve(
        nlp: PlanNLP,
        w: np.ndarray,
        inflation: float,
        margin_used: float,
        stage: str,
        iterations: int,
        warm: SolveOutcome | None = None,
    ) -> SolveOutcome:
        clock = time.perf_counter()
        outcome = nlp.solve(
            w,
            inflation,
            margin_used,
            min(options.ipopt_time or np.inf, context.remaining()),
            min(iterations, options.ipopt_max_iter),
            None if warm is None else warm.lam_g,
            None if warm is None else warm.lam_x,
            wall_time=context.remaining_wall(),
        )
        context.timings["solve"] += time.perf_counter() - clock
        record(outcome, stage, inflation, margin_used, nlp)
        return outcome

    def continued(nlp: PlanNLP, w0: np.ndarray, prefix: str) -> tuple[SolveOutcome, SolveOutcome, str]:
        """Solve at the certified tube; if that fails, the continuation: the tube shrunk to half
        and grown back step by step, each step warm-started from the last.  Returns the final
        outcome, the certified-tube one and a phrase on how the continuation ended."""
        outcome = first = solve(nlp, w0, context.inflation, margin, f"{prefix}certified tube", FIRST_ITERATIONS)
        if outcome.success or context.remaining() <= 0.1:
            return outcome, first, ""
        previous = None
        for fraction in CONTINUATION:
            if context.remaining() <= 0.1:
                return outcome, first, f"; the continuation ran out of time before {fraction:g} x tube"
            step = solve(
                nlp,
                w0 if previous is None else previous.w,
                fraction * context.inflation,
                margin,
                f"{prefix}continuation {fraction:g} x tube",
                FIRST_ITERATIONS if previous is None else STEP_ITERATIONS,
                warm=previous,
            )
            if not step.success:
                return step, first, f"; the continuation stopped at {fraction:g} x tube ({step.return_status})"
            previous = outcome = step
        return outcome, first, ""

    clock = time.perf_counter()
    X0, U0 = rollout(knots)
    T0 = guess_time
    nlp, w0 = prepare(knots, X0, U0, T0)
    context.timings["solve"] += time.perf_counter() - clock
    outcome, first, continuation = continued(nlp, w0, "")
    if not outcome.success:
        # the certified-tube solve's binding constraints say what the problem is; the
        # continuation only says how far the shrunken problems got
        return _failure(first, horizon, continuation)

    everywhere: set[int] = set()  # obstacles imposed at every point since the dense check found them

    def rebuild(X: np.ndarray, U: np.ndarray, final_time: float, substeps: int) -> tuple[PlanNLP, np.ndarray]:
        every = np.arange(knots * substeps)
        return prepare(knots, X, U, final_time, {i: every for i in everywhere}, substeps=substeps)

    for _ in range(MARGIN_RETRIES + 2 + 2 * MAX_SUBSTEPS):
        check = _dense_check(context, nlp, outcome.w)
        horizon["knot_mismatch_m"] = check["mismatch"]
        if check["ok"]:
            X, U, final_time = nlp.unpack(outcome.w)
            return PlanResult(
                PlanStatus.SOLVED,
                "",
                t=np.linspace(0.0, final_time, knots + 1),
                x=X,
                u=U,
                final_time=final_time,
                cost=outcome.objective,
                substeps=nlp.substeps,
                min_clearance=check["clearance"],
                horizon=horizon,
                smoothness=smoothness(adapter, X, U, final_time, system.equilibrium_input()),
            )
        if context.remaining() <= 0.1:
            return PlanResult(check["status"], check["reason"] + " and no time was left to re-solve", horizon=horizon)
        previous_nlp, previous = nlp, outcome
        clock = time.perf_counter()
        if check["status"] == "integration":
            # the knots' RK4 lands too far from the fine flight: one more substep per interval,
            # from the solution (cold: the problem has new rows)
            if nlp.substeps >= MAX_SUBSTEPS:
                return PlanResult(PlanStatus.SOLVER_FAILED, check["reason"], horizon=horizon)
            nlp, w = rebuild(*nlp.unpack(outcome.w), nlp.substeps + 1)
            stage = f"{nlp.substeps} substeps"
        elif check["missing"]:
            # an obstacle imposed at some points only is close elsewhere: impose it everywhere
            # (from the guess, cold: the solution that came near it violates it by a lot, and a
            # warm start at an infeasible point crawls)
            everywhere.update(check["missing"])
            nlp, w = rebuild(X0, U0, T0, nlp.substeps)
            stage = "obstacles added"
        elif check["shortfall"] > DEEP_CUT and nlp.substeps < MAX_SUBSTEPS:
            # a deep corner cut (a wall's corner between two knots): constrain the inner RK4
            # steps too, rather than push the whole path away with a margin
            nlp, w = rebuild(*nlp.unpack(outcome.w), nlp.substeps + 1)
            stage = f"{nlp.substeps} substeps"
        else:
            w, stage = None, "larger margin"
        context.timings["solve"] += time.perf_counter() - clock
        if w is not None:
            outcome = solve(nlp, w, context.inflation, margin, stage, FIRST_ITERATIONS)
            if not outcome.success and stage.endswith("substeps") and context.remaining() > 0.1:
                # the finer problem stalled: back to the solution it started from, with a margin
                nlp, outcome, w = previous_nlp, previous, None
        if w is None:
            margin = margin + 1.5 * check.get("shortfall", 0.02) + 0.01
            outcome = solve(nlp, previous.w, context.inflation, margin, "larger margin", STEP_ITERATIONS, warm=previous)
            if not outcome.success and context.remaining() > 0.1:
                # the warm step from the old margin's solution stalled: once more, cold from it
                outcome = solve(nlp, previous.w, context.inflation, margin, "larger margin, cold", FIRST_ITERATIONS)
        if not outcome.success:
            return _failure(outcome, horizon)
    return PlanResult(check["status"], check["reason"], horizon=horizon)


def _substeps_for_corners(
    scenario: Scenario, inflation: float, margin: float, least: int, speed: float, interval: float
) -> int:
    """RK4 substeps per interval (at least ``least``) so that the constrained points along a
    route are close enough for the sharpest inflated corner: a chord of length d past a corner
    of radius R cuts d^2 / (8 R) into it, which twice the clearance margin should cover (the
    dense check adds a substep where a cut goes deeper).  d is the distance flown per substep at
    the route's median speed; the sharpest corner is the inflation itself at a polygon's vertex,
    else the smallest inflated circle.  At sigma = 0.2 (inflation 0.18 m) a knot every 0.5 s at
    about 1 m/s needs two substeps; at sigma = 1 (0.7 m) one does."""
    if not scenario.obstacles:
        return least
    radii = [inflation + o.radius for o in scenario.obstacles if isinstance(o, Circle)]
    corner = inflation if len(radii) < len(scenario.obstacles) else min(radii)
    chord = speed * interval
    needed = int(np.ceil(chord / np.sqrt(8.0 * max(corner, 1e-3) * 2.0 * max(margin, 0.01))))
    return int(min(max(least, needed), MAX_SUBSTEPS))


def _failure(outcome: SolveOutcome, horizon: dict[str, Any], suffix: str = "") -> PlanResult:
    reason = f"Ipopt: {outcome.return_status} after {outcome.iterations} iterations"
    binding = describe_binding(outcome.binding)
    return PlanResult(PlanStatus.SOLVER_FAILED, reason + (f"; {binding}" if binding else "") + suffix, horizon=horizon)


def point_times(knots: int, substeps: int) -> np.ndarray:
    """The time of each constrained point in knot intervals: knots 1..N, then the inner
    substeps of each interval (the order of ``constrained_points``)."""
    inner = (np.arange(knots)[:, None] + np.arange(1, substeps)[None, :] / substeps).ravel()
    return np.concatenate([np.arange(1, knots + 1, dtype=float), inner])


def _near_points(
    scenario: Scenario, points: np.ndarray, times: np.ndarray, reach: float, window: float
) -> dict[int, np.ndarray]:
    """For each obstacle, the indices of ``points`` (count, 2) it is imposed at: those whose time
    lies within ``window`` knot intervals of a guess point within ``reach`` of it (the optimum's
    timing differs from the guess's, so a point slides along the route); every point for every
    circle when that makes at most CIRCLE_PAIRS rows (a circle costs a row per point and no
    variable, and a plan may swing far from its guess)."""
    shapes = shapely.points(points)
    circles = [i for i, obstacle in enumerate(scenario.obstacles) if isinstance(obstacle, Circle)]
    every_circle = len(circles) * len(points) <= CIRCLE_PAIRS
    pairs = {}
    for i, obstacle in enumerate(scenario.obstacles):
        if every_circle and isinstance(obstacle, Circle):
            pairs[i] = np.arange(len(points))
            continue
        near_times = np.sort(times[shapely.distance(obstacle.geometry(), shapes) <= reach])
        if not len(near_times):
            continue
        # distance in time from each point to the nearest near one
        where = (
            np.clip(np.searchsorted(near_times, times), 1, len(near_times))
            if len(near_times) > 1
            else np.ones(len(times), dtype=int)
        )
        before = near_times[np.maximum(where - 1, 0)]
        after = near_times[np.minimum(where, len(near_times) - 1)]
        gap = np.minimum(np.abs(times - before), np.abs(times - after))
        pairs[i] = np.flatnonzero(gap <= window)
    return pairs


def _dense_check(context: _Context, nlp: PlanNLP, w: np.ndarray) -> dict[str, Any]:
    """The nominal between its knots against every obstacle and the workspace edge."""
    clock = time.perf_counter()
    system, scenario = context.system, context.scenario
    X, U, final_time = nlp.unpack(w)
    dense = dense_states(system, X, U, final_time, DENSE_FACTOR * nlp.substeps)
    mismatch = float(
        np.max(knot_mismatch(system, X, U, final_time, DENSE_FACTOR * nlp.substeps)[:, list(context.adapter.position)])
    )
    positions = dense[:, list(context.adapter.position)]
    points = shapely.points(positions)
    inflation = context.inflation
    clearance: float | None = None  # no obstacle: no clearance to report (JSON has no inf)
    missing = []
    if context.obstacle_tree is not None:
        # the nearest obstacle of each point through the R-tree: the cost follows the points, not
        # points times obstacles
        _, distances = context.obstacle_tree.query_nearest(points, return_distance=True, all_matches=False)
        clearance = float(np.min(distances))
        if nlp.corridors is None:
            close = context.obstacle_tree.query(points, predicate="dwithin", distance=inflation - 1e-4)[1]
            for index in np.unique(close):
                if len(nlp.obstacle_points.get(int(index), ())) < nlp.point_count:
                    missing.append(int(index))  # an obstacle imposed at only some points (or none) is too close
    workspace = scenario.workspace.geometry().buffer(-inflation + 1e-6, join_style="mitre")
    inside = bool(np.all(shapely.contains_xy(workspace, positions[:, 0], positions[:, 1])))
    context.timings["check"] += time.perf_counter() - clock
    clear = clearance is None or clearance >= inflation - 1e-4
    ok = inside and clear and mismatch <= KNOT_MISMATCH
    if ok:
        return {"ok": True, "clearance": clearance, "mismatch": mismatch}
    if mismatch > KNOT_MISMATCH:
        return {
            "ok": False,
            "missing": [],
            "mismatch": mismatch,
            "status": "integration",
            "reason": f"the knots' RK4 lands {mismatch:.3g} m from the finely integrated flight "
            f"(more than {KNOT_MISMATCH:g} m) even with {nlp.substeps} substeps",
        }
    if not inside:
        return {
            "ok": False,
            "missing": [],
            "shortfall": 0.02,
            "status": "collision_between_knots",
            "mismatch": mismatch,
            "reason": "the nominal path leaves the workspace between knots",
        }
    return {
        "ok": False,
        "missing": missing,
        "shortfall": inflation - (clearance or 0.0),
        "status": "collision_between_knots",
        "mismatch": mismatch,
        "reason": f"the nominal path comes within {clearance:.3g} m of an obstacle between knots "
        f"(needs {inflation:.3g})",
    }


__all__ = ["PlanResult", "PlanningTubes", "dense_states", "plan_trajectory", "smoothness", "tightened_bounds"]

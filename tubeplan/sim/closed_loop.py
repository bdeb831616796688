"""Batched closed-loop simulation with fixed-step RK4.

The actual state x follows xdot = f(x) + B(x) u + Bw(x) w with u = controller(x, x*, u*)
and w = disturbance(t, x).  The nominal (x*, u*) is either a nominal input signal u*(t)
whose state x* is integrated alongside with the same RK4 steps (so x(0) = x*(0), w = 0
and u = u* at x = x* reproduce x* exactly), or a tabulated trajectory that is
interpolated at the stage times.  The controller and disturbance are evaluated at every
RK4 stage, i.e. the loop is simulated in continuous time.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass

import numpy as np

from tubeplan.systems.base import Box, ControlAffineSystem, OutputMap

Controller = Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray]
"""u(x (batch, n), x_ref (batch, n), u_ref (batch, m)) -> (batch, m)."""
Disturbance = Callable[[float, np.ndarray], np.ndarray]
"""w(t, x (batch, n)) -> (batch, p)."""


def rk4_step(rhs: Callable[[float, np.ndarray], np.ndarray], t: float, y: np.ndarray, dt: float) -> np.ndarray:
    """One classical Runge-Kutta step of y' = rhs(t, y); any array shape."""
    k1 = rhs(t, y)
    k2 = rhs(t + dt / 2, y + dt / 2 * k1)
    k3 = rhs(t + dt / 2, y + dt / 2 * k2)
    k4 = rhs(t + dt, y + dt * k3)
    return y + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


def rk4_amplification(z: np.ndarray) -> np.ndarray:
    """|R(z)| of RK4's stability polynomial R(z) = 1 + z + z^2/2 + z^3/6 + z^4/24 at z = lambda dt:
    one step multiplies the mode exp(lambda t) by R(lambda dt)."""
    z = np.asarray(z, dtype=complex)
    return np.abs(1 + z + z**2 / 2 + z**3 / 6 + z**4 / 24)


def closed_loop_jacobian(
    system: ControlAffineSystem, controller: Controller, x_ref: np.ndarray, u_ref: np.ndarray, step: float = 1e-6
) -> np.ndarray:
    """(n, n): d/dx of f(x) + B(x) u(x, x_ref, u_ref) at x = x_ref, by central differences of the
    numpy dynamics and controller; x_ref (n,), u_ref (m,)."""
    x_ref, u_ref = np.asarray(x_ref, dtype=float), np.asarray(u_ref, dtype=float)

    def rate(x: np.ndarray) -> np.ndarray:
        u = np.asarray(controller(x[None], x_ref[None], u_ref[None]), dtype=float).reshape(1, -1)
        return system.xdot(x[None], u)[0]

    columns = [(rate(x_ref + step * e) - rate(x_ref - step * e)) / (2 * step) for e in np.eye(system.n)]
    return np.stack(columns, axis=1)


def check_rk4_step(
    system: ControlAffineSystem, controller: Controller, x_ref: np.ndarray, u_ref: np.ndarray, dt: float
) -> None:
    """Raise ``ValueError`` when RK4 at ``dt`` would amplify a decaying mode of the closed loop
    linearised at (x_ref, u_ref): its runs would then diverge from the integrator, not from the
    physics or the disturbance (on the rope a linear-start gain puts a mode at 200 1/s, which the
    attack's default 0.02 s step turned into tube exits). A necessary check only: the loop is
    linearised at one state."""
    eigenvalues = np.linalg.eigvals(closed_loop_jacobian(system, controller, x_ref, u_ref))
    decaying = eigenvalues[eigenvalues.real < 0]
    if decaying.size == 0 or np.all(rk4_amplification(decaying * dt) <= 1.0 + 1e-12):
        return

    def amplifies(step: float) -> bool:
        return bool(np.any(rk4_amplification(decaying * step) > 1.0 + 1e-12))

    stable, unstable = dt, dt
    while amplifies(stable):
        unstable, stable = stable, 0.5 * stable
    for _ in range(50):  # the largest stable step, bisected along the rays lambda dt
        middle = 0.5 * (stable + unstable)
        stable, unstable = (stable, middle) if amplifies(middle) else (middle, unstable)
    unit = 10.0 ** (math.floor(math.log10(stable)) - 1)
    stable = math.floor(stable / unit) * unit  # two digits, rounded down so that it stays stable
    fastest = float(np.abs(decaying).max())
    raise ValueError(
        f"dt {dt:g} is too large for this closed loop: linearised at the nominal's start it has a mode "
        f"of |lambda| = {fastest:.3g} 1/s that decays, and RK4 at dt {dt:g} amplifies it; use dt {stable:.2g} "
        "or smaller"
    )


def time_grid(horizon: float, dt: float) -> np.ndarray:
    """0, dt, ..., horizon; ``horizon`` must be a whole number of steps (to 1e-9)."""
    if not (np.isfinite(horizon) and np.isfinite(dt)) or horizon <= 0 or dt <= 0:
        raise ValueError(f"horizon and dt must be positive and finite, got {horizon} and {dt}")
    steps = round(horizon / dt)
    if steps < 1 or abs(steps * dt - horizon) > 1e-9 * max(1.0, horizon):
        raise ValueError(f"horizon {horizon} is not a whole number of steps of {dt}")
    return np.arange(steps + 1) * dt


# ---- nominal trajectories ------------------------------------------------------------------
@dataclass(frozen=True)
class NominalInput:
    """A nominal input signal u*(t) from x*(0); x* is integrated with the simulation.

    x0: (n,) or (batch, n); input_signal(t) -> (m,) or (batch, m).  With ``hold`` the signal
    is sampled at the start of each simulation step and held over its RK4 stages (a
    zero-order hold, for inputs tabulated on the simulation grid).
    """

    x0: np.ndarray
    input_signal: Callable[[float], np.ndarray]
    hold: bool = False


@dataclass(frozen=True)
class TabulatedNominal:
    """A nominal trajectory on knots: t (K,), x (K, n) or (batch, K, n), u (K, m) or (batch, K, m).

    x* is a cubic Hermite interpolant whose knot slopes are the dynamics, f(x*) + B(x*) u*,
    and u* is piecewise linear, or with ``hold_input`` constant at u_k on [t_k, t_k+1) (then
    the slope at the right end of an interval uses u_k too); outside [t0, tK] both are held
    at the end values.
    """

    t: np.ndarray
    x: np.ndarray
    u: np.ndarray
    hold_input: bool = False


def piecewise_constant_signal(t_knots: np.ndarray, u_knots: np.ndarray) -> Callable[[float], np.ndarray]:
    """u(t) = u_knots[k] on [t_k, t_{k+1}); held at the last value after the end.

    t_knots (K+1,), u_knots (K, m) or (batch, K, m).
    """
    t_knots = np.asarray(t_knots, dtype=float)
    u_knots = np.asarray(u_knots, dtype=float)

    def signal(t: float) -> np.ndarray:
        index = int(np.clip(np.searchsorted(t_knots, t, side="right") - 1, 0, u_knots.shape[-2] - 1))
        return u_knots[..., index, :]

    return signal


# ---- results ---------------------------------------------------------------------------------
@dataclass(frozen=True)
class SimulationResult:
    """Trajectories on the time grid: t (T+1,), x, x_ref (batch, T+1, n), u, u_ref (batch, T+1, m),
    w (batch, T+1, p)."""

    t: np.ndarray
    x: np.ndarray
    u: np.ndarray
    w: np.ndarray
    x_ref: np.ndarray
    u_ref: np.ndarray

    @property
    def runs(self) -> int:
        return self.x.shape[0]

    def deviation(self, output: OutputMap) -> np.ndarray:
        """||z(t) - z*(t)|| for z = C x + D u, shape (batch, T+1)."""
        error = output.evaluate(self.x - self.x_ref, self.u - self.u_ref)
        return np.linalg.norm(error, axis=-1)

    def max_deviation(self, output: OutputMap) -> np.ndarray:
        """Largest deviation of the output over time, shape (batch,)."""
        return self.deviation(output).max(axis=1)

    def tracking_error(self, output: OutputMap) -> np.ndarray:
        """The paper's total tracking error: (1/T) * integral of ||z - z*|| dt (trapezoid), (batch,)."""
        deviation = self.deviation(output)
        return np.trapezoid(deviation, self.t, axis=1) / (self.t[-1] - self.t[0])

    def inside_tubes(self, system: ControlAffineSystem, radii: Mapping[str, float]) -> dict[str, np.ndarray]:
        """Per named output (e.g. ``{"position": 0.5}``), whether each run kept ||z - z*|| <= radius
        at all grid times, (batch,) bool."""
        return {name: self.max_deviation(system.output(name)) <= radius for name, radius in radii.items()}

    def inside_box(self, box: Box, states: tuple[int, ...] | None = None) -> np.ndarray:
        """Whether each run's state stayed in ``box`` (on ``states`` only, if given), (batch,) bool."""
        indices = list(range(self.x.shape[-1])) if states is None else list(states)
        low, high = box.low[indices], box.high[indices]
        values = self.x[..., indices]
        return np.all((values >= low) & (values <= high), axis=(1, 2))

    def inputs_inside(self, box: Box) -> np.ndarray:
        """Whether each run's input stayed in ``box`` at all grid times, (batch,) bool."""
        return np.all(box.contains(self.u), axis=1)


# ---- simulation ------------------------------------------------------------------------------
def _as_batch(array: np.ndarray, runs: int, size: int, what: str) -> np.ndarray:
    array = np.asarray(array, dtype=float)
    if array.shape == (size,):
        return np.broadcast_to(array, (runs, size)).copy()
    if array.shape == (runs, size):
        return array
    raise ValueError(f"{what} must have shape ({size},) or ({runs}, {size}), got {array.shape}")


class _HermiteNominal:
    def __init__(self, system: ControlAffineSystem, nominal: TabulatedNominal, runs: int) -> None:
        t = np.asarray(nominal.t, dtype=float)
        if t.ndim != 1 or t.size < 2 or np.any(np.diff(t) <= 0):
            raise ValueError("tabulated nominal times must be strictly increasing, at least two knots")
        x = np.asarray(nominal.x, dtype=float)
        u = np.asarray(nominal.u, dtype=float)
        x = np.broadcast_to(x, (runs, t.size, system.n)) if x.ndim == 2 else x
        u = np.broadcast_to(u, (runs, t.size, system.m)) if u.ndim == 2 else u
        if x.shape != (runs, t.size, system.n) or u.shape != (runs, t.size, system.m):
            raise ValueError(
                f"tabulated nominal x must be ({t.size}, {system.n}) and u ({t.size}, {system.m}) "
                f"(or with a leading batch of {runs}), got {x.shape} and {u.shape}"
            )
        self.t, self.x, self.u, self.hold = t, x, u, nominal.hold_input
        flat_x = x.reshape(-1, system.n)
        self.slope = system.xdot(flat_x, u.reshape(-1, system.m)).reshape(x.shape)
        # With a held input, the slope at the right end of interval k uses u_k.
        previous_u = np.concatenate([u[:, :1], u[:, :-1]], axis=1)
        self.slope_left = system.xdot(flat_x, previous_u.reshape(-1, system.m)).reshape(x.shape)

    def __call__(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        t = float(np.clip(t, self.t[0], self.t[-1]))
        k = int(np.clip(np.searchsorted(self.t, t, side="right") - 1, 0, self.t.size - 2))
        h = self.t[k + 1] - self.t[k]
        s = (t - self.t[k]) / h
        h00, h10 = 2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s
        h01, h11 = -2 * s**3 + 3 * s**2, s**3 - s**2
        right_slope = self.slope_left[:, k + 1] if self.hold else self.slope[:, k + 1]
        x = h00 * self.x[:, k] + h10 * h * self.slope[:, k] + h01 * self.x[:, k + 1] + h11 * h * right_slope
        u = self.u[:, k] if self.hold else (1 - s) * self.u[:, k] + s * self.u[:, k + 1]
        return x, u


def simulate(
    system: ControlAffineSystem,
    controller: Controller,
    nominal: NominalInput | TabulatedNominal,
    disturbance: Disturbance,
    horizon: float,
    dt: float = 0.01,
    x0: np.ndarray | None = None,
    runs: int | None = None,
    control_hold: bool | None = None,
    plant: ControlAffineSystem | None = None,
) -> SimulationResult:
    """Simulate ``runs`` closed loops over [0, horizon] with RK4 steps of ``dt``.

    ``plant``: the system the actual state flies on (default ``system``), with the same states and
    inputs; the nominal is integrated on ``system`` and the disturbance has ``plant.p`` components
    (a learned model's nominal, flown on the true system it was fitted to).

    x0 (n,) or (runs, n) is the actual initial state; it defaults to x*(0).  ``runs`` is
    taken from the batch of x0 or of the nominal when not given.  With ``control_hold`` the
    controller runs once per step and its output is held over the step (a digital controller
    at rate 1 / dt); the default is the controller's own ``sample_and_hold`` attribute (False
    when absent: the controller is evaluated at every RK4 stage).
    """
    if control_hold is None:
        control_hold = bool(getattr(controller, "sample_and_hold", False))
    t_grid = time_grid(horizon, dt)
    if runs is None:
        candidates = [np.shape(x0)[0] if x0 is not None and np.ndim(x0) == 2 else None]
        if isinstance(nominal, NominalInput) and np.ndim(nominal.x0) == 2:
            candidates.append(np.shape(nominal.x0)[0])
        if isinstance(nominal, TabulatedNominal) and np.ndim(nominal.x) == 3:
            candidates.append(np.shape(nominal.x)[0])
        runs = next((c for c in candidates if c is not None), 1)
    plant = system if plant is None else plant
    if (plant.n, plant.m) != (system.n, system.m):
        raise ValueError(
            f"plant {plant.name} has {plant.n} states and {plant.m} inputs, the nominal's system "
            f"{system.name} {system.n} and {system.m}"
        )
    n, m, p = system.n, system.m, plant.p

    held_input: list[np.ndarray] = []  # the sample of the current step when ``hold`` is set
    if isinstance(nominal, NominalInput):
        x_ref0 = _as_batch(nominal.x0, runs, n, "nominal x0")

        def reference(t: float, x_ref: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            if nominal.hold:
                return x_ref, held_input[0]
            return x_ref, _as_batch(nominal.input_signal(t), runs, m, "nominal input")

        integrate_reference = True
    elif isinstance(nominal, TabulatedNominal):
        table = _HermiteNominal(system, nominal, runs)
        x_ref0 = table(0.0)[0]

        def reference(t: float, x_ref: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            return table(t)

        integrate_reference = False
    else:
        raise TypeError(f"nominal must be NominalInput or TabulatedNominal, got {type(nominal).__name__}")

    x_start = x_ref0.copy() if x0 is None else _as_batch(x0, runs, n, "x0")
    system._check_numpy(x_start, n, "initial state")

    held_control: list[np.ndarray] = []  # the controller's output of the current step (control_hold)

    def closed_loop(t: float, x_ref: np.ndarray, x: np.ndarray):
        x_ref_t, u_ref_t = reference(t, x_ref)
        if held_control:
            u = held_control[0]
        else:
            u = _as_batch(controller(x, x_ref_t, u_ref_t), runs, m, "controller output")
        w = _as_batch(disturbance(t, x), runs, p, "disturbance")
        return x_ref_t, u_ref_t, u, w

    def rhs(t: float, stacked: np.ndarray) -> np.ndarray:
        x_ref, x = stacked[0], stacked[1]
        x_ref_t, u_ref_t, u, w = closed_loop(t, x_ref, x)
        ref_rate = system.xdot(x_ref_t, u_ref_t) if integrate_reference else np.zeros_like(x_ref)
        return np.stack([ref_rate, plant.xdot(x, u, w)])

    steps = t_grid.size
    xs = np.empty((runs, steps, n))
    x_refs = np.empty((runs, steps, n))
    us = np.empty((runs, steps, m))
    u_refs = np.empty((runs, steps, m))
    ws = np.empty((runs, steps, p))
    state = np.stack([x_ref0, x_start])
    hold = isinstance(nominal, NominalInput) and nominal.hold
    for k, t in enumerate(t_grid):
        if hold and isinstance(nominal, NominalInput):  # hold implies a NominalInput; this narrows the type
            held_input[:] = [_as_batch(nominal.input_signal(t), runs, m, "nominal input")]
        held_control.clear()
        x_ref_t, u_ref_t, u, w = closed_loop(t, state[0], state[1])
        xs[:, k], x_refs[:, k], us[:, k], u_refs[:, k], ws[:, k] = state[1], x_ref_t, u, u_ref_t, w
        if control_hold:
            held_control.append(u)
        if k + 1 < steps:
            state = rk4_step(rhs, t, state, dt)
    return SimulationResult(t=t_grid, x=xs, u=us, w=ws, x_ref=x_refs, u_ref=u_refs)


# ---- simple controllers -----------------------------------------------------------------------
def feedforward_controller(x: np.ndarray, x_ref: np.ndarray, u_ref: np.ndarray) -> np.ndarray:
    """u = u*: open loop."""
    return np.array(u_ref, copy=True)


@dataclass(frozen=True)
class LinearFeedback:
    """u = u* + K (x - x*) with a constant gain K (m, n)."""

    gain: np.ndarray

    def __call__(self, x: np.ndarray, x_ref: np.ndarray, u_ref: np.ndarray) -> np.ndarray:
        return u_ref + (x - x_ref) @ np.asarray(self.gain).T

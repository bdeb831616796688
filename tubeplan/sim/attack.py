"""Worst-case disturbances in closed loop, measured against the certified tubes.

A certified model claims ||z(t) - z*(t)|| <= alpha * sigma for x(0) = x*(0) under every
disturbance with ||w(t)|| <= sigma.  The attack searches for the w that pushes the closed loop
furthest from the nominal, per named output z = C x + D u, so that the tube's slack (or its
failure) is measured rather than sampled:

1. gradient ascent through a differentiable batched RK4 rollout in torch (float64) of the
   controller, w piecewise constant on segments, projected onto the ball after every step,
   one ascent per output, several restarts;
2. the best iterates, their bang-bang roundings and a fixed family of candidates (constant
   pushes, sinusoids) are re-simulated with the production numpy simulator
   :func:`tubeplan.sim.closed_loop.simulate`, which also checks the torch rollout;
3. for controllers without a differentiable form (the RCCM-P geodesic controller), a
   derivative-free search: the same candidates, random bang-bang sequences, bang-bang
   roundings of an ascent on the first-order surrogate u* + K(x)(x - x*), then a greedy
   search flipping one segment at a time, within a budget of simulated runs.

The reported worst deviation is always the numpy simulator's.  Everything is deterministic
under ``seed``; only the measured seconds vary.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, TypedDict

import numpy as np
import torch

from tubeplan.sim.closed_loop import (
    Controller,
    NominalInput,
    TabulatedNominal,
    _HermiteNominal,
    check_rk4_step,
    simulate,
    time_grid,
)
from tubeplan.sim.reference import sample_references
from tubeplan.systems.base import ControlAffineSystem, OutputMap, SystemInputError
from tubeplan.systems.linear import hover_peaks

if TYPE_CHECKING:
    pass

TorchController = Callable[[torch.Tensor, torch.Tensor, torch.Tensor], torch.Tensor]
"""u(x (B, n), x_ref (B, n), u_ref (B, m)) -> (B, m), differentiable, float64."""

CANDIDATE_KINDS = ("gradient", "bang-bang", "constant", "sinusoid", "random", "surrogate", "flip")
"""gradient: an ascent's best iterate as it is; bang-bang: its rounding to ||w|| = sigma;
constant: +-sigma along an axis or a random direction; sinusoid: sigma d sin(2 pi t / T + phase);
random: a random bang-bang sequence; surrogate: the bang-bang rounding of an ascent on a
surrogate controller (RCCM-P's first-order form); flip: the greedy one-segment flip search."""

_STAGES = np.array([0.0, 0.5, 0.5, 1.0])  # RK4 stage times as fractions of dt
_SEGMENT_TOLERANCE = 1e-9  # a stage time this close (in segments) below a boundary is on it


# ---- the model's parts ---------------------------------------------------------------------
def hover_gain(target: AttackTarget) -> np.ndarray:
    """K (m, n) = du/dx of the target's torch controller at x = x* = the equilibrium, u* its
    input: the learned controller's differential gain there, or RCCM-P's K(x*)."""
    if target.torch_controller is None:
        raise ValueError("hover_gain: the target has no torch controller")
    system = target.system
    x_eq = torch.tensor(np.array(system.equilibrium_state, dtype=float), dtype=torch.float64)
    u_eq = torch.tensor(np.array(system.equilibrium_input(), dtype=float), dtype=torch.float64)
    law = target.torch_controller
    jacobian = torch.func.jacrev(lambda x: law(x[None], x_eq[None], u_eq[None])[0])(x_eq.clone())
    return jacobian.detach().numpy().astype(float)


def hover_bounds(target: AttackTarget, maps: Sequence[OutputMap]) -> dict[str, float | None]:
    """Per unit sigma, the smallest tube gain any metric can certify for each output of the
    target's controller (:func:`tubeplan.certify.certification.hover.hover_certificate_bounds`;
    None without a torch controller or where the hover loop is unstable)."""
    from tubeplan.certify.certification.hover import hover_certificate_bounds

    if target.torch_controller is None:
        return {output.name: None for output in maps}
    bounds = hover_certificate_bounds(
        target.system, hover_gain(target), {output.name: (output.C, output.D) for output in maps}
    )
    return {name: None if bound is None else bound.alpha for name, bound in bounds.items()}


def hover_linear_peaks(target: AttackTarget, maps: Sequence[OutputMap]) -> dict[str, float | None]:
    """Per unit sigma, the exact worst case of each output of the target's hover linearisation
    (None for every output where the target has no torch controller or the loop is unstable)."""
    if target.torch_controller is None:
        return {output.name: None for output in maps}
    gain = hover_gain(target)
    return hover_peaks(target.system, gain, {output.name: (output.C, output.D) for output in maps})


def _is_tracking_controller(module: Any) -> bool:
    from tubeplan.certify.learning.networks import TrackingController

    return isinstance(module, TrackingController)


@dataclass(frozen=True)
class AttackTarget:
    """What the attack needs of a model.

    ``numpy_controller()`` returns a fresh production controller (the geodesic controller keeps
    warm starts per batch row); ``torch_controller`` is a batched differentiable form, exact
    when ``differentiable`` (the learned networks) or a surrogate otherwise (RCCM-P's
    u* + K(x)(x - x*)); ``alphas`` maps output names to tube radii per unit sigma.
    """

    system: ControlAffineSystem
    sigma: float
    numpy_controller: Callable[[], Controller]
    torch_controller: TorchController | None = None
    differentiable: bool = True
    alphas: Mapping[str, float] = field(default_factory=dict)

    @classmethod
    def from_model(cls, model: Any) -> AttackTarget:
        """From a LearnedModel or an RCCMModel (``model.gain`` marks RCCM-P)."""
        alphas = {name: float(tube.alpha) for name, tube in model.tubes.items()}
        # Other modules are used as they are: the ascent asks autograd.grad for d/dw only, which
        # writes no .grad to the model's weights.
        from tubeplan.certify.models.values import fused_torch_controller

        controller = model.controller
        torch_law = fused_torch_controller(controller) if _is_tracking_controller(controller) else controller
        return cls(model.system, float(model.sigma), model.numpy_controller, torch_law, model.gain is None, alphas)


# ---- nominals on the simulation grid --------------------------------------------------------
@dataclass(frozen=True)
class AttackNominal:
    """N nominal trajectories with the reference the simulator feeds the controller.

    ``simulator`` is what :func:`simulate` gets (batch N).  t (T+1,); x_grid (N, T+1, n) and
    u_grid (N, T+1, m) on the grid; x_stage (N, T, 4, n) and u_stage (N, T, 4, m) at the RK4
    stages of each step, exactly as the simulator computes them.
    """

    label: str
    simulator: NominalInput | TabulatedNominal
    horizon: float
    dt: float
    t: np.ndarray
    x_grid: np.ndarray
    u_grid: np.ndarray
    x_stage: np.ndarray
    u_stage: np.ndarray

    @property
    def count(self) -> int:
        return self.x_grid.shape[0]

    @property
    def steps(self) -> int:
        return self.t.size - 1

    def rows(self, index: np.ndarray) -> NominalInput | TabulatedNominal:
        """The simulator's nominal for batch rows that pick nominals ``index`` (R,)."""
        index = np.asarray(index, dtype=int)
        nominal = self.simulator
        if isinstance(nominal, NominalInput):
            count, signal = self.count, nominal.input_signal
            x0 = np.broadcast_to(np.asarray(nominal.x0, dtype=float), (count, self.x_grid.shape[-1]))[index]

            def picked(t: float) -> np.ndarray:
                return np.broadcast_to(np.asarray(signal(t), dtype=float), (count, self.u_grid.shape[-1]))[index]

            return NominalInput(x0=x0.copy(), input_signal=picked, hold=nominal.hold)
        x, u = np.asarray(nominal.x, dtype=float), np.asarray(nominal.u, dtype=float)
        return TabulatedNominal(
            t=nominal.t,
            x=x[index] if x.ndim == 3 else x,
            u=u[index] if u.ndim == 3 else u,
            hold_input=nominal.hold_input,
        )


def nominal_from_simulator(
    system: ControlAffineSystem, nominal: NominalInput | TabulatedNominal, horizon: float, dt: float, label: str
) -> AttackNominal:
    """Tabulate what :func:`simulate` feeds the controller at each grid time and RK4 stage.

    A NominalInput's x* is integrated with the same RK4 steps (x*(0) batch N); a
    TabulatedNominal is interpolated by the simulator's own Hermite interpolant.
    """
    grid = time_grid(horizon, dt)
    steps, n, m = grid.size - 1, system.n, system.m
    if isinstance(nominal, NominalInput):
        x_ref = np.atleast_2d(np.asarray(nominal.x0, dtype=float))
        count = x_ref.shape[0]

        signal = nominal.input_signal

        def inputs(t: float) -> np.ndarray:
            return np.broadcast_to(np.asarray(signal(t), dtype=float), (count, m)).copy()

        x_stage = np.empty((count, steps, 4, n))
        u_stage = np.empty((count, steps, 4, m))
        for k in range(steps):
            t = grid[k]
            held = inputs(t) if nominal.hold else None
            stage_u = [held if held is not None else inputs(t + c * dt) for c in _STAGES]
            # the simulator's RK4 on x* alone (its rows of the stacked state do not see x)
            slopes: list[np.ndarray] = []
            stage_x: list[np.ndarray] = []
            for c, u in zip((0.0, 0.5, 0.5, 1.0), stage_u):
                y = x_ref if not slopes else x_ref + c * dt * slopes[-1]
                stage_x.append(y)
                slopes.append(system.xdot(y, u))
            x_stage[:, k] = np.stack(stage_x, axis=1)
            u_stage[:, k] = np.stack(stage_u, axis=1)
            # the same arithmetic as rk4_step, so x* matches the simulator's to the bit
            x_ref = x_ref + dt / 6 * (slopes[0] + 2 * slopes[1] + 2 * slopes[2] + slopes[3])
        x_last, u_last = x_ref, inputs(grid[-1])
    elif isinstance(nominal, TabulatedNominal):
        x_table = np.asarray(nominal.x)
        count = x_table.shape[0] if x_table.ndim == 3 else 1
        table = _HermiteNominal(system, nominal, count)
        x_stage = np.empty((count, steps, 4, n))
        u_stage = np.empty((count, steps, 4, m))
        for k in range(steps):
            for j, c in enumerate(_STAGES):
                x_stage[:, k, j], u_stage[:, k, j] = table(grid[k] + c * dt)
        x_last, u_last = table(grid[-1])
        if count == 1 and x_table.ndim == 2:
            nominal = TabulatedNominal(nominal.t, x_table[None], np.asarray(nominal.u)[None], nominal.hold_input)
    else:
        raise TypeError(f"nominal must be NominalInput or TabulatedNominal, got {type(nominal).__name__}")
    x_grid = np.concatenate([x_stage[:, :, 0], x_last[:, None]], axis=1)
    u_grid = np.concatenate([u_stage[:, :, 0], u_last[:, None]], axis=1)
    return AttackNominal(label, nominal, float(horizon), float(dt), grid, x_grid, u_grid, x_stage, u_stage)


def hover_nominal(system: ControlAffineSystem, horizon: float, dt: float) -> AttackNominal:
    """x* = the equilibrium state, u* = the equilibrium input (N = 1)."""
    x_eq, u_eq = np.asarray(system.equilibrium_state, dtype=float), system.equilibrium_input()
    return nominal_from_simulator(
        system, NominalInput(x0=x_eq[None].copy(), input_signal=lambda t: u_eq[None]), horizon, dt, "hover"
    )


def sines_nominal(
    system: ControlAffineSystem, horizon: float, dt: float, count: int = 4, seed: int = 0, amplitude: float = 0.1
) -> AttackNominal:
    """``count`` reference trajectories of :func:`tubeplan.sim.reference.sample_references`."""
    references = sample_references(system, count, horizon=horizon, dt=dt, amplitude=amplitude, seed=seed)
    return nominal_from_simulator(system, references, horizon, dt, "sines")


def plan_nominal(
    system: ControlAffineSystem, t: np.ndarray, x: np.ndarray, u: np.ndarray, dt: float = 0.01
) -> AttackNominal:
    """A plan's nominal (plan.json "nominal": t (K+1,), x (K+1, n), u (K, m) held on intervals),
    fed to the simulator as :func:`tubeplan.evaluate.plan_run.closed_loop_check` does: whole
    steps per interval (dt shrinks to fit), dense states restarting at each knot, held inputs."""
    from tubeplan.planning.trajectory import dense_states  # planning pulls CasADi models in

    t, x, u = (np.asarray(a, dtype=float) for a in (t, x, u))
    final_time = float(t[-1] - t[0])
    intervals = u.shape[0]
    per_interval = max(1, int(np.ceil(final_time / intervals / dt)))
    steps = intervals * per_interval
    step = final_time / steps
    dense = dense_states(system, x, u, final_time, per_interval)
    held = np.repeat(u, per_interval, axis=0)
    held = np.concatenate([held, held[-1:]])
    table = TabulatedNominal(t=np.linspace(0.0, final_time, steps + 1), x=dense, u=held, hold_input=True)
    # time_grid wants a whole number of steps: rebuild the horizon from them exactly
    return nominal_from_simulator(system, table, steps * step, step, "plan")


def make_nominal(
    system: ControlAffineSystem, nominal: Any, horizon: float, dt: float, seed: int = 0, references: int = 4
) -> AttackNominal:
    """``"hover"``, ``"sines"``, an :class:`AttackNominal`, a TabulatedNominal, a NominalInput or a
    plan.json "nominal" mapping (t, x, u) -> :class:`AttackNominal`."""
    if isinstance(nominal, AttackNominal):
        return nominal
    if nominal == "hover":
        return hover_nominal(system, horizon, dt)
    if nominal == "sines":
        return sines_nominal(system, horizon, dt, references, seed)
    if isinstance(nominal, TabulatedNominal):
        return nominal_from_simulator(system, nominal, horizon, dt, "tabulated")
    if isinstance(nominal, NominalInput):
        return nominal_from_simulator(system, nominal, horizon, dt, "input")
    if isinstance(nominal, Mapping) and {"t", "x", "u"} <= set(nominal):
        return plan_nominal(system, nominal["t"], nominal["x"], nominal["u"], dt)
    raise ValueError(f"unknown nominal {nominal!r}: use 'hover', 'sines', a TabulatedNominal or a plan nominal")


# ---- disturbances ---------------------------------------------------------------------------
def segment_count(horizon: float, segment: float) -> int:
    """Segments of ``segment`` seconds covering [0, horizon] (the last may be partial)."""
    if not (np.isfinite(segment) and segment > 0):
        raise ValueError(f"segment must be positive and finite, got {segment}")
    return max(1, math.ceil(horizon / segment - _SEGMENT_TOLERANCE))


def segment_index(t: np.ndarray | float, segment: float, segments: int) -> np.ndarray:
    """The segment that time(s) t fall in; t on a boundary (to 1e-9 segments) is in the later one."""
    return np.clip(np.floor(np.asarray(t, dtype=float) / segment + _SEGMENT_TOLERANCE), 0, segments - 1).astype(int)


def clip_to_ball(w: np.ndarray, sigma: float) -> np.ndarray:
    """Scale rows with ||w|| > sigma back onto the ball, (..., p) -> (..., p)."""
    norms = np.linalg.norm(w, axis=-1, keepdims=True)
    # 4 ulps inside: the rescaled norm, recomputed, must not round back above sigma
    shrink = sigma / np.maximum(norms, np.finfo(float).tiny) * (1 - 4 * np.finfo(float).eps)
    return w * np.where(norms > sigma, shrink, 1.0)


def project_to_ball(v: torch.Tensor, radius: float = 1.0) -> torch.Tensor:
    """Euclidean projection of each last-axis vector onto ||v|| <= radius, (..., p) -> (..., p)."""
    norms = torch.linalg.vector_norm(v, dim=-1, keepdim=True)
    return v * torch.clamp(radius / torch.clamp(norms, min=torch.finfo(v.dtype).tiny), max=1.0)


def bang_bang(v: np.ndarray, sigma: float) -> np.ndarray:
    """sigma v / ||v|| per segment (the sign for p = 1; +sigma e_0 where v = 0), (..., p)."""
    norms = np.linalg.norm(v, axis=-1, keepdims=True)
    first = np.zeros(v.shape[-1])
    first[0] = 1.0
    direction = np.where(norms > 0, v / np.maximum(norms, np.finfo(float).tiny), first)
    return clip_to_ball(sigma * direction, sigma)


@dataclass
class CandidateDisturbance:
    """w(t, x) for a batch of rows: piecewise constant ``values`` (R, S, p) on segments of
    ``segment`` s, except rows with ``sine_period`` > 0, which are sigma d sin(2 pi t / T + phase)
    with d = ``sine_direction`` (R, p) a unit vector.  Every value obeys ||w|| <= sigma."""

    values: np.ndarray
    segment: float
    sigma: float
    sine_direction: np.ndarray | None = None
    sine_period: np.ndarray | None = None
    sine_phase: np.ndarray | None = None

    def __call__(self, t: float, x: np.ndarray) -> np.ndarray:
        w = self.values[:, int(segment_index(t, self.segment, self.values.shape[1]))]
        if self.sine_period is not None:
            if self.sine_direction is None or self.sine_phase is None:
                raise ValueError("CandidateDisturbance: sine_period needs sine_direction and sine_phase")
            sine = self.sine_period > 0
            wave = np.sin(2 * np.pi * t / np.where(sine, self.sine_period, 1.0) + self.sine_phase)
            w = np.where(sine[:, None], self.sigma * wave[:, None] * self.sine_direction, w)
        return clip_to_ball(w, self.sigma)


# ---- the differentiable rollout -------------------------------------------------------------
def _torch_dynamics(system: ControlAffineSystem) -> Callable[[torch.Tensor, torch.Tensor, torch.Tensor], torch.Tensor]:
    """xdot(x, u, w) in torch; a constant B(x) is evaluated once (a third of the cost per call)."""
    if not system.input_matrix_is_constant:
        return system.xdot
    input_matrix_t = torch.as_tensor(system.B(np.asarray(system.equilibrium_state, dtype=float))).T.contiguous()

    def xdot(x: torch.Tensor, u: torch.Tensor, w: torch.Tensor) -> torch.Tensor:
        return system.f(x) + u @ input_matrix_t + (system.Bw(x) * w.unsqueeze(-2)).sum(-1)

    return xdot


def torch_rollout(
    system: ControlAffineSystem,
    controller: TorchController,
    x_stage: torch.Tensor,
    u_stage: torch.Tensor,
    x_last: torch.Tensor,
    u_last: torch.Tensor,
    w_stage: torch.Tensor,
    dt: float,
    hold: bool = False,
) -> tuple[torch.Tensor, torch.Tensor]:
    """The simulator's RK4 closed loop in torch, from x(0) = x*(0).

    x_stage (B, T, 4, n), u_stage (B, T, 4, m): the reference at each step's RK4 stages;
    x_last (B, n), u_last (B, m): at the final grid time; w_stage (B, T, 4, p): the disturbance
    at each stage.  With ``hold`` the control of each step's start is held over its stages
    (a sample-and-hold controller).  Returns x (B, T+1, n) and u (B, T+1, m) on the grid.
    """
    xdot = _torch_dynamics(system)
    x = x_stage[:, 0, 0]
    xs, us = [x], []
    for k in range(x_stage.shape[1]):
        xr, ur, w = x_stage[:, k], u_stage[:, k], w_stage[:, k]
        u1 = controller(x, xr[:, 0], ur[:, 0])
        us.append(u1)
        k1 = xdot(x, u1, w[:, 0])
        y = x + dt / 2 * k1
        k2 = xdot(y, u1 if hold else controller(y, xr[:, 1], ur[:, 1]), w[:, 1])
        y = x + dt / 2 * k2
        k3 = xdot(y, u1 if hold else controller(y, xr[:, 2], ur[:, 2]), w[:, 2])
        y = x + dt * k3
        k4 = xdot(y, u1 if hold else controller(y, xr[:, 3], ur[:, 3]), w[:, 3])
        x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        xs.append(x)
    us.append(controller(x, x_last, u_last))
    return torch.stack(xs, dim=1), torch.stack(us, dim=1)


def _torch_deviations(
    x: torch.Tensor, u: torch.Tensor, x_ref: torch.Tensor, u_ref: torch.Tensor, outputs: Sequence[OutputMap]
) -> torch.Tensor:
    """max over time of ||C (x - x*) + D (u - u*)|| per row and output, (B, len(outputs))."""
    ex, eu = x - x_ref, u - u_ref
    columns = []
    for output in outputs:
        z = ex @ torch.as_tensor(output.C, dtype=x.dtype).T + eu @ torch.as_tensor(output.D, dtype=x.dtype).T
        # sqrt(sum + tiny): the error is exactly 0 at t = 0, where the norm's gradient is NaN
        columns.append(torch.sqrt((z * z).sum(-1) + 1e-300).max(dim=1).values)
    return torch.stack(columns, dim=1)


@dataclass
class _Rollout:
    """The torch side of one attack: the reference per row and the stage -> segment map."""

    system: ControlAffineSystem
    controller: TorchController
    nominal: AttackNominal
    rows: np.ndarray  # (B,) nominal index per row
    segments: int
    segment: float
    sigma: float
    hold: bool

    def __post_init__(self) -> None:
        nom, idx = self.nominal, self.rows
        as_tensor = lambda a: torch.as_tensor(np.ascontiguousarray(a), dtype=torch.float64)  # noqa: E731
        self.x_stage, self.u_stage = as_tensor(nom.x_stage[idx]), as_tensor(nom.u_stage[idx])
        self.x_grid, self.u_grid = as_tensor(nom.x_grid[idx]), as_tensor(nom.u_grid[idx])
        # the segment each RK4 stage sees: the numpy disturbance's rule on the same float times
        stage_times = nom.t[:-1, None] + _STAGES[None] * nom.dt
        self.stage_segment = torch.as_tensor(segment_index(stage_times, self.segment, self.segments))

    def run(self, v: torch.Tensor, outputs: Sequence[OutputMap]) -> torch.Tensor:
        """v (B, S, p) in the unit ball -> max deviations (B, len(outputs)) with w = sigma v."""
        w_stage = (self.sigma * v)[:, self.stage_segment]
        x, u = torch_rollout(
            self.system,
            self.controller,
            self.x_stage,
            self.u_stage,
            self.x_grid[:, -1],
            self.u_grid[:, -1],
            w_stage,
            self.nominal.dt,
            self.hold,
        )
        return _torch_deviations(x, u, self.x_grid, self.u_grid, outputs)


def _ascend(
    rollout: _Rollout,
    outputs: Sequence[OutputMap],
    target_output: np.ndarray,
    v0: np.ndarray,
    iters: int,
    lr: float,
    lr_final: float,
    optimizer: str,
) -> tuple[np.ndarray, np.ndarray]:
    """Projected ascent of each row's own output (``target_output`` (B,)) from v0 (B, S, p).

    Returns the best iterate per row (B, S, p) and its torch deviation (B,).
    """
    v = torch.as_tensor(v0, dtype=torch.float64).clone()
    pick = torch.as_tensor(target_output)[:, None]
    best_v, best = v.clone(), torch.full((v.shape[0],), -np.inf, dtype=torch.float64)
    first, second = torch.zeros_like(v), torch.zeros_like(v)
    beta1, beta2 = 0.9, 0.999
    for i in range(iters):
        v.requires_grad_(True)
        value = torch.gather(rollout.run(v, outputs), 1, pick)[:, 0]
        (gradient,) = torch.autograd.grad(value.sum(), v)
        v = v.detach()
        value = value.detach()
        better = value > best
        best = torch.where(better, value, best)
        best_v[better] = v[better]
        if i == iters - 1:
            break  # the last update would go unevaluated
        # geometric decay from lr to lr_final: large moves first, then settle on the boundary
        step = lr * (lr_final / lr) ** (i / max(1, iters - 2))
        if optimizer == "adam":
            first = beta1 * first + (1 - beta1) * gradient
            second = beta2 * second + (1 - beta2) * gradient * gradient
            direction = (first / (1 - beta1 ** (i + 1))) / (torch.sqrt(second / (1 - beta2 ** (i + 1))) + 1e-12)
        elif optimizer == "sign":
            norms = torch.linalg.vector_norm(gradient, dim=-1, keepdim=True)
            direction = gradient / torch.clamp(norms, min=1e-300)  # the sign for p = 1
        else:
            raise ValueError(f"unknown optimizer {optimizer!r}; known: adam, sign")
        v = project_to_ball(v + step * direction)
    return best_v.numpy(), best.numpy()


# ---- results ---------------------------------------------------------------------------------
def _finite_or_none(value: float) -> float | None:
    """JSON has no infinity: an unbounded deviation is written as null."""
    return float(value) if math.isfinite(value) else None


def _inf_if_none(value: float | None) -> float:
    return math.inf if value is None else float(value)


def _array_or_none(value: Any) -> np.ndarray | None:
    return None if value is None else np.asarray(value, dtype=float)


@dataclass(frozen=True)
class WorstCase:
    """The worst disturbance found for one output, from the numpy re-simulation.

    deviation: max over time of ||z - z*||; time: when it peaks; kind (one of CANDIDATE_KINDS)
    and detail: which candidate gave it; nominal_index: which nominal row; torch_deviation: the
    torch rollout's value for the same w (gradient and bang-bang candidates, else None);
    tube_radius: alpha * sigma (None without a tube); tightness: tube_radius / deviation (> 1:
    slack, < 1: the tube is exceeded; None without a tube or at zero deviation); exceeded:
    deviation > tube_radius; by_kind: the worst deviation per candidate kind; values (S, p): the
    segment values of w, or None for a sinusoid, whose ``sinusoid`` holds direction, period and
    phase.
    """

    output: str
    deviation: float
    time: float
    kind: str
    detail: str
    nominal_index: int
    torch_deviation: float | None
    tube_radius: float | None
    tightness: float | None
    exceeded: bool | None
    by_kind: Mapping[str, float]
    values: np.ndarray | None
    sinusoid: Mapping[str, Any] | None = None
    diverged: bool = False
    """The closed loop under this w became unbounded (a non-finite state or input): deviation is
    infinite, ``time`` the longest horizon over which it stayed finite."""
    left_domain_at: float | None = None
    """For a diverged case: when the state first left X before it diverged (None: it diverged
    inside X, which no certificate allows; the certificate speaks only of states inside X)."""
    linear_peak: float | None = None
    """The exact worst case, at the attack's sigma, of the controller's own hover linearisation
    (the L1 norm of its impulse response from w, :func:`tubeplan.systems.linear.hover_peaks`):
    what the controller allows near hover, beside what the certificate claims (tube_radius) and
    what the attack found (deviation). None for an output of more than three rows."""
    hover_bound: float | None = None
    """The smallest tube, at the attack's sigma, that any metric can certify for this controller
    and output (the conditions at hover alone, :mod:`tubeplan.certify.certification.hover`): a
    certified tube above it is the rest of the domain, a worst case below it the ellipsoid argument."""

    def to_data(self) -> dict[str, Any]:
        return {
            "output": self.output,
            "deviation": _finite_or_none(self.deviation),  # null: unbounded (diverged)
            "time": self.time,
            "kind": self.kind,
            "detail": self.detail,
            "nominal_index": self.nominal_index,
            "torch_deviation": self.torch_deviation,
            "tube_radius": self.tube_radius,
            "tightness": self.tightness,
            "exceeded": self.exceeded,
            "by_kind": {kind: _finite_or_none(value) for kind, value in self.by_kind.items()},
            "values": None if self.values is None else self.values.tolist(),
            "sinusoid": None if self.sinusoid is None else dict(self.sinusoid),
            "diverged": self.diverged,
            "left_domain_at": self.left_domain_at,
            "linear_peak": self.linear_peak,
            "hover_bound": self.hover_bound,
        }

    @classmethod
    def from_data(cls, data: Mapping[str, Any]) -> WorstCase:
        return cls(
            data["output"],
            _inf_if_none(data["deviation"]),
            float(data["time"]),
            data["kind"],
            data["detail"],
            int(data["nominal_index"]),
            data.get("torch_deviation"),
            data.get("tube_radius"),
            data.get("tightness"),
            data.get("exceeded"),
            {kind: _inf_if_none(value) for kind, value in data.get("by_kind", {}).items()},
            _array_or_none(data.get("values")),
            data.get("sinusoid"),
            bool(data.get("diverged", False)),
            data.get("left_domain_at"),
            data.get("linear_peak"),
            data.get("hover_bound"),
        )


@dataclass(frozen=True)
class AttackSettings:
    """The settings an attack ran with (after defaults were filled in)."""

    method: str  # "gradient" or "search"
    nominal: str
    nominals: int
    outputs: tuple[str, ...]
    horizon: float
    dt: float
    segment: float
    segments: int
    sigma: float
    seed: int
    restarts: int
    iters: int
    lr: float
    lr_final: float
    optimizer: str
    periods: tuple[float, ...]
    phases: tuple[float, ...]
    random_directions: int
    random_sequences: int
    budget: int | None

    def to_data(self) -> dict[str, Any]:
        data = dict(self.__dict__)
        data.update(outputs=list(self.outputs), periods=list(self.periods), phases=list(self.phases))
        return data

    @classmethod
    def from_data(cls, data: Mapping[str, Any]) -> AttackSettings:
        data = dict(data)
        data.update(outputs=tuple(data["outputs"]), periods=tuple(data["periods"]), phases=tuple(data["phases"]))
        return cls(**data)


@dataclass(frozen=True)
class AttackResult:
    """Worst cases per output with the settings, the work done and its cost.

    counts: torch_iterations (ascent steps), torch_rollouts (rows x forward passes), simulations
    (numpy simulate calls), simulated_runs (numpy rows) and candidates per kind; seconds:
    torch, numpy and total; torch_numpy_gap: the largest |torch - numpy| deviation over the
    re-simulated gradient and bang-bang rows (a check of the torch rollout, None when none ran).
    """

    system: str
    settings: AttackSettings
    worst: Mapping[str, WorstCase]
    counts: Mapping[str, Any]
    seconds: Mapping[str, float]
    torch_numpy_gap: float | None

    def to_data(self) -> dict[str, Any]:
        return {
            "system": self.system,
            "settings": self.settings.to_data(),
            "worst": {name: case.to_data() for name, case in self.worst.items()},
            "counts": {k: (dict(v) if isinstance(v, Mapping) else v) for k, v in self.counts.items()},
            "seconds": dict(self.seconds),
            "torch_numpy_gap": self.torch_numpy_gap,
        }

    def to_json(self, indent: int | None = 2) -> str:
        """Strict JSON: an unbounded (diverged) deviation is null."""
        return json.dumps(self.to_data(), indent=indent, allow_nan=False)

    @classmethod
    def from_json(cls, text: str | bytes) -> AttackResult:
        return cls.from_data(json.loads(text))

    @classmethod
    def from_data(cls, data: Mapping[str, Any]) -> AttackResult:
        return cls(
            data["system"],
            AttackSettings.from_data(data["settings"]),
            {name: WorstCase.from_data(case) for name, case in data["worst"].items()},
            dict(data["counts"]),
            dict(data["seconds"]),
            data.get("torch_numpy_gap"),
        )


# ---- candidate bookkeeping --------------------------------------------------------------------
@dataclass
class _Row:
    kind: str
    detail: str
    nominal: int
    values: np.ndarray | None  # (S, p) piecewise constant, or None for a sinusoid
    sinusoid: dict[str, Any] | None = None
    torch: np.ndarray | None = None  # torch deviation per output
    source: int | None = None  # the output whose ascent gave the row
    deviation: np.ndarray | None = None  # numpy deviation per output
    peak: np.ndarray | None = None  # time of the numpy peak per output
    finite_until: float | None = None  # diverged rows: the longest horizon the state stayed finite
    left_domain_at: float | None = None  # diverged rows: when the state first left X (None: it did not)

    @property
    def numpy_deviation(self) -> np.ndarray:
        """``deviation``, which every simulated row has."""
        if self.deviation is None:
            raise ValueError(f"candidate {self.detail!r} has not been simulated")
        return self.deviation

    @property
    def numpy_peak(self) -> np.ndarray:
        """``peak``, which every simulated row has."""
        if self.peak is None:
            raise ValueError(f"candidate {self.detail!r} has not been simulated")
        return self.peak

    @property
    def torch_deviation(self) -> np.ndarray:
        """``torch``, which every row from an ascent has."""
        if self.torch is None:
            raise ValueError(f"candidate {self.detail!r} has no torch deviation")
        return self.torch


def _torch_deviation_of(output_index: int) -> Callable[[_Row], float]:
    """Sort key: a row's torch deviation on one output."""
    return lambda row: row.torch_deviation[output_index]


class _FlipState(TypedDict):
    row: _Row  # the best piecewise row of one output so far
    tried: set[int]  # the segments flipped from it


class _Ledger:
    """Every simulated candidate, the clocks and the counts."""

    def __init__(
        self,
        target: AttackTarget,
        nominal: AttackNominal,
        outputs: Sequence[OutputMap],
        sigma: float,
        segment: float,
        segments: int,
    ) -> None:
        self.target, self.nominal, self.outputs = target, nominal, outputs
        self.sigma, self.segment, self.segments = sigma, segment, segments
        self.rows: list[_Row] = []
        self.simulations = 0
        self.numpy_seconds = 0.0

    def simulate(self, rows: list[_Row]) -> None:
        """Run rows through the production simulator (one batched call) and record them; when
        the batch diverges (a non-finite state or input), each row runs alone and a row that
        diverges on its own is recorded with an infinite deviation (:meth:`_diverged`)."""
        if not rows:
            return
        try:
            self._simulate(rows)
        except SystemInputError:
            if len(rows) == 1:
                self._diverged(rows[0])
                return
            for row in rows:
                self.simulate([row])

    def _diverged(self, row: _Row) -> None:
        """An unbounded row: an infinite deviation for every output (where, see :meth:`locate`)."""
        row.deviation = np.full(len(self.outputs), np.inf)
        row.peak = np.full(len(self.outputs), self.nominal.horizon)  # the flip search may flip any segment
        self.rows.append(row)
        self.simulations += 1

    def locate(self, row: _Row) -> None:
        """For a diverged row: ``finite_until``, the longest horizon (halving from the nominal's)
        over which the closed loop stays finite, and ``left_domain_at``, when the state first
        left X on that prefix (None if it stayed inside: then the divergence began inside X)."""
        started = time.perf_counter()
        horizon, system = self.nominal.horizon, self.target.system
        states = list(system.dynamics_states)
        while horizon > 4 * self.nominal.dt:
            horizon = round(horizon / 2 / self.nominal.dt) * self.nominal.dt
            try:
                result = self._run([row], horizon)
            except SystemInputError:
                continue
            row.finite_until = float(horizon)
            values = result.x[0][:, states]
            inside = np.all((values >= system.X.low[states]) & (values <= system.X.high[states]), axis=1)
            outside = np.flatnonzero(~inside)
            row.left_domain_at = float(result.t[outside[0]]) if outside.size else None
            break
        self.simulations += 1
        self.numpy_seconds += time.perf_counter() - started

    def _run(self, rows: list[_Row], horizon: float):
        count, p = len(rows), self.target.system.p
        values = np.zeros((count, self.segments, p))
        direction, period, phase = np.zeros((count, p)), np.zeros(count), np.zeros(count)
        for i, row in enumerate(rows):
            if row.sinusoid is None:
                values[i] = row.values
            else:
                direction[i] = row.sinusoid["direction"]
                period[i], phase[i] = row.sinusoid["period"], row.sinusoid["phase"]
        has_sine = bool(np.any(period > 0))
        disturbance = CandidateDisturbance(
            values,
            self.segment,
            self.sigma,
            direction if has_sine else None,
            period if has_sine else None,
            phase if has_sine else None,
        )
        index = np.array([row.nominal for row in rows])
        with np.errstate(all="ignore"):  # a diverging run raises below; overflow on its way is no news
            return simulate(
                self.target.system,
                self.target.numpy_controller(),
                self.nominal.rows(index),
                disturbance,
                horizon,
                self.nominal.dt,
                runs=count,
            )

    def _simulate(self, rows: list[_Row]) -> None:
        started = time.perf_counter()
        result = self._run(rows, self.nominal.horizon)
        for output_index, output in enumerate(self.outputs):
            deviation = result.deviation(output)
            for i, row in enumerate(rows):
                if row.deviation is None:
                    row.deviation = np.zeros(len(self.outputs))
                    row.peak = np.zeros(len(self.outputs))
                row.deviation[output_index] = deviation[i].max()
                row.numpy_peak[output_index] = result.t[int(np.argmax(deviation[i]))]
        self.rows.extend(rows)
        self.simulations += 1
        self.numpy_seconds += time.perf_counter() - started

    @property
    def simulated_runs(self) -> int:
        return len(self.rows)

    def best(self, output_index: int, piecewise_only: bool = False) -> _Row:
        pool = [row for row in self.rows if not piecewise_only or row.values is not None]
        return max(pool, key=lambda row: row.numpy_deviation[output_index])


def _fixed_candidates(
    p: int,
    segments: int,
    sigma: float,
    nominals: int,
    periods: Sequence[float],
    phases: Sequence[float],
    random_directions: int,
    random_sequences: int,
    rng: np.random.Generator,
) -> list[_Row]:
    """Constant pushes (+-sigma e_j, random directions), sinusoids, random bang-bang sequences."""
    directions: list[tuple[np.ndarray, str]] = []
    for j in range(p):
        for sign in (1.0, -1.0):
            axis = np.zeros(p)
            axis[j] = sign
            directions.append((axis, f"{'+' if sign > 0 else '-'}e{j}"))
    random_units = rng.standard_normal((random_directions if p > 1 else 0, p))
    for i, d in enumerate(random_units):
        directions.append((d / np.linalg.norm(d), f"random direction {i}"))
    rows: list[_Row] = []
    for nominal in range(nominals):
        for d, name in directions:
            rows.append(_Row("constant", f"constant sigma {name}", nominal, np.tile(sigma * d, (segments, 1))))
        # sinusoids along +e_j (their phases cover the sign) and the random directions
        wave_directions = [(d, name) for d, name in directions if not name.startswith("-")]
        for d, name in wave_directions:
            for period in periods:
                for phase in phases:
                    rows.append(
                        _Row(
                            "sinusoid",
                            f"sigma {name} sin(2 pi t / {period:g} + {phase:.4g})",
                            nominal,
                            None,
                            {"direction": d.tolist(), "period": float(period), "phase": float(phase)},
                        )
                    )
    for i in range(random_sequences):
        nominal = i % nominals
        rows.append(
            _Row(
                "random",
                f"random bang-bang sequence {i}",
                nominal,
                bang_bang(rng.standard_normal((segments, p)), sigma),
            )
        )
    return rows


def _initial_v(rng: np.random.Generator, rows: int, restarts: int, segments: int, p: int) -> np.ndarray:
    """Restart 0 and 1 of each group start as the half-strength constant pushes +-e_0 (the
    usual worst case of a well-damped loop); the rest uniformly in the ball."""
    directions = rng.standard_normal((rows, segments, p))
    directions /= np.maximum(np.linalg.norm(directions, axis=-1, keepdims=True), 1e-300)
    v = directions * rng.random((rows, segments, 1)) ** (1.0 / p)
    restart = np.arange(rows) % restarts
    for r, sign in ((0, 0.5), (1, -0.5)):
        if restarts > r:
            v[restart == r] = 0.0
            v[restart == r, :, 0] = sign
    return v


def _gradient_rows(
    target: AttackTarget,
    controller: TorchController,
    nominal: AttackNominal,
    outputs: Sequence[OutputMap],
    names: Sequence[str],
    sigma: float,
    segment: float,
    segments: int,
    restarts: int,
    iters: int,
    lr: float,
    lr_final: float,
    optimizer: str,
    hold: bool,
    rng: np.random.Generator,
    kinds: tuple[str, ...],
) -> tuple[list[_Row], int, int]:
    """One ascent per output x nominal x restart (all in one batch); returns the candidate rows
    (per kind in ``kinds``: the raw best iterate "gradient", its rounding "bang-bang" or
    "surrogate"), the number of ascent steps and of row rollouts."""
    groups = len(outputs) * nominal.count
    batch = groups * restarts
    target_output = np.repeat(np.arange(len(outputs)), nominal.count * restarts)
    nominal_row = np.tile(np.repeat(np.arange(nominal.count), restarts), len(outputs))
    rollout = _Rollout(target.system, controller, nominal, nominal_row, segments, segment, sigma, hold)
    v0 = _initial_v(rng, batch, restarts, segments, target.system.p)
    best_v, _ = _ascend(rollout, outputs, target_output, v0, iters, lr, lr_final, optimizer)
    rows: list[_Row] = []
    candidates = []
    if "gradient" in kinds:
        candidates.append(("gradient", sigma * best_v))
    rounded = bang_bang(best_v, sigma)
    for kind in kinds:
        if kind != "gradient":
            candidates.append((kind, rounded))
    with torch.no_grad():
        for kind, values in candidates:
            torch_values = rollout.run(torch.as_tensor(values / sigma if sigma > 0 else values), outputs).numpy()
            for b in range(batch):
                detail = f"{kind} of the {names[target_output[b]]} ascent, restart {b % restarts}"
                rows.append(
                    _Row(
                        kind,
                        detail,
                        int(nominal_row[b]),
                        values[b],
                        torch=torch_values[b],
                        source=int(target_output[b]),
                    )
                )
    return rows, iters, iters * batch + len(candidates) * batch


def _flip_search(ledger: _Ledger, budget: int, flips_per_round: int) -> None:
    """Greedy: per output, from its best piecewise sequence, try negating one segment at a time
    (latest before the peak first, where the response is most sensitive), keep the best
    improvement of each round; stops at a local optimum or when ``budget`` runs are spent."""
    outputs = range(len(ledger.outputs))
    state: dict[int, _FlipState] = {}
    for o in outputs:
        best = ledger.best(o)
        if best.values is None and budget > 0:
            # a sinusoid leads: start from its sign-rounded segment version, sampled mid-segment
            mids = (np.arange(ledger.segments) + 0.5) * ledger.segment
            sine = best.sinusoid
            if sine is None:
                raise ValueError(f"candidate {best.detail!r} has neither segment values nor a sinusoid")
            wave = (
                np.sin(2 * np.pi * mids / sine["period"] + sine["phase"])[:, None] * np.asarray(sine["direction"])[None]
            )
            ledger.simulate(
                [_Row("flip", f"segment rounding of {best.detail}", best.nominal, bang_bang(wave, ledger.sigma))]
            )
            budget -= 1
        state[o] = {"row": ledger.best(o, piecewise_only=True), "tried": set()}
    while budget > 0 and state:
        proposals: list[tuple[int, _Row]] = []
        for o, s in list(state.items()):
            row = s["row"]
            # the segment that ends at (or contains) the peak, then earlier ones, then later ones
            peak = min(
                max(math.ceil(row.numpy_peak[o] / ledger.segment - _SEGMENT_TOLERANCE) - 1, 0), ledger.segments - 1
            )
            order = list(range(peak, -1, -1)) + list(range(peak + 1, ledger.segments))
            fresh = [j for j in order if j not in s["tried"]][:flips_per_round]
            if not fresh:
                del state[o]  # a local optimum under one-segment flips
                continue
            if row.values is None:
                raise ValueError(f"the flip search needs a piecewise row, got {row.detail!r}")
            for j in fresh[: max(0, budget - len(proposals))]:
                s["tried"].add(j)
                values = row.values.copy()
                values[j] = -values[j]
                proposals.append(
                    (
                        o,
                        _Row(
                            "flip", f"flip search: segment {j} negated ({len(s['tried'])} tried)", row.nominal, values
                        ),
                    )
                )
        if not proposals:
            break
        ledger.simulate([row for _, row in proposals])
        budget -= len(proposals)
        for o, s in state.items():
            challenger = max((row for _, row in proposals), key=lambda row: row.numpy_deviation[o])
            if challenger.numpy_deviation[o] > s["row"].numpy_deviation[o]:
                s["row"], s["tried"] = challenger, set()


# ---- the attack -----------------------------------------------------------------------------
# Defaults, measured on this project's 2-core machine (torch 2.13 CPU, float64) with the shipped
# PVTOL models: one ascent step (forward + backward through 250 RK4 steps, 4 controller calls
# each) costs about 0.2 s at 32 rows (hover) and 0.5 s at 128 rows (4 sine references x 2
# outputs x 16 restarts); the numpy re-simulation of ~300 rows about 3 s.  A constant push's
# deviation has settled by 3 s, so a 5 s horizon leaves room for the transient the attack builds;
# dt = 0.02 changes the worst deviation by less than 1e-3 against dt = 0.01; 0.1 s segments are
# several per closed-loop time constant (about 0.5 s).  16 restarts x 50 steps: the hover
# attack takes ~15 s, the sines attack ~40 s.
GRADIENT_DEFAULTS = {"horizon": 5.0, "dt": 0.02, "segment": 0.1, "restarts": 8, "iters": 30}
# The geodesic controller solves an NLP per row and step, ~6-9 ms each: one 3 s run at dt = 0.02
# costs ~1.3 s.  3 s covers the settling of the RCCM-P loop under a constant push, 0.2 s
# segments halve the flip search's dimension, and 40 runs (14 fixed candidates, 2 surrogate
# roundings, 24 flips) fit in about a minute.  The surrogate ascent (first-order controller
# in torch, sample-and-hold) adds a few seconds.
SEARCH_DEFAULTS = {"horizon": 3.0, "dt": 0.02, "segment": 0.2, "restarts": 4, "iters": 10, "budget": 40}


def attack(
    model: Any,
    nominal: Any = "hover",
    outputs: Sequence[str] = ("position", "input"),
    horizon: float | None = None,
    dt: float | None = None,
    segment: float | None = None,
    restarts: int | None = None,
    iters: int | None = None,
    seed: int = 0,
    sigma: float | None = None,
    method: str = "auto",
    lr: float = 0.3,
    lr_final: float = 0.03,
    optimizer: str = "adam",
    periods: Sequence[float] | None = None,
    phases: Sequence[float] = (0.0, 0.5 * math.pi, math.pi, 1.5 * math.pi),
    random_directions: int = 4,
    random_sequences: int | None = None,
    budget: int | None = None,
    references: int = 4,
    flips_per_round: int = 2,
) -> AttackResult:
    """The worst disturbance found against ``model`` (a LearnedModel, RCCMModel or AttackTarget).

    nominal: "hover", "sines" (``references`` trajectories of sample_references, seeded), a
    TabulatedNominal, a plan.json "nominal" mapping or an AttackNominal (whose horizon and dt
    are then used).  outputs: named outputs of the system.  w is piecewise constant on
    ``segment`` s, ||w|| <= sigma (default the model's).  method: "gradient" (needs an exact
    differentiable controller), "search" (derivative-free, budget of ``budget`` simulated
    runs) or "auto" (gradient when possible).  None settings take the method's defaults
    (GRADIENT_DEFAULTS, SEARCH_DEFAULTS).
    """
    started = time.perf_counter()
    target = model if isinstance(model, AttackTarget) else AttackTarget.from_model(model)
    system = target.system
    if method == "auto":
        method = "gradient" if target.differentiable and target.torch_controller is not None else "search"
    if method not in ("gradient", "search"):
        raise ValueError(f"unknown method {method!r}; known: auto, gradient, search")
    if method == "gradient" and (target.torch_controller is None or not target.differentiable):
        raise ValueError("the gradient attack needs the model's exact differentiable controller; use method='search'")
    defaults = GRADIENT_DEFAULTS if method == "gradient" else SEARCH_DEFAULTS
    dt = float(defaults["dt"] if dt is None else dt)
    if isinstance(nominal, Mapping) and {"t", "x", "u"} <= set(nominal):
        # a plan's nominal sets its own grid: whole steps of about dt per planned interval
        nominal = plan_nominal(system, nominal["t"], nominal["x"], nominal["u"], dt)
    if isinstance(nominal, AttackNominal):
        if horizon is not None and abs(horizon - nominal.horizon) > 1e-9:
            raise ValueError(f"horizon {horizon:g} differs from the nominal's {nominal.horizon:g}")
        horizon, dt = nominal.horizon, nominal.dt
    elif isinstance(nominal, TabulatedNominal):
        end = float(np.asarray(nominal.t)[-1])
        horizon = end if horizon is None else float(horizon)
        if horizon > end + 1e-9:
            raise ValueError(f"horizon {horizon:g} runs past the tabulated nominal's end {end:g}")
    horizon = float(defaults["horizon"] if horizon is None else horizon)
    segment = float(defaults["segment"] if segment is None else segment)
    restarts = int(defaults["restarts"] if restarts is None else restarts)
    iters = int(defaults["iters"] if iters is None else iters)
    if method == "search":
        budget = int(defaults["budget"] if budget is None else budget)
        if budget < 1:
            raise ValueError(f"the search needs a budget of at least 1 simulated run, got {budget}")
    sigma = float(target.sigma if sigma is None else sigma)
    if not np.isfinite(sigma) or sigma < 0:
        raise ValueError(f"sigma must be finite and >= 0, got {sigma}")
    if restarts < 1 or iters < 1:
        raise ValueError("restarts and iters must be at least 1")
    if periods is None:
        periods = (0.5, 1.0, 2.0, 4.0) if method == "gradient" else (1.0, 2.0, 4.0)
    if random_sequences is None:
        random_sequences = 0 if method == "gradient" else 2
    names = tuple(outputs)
    maps = [system.output(name) for name in names]
    rng = np.random.default_rng(seed)
    nominal = make_nominal(system, nominal, horizon, dt, seed, references)
    horizon, dt = nominal.horizon, nominal.dt
    # a sample-and-hold production controller (the geodesic one) is rolled out held in torch too
    production = target.numpy_controller()
    hold = bool(getattr(production, "sample_and_hold", False))
    if not hold:
        # A step RK4 cannot take turns a decaying mode into growth: the worst case found would be
        # the integrator's. (A held controller makes a discrete loop; the check is for RK4's.)
        check_rk4_step(system, production, nominal.x_grid[0, 0], nominal.u_grid[0, 0], dt)
    segments = segment_count(horizon, segment)
    ledger = _Ledger(target, nominal, maps, sigma, segment, segments)
    torch_seconds, torch_iterations, torch_rollouts = 0.0, 0, 0

    fixed = _fixed_candidates(
        system.p, segments, sigma, nominal.count, periods, phases, random_directions, random_sequences, rng
    )
    if method == "gradient":
        if target.torch_controller is None:  # refused above; narrows the type
            raise ValueError("the gradient attack needs the model's exact differentiable controller")
        clock = time.perf_counter()
        rows, torch_iterations, torch_rollouts = _gradient_rows(
            target,
            target.torch_controller,
            nominal,
            maps,
            names,
            sigma,
            segment,
            segments,
            restarts,
            iters,
            lr,
            lr_final,
            optimizer,
            hold,
            rng,
            ("gradient", "bang-bang"),
        )
        torch_seconds = time.perf_counter() - clock
        ledger.simulate(fixed + rows)
    else:
        if budget is None:  # set above for the search; narrows the type
            raise ValueError("the search needs a budget of simulated runs")
        ledger.simulate(fixed[:budget])
        spent = min(len(fixed), budget)
        if target.torch_controller is not None and budget - spent > 0:
            # ascend on the surrogate with one restart group per output, then keep the single
            # best rounding per output (the geodesic re-simulation is the expensive part)
            clock = time.perf_counter()
            rows, torch_iterations, torch_rollouts = _gradient_rows(
                target,
                target.torch_controller,
                nominal,
                maps,
                names,
                sigma,
                segment,
                segments,
                restarts,
                iters,
                lr,
                lr_final,
                optimizer,
                hold,
                rng,
                ("surrogate",),
            )
            torch_seconds = time.perf_counter() - clock
            chosen = [
                max((row for row in rows if row.source == o), key=_torch_deviation_of(o)) for o in range(len(maps))
            ]
            chosen = chosen[: budget - spent]
            ledger.simulate(chosen)
            spent += len(chosen)
        _flip_search(ledger, budget - spent, flips_per_round)

    linear_peaks = hover_linear_peaks(target, maps)
    certificate_floor = hover_bounds(target, maps)
    worst: dict[str, WorstCase] = {}
    for o, name in enumerate(names):
        row = ledger.best(o)
        by_kind: dict[str, float] = {}
        for candidate in ledger.rows:
            by_kind[candidate.kind] = max(by_kind.get(candidate.kind, -np.inf), float(candidate.numpy_deviation[o]))
        alpha = target.alphas.get(name)
        # an infinite alpha is a model without a tube for this output: nothing to compare against
        radius = None if alpha is None or not math.isfinite(float(alpha)) else float(alpha) * sigma
        deviation = float(row.numpy_deviation[o])
        diverged = not math.isfinite(deviation)
        if diverged and row.finite_until is None:
            ledger.locate(row)
        worst[name] = WorstCase(
            output=name,
            deviation=deviation,
            time=float(row.finite_until or 0.0) if diverged else float(row.numpy_peak[o]),
            kind=row.kind,
            detail=row.detail,
            nominal_index=row.nominal,
            torch_deviation=float(row.torch_deviation[o]) if row.kind in ("gradient", "bang-bang") else None,
            tube_radius=radius,
            tightness=None if radius is None or deviation == 0 else radius / deviation,
            exceeded=None if radius is None else bool(deviation > radius),
            by_kind=by_kind,
            values=None if row.values is None else np.array(row.values),
            sinusoid=row.sinusoid,
            diverged=diverged,
            left_domain_at=row.left_domain_at if diverged else None,
            linear_peak=None if (peak := linear_peaks[name]) is None else peak * sigma,
            hover_bound=None if (bound := certificate_floor[name]) is None else bound * sigma,
        )
    checked = [
        row
        for row in ledger.rows
        if row.torch is not None and row.kind != "surrogate" and np.all(np.isfinite(row.numpy_deviation))
    ]
    gap = max((float(np.max(np.abs(row.torch_deviation - row.numpy_deviation))) for row in checked), default=None)
    kind_counts: dict[str, int] = {}
    for row in ledger.rows:
        kind_counts[row.kind] = kind_counts.get(row.kind, 0) + 1
    settings = AttackSettings(
        method=method,
        nominal=nominal.label,
        nominals=nominal.count,
        outputs=names,
        horizon=horizon,
        dt=dt,
        segment=segment,
        segments=segments,
        sigma=sigma,
        seed=seed,
        restarts=restarts,
        iters=iters,
        lr=lr,
        lr_final=lr_final,
        optimizer=optimizer,
        periods=tuple(float(p) for p in periods),
        phases=tuple(float(p) for p in phases),
        random_directions=random_directions,
        random_sequences=random_sequences,
        budget=budget,
    )
    counts = {
        "torch_iterations": torch_iterations,
        "torch_rollouts": torch_rollouts,
        "simulations": ledger.simulations,
        "simulated_runs": ledger.simulated_runs,
        "candidates": kind_counts,
        "diverged": sum(1 for row in ledger.rows if not np.all(np.isfinite(row.numpy_deviation))),
    }
    seconds = {"torch": torch_seconds, "numpy": ledger.numpy_seconds, "total": time.perf_counter() - started}
    return AttackResult(system.name, settings, worst, counts, seconds, gap)

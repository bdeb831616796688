"""Fit the learned rope model to demonstrations, measure its prediction errors, bound its error.

- :func:`fit_dynamics`: a tanh network for the 18 rows of the angles and momenta, from the 20
  dynamics states, fitted by Adam on the demonstrations' measured rates (train split only;
  inputs and targets standardised by their means and standard deviations, folded into the layers
  afterwards, so the stored network maps raw states to raw rates).
- :func:`prediction_errors`: held-out one-step errors (rate and the state after one recording
  interval) and multi-step errors (open-loop rollouts of the model with the recorded inputs).
- :func:`model_error_bound`: per-row scales ``s`` and a bound ``rho`` such that the residual of
  the true rope against the model, with the true free-end force at its bound, satisfies
  ``||diag(rho s)^-1 (f + Bw w - f_hat)|| <= 1`` at every evaluation point and every ``||w|| <= 1``.
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
import torch

from tubeplan.sim.closed_loop import rk4_step
from tubeplan.systems.base import ControlAffineSystem
from tubeplan.systems.learned_dynamics import LEARNED_ROWS, NETWORK_INPUTS, Layers, LearnedRope
from tubeplan.systems.rope import free_end


@dataclass(frozen=True)
class FitSettings:
    hidden: tuple[int, ...] = (128, 128)
    steps: int = 10000
    batch_size: int = 512
    lr: float = 3e-3
    lr_final: float = 3e-5
    held_out_fraction: float = 0.2
    seed: int = 0


def flat_parameters(data: dict[str, Any], indices: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    x = data["x"][indices, :-1].reshape(-1, data["x"].shape[-1])
    u = data["u"][indices].reshape(-1, data["u"].shape[-1])
    xdot = data["xdot"][indices].reshape(-1, data["xdot"].shape[-1])
    return x, u, xdot


def fit_dynamics(
    system: ControlAffineSystem, data: dict[str, Any], train: np.ndarray, settings: FitSettings
) -> tuple[Layers, tuple[np.ndarray, np.ndarray], dict[str, Any]]:
    """The fitted network's layers and linear part (raw states in, raw rates out) and a summary
    (loss, seconds)."""
    started = time.perf_counter()
    x, _, xdot = flat_parameters(data, train)
    inputs = x[:, NETWORK_INPUTS]
    targets = xdot[:, LEARNED_ROWS]
    in_mean, in_scale = inputs.mean(0), inputs.std(0) + 1e-9
    # A linear model by least squares first (the rope near hanging is nearly linear); the network
    # fits what it leaves.
    design = np.hstack([inputs, np.ones((len(inputs), 1))])
    solution, *_ = np.linalg.lstsq(design, targets, rcond=None)
    linear_weight, linear_bias = solution[:-1].T.copy(), solution[-1].copy()
    targets = targets - design @ solution
    out_mean, out_scale = targets.mean(0), targets.std(0) + 1e-9
    generator = torch.Generator().manual_seed(settings.seed)
    torch.manual_seed(settings.seed)
    sizes = [len(NETWORK_INPUTS), *settings.hidden, len(LEARNED_ROWS)]
    modules: list[torch.nn.Module] = []
    for k in range(len(sizes) - 1):
        modules.append(torch.nn.Linear(sizes[k], sizes[k + 1]))
        if k < len(sizes) - 2:
            modules.append(torch.nn.Tanh())
    net = torch.nn.Sequential(*modules).double()
    z = torch.as_tensor((inputs - in_mean) / in_scale)
    y = torch.as_tensor((targets - out_mean) / out_scale)
    optimiser = torch.optim.Adam(net.parameters(), lr=settings.lr)
    losses = []
    for step in range(settings.steps):
        progress = math.cos(math.pi * step / settings.steps)
        lr = settings.lr_final + 0.5 * (settings.lr - settings.lr_final) * (1 + progress)
        for group in optimiser.param_groups:
            group["lr"] = lr
        batch = torch.randint(0, len(z), (settings.batch_size,), generator=generator)
        loss = torch.mean((net(z[batch]) - y[batch]) ** 2)
        optimiser.zero_grad()
        loss.backward()
        optimiser.step()
        losses.append(loss.item())
    modules_fitted = [module for module in net if isinstance(module, torch.nn.Linear)]
    layers: Layers = []
    for k, module in enumerate(modules_fitted):
        weight = module.weight.detach().numpy().copy()
        bias = module.bias.detach().numpy().copy()
        if k == 0:
            weight = weight / in_scale[None, :]
            bias = bias - weight @ in_mean
        if k == len(modules_fitted) - 1:
            weight, bias = weight * out_scale[:, None], bias * out_scale + out_mean
        layers.append((weight, bias))
    # The rope hanging at rest is an equilibrium (prior knowledge, exact for the true rope): shift
    # the linear part's bias so that f_hat is zero there, which also gives the model its
    # equilibrium input 0.
    linear: tuple[np.ndarray, np.ndarray] = (linear_weight, linear_bias)
    at_rest = LearnedRope(layers, np.ones(len(LEARNED_ROWS)), linear).f(system.equilibrium_state)[list(LEARNED_ROWS)]
    linear = (linear_weight, linear_bias - at_rest)
    with torch.no_grad():
        full = float(torch.mean((net(z) - y) ** 2))
    return (
        layers,
        linear,
        {
            "train_points": int(len(z)),
            "final_batch_loss": float(np.mean(losses[-100:])),
            "train_mse_normalised": full,
            "seconds": time.perf_counter() - started,
            "settings": asdict(settings),
        },
    )


def _rollout(
    system: ControlAffineSystem, x0: np.ndarray, inputs: np.ndarray, dt: float, substeps: int = 2
) -> np.ndarray:
    """States (T, K + 1, n) of the system from x0 (T, n) with inputs (T, K, m) held over dt."""
    states = [x0]
    x = x0
    h = dt / substeps
    for k in range(inputs.shape[1]):
        u = inputs[:, k]

        def rhs(t: float, y: np.ndarray, u: np.ndarray = u) -> np.ndarray:
            return system.xdot(y, u)

        for _ in range(substeps):
            x = rk4_step(rhs, 0.0, x, h)
        states.append(x)
    return np.stack(states, axis=1)


def prediction_errors(
    model: LearnedRope, data: dict[str, Any], held: np.ndarray, horizons: tuple[float, ...] = (0.1, 0.5, 1.0)
) -> dict[str, Any]:
    """Held-out errors of the model: one step (rate; state after one recording interval) and
    open-loop rollouts with the recorded inputs (free end and state, per horizon)."""
    dt = float(data["record_dt"])
    x, u, xdot = flat_parameters(data, held)
    rate_error = model.xdot(x, u) - xdot
    relative_rate = float(np.linalg.norm(rate_error) / np.linalg.norm(xdot[:, LEARNED_ROWS]))
    next_states = data["x"][held, 1:].reshape(-1, x.shape[-1])
    one_step = rk4_step(lambda t, y: model.xdot(y, u), 0.0, x, dt) - next_states
    report: dict[str, Any] = {
        "held_out_points": int(len(x)),
        "rate_rms": float(np.sqrt(np.mean(np.sum(rate_error**2, axis=-1)))),
        "rate_relative": relative_rate,
        "one_step_state_rms": float(np.sqrt(np.mean(np.sum(one_step**2, axis=-1)))),
        "one_step_free_end_rms_m": float(
            np.sqrt(np.mean(np.sum((free_end(next_states + one_step) - free_end(next_states)) ** 2, axis=-1)))
        ),
        "record_dt": dt,
        "rollouts": {},
    }
    recorded = data["x"][held]
    for horizon in horizons:
        steps = min(int(round(horizon / dt)), data["u"].shape[1])
        predicted = _rollout(model, recorded[:, 0], data["u"][held, :steps], dt)
        actual = recorded[:, : steps + 1]
        end_error = np.linalg.norm(free_end(predicted) - free_end(actual), axis=-1)
        state_error = np.linalg.norm(predicted - actual, axis=-1)
        report["rollouts"][f"{horizon:g}"] = {
            "free_end_mean_m": float(end_error.mean()),
            "free_end_final_mean_m": float(end_error[:, -1].mean()),
            "free_end_max_m": float(end_error.max()),
            "state_final_mean": float(state_error[:, -1].mean()),
        }
    return report


def residual_terms(
    true_system: ControlAffineSystem, model: LearnedRope, x: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """On the learned rows: the model error ``f(x) - f_hat(x)`` (N, 18) (B is the same for both)
    and the true force channel ``Bw(x)`` (N, 18, 2)."""
    rows = list(LEARNED_ROWS)
    return (true_system.f(x) - model.f(x))[:, rows], true_system.Bw(x)[:, rows]


def model_error_bound(
    true_system: ControlAffineSystem,
    model: LearnedRope,
    points: dict[str, np.ndarray],
    scale_from: str = "held_out",
    bound_from: tuple[str, ...] = ("held_out",),
) -> dict[str, Any]:
    """Per-row scales ``s`` (from the ``scale_from`` points: the 99th percentile of |error| plus
    the largest norm of the force channel's row) and, per named set of points, the largest
    ``||s^-1 e(x)|| + ||s^-1 Bw(x)||_2`` (the worst force ``||w|| <= 1`` exactly, by the triangle
    inequality); ``rho`` is the largest over the sets named in ``bound_from`` (the others are
    reported only) and ``disturbance_scale = rho s``."""
    error, channel = residual_terms(true_system, model, points[scale_from])
    scale = np.quantile(np.abs(error), 0.99, axis=0) + np.linalg.norm(channel, axis=-1).max(axis=0)
    per_set = {}
    for name, x in points.items():
        e, bw = residual_terms(true_system, model, x)
        lumped = np.linalg.norm(e / scale, axis=-1) + np.linalg.norm(bw / scale[None, :, None], ord=2, axis=(-2, -1))
        error_only = np.linalg.norm(e / scale, axis=-1)
        per_set[name] = {
            "points": int(len(x)),
            "max": float(lumped.max()),
            "quantile_0.999": float(np.quantile(lumped, 0.999)),
            "model_error_only_max": float(error_only.max()),
            "model_error_rms": float(np.sqrt(np.mean(np.sum(e**2, axis=-1)))),
        }
    rho = max(per_set[name]["max"] for name in bound_from)
    return {
        "scale": scale.tolist(),
        "rho": rho,
        "disturbance_scale": (rho * scale).tolist(),
        "sets": per_set,
        "bound_from": list(bound_from),
    }

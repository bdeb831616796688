"""Seeded expert demonstrations on the true rope.

The expert is an LQR controller of the true rope linearised at the hanging equilibrium, tracking
a random smooth gripper motion (a sum of sinusoids per axis) with the rope hanging straight down
as its reference, plus piecewise-constant exploration noise on its input, saturated to U. Each
demonstration starts from a random state near the hanging one, or (a share) uniformly in X.
The recorded data are the states on a grid of ``record_dt``, the inputs held over each
interval, and the state's rate at each recorded point (what a rate sensor would measure):
``x (T, K + 1, 22)``, ``u (T, K, 2)``,
``xdot (T, K, 22)``. No disturbance acts during the demonstrations.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from tubeplan.sim.closed_loop import rk4_step
from tubeplan.systems.base import ControlAffineSystem
from tubeplan.systems.linear import linearise, lqr


@dataclass(frozen=True)
class DemonstrationSettings:
    """How the demonstrations are drawn (all of it recorded with the data)."""

    trajectories: int = 600
    """Number of demonstrations."""
    horizon: float = 1.0
    """Seconds per demonstration (many short demonstrations generalise better than a few long ones:
    held-out rate error 21% with 600 x 1 s against 39% with 120 x 5 s, same 30,000 samples)."""
    dt: float = 0.01
    """RK4 step of the true simulator."""
    record_every: int = 2
    """Record every this many steps (record_dt = dt * record_every)."""
    gripper_amplitude: float = 0.05
    """Largest amplitude (m) of each sinusoid of the gripper's reference motion."""
    frequencies: tuple[float, float] = (0.05, 0.4)
    """Range (Hz) of the reference sinusoids' frequencies."""
    components: int = 3
    """Sinusoids per axis."""
    noise: float = 0.15
    """Standard deviation (m/s^2) of the exploration noise on the expert's input."""
    noise_hold: float = 0.1
    """Seconds each exploration-noise value is held."""
    initial_angle: float = 0.2
    """Half-width (rad) of the initial angles' uniform draw."""
    initial_momentum: float = 0.2
    """Half-width of the initial scaled momenta's uniform draw."""
    initial_velocity: float = 0.1
    """Half-width (m/s) of the initial gripper velocity's uniform draw."""
    uniform_start_fraction: float = 0.5
    """Share of the demonstrations that start instead from velocities and angles drawn uniformly in
    X (momenta in a third of X's box), so that the data cover more of the certificate's domain."""
    seed: int = 0

    @property
    def record_dt(self) -> float:
        return self.dt * self.record_every


def expert_gain(system: ControlAffineSystem, input_weight: float = 1.0) -> np.ndarray:
    """LQR gain K (m, n) of the system linearised at its equilibrium (all 22 states, Q = I,
    R = ``input_weight`` I): u = u_ref + K (x - x_ref)."""
    A, B, _ = linearise(system)
    return lqr(A, B, np.eye(system.n), input_weight * np.eye(system.m))


def generate_demonstrations(system: ControlAffineSystem, settings: DemonstrationSettings) -> dict[str, Any]:
    """The demonstrations (see the module docstring) as a dict of arrays, with ``settings``."""
    rng = np.random.default_rng(settings.seed)
    count, m = settings.trajectories, system.m
    amplitudes = settings.gripper_amplitude * rng.uniform(0.2, 1.0, (count, settings.components, m))
    frequencies = 2 * np.pi * rng.uniform(*settings.frequencies, (count, settings.components, m))
    phases = rng.uniform(0, 2 * np.pi, (count, settings.components, m))
    offsets = rng.uniform(-0.3, 0.3, (count, m))

    def reference(t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        angle = frequencies * t + phases
        position = offsets + np.sum(amplitudes * (np.sin(angle) - np.sin(phases)), axis=1)
        velocity = np.sum(amplitudes * frequencies * np.cos(angle), axis=1)
        acceleration = -np.sum(amplitudes * frequencies**2 * np.sin(angle), axis=1)
        return position, velocity, acceleration

    gain = expert_gain(system)
    x = np.zeros((count, system.n))
    x[:, 0:2] = offsets
    x[:, 2:4] = rng.uniform(-1, 1, (count, 2)) * settings.initial_velocity
    x[:, 4:13] = rng.uniform(-1, 1, (count, 9)) * settings.initial_angle
    x[:, 13:22] = rng.uniform(-1, 1, (count, 9)) * settings.initial_momentum
    uniform = rng.random(count) < settings.uniform_start_fraction
    # velocities and angles anywhere in X; momenta uniform in a third of X's (independent full-size
    # momenta swing the light end links far outside X)
    drawn = system.X.sample(rng, int(uniform.sum()))
    x[uniform, 2:13] = drawn[:, 2:13]
    x[uniform, 13:22] = drawn[:, 13:22] / 3.0
    steps = int(round(settings.horizon / settings.dt))
    hold = max(1, int(round(settings.noise_hold / settings.dt)))
    noise = settings.noise * rng.standard_normal((count, steps // hold + 1, m))
    states, inputs, rates = [x.copy()], [], []
    for k in range(steps):
        t = k * settings.dt
        position, velocity, acceleration = reference(t)
        x_ref = np.zeros_like(x)
        x_ref[:, 0:2], x_ref[:, 2:4] = position, velocity
        u = acceleration + (x - x_ref) @ gain.T + noise[:, k // hold]
        u = np.clip(u, system.U.low, system.U.high)
        if k % settings.record_every == 0:
            hold_input = u  # recorded inputs are held over each recording interval
            inputs.append(hold_input.copy())
            rates.append(system.xdot(x, hold_input))

        def rhs(s: float, y: np.ndarray, u: np.ndarray = hold_input) -> np.ndarray:
            return system.xdot(y, u)

        x = rk4_step(rhs, t, x, settings.dt)
        if (k + 1) % settings.record_every == 0:
            states.append(x.copy())
    return {
        "x": np.stack(states, axis=1),
        "u": np.stack(inputs, axis=1),
        "xdot": np.stack(rates, axis=1),
        "record_dt": np.array(settings.record_dt),
        "settings": asdict(settings),
    }


def split_trajectories(count: int, held_out_fraction: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Indices of the training and held-out demonstrations (a split by whole trajectories)."""
    order = np.random.default_rng([seed, 15]).permutation(count)
    held = max(1, int(round(held_out_fraction * count)))
    return np.sort(order[held:]), np.sort(order[:held])

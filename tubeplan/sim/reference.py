"""Reference trajectories of the paper's tracking experiments (C3M protocol).

A nominal input of hover plus a sum of sinusoids,

    u*(t) = u_eq + amplitude * sum_k a_k sin(2 pi k t / horizon + phase_k),   k = 1..frequencies,

with each input's coefficient vector a_(., j) a random unit vector, integrated from x*(0)
drawn uniformly in X0.  Draws whose nominal state leaves the certified domain X (on the
states the dynamics depend on) or whose input leaves U are redrawn.

Open-loop hover is unstable for PVTOL (and the quadrotor): from X0's tilt of up to 0.1 rad
the vehicle leaves X within about two seconds whatever the sinusoids do.  With
``stabilise=True`` (the default) the reference input also contains an LQR feedback on the
nominal state about the equilibrium, u* = hover + sinusoids + K (x_eq - x*), so that long,
in-domain references exist; the resulting u* is tabulated on the time grid and the
nominal is a zero-order-hold input signal, integrated again by the simulator.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tubeplan.sim.closed_loop import NominalInput, piecewise_constant_signal, rk4_step, time_grid
from tubeplan.systems.base import ControlAffineSystem
from tubeplan.systems.linear import linearise, lqr


@dataclass(frozen=True)
class SinusoidalInputs:
    """Hover plus sinusoids: ``coefficients`` and ``phases`` (runs, K, m)."""

    equilibrium_input: np.ndarray
    amplitude: float
    horizon: float
    coefficients: np.ndarray
    phases: np.ndarray

    def __call__(self, t: float) -> np.ndarray:
        """u*(t), shape (runs, m)."""
        k = np.arange(1, self.coefficients.shape[1] + 1)[None, :, None]
        waves = np.sin(2 * np.pi * k * t / self.horizon + self.phases)
        return self.equilibrium_input + self.amplitude * np.sum(self.coefficients * waves, axis=1)


def lqr_gain(system: ControlAffineSystem, input_weight: float = 10.0) -> np.ndarray:
    """Continuous-time LQR gain K (m, n) at the equilibrium; u = u_eq + K (x - x_eq) stabilises
    the states the dynamics depend on and leaves the others (positions) free.

    The design uses the subsystem of the dynamics states (closed under the dynamics by their
    definition), Q = I on it and R = ``input_weight`` I, which keeps the gains moderate
    (PVTOL's fastest closed-loop pole is then about -29 rad/s, inside RK4's stability region
    at dt = 0.02).  The columns of K for the other states are zero.
    """
    states = list(system.dynamics_states)
    A, B, _ = linearise(system)
    gain = np.zeros((system.m, system.n))
    gain[:, states] = lqr(A[np.ix_(states, states)], B[states], np.eye(len(states)), input_weight * np.eye(system.m))
    return gain


def sample_references(
    system: ControlAffineSystem,
    runs: int,
    horizon: float = 10.0,
    dt: float = 0.01,
    amplitude: float = 0.1,
    frequencies: int = 10,
    seed: int = 0,
    stabilise: bool = True,
    check_inputs: bool | None = None,
    max_attempts: int = 50,
) -> NominalInput:
    """``runs`` reference trajectories that stay in X (dynamics states) and U on [0, horizon].

    Returns a :class:`NominalInput` with ``x0`` (runs, n) and an input signal giving (runs, m),
    held constant over each step of ``dt``.  ``check_inputs`` (default: whether the equilibrium
    input lies strictly inside U; the paper's Neural Lander and arm sets put it outside or on
    the boundary) also redraws references whose input leaves U.  Raises ``RuntimeError`` when fewer than
    ``runs`` valid draws are found in ``max_attempts`` rounds.
    """
    rng = np.random.default_rng(seed)
    u_eq = system.equilibrium_input()
    gain = lqr_gain(system) if stabilise else np.zeros((system.m, system.n))
    if check_inputs is None:
        check_inputs = bool(np.all((u_eq > system.U.low) & (u_eq < system.U.high)))
    states = list(system.dynamics_states)
    low, high = system.X.low[states], system.X.high[states]
    grid = time_grid(horizon, dt)
    found_x0: list[np.ndarray] = []
    found_u: list[np.ndarray] = []
    for _ in range(max_attempts):
        x0 = system.X0.sample(rng, runs)
        coefficients = rng.standard_normal((runs, frequencies, system.m))
        coefficients /= np.linalg.norm(coefficients, axis=1, keepdims=True)
        phases = rng.uniform(0, 2 * np.pi, (runs, frequencies, system.m))
        sinusoids = SinusoidalInputs(u_eq, amplitude, horizon, coefficients, phases)
        valid = np.ones(runs, dtype=bool)
        x = x0.copy()
        inputs = np.empty((runs, grid.size, system.m))
        for k, t in enumerate(grid):
            valid &= np.all((x[:, states] >= low) & (x[:, states] <= high), axis=1)
            u = sinusoids(t) + (x - system.equilibrium_state) @ gain.T
            if check_inputs:
                valid &= system.U.contains(u)
            inputs[:, k] = u
            # Rejected runs restart from x0 so that nothing overflows while the batch goes on.
            x = np.where(valid[:, None], x, x0)

            def rhs(s: float, y: np.ndarray, u: np.ndarray = u) -> np.ndarray:
                return system.xdot(y, u)

            x = rk4_step(rhs, t, x, dt)
        found_x0.append(x0[valid])
        found_u.append(inputs[valid])
        if sum(len(a) for a in found_x0) >= runs:
            break
    else:
        raise RuntimeError(
            f"{system.name}: found only {sum(len(a) for a in found_x0)} of {runs} reference "
            f"trajectories inside X and U in {max_attempts} rounds; lower the amplitude or the horizon"
        )
    x0 = np.concatenate(found_x0)[:runs]
    u_table = np.concatenate(found_u)[:runs]
    return NominalInput(x0=x0, input_signal=piecewise_constant_signal(grid, u_table), hold=True)

"""Linear tools at an operating point, with one sign convention: a gain K means u - u* = K (x - x*).

- :func:`linearise`: (A, B, Bw) of a system at its equilibrium (or any state and input).
- :func:`lqr`: the continuous LQR gain, optionally of ``A + shift I`` (a prescribed degree of
  stability: every closed-loop eigenvalue then has a real part below ``-shift``).
- :func:`zero_order_hold` and :func:`discrete_lqr`: the sampled model and its LQR gain.
- :func:`peak_gain`: the exact worst-case peak of an output of a stable linear loop under a
  bounded disturbance, the L1 norm of its impulse response (Balakrishnan and Boyd 1992).

Every LQR in tubeplan (the planner's guess, the simulator's references, the rope's expert, the
feedback frontier, the linear start of the trainer) goes through these.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg

from tubeplan.systems.base import ControlAffineSystem


def linearise(
    system: ControlAffineSystem, state: np.ndarray | None = None, inputs: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(A (n, n), B (n, m), Bw (n, p)) of ``system`` at ``state`` and ``inputs`` (default: its
    equilibrium and the input that holds it), w = 0; float64."""
    x = np.asarray(system.equilibrium_state if state is None else state, dtype=float)
    u = np.asarray(system.equilibrium_input(x) if inputs is None else inputs, dtype=float)
    A = np.array(system.casadi_functions["A"](x, u, np.zeros(system.p)), dtype=float)
    return A, np.asarray(system.B(x), dtype=float), np.asarray(system.Bw(x), dtype=float)


def lqr(A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray, shift: float = 0.0) -> np.ndarray:
    """K (m, n) minimising the integral of e^T Q e + v^T R v for e' = (A + shift I) e + B v with
    v = K e: K = -R^-1 B^T P. With ``shift`` > 0 every eigenvalue of A + B K has a real part
    below -shift (Anderson and Moore 1971)."""
    shifted = A + shift * np.eye(A.shape[0]) if shift else A
    P = scipy.linalg.solve_continuous_are(shifted, B, Q, R)
    if np.count_nonzero(R - np.diag(np.diag(R))) == 0:
        return -(B.T @ P) / np.diag(R)[:, None]  # a diagonal R: a division, correctly rounded
    return -np.linalg.solve(R, B.T @ P)


def zero_order_hold(A: np.ndarray, B: np.ndarray, step: float) -> tuple[np.ndarray, np.ndarray]:
    """(Ad, Bd) of e' = A e + B v with v held over ``step`` seconds."""
    n, m = B.shape
    block = np.zeros((n + m, n + m))
    block[:n, :n], block[:n, n:] = A, B
    exponential = scipy.linalg.expm(block * step)
    return exponential[:n, :n], exponential[:n, n:]


def discrete_lqr(Ad: np.ndarray, Bd: np.ndarray, Q: np.ndarray, R: np.ndarray) -> np.ndarray:
    """K (m, n) of the discrete LQR of (Ad, Bd): v_k = K e_k, K = -(R + Bd^T P Bd)^-1 Bd^T P Ad."""
    P = scipy.linalg.solve_discrete_are(Ad, Bd, Q, R)
    return -np.linalg.solve(R + Bd.T @ P @ Bd, Bd.T @ P @ Ad)


def impulse_response(
    closed: np.ndarray, channel: np.ndarray, output: np.ndarray, steps: int = 20_000
) -> tuple[np.ndarray, np.ndarray]:
    """Times (T,) and the impulse response (T, q, p) of output e -> ``output`` e of the loop
    e' = ``closed`` e + ``channel`` w, over ten times its slowest time constant."""
    decay = float(-np.linalg.eigvals(closed).real.max())
    if decay <= 0:
        raise ValueError(f"the loop is not stable: its slowest eigenvalue has real part {-decay:.3g}")
    horizon = 40.0 / decay
    times = np.linspace(0.0, horizon, steps + 1)
    step = scipy.linalg.expm(closed * (times[1] - times[0]))
    state = np.array(channel, dtype=float)
    response = np.empty((len(times), output.shape[0], channel.shape[1]))
    for k in range(len(times)):
        response[k] = output @ state
        state = step @ state
    return times, response


def peak_gain(closed: np.ndarray, channel: np.ndarray, output: np.ndarray, directions: int = 3600) -> float:
    """The largest ||output e(t)|| (Euclidean) over all t and all disturbances with ||w(t)|| <= 1
    (Euclidean) of e' = ``closed`` e + ``channel`` w from e(0) = 0: the L1 norm of the impulse
    response, max over unit d of the integral of ||d^T h(s)||. Exact up to the time grid (the
    trapezoid rule on 20,000 steps: a relative 4e-5 low where h changes sign every second) and,
    for outputs of two or three rows, the directions d searched (two rows: 360 angles, then
    ``directions`` / 10 about the best; three rows: ``directions`` points of a Fibonacci
    hemisphere); outputs of more rows raise."""
    times, response = impulse_response(closed, channel, output)
    q = output.shape[0]

    def largest(units: np.ndarray) -> tuple[float, np.ndarray]:
        """The largest L1 norm over the unit rows of ``units`` and the row that gives it."""
        best, best_unit = -1.0, units[0]
        for start in range(0, len(units), 256):  # (chunk, T, p) at a time: the whole grid is ~1 GB
            chunk = units[start : start + 256]
            along = np.linalg.norm(np.einsum("dq,tqp->dtp", chunk, response), axis=2)
            norms = np.trapezoid(along, times, axis=1)
            if norms.max() > best:
                best, best_unit = float(norms.max()), chunk[int(norms.argmax())]
        return best, best_unit

    if q == 1:
        return largest(np.ones((1, 1)))[0]
    if q == 2:
        # f(d) is a norm of d, so a coarse grid of angles, then a fine one about the best
        coarse = np.pi / 360
        angle = np.arange(360) * coarse
        _, unit = largest(np.stack([np.cos(angle), np.sin(angle)], axis=1))
        centre = float(np.arctan2(unit[1], unit[0]))
        fine = centre + np.linspace(-coarse, coarse, directions // 10 + 1)
        return largest(np.stack([np.cos(fine), np.sin(fine)], axis=1))[0]
    if q == 3:
        k = np.arange(directions) + 0.5
        polar = np.arccos(1.0 - k / directions)  # a hemisphere suffices: f(-d) = f(d)
        azimuth = np.pi * (1.0 + 5.0**0.5) * k
        sphere = np.stack([np.sin(polar) * np.cos(azimuth), np.sin(polar) * np.sin(azimuth), np.cos(polar)], axis=1)
        return largest(sphere)[0]
    raise ValueError(f"peak_gain: outputs of {q} rows are not supported (1 to 3)")


def hover_peaks(
    system: ControlAffineSystem, gain: np.ndarray, outputs: dict[str, tuple[np.ndarray, np.ndarray]]
) -> dict[str, float | None]:
    """The exact worst-case peak per unit sigma of each output (name -> (C (q, n), D (q, m))) of
    ``system`` linearised at its equilibrium in closed loop with u - u* = ``gain`` (m, n) (x - x*):
    :func:`peak_gain` of (A + B K, Bw, C + D K). None where an output has more than three rows or
    the loop is not stable there."""
    A, B, Bw = linearise(system)
    closed = A + B @ gain
    peaks: dict[str, float | None] = {}
    for name, (C, D) in outputs.items():
        try:
            peaks[name] = peak_gain(closed, Bw, C + D @ gain)
        except ValueError:
            peaks[name] = None
    return peaks

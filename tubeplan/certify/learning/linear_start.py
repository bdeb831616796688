"""A start for the networks from the linearisation at the equilibrium: an LQR gain K0 and the
constant metric W0 of its closed loop, which certify contraction at the training rate near the
equilibrium before any training.

Random networks start far from any certificate, and on stiff, high-dimensional systems (the
22-state rope) the eigen objective does not find one from there: C1 stayed violated at every
sample through training even on a box where this linear pair satisfies it (docs/rope.md).
Starting from the pair, training has to widen a certificate instead of finding one.

- K0: the LQR of (A + 2 rate I, B) at the equilibrium with Bryson's weights (Q = diag(1 / h_x^2)
  over the certified domain's half-widths, R = diag(1 / h_u^2)), so that every mode of
  A + B K0 decays faster than 2 rate.
- W0 = c M0^-1, M0 solving (A_cl + 1.5 rate I)^T M + M (A_cl + 1.5 rate I) = -I, so that
  A_cl^T M0 + M0 A_cl + 2 rate M0 = -I - rate M0 < 0: the conditions' Q (rate M) and, by
  congruence with W0, C3 (2 rate W) hold at the equilibrium for a constant metric. The scale c,
  which C1 (mu = 1, its disturbance block fixed) and C3 feel in opposite directions, is the one
  leaving both the most room there, with W0 >= 2 w_lb I.
- The networks' last layers are set so that, before training, W(x) = W0 exactly and
  u = u* + a_u tanh(K0 (x - x*) / a_u): the controller's Jacobian at x = x* is K0, and a_u (ten
  times the largest |K0 e| over the error box) keeps the tanh within 1% of linear there. (At
  twice, the tanh's lower slope at the box's edge broke the pair's certificate at half the
  samples of the rope's smallest box.)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg
import torch

from tubeplan.certify.learning.networks import DualMetric, TrackingController
from tubeplan.systems.base import ControlAffineSystem
from tubeplan.systems.linear import linearise, lqr


@dataclass(frozen=True)
class LinearStart:
    """The linear pair and the slowest decay of its closed loop."""

    gain: np.ndarray
    """K0, (m, n): u - u* = K0 (x - x*) near the equilibrium."""
    metric: np.ndarray
    """W0, (n, n), symmetric positive definite."""
    slowest_decay: float
    """-max Re eig(A + B K0), 1/s."""


def linear_start(system: ControlAffineSystem, rate: float, w_lb: float, mu_trained: bool = False) -> LinearStart:
    """The LQR gain and constant metric described in the module docstring; ``rate`` is the
    contraction rate trained at (the conditions' lambda); ``mu_trained``: mu is trained, so C1's
    disturbance block does not bind the metric's scale (mu absorbs it)."""
    A, B, _ = linearise(system)
    state_weight = np.diag(1.0 / np.asarray(system.X.half_width, dtype=float) ** 2)
    input_weight = np.diag(1.0 / np.asarray(system.U.half_width, dtype=float) ** 2)
    # The LQR of (A + 2 rate I, B): every closed-loop eigenvalue of A + B K0 has a real part below
    # -2 rate, whatever the weights (a prescribed degree of stability).
    gain = lqr(A, B, state_weight, input_weight, shift=2.0 * rate)
    closed = A + B @ gain
    decay = float(-np.linalg.eigvals(closed).real.max())
    shifted = closed + 1.5 * rate * np.eye(system.n)
    # -I, not Bryson's -D: on the true rope, -D gives tubes at the equilibrium about half as large
    # (experiments/rope_certificate_probes.py ellipsoid) but left Q > 0 at 1% of its 2% box's samples,
    # where -I holds at all of them.
    M = scipy.linalg.solve_continuous_lyapunov(shifted.T, -np.eye(system.n))
    M = 0.5 * (M + M.T)
    W = np.linalg.inv(M)
    W = 0.5 * (W + W.T)
    W *= _best_scale(system, closed, W, rate, w_lb, mu_trained)
    return LinearStart(gain=gain, metric=W, slowest_decay=decay)


def _best_scale(
    system: ControlAffineSystem, closed: np.ndarray, W: np.ndarray, rate: float, w_lb: float, mu_trained: bool
) -> float:
    """The factor c of W that leaves the most room in C1 (mu = 1; Q alone when mu is trained) and
    C3 at the equilibrium, their largest eigenvalues scaling as 1/c and c, with c W >= 2 w_lb I.
    (The eigen objective's hinges have an absolute margin, so the scale matters to training even
    though the signs the verifier checks do not depend on it.)"""
    x0 = np.asarray(system.equilibrium_state, dtype=float)
    M = np.linalg.inv(W)
    MBw = M @ np.asarray(system.Bw(x0), dtype=float)
    Q = closed.T @ M + M @ closed + rate * M
    # C3 reads df/dx; on the annihilator of B the closed loop's B K drops out, so closed serves.
    annihilator = scipy.linalg.null_space(np.asarray(system.B(x0), dtype=float).T)
    dual = annihilator.T @ (closed @ W + W @ closed.T + 2.0 * rate * W) @ annihilator
    dual_max = float(np.linalg.eigvalsh(0.5 * (dual + dual.T)).max())

    def first_max(c: float) -> float:
        if mu_trained:
            return float(np.linalg.eigvalsh(Q / c).max())
        c1 = np.block([[Q / c, MBw / c], [MBw.T / c, -np.eye(MBw.shape[1])]])
        return float(np.linalg.eigvalsh(c1).max())

    def room(c: float) -> float:
        return -max(first_max(c), c * dual_max)

    smallest = 2.0 * w_lb / np.linalg.eigvalsh(W).min()
    candidates = smallest * np.logspace(0, 8, 161)
    return float(max(candidates, key=room))


def apply_linear_start(
    start: LinearStart, metric: DualMetric, controller: TrackingController, error_half_widths: np.ndarray
) -> None:
    """Set the networks' last layers so that W(x) = W0 and du/dx = K0 at x = x* (in place)."""
    order = metric.order.numpy()
    sorted_metric = start.metric[np.ix_(order, order)] - metric.w_lb * np.eye(metric.n)
    factor = np.linalg.cholesky(sorted_metric)  # lower triangular: the top block's zeros hold
    nu, n = metric.nu, metric.n
    with torch.no_grad():
        _set_constant(metric.top_net, factor[:nu, :nu].reshape(-1))
        if metric.bottom_net is not None:
            _set_constant(metric.bottom_net, factor[nu:, :].reshape(-1))
        m, width = controller.m, controller.width
        reach = float((np.abs(start.gain) @ np.asarray(error_half_widths, dtype=float)).max())
        scale = max(10.0 * reach, 1e-6)
        phi1 = np.zeros((width, n))
        phi1[:m] = start.gain / scale
        phi2 = np.zeros((m, width))
        phi2[:, :m] = scale * np.eye(m)
        _set_constant(controller.phi1, phi1.reshape(-1))
        _set_constant(controller.phi2, phi2.reshape(-1))


def _set_constant(network: torch.nn.Sequential, value: np.ndarray) -> None:
    last = network[-1]
    assert isinstance(last, torch.nn.Linear) and last.out_features == value.size
    last.weight.zero_()
    last.bias.copy_(torch.as_tensor(value, dtype=last.bias.dtype))

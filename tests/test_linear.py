"""The linear tools (tubeplan.systems.linear): known answers for the linearisation, the LQR gains
and their sign convention, the sampled model, and the exact worst-case peak."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg

from tubeplan.systems import get_system
from tubeplan.systems.linear import discrete_lqr, hover_peaks, linearise, lqr, peak_gain, zero_order_hold


def test_linearisation_matches_finite_differences():
    pvtol = get_system("pvtol")
    A, B, Bw = linearise(pvtol)
    x0, u0 = pvtol.equilibrium_state, pvtol.equilibrium_input()
    step = 1e-6
    columns = [(pvtol.xdot(x0 + step * e, u0) - pvtol.xdot(x0 - step * e, u0)) / (2 * step) for e in np.eye(pvtol.n)]
    np.testing.assert_allclose(A, np.stack(columns, axis=1), atol=1e-7)
    np.testing.assert_allclose(B, pvtol.B(x0))
    np.testing.assert_allclose(Bw, pvtol.Bw(x0))


def test_lqr_convention_and_prescribed_degree_of_stability():
    pvtol = get_system("pvtol")
    A, B, _ = linearise(pvtol)
    Q, R = np.eye(pvtol.n), 0.5 * np.eye(pvtol.m)
    K = lqr(A, B, Q, R)
    # u - u* = K (x - x*): A + B K is the closed loop, and K is the Riccati gain -R^-1 B^T P
    P = scipy.linalg.solve_continuous_are(A, B, Q, R)
    np.testing.assert_allclose(K, -np.linalg.solve(R, B.T @ P), rtol=1e-12)
    assert np.linalg.eigvals(A + B @ K).real.max() < 0
    shifted = lqr(A, B, Q, R, shift=1.5)
    assert np.linalg.eigvals(A + B @ shifted).real.max() < -1.5
    full = np.array([[1.0, 0.3], [0.3, 2.0]])  # a non-diagonal R takes the solve
    np.testing.assert_allclose(
        lqr(A, B, Q, full), -np.linalg.solve(full, B.T @ scipy.linalg.solve_continuous_are(A, B, Q, full))
    )


def test_zero_order_hold_of_an_integrator_and_its_discrete_lqr():
    Ad, Bd = zero_order_hold(np.array([[0.0, 1.0], [0.0, 0.0]]), np.array([[0.0], [1.0]]), 0.1)
    np.testing.assert_allclose(Ad, [[1.0, 0.1], [0.0, 1.0]], atol=1e-15)
    np.testing.assert_allclose(Bd, [[0.005], [0.1]], atol=1e-15)
    K = discrete_lqr(Ad, Bd, np.eye(2), np.eye(1))
    assert np.abs(np.linalg.eigvals(Ad + Bd @ K)).max() < 1


def test_peak_of_a_first_order_loop_is_its_dc_gain():
    # e' = -a e + w, |w| <= 1: the worst case is the constant push, 1 / a
    assert peak_gain(np.array([[-2.0]]), np.array([[1.0]]), np.array([[1.0]])) == pytest.approx(0.5, rel=1e-6)


def test_peak_of_an_oscillating_loop_beats_its_dc_gain_and_matches_a_bang_bang_simulation():
    # a lightly damped mode: the impulse response changes sign, so the worst w is bang-bang
    # (w(t) = sign h(T - t)), and its peak is the L1 norm, above the constant push's 1 / w0^2
    omega, zeta = 2.0, 0.1
    closed = np.array([[0.0, 1.0], [-(omega**2), -2 * zeta * omega]])
    channel, output = np.array([[0.0], [1.0]]), np.array([[1.0, 0.0]])
    peak = peak_gain(closed, channel, output)
    assert peak > 1.5 / omega**2
    dt, horizon = 1e-3, 40.0
    times = np.arange(0.0, horizon, dt)
    step = scipy.linalg.expm(closed * dt)
    response, h = channel[:, 0].copy(), np.empty(len(times))
    for k in range(len(times)):
        h[k] = output[0] @ response
        response = step @ response
    w = np.sign(h[::-1])
    e = np.zeros(2)
    Ad, Bd = zero_order_hold(closed, channel, dt)
    for value in w:
        e = Ad @ e + Bd[:, 0] * value
    assert abs(output[0] @ e) == pytest.approx(peak, rel=2e-3)


def test_peak_of_a_two_row_output_is_the_largest_direction():
    # e' = -e + [1, 1] w, z = e: ||z|| peaks along (1, 1), at sqrt(2)
    closed, channel = -np.eye(2), np.ones((2, 1))
    assert peak_gain(closed, channel, np.eye(2)) == pytest.approx(np.sqrt(2), rel=1e-6)
    three = peak_gain(-np.eye(3), np.ones((3, 1)), np.eye(3), directions=20_000)
    assert three == pytest.approx(np.sqrt(3), rel=1e-3) and three <= np.sqrt(3) * (1 + 1e-6)


def test_peaks_refuse_an_unstable_loop_and_wide_outputs():
    with pytest.raises(ValueError, match="not stable"):
        peak_gain(np.array([[0.5]]), np.array([[1.0]]), np.array([[1.0]]))
    with pytest.raises(ValueError, match="4 rows"):
        peak_gain(-np.eye(4), np.ones((4, 1)), np.eye(4))
    pvtol = get_system("pvtol")
    open_loop = hover_peaks(pvtol, np.zeros((pvtol.m, pvtol.n)), {"px": (np.eye(pvtol.n)[[0]], np.zeros((1, pvtol.m)))})
    assert open_loop == {"px": None}  # PVTOL at hover without feedback is not stable


def test_hover_peaks_of_an_lqr_on_pvtol():
    pvtol = get_system("pvtol")
    A, B, Bw = linearise(pvtol)
    K = lqr(A, B, np.eye(pvtol.n), np.eye(pvtol.m))
    outputs = {name: (pvtol.output(name).C, pvtol.output(name).D) for name in ("position", "input", "vz")}
    peaks = hover_peaks(pvtol, K, outputs)
    # w pushes vx alone at hover and the loop decouples: vz never moves, px does
    assert peaks["vz"] == pytest.approx(0.0, abs=1e-12)
    assert peaks["position"] == pytest.approx(peak_gain(A + B @ K, Bw, np.eye(pvtol.n)[[0]]), rel=1e-9)
    assert peaks["input"] > 0

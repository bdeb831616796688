"""Interval enclosures, second-order jets and the continuum (cell) certificate of RCCM-P models."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import torch
from torch.func import hessian, jacrev

from tubeplan.certify.certification.conditions import sample_terms
from tubeplan.certify.certification.continuum import (
    ContinuumCertificate,
    ContinuumError,
    build_continuum_problem,
    c1_matrix_points,
    cell_bound_c1,
    cell_bound_c2,
    cell_bound_w,
    certify_continuum,
    certify_w,
    continuum_problem,
    metric_points,
)
from tubeplan.certify.certification.intervals import JET_OPS, Interval, Jet2, as_jet
from tubeplan.certify.models.model_file import load_model
from tubeplan.certify.rccm.polynomial import PolynomialBasis
from tubeplan.certify.rccm.problem import GridPoints, c1_data, symmetric_basis
from tubeplan.systems import get_system

PVTOL = get_system("pvtol")
SHIPPED = str(Path(__file__).resolve().parents[1] / "models" / "pvtol_rccm_position_input.safetensors")


@pytest.fixture(scope="module")
def shipped():
    model = load_model(SHIPPED)
    return model, continuum_problem(model)


def random_interval(rng, shape, spread=3.0, width=1.0):
    lo = rng.uniform(-spread, spread, shape)
    return Interval(lo, lo + rng.uniform(0, width, shape))


def sample_in(rng, interval: Interval, count: int) -> np.ndarray:
    return interval.lo + (interval.hi - interval.lo) * rng.random((count, *interval.shape))


# ---- intervals ---------------------------------------------------------------------------------
def test_interval_arithmetic_encloses_point_values():
    rng = np.random.default_rng(0)
    a, b = random_interval(rng, (50,)), random_interval(rng, (50,))
    c = rng.normal(size=50)
    xa, xb = sample_in(rng, a, 200), sample_in(rng, b, 200)
    cases = [
        (a + b, xa + xb),
        (a - b, xa - xb),
        (-a, -xa),
        (a * b, xa * xb),
        (a * c, xa * c),
        (c * a, c * xa),
        (2.0 - a, 2.0 - xa),
        (c + a, c + xa),
        (a.sin(), np.sin(xa)),
        (a.cos(), np.cos(xa)),
        (a**2, xa**2),
        (a**3, xa**3),
        (a**0, xa**0),
    ]
    for enclosure, values in cases:
        assert np.all(enclosure.contains(values, 1e-12)), enclosure


def test_interval_matmul_and_transpose():
    rng = np.random.default_rng(1)
    A, B = random_interval(rng, (4, 3, 5)), random_interval(rng, (4, 5, 2))
    C = rng.normal(size=(5, 2))
    for _ in range(50):
        a, b = sample_in(rng, A, 1)[0], sample_in(rng, B, 1)[0]
        assert np.all((A @ B).contains(a @ b, 1e-12))
        assert np.all((A @ C).contains(a @ C, 1e-12))
        assert np.all((C.T @ A.transpose()).contains(C.T @ np.swapaxes(a, -1, -2), 1e-12))
    assert A.transpose().shape == (4, 5, 3) and A.mT.shape == (4, 5, 3)
    point = Interval(rng.normal(size=(3, 3)))
    assert np.array_equal((point @ point).lo, point.lo @ point.lo)


def test_sin_cos_extrema():
    pi = math.pi
    s = Interval(
        [0.0, pi / 2 - 0.1, -pi / 2 - 0.1, 0.1, 2 * pi + pi / 2 - 0.01, -3 * pi / 2 - 0.1, 0.0],
        [pi, pi / 2 + 0.1, -pi / 2 + 0.1, 0.2, 2 * pi + pi / 2 + 0.01, -3 * pi / 2 + 0.1, 2 * pi],
    ).sin()
    assert s.hi[0] == 1.0 and s.lo[0] == pytest.approx(0.0, abs=1e-15)
    assert s.hi[1] == 1.0 and s.lo[1] == pytest.approx(math.sin(pi / 2 - 0.1))
    assert s.lo[2] == -1.0 and s.hi[2] == pytest.approx(math.sin(-pi / 2 + 0.1))
    assert (s.lo[3], s.hi[3]) == (math.sin(0.1), math.sin(0.2))  # monotone piece: the end points
    assert s.hi[4] == 1.0  # k = 1
    assert s.hi[5] == 1.0  # -3 pi / 2 = pi / 2 - 2 pi: k = -1
    assert (s.lo[6], s.hi[6]) == (-1.0, 1.0)  # width 2 pi
    c = Interval([-0.1, pi - 0.1, 3 * pi - 0.1, 1.0, -10.0], [0.1, pi + 0.1, 3 * pi + 0.1, 2.0, 10.0]).cos()
    assert c.hi[0] == 1.0 and c.lo[0] == pytest.approx(math.cos(0.1))
    assert c.lo[1] == -1.0 and c.lo[2] == -1.0
    assert (c.lo[3], c.hi[3]) == (math.cos(2.0), math.cos(1.0))
    assert (c.lo[4], c.hi[4]) == (-1.0, 1.0)
    with pytest.raises(ValueError):
        Interval([1.0], [0.0])


# ---- jets ----------------------------------------------------------------------------------------
def _pvtol_jets(values):
    """f and Bw of PVTOL on jets in (phi, vx, vz, phidot); values: 4 Intervals or arrays (N,)."""
    jets = Jet2.variables(values)
    shape = np.shape(values[0].lo if isinstance(values[0], Interval) else values[0])
    constant = [Jet2.constant(Interval(np.zeros(shape)) if isinstance(values[0], Interval) else np.zeros(shape), 4)] * 2
    components = constant + jets
    interval = isinstance(values[0], Interval)
    f = [as_jet(e, 4, shape, interval) for e in PVTOL._f(components, JET_OPS)]
    Bw = [as_jet(row[0], 4, shape, interval) for row in PVTOL._Bw(components, JET_OPS)]
    return f, Bw


def _torch_derivatives(point):
    """Value, gradient and Hessian of f_i + 0.7 Bw_i (PVTOL) in (phi, vx, vz, phidot), torch autograd."""

    def rate(z):
        x = torch.cat([torch.zeros(2, dtype=z.dtype), z])
        return PVTOL.f(x) + 0.7 * PVTOL.Bw(x)[:, 0]

    z = torch.as_tensor(point)
    return rate(z).numpy(), jacrev(rate)(z).numpy(), hessian(rate)(z).numpy()


def test_jet_enclosures_contain_point_derivatives():
    rng = np.random.default_rng(2)
    boxes = [random_interval(rng, (20,), spread=1.5, width=0.6) for _ in range(4)]
    f, Bw = _pvtol_jets(boxes)
    rates = [fi + bi * 0.7 for fi, bi in zip(f, Bw)]
    for _ in range(8):
        index = rng.integers(20)
        point = np.array([sample_in(rng, box[index], 1)[0] for box in boxes])
        value, grad, hess = _torch_derivatives(point)
        for i, jet in enumerate(rates):
            assert jet.value[index].contains(value[i], 1e-12)
            assert np.all(jet.grad[index].contains(grad[i], 1e-12))
            assert np.all(jet.hess[index].contains(hess[i], 1e-12))


def test_point_jets_match_autograd_and_products():
    rng = np.random.default_rng(3)
    point = rng.uniform(-1, 1, (1, 4))
    f, Bw = _pvtol_jets(list(point.T))
    value, grad, hess = _torch_derivatives(point[0])
    for i, (fi, bi) in enumerate(zip(f, Bw)):
        jet = fi + bi * 0.7
        np.testing.assert_allclose(jet.value[0], value[i], atol=1e-12)
        np.testing.assert_allclose(jet.grad[0], grad[i], atol=1e-12)
        np.testing.assert_allclose(jet.hess[0], hess[i], atol=1e-12)
    # powers and products of interval jets against finite differences of a polynomial
    a, b = Jet2.variables([Interval([0.3]), Interval([-0.4])])
    p = (a**3) * b - 2.0 * a * (b**2) + 1.5

    def poly(u, v):
        return u**3 * v - 2 * u * v**2 + 1.5

    u, v, h = 0.3, -0.4, 1e-4
    np.testing.assert_allclose(p.value.lo, poly(u, v))
    np.testing.assert_allclose(p.grad.lo[0], [3 * u**2 * v - 2 * v**2, u**3 - 4 * u * v])
    fd = (poly(u + h, v + h) - poly(u + h, v - h) - poly(u - h, v + h) + poly(u - h, v - h)) / (4 * h * h)
    np.testing.assert_allclose(p.hess.lo[0, 0, 1], fd, rtol=1e-6)


def test_jet_ops_refuse_relu_networks():
    with pytest.raises(NotImplementedError, match="relu_mlp"):
        JET_OPS.relu_mlp([], [])


# ---- the cell certificate ----------------------------------------------------------------------
def _points_in_cell(problem, low, high, vertex, count, seed=0):
    rng = np.random.default_rng(seed)
    g = low + (high - low) * rng.random((count, len(low)))
    corners = np.array([[low[0], low[1]], [low[0], high[1]], [high[0], low[1]], [high[0], high[1]]])
    g = np.vstack([g, corners, 0.5 * (low + high)])
    x = np.tile(problem.system.X.center, (len(g), 1))
    x[:, list(problem.grid)] = g
    x[:, list(problem.vertex)] = vertex[: len(problem.vertex)]
    w = np.zeros((len(g), problem.system.p))
    w[:, list(problem.w_vertex)] = vertex[len(problem.vertex) :]
    return x, w


def _lambda_max(problem, x, w, mu):
    return np.linalg.eigvalsh(c1_matrix_points(problem, x, w, mu))[..., -1]


def test_c1_points_match_sdp_data_and_verifier(shipped):
    model, problem = shipped
    rng = np.random.default_rng(4)
    x = PVTOL.X.sample(rng, 6)
    w = rng.uniform(-1, 1, (6, 1))
    C = c1_matrix_points(problem, x, w, 0.5)
    linear, constant, _ = c1_data(PVTOL, problem.basis, GridPoints(x, w, x), problem.lam)
    upper = [(k, i, j) for k in range(problem.basis.size) for i in range(6) for j in range(i, 6)]
    assert len(upper) == problem.basis.size * len(symmetric_basis(6))
    theta = np.concatenate(
        [[problem.W_coefficients[k, i, j] for k, i, j in upper], problem.Y_coefficients.ravel(), [0.5, 0.0]]
    )
    np.testing.assert_allclose(C, (linear @ theta + constant).reshape(6, 7, 7), atol=1e-9)
    xt = torch.as_tensor(x)
    terms = sample_terms(
        PVTOL,
        model.metric,
        model.controller,
        xt,
        xt,
        torch.zeros(6, 2),
        torch.as_tensor(w),
        problem.lam,
        gain=model.gain,
    )
    np.testing.assert_allclose(C[:, :6, :6], (terms.W @ terms.Q @ terms.W).numpy(), atol=1e-8)
    W, _ = metric_points(problem, x)
    np.testing.assert_allclose(W, terms.W.numpy(), atol=1e-12)


def test_cell_bound_rejects_a_violating_cell(shipped):
    """A planted violation: the shipped metric with its gain weakened to a tenth (Y / 10) no longer
    contracts the open-loop-unstable PVTOL in part of X; the bound of a small cell around the worst
    point of a coarse search is positive and encloses every value sampled in the cell."""
    model, _ = shipped
    problem = build_continuum_problem(
        PVTOL,
        model.metric.basis,
        model.metric.W_coefficients.numpy(),
        0.1 * model.metric.Y_coefficients.numpy(),
        model.lam,
        model.sigma,
    )
    mu = model.record.sdp["grid_mu"]
    vertex = np.array([1.0, math.pi / 3, -1.0])  # vz, phidot, w
    phi, vx = np.meshgrid(np.linspace(-0.9, 0.9, 13), np.linspace(-1.8, 1.8, 13), indexing="ij")
    grid = np.stack([phi.ravel(), vx.ravel()], axis=1)
    values = [_lambda_max(problem, *_points_in_cell(problem, g, g, vertex, 0), mu)[-1] for g in grid]
    point = grid[int(np.argmax(values))]
    x, w = _points_in_cell(problem, point, point, vertex, 0)
    true_value = _lambda_max(problem, x[-1:], w[-1:], mu)[0]
    assert true_value > 0.04
    low, high = point - 0.004, point + 0.004
    bounds = cell_bound_c1(problem, low[None], high[None], vertex[None], mu)
    assert bounds.bound[0] > 0
    xs, ws = _points_in_cell(problem, low, high, vertex, 200)
    assert bounds.bound[0] >= _lambda_max(problem, xs, ws, mu).max() >= true_value


def test_cell_bound_accepts_a_cell_with_margin(shipped):
    model, problem = shipped
    mu = model.record.sdp["grid_mu"]
    vertex = np.array([1.0, -math.pi / 3, -1.0])
    centre, half = np.array([0.83775804, -1.7]), np.array([0.005, 0.01])
    xs, ws = _points_in_cell(problem, centre - half, centre + half, vertex, 300)
    sampled = _lambda_max(problem, xs, ws, mu).max()
    assert sampled < -0.25
    bounds = cell_bound_c1(problem, (centre - half)[None], (centre + half)[None], vertex[None], mu)
    assert sampled <= bounds.bound[0] < 0


def test_cell_bounds_enclose_dense_samples(shipped):
    model, problem = shipped
    mu = model.record.sdp["grid_mu"]
    rng = np.random.default_rng(5)
    count = 12
    size = np.array([0.02, 0.04])
    lows = problem.grid_low + (problem.grid_high - problem.grid_low - size) * rng.random((count, 2))
    highs = lows + size * rng.uniform(0.2, 1.0, (count, 2))
    vertices = problem.vertices[rng.integers(len(problem.vertices), size=count)]
    c1 = cell_bound_c1(problem, lows, highs, vertices, mu)
    c2 = cell_bound_c2(problem, lows, highs, PVTOL.output("position,input"), 0.55)
    w_bound = cell_bound_w(problem, lows, highs)
    for i in range(count):
        xs, ws = _points_in_cell(problem, lows[i], highs[i], vertices[i], 150, seed=i)
        assert c1.bound[i] >= _lambda_max(problem, xs, ws, mu).max() - 1e-12
        assert c1.centre_value[i] <= c1.bound[i]
        W, Y = metric_points(problem, xs)
        assert w_bound.bound[i] <= np.linalg.eigvalsh(W)[:, 0].min() + 1e-12
        out = PVTOL.output("position,input")
        G = np.einsum("ki,nij->nkj", out.C, W) + np.einsum("ki,nij->nkj", out.D, Y)
        top = np.concatenate([problem.lam * W, np.swapaxes(G, 1, 2)], axis=2)
        bottom = np.concatenate([G, np.broadcast_to(0.55 * np.eye(4), (len(W), 4, 4))], axis=2)
        assert c2.bound[i] <= np.linalg.eigvalsh(np.concatenate([top, bottom], axis=1))[:, 0].min() + 1e-12


def test_overestimate_shrinks_quadratically(shipped):
    model, problem = shipped
    mu = model.record.sdp["grid_mu"]
    vertex = problem.vertices[1]
    centre, shape = np.array([0.3, 0.7]), np.array([1.0, 2.0])
    overestimates, plain = [], []
    for half in (0.04, 0.02, 0.01):
        low, high = centre - half * shape, centre + half * shape
        bounds = cell_bound_c1(problem, low[None], high[None], vertex[None], mu)
        xs, ws = _points_in_cell(problem, low, high, vertex, 600)
        sampled = _lambda_max(problem, xs, ws, mu).max()
        overestimates.append(bounds.bound[0] - sampled)
        plain.append(bounds.affine[0] + bounds.remainder[0] - sampled)
    ratios = np.array(plain[:-1]) / np.array(plain[1:])
    assert np.all((ratios > 3.0) & (ratios < 5.5)), ratios  # halving the cell quarters the excess
    assert np.all(np.array(overestimates) <= np.array(plain) + 1e-6)  # the better of the two forms


def test_certificate_round_trip_and_report(shipped):
    model, problem = shipped
    cert = certify_continuum(model, outputs=["position"], initial_cells=4, max_depth=1, sample_points=9, eps=(0.05,))
    assert not cert.certified  # a depth-1 refinement of 4 x 4 cells is far too coarse to prove it
    assert cert.c1.uncertified > 0 and cert.c1.worst and cert.c1.bound > 0
    data = json.loads(json.dumps(cert.as_dict()))
    again = ContinuumCertificate.from_dict(data)
    assert again.as_dict() == cert.as_dict()
    assert set(again.tubes) == {"position"} and again.coordinates["grid"] == ["phi", "vx"]


def test_w_is_certified_positive_over_the_continuum(shipped):
    _, problem = shipped
    report = certify_w(problem, cells=16, max_depth=6)
    assert report.certified and report.bound > 0


def test_refuses_models_it_cannot_handle(shipped, fixture_model):
    model, problem = shipped
    with pytest.raises(ContinuumError, match="RCCM-P"):
        continuum_problem(load_model(fixture_model))
    actuated = PolynomialBasis((4,), (0.0,), (1.0,), 1)  # vz is actuated: Wdot would involve u
    with pytest.raises(ContinuumError, match="actuated"):
        build_continuum_problem(PVTOL, actuated, np.zeros((2, 6, 6)), np.zeros((2, 2, 6)), 1.0, 1.0)
    arm = get_system("two_link_arm")
    with pytest.raises(ContinuumError, match="constant input matrix"):
        build_continuum_problem(
            arm, PolynomialBasis((0,), (0.0,), (1.0,), 1), np.zeros((2, 4, 4)), np.zeros((2, 2, 4)), 1.0, 1.0
        )

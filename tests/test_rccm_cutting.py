"""The RCCM-P SDP by sampled cutting planes (scheme: cutting_plane): its conic data against the
dense scheme's, its vertex reduction, its rounds, the certified domain, and the Quadrotor."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from tubeplan.certify.models.model_file import RCCMModel, load_model, save_model
from tubeplan.certify.models.values import model_record
from tubeplan.certify.rccm.cutting import (
    ConicBlocks,
    c1_matrices,
    cutting_coordinates,
    expand_vertices,
    metric_points,
    solve_blocks,
    triangle_vector,
    vertex_table,
)
from tubeplan.certify.rccm.polynomial import PolynomialMetric
from tubeplan.certify.rccm.problem import c1_data
from tubeplan.certify.rccm.sdp import GridPoints, RCCMConfig, build_problem, make_basis, search_metric
from tubeplan.systems import get_system

PVTOL = get_system("pvtol")
QUADROTOR = get_system("quadrotor")


def test_triangles_are_in_clarabels_order_and_scale():
    from scipy import sparse

    # minimise t subject to [[t, 0, 1], [0, 1, 0], [1, 0, 1]] >= 0: t = 1 (the (0, 2) entry sits
    # fourth in the column-major upper triangle, with sqrt 2)
    constant = np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [1.0, 0.0, 1.0]]).reshape(1, -1)
    t = np.zeros((1, 9))
    t[0, 0] = 1.0
    blocks = ConicBlocks()
    # variables theta = [t, mu, alpha]: the solver minimises alpha >= mu >= 0, so tie alpha to t
    A = -sparse.csr_matrix(np.stack([triangle_vector(t, 3), np.zeros(6), np.zeros(6)], axis=1))
    blocks.add(A, triangle_vector(constant, 3), 3, 1)
    tie = sparse.csr_matrix(np.array([[1.0, 0.0, -1.0]]))  # alpha - t >= 0 as a 1 x 1 PSD cone
    blocks.add(tie, np.zeros(1), 1, 1)
    status, theta, _ = solve_blocks(blocks, 3)
    assert status == "optimal" and theta is not None
    assert theta[0] == pytest.approx(1.0, abs=1e-6) and theta[-1] == pytest.approx(1.0, abs=1e-6)
    assert triangle_vector(constant, 3).tolist() == pytest.approx([0, 0, 1, np.sqrt(2), 0, 1])


@pytest.mark.slow
def test_with_the_dense_schemes_points_both_schemes_give_the_same_alpha():
    config = RCCMConfig(degree=2, grid=3, lambdas=[1.2])
    dense = search_metric(config)
    cut = search_metric(config.model_copy(update={"scheme": "cutting_plane", "cut_rounds": 0, "cut_samples": 10}))
    assert (
        dense.coordinates == cut.coordinates == {"grid": ["phi", "vx"], "vertex": ["vz", "phidot", "w0"], "unused": []}
    )
    assert cut.best.alpha == pytest.approx(dense.best.alpha, rel=1e-6)
    assert cut.best.rounds[0]["c1_points"] == 9 * 8 and cut.best.rounds[0]["metric_points"] == 9


def test_direct_evaluation_equals_the_sdp_maps():
    basis = make_basis(QUADROTOR, 1)
    rng = np.random.default_rng(0)
    x = QUADROTOR.X.sample(rng, 5)
    w = rng.uniform(-1, 1, (5, 3))
    lam = 0.7
    linear, constant, dim = c1_data(QUADROTOR, basis, GridPoints(x, w, x), lam)
    theta = rng.standard_normal(dim)
    problem = build_problem(PVTOL, RCCMConfig(degree=2, grid=2), lam)  # only for unpack's layout
    problem.basis, problem.n, problem.m, problem.dim = basis, QUADROTOR.n, QUADROTOR.m, dim
    W, Y, mu, _ = problem.unpack(theta)
    mapped = (np.einsum("pij,j->pi", linear, theta) + constant).reshape(5, 13, 13)
    direct = c1_matrices(QUADROTOR, basis, W, Y, mu, lam, x, w)
    assert np.allclose(0.5 * (mapped + mapped.transpose(0, 2, 1)), direct, atol=1e-10)


def test_a_degree_one_quadrotor_metric_takes_the_velocities_at_their_vertices():
    basis = make_basis(QUADROTOR, 1)
    coordinates = cutting_coordinates(QUADROTOR, basis, 1.0, 1.0)
    assert coordinates.describe(QUADROTOR) == {
        "grid": ["phi", "theta"],
        "vertex": ["vx", "vy", "vz", "f", "w0", "w1", "w2"],
        "unused": [],
    }
    vertices = vertex_table(QUADROTOR, coordinates, 1.0)
    assert vertices.shape == (128, 7)
    assert len(metric_points(QUADROTOR, basis, coordinates, 9)) == 8  # W and C2d: the corners of v
    # multi-affine in the vertex coordinates: lambda_max(C1d) inside their box never exceeds its
    # largest value over the vertices (random coefficients, random attitudes)
    rng = np.random.default_rng(1)
    K = basis.size
    root = rng.standard_normal((K, 10, 10))
    W = np.einsum("kij,klj->kil", root, root) / 10 + np.eye(10)[None]
    Y = rng.standard_normal((K, 4, 10))
    for _ in range(3):
        base = QUADROTOR.X.sample(rng, 1)
        x, w = expand_vertices(QUADROTOR, coordinates, base, vertices)
        at_vertices = np.linalg.eigvalsh(c1_matrices(QUADROTOR, basis, W, Y, 0.5, 1.0, x, w))[..., -1].max()
        inside = np.repeat(base, 200, axis=0)
        states = list(coordinates.vertex)
        inside[:, states] = rng.uniform(QUADROTOR.X.low[states], QUADROTOR.X.high[states], (200, len(states)))
        w_inside = rng.uniform(-1, 1, (200, 3))
        top = np.linalg.eigvalsh(c1_matrices(QUADROTOR, basis, W, Y, 0.5, 1.0, inside, w_inside))[..., -1]
        assert top.max() <= at_vertices + 1e-9


def test_certified_domain_restricts_the_system_and_survives_the_model_file(tmp_path):
    config = RCCMConfig(system="quadrotor", degree=0, certified_domain={"phi": (-0.5, 0.5), "f": (7.0, 13.0)})
    system = config.build_system()
    assert system.X.low[system.state_index("phi")] == -0.5 and system.X.high[system.state_index("f")] == 13.0
    with pytest.raises(ValueError, match="the config is for 'quadrotor'"):
        config.build_system(PVTOL)
    basis = make_basis(system, 0)
    metric = PolynomialMetric(basis, torch.eye(10)[None].double(), torch.zeros(1, 4, 10).double())
    record = {"config": config.model_dump() | {"error_box": 1.0, "clip_to_domain": True}}
    path = tmp_path / "q.safetensors"
    save_model(path, RCCMModel(system, metric, 1.0, 1.0, 1e-3, model_record(system, record)))
    back = load_model(path, trust_unverified=True)
    assert np.array_equal(back.system.X.low, system.X.low) and np.array_equal(back.system.X.high, system.X.high)


def test_cutting_plane_rounds_add_the_violations_they_find():
    config = RCCMConfig(
        degree=1, grid=3, lambdas=[0.5], scheme="cutting_plane", cut_rounds=1, cut_samples=200, cut_add=20
    )
    rounds = []
    search = search_metric(config, on_round=rounds.append)
    # degree 1 does not free vx here: A depends on vx (pxdot = vx cos phi - vz sin phi), so A W is quadratic in it
    assert search.coordinates == {"grid": ["phi", "vx"], "vertex": ["vz", "phidot", "w0"], "unused": []}
    assert [r["round"] for r in rounds] == [0, 1]
    first, last = rounds[0], rounds[-1]
    assert first["c1_points"] == 9 * 8 and first["metric_points"] == 9
    # a 3 x 3 grid leaves C1d violated between its points; the cuts join the SDP and cost alpha
    assert first["c1_violations"] > 0 and first["c1_added"] == 20
    assert rounds[1]["c1_points"] == first["c1_points"] + 20
    assert last["alpha"] >= first["alpha"] - 1e-7 and last["worst_c1"] < first["worst_c1"]
    assert search.best.summary()["rounds"] == rounds


def test_the_dense_scheme_records_no_rounds():
    from tubeplan.certify.rccm.sdp import SDPResult

    assert "rounds" not in SDPResult(1.0, "optimal", 0.5, 0.5, 1.0).summary()


def test_the_quadrotor_recipes_sdp_gives_its_recorded_alpha():
    # the dense scheme refuses the Quadrotor (tests/test_rccm.py); the recipe's cutting-plane SDP
    # at its chosen rate solves in seconds and finds no off-grid violation to add
    from pathlib import Path

    from tubeplan.files import read_data_file
    from tubeplan.recipes import parse_recipe

    path = Path(__file__).resolve().parents[1] / "recipes" / "quadrotor_rccm_position_input.yaml"
    recipe = parse_recipe(read_data_file(path, "recipe"), str(path))
    config = RCCMConfig(**recipe.stages[0].settings(), system="quadrotor").model_copy(
        update={"lambdas": [1.0], "cut_rounds": 1}
    )
    rounds = []
    search = search_metric(config, on_round=rounds.append)
    assert search.coordinates == {"grid": ["phi", "theta"], "vertex": ["f"], "unused": ["w0", "w1", "w2"]}
    assert rounds[0]["c1_points"] == 3 * 3 * 2 and rounds[0]["converged"] and rounds[0]["c1_added"] == 0
    assert search.best.alpha == pytest.approx(1.7323114787, rel=1e-4)  # the model file's record


def test_a_constant_metric_controller_is_the_geodesic_in_closed_form():
    from tubeplan.certify.rccm.geodesic import GeodesicController

    basis = make_basis(QUADROTOR, 0)
    rng = np.random.default_rng(4)
    root = rng.standard_normal((10, 10))
    W = root @ root.T + np.eye(10)
    Y = rng.standard_normal((4, 10))
    fast = GeodesicController(QUADROTOR, basis, W[None], Y[None])
    solved = GeodesicController(QUADROTOR, basis, W[None], Y[None], solve_constant_metric=True)
    assert fast.closed_form and not solved.closed_form
    x_ref = QUADROTOR.equilibrium_state
    x = x_ref + 0.1 * rng.standard_normal(10)
    u_ref = QUADROTOR.equilibrium_input()
    assert np.allclose(fast(x, x_ref, u_ref), solved(x, x_ref, u_ref), atol=1e-8)
    assert np.allclose(fast(x, x_ref, u_ref), u_ref + Y @ np.linalg.solve(W, x - x_ref), atol=1e-12)
    assert fast.stats.solves == 0 and solved.stats.solves == 1

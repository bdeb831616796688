"""RCCM-P baseline: polynomial metric, SDP data against a direct evaluation, the solved
certificate on and off its grid, the geodesic controller, model files and the CLI."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
import torch

from tubeplan.certify.certification.verify import verify
from tubeplan.certify.models.model_file import ModelFileError, RCCMModel, load_model, save_model
from tubeplan.certify.models.values import model_record
from tubeplan.certify.rccm.geodesic import GeodesicController, chebyshev_matrices, clenshaw_curtis
from tubeplan.certify.rccm.polynomial import PolynomialMetric
from tubeplan.certify.rccm.problem import c1_data
from tubeplan.certify.rccm.sdp import (
    GridPoints,
    RCCMConfig,
    build_problem,
    classify_coordinates,
    grid_points,
    make_basis,
    metric_states,
    search_metric,
)
from tubeplan.cli import main
from tubeplan.sim.closed_loop import NominalInput, simulate
from tubeplan.systems import get_system

PVTOL = get_system("pvtol")
SMALL = RCCMConfig(degree=2, grid=4, lambdas=[1.2])


@pytest.fixture(scope="module")
def small_model():
    search = search_metric(SMALL)
    metric = PolynomialMetric(
        search.basis, torch.as_tensor(search.best.W_coefficients), torch.as_tensor(search.best.Y_coefficients)
    )
    record = {"config": SMALL.model_dump() | {"error_box": 1.0, "clip_to_domain": True}}
    return search, RCCMModel(PVTOL, metric, search.best.lam, 1.0, SMALL.w_min, model_record(PVTOL, record))


def test_metric_states_of_pvtol_are_phi_and_vx():
    assert [PVTOL.state_names[i] for i in metric_states(PVTOL)] == ["phi", "vx"]


def test_basis_backends_agree_and_gradient_matches_finite_differences():
    basis = make_basis(PVTOL, 4)
    assert basis.size == 15 and basis.exponents[0].tolist() == [0, 0]
    rng = np.random.default_rng(0)
    x = PVTOL.X.sample(rng, 5)
    values = basis.values(x)
    assert np.allclose(values, basis.torch_values(torch.as_tensor(x)).numpy(), atol=1e-14)
    point = ca.SX.sym("x", PVTOL.n)
    casadi_values = ca.Function("m", [point], [ca.vertcat(*basis.casadi_values(point))])
    assert np.allclose(values[0], np.asarray(casadi_values(x[0])).ravel(), atol=1e-14)
    h = 1e-6
    for j, state in enumerate(basis.states):
        step = np.zeros(PVTOL.n)
        step[state] = h
        numeric = (basis.values(x + step) - basis.values(x - step)) / (2 * h)
        assert np.allclose(basis.gradient(x)[..., j], numeric, atol=1e-7)


def test_sdp_data_equal_a_direct_evaluation_of_the_dual_inequalities():
    lam = 0.9
    rng = np.random.default_rng(1)
    basis = make_basis(PVTOL, 2)
    x = PVTOL.X.sample(rng, 1)
    w = rng.uniform(-1, 1, (1, 1))
    linear, constant, dim = c1_data(PVTOL, basis, GridPoints(x, w, x), lam)
    problem = build_problem(PVTOL, RCCMConfig(degree=2, grid=2, lambdas=[lam]), lam)
    theta = rng.standard_normal(dim)
    W_c, Y_c, mu, _ = problem.unpack(theta)
    # direct: W, Y, Wdot (finite differences of W along xdot), A by CasADi
    W = np.einsum("k,kij->ij", basis.values(x)[0], W_c)
    Y = np.einsum("k,kij->ij", basis.values(x)[0], Y_c)
    u = np.zeros(2)
    xdot = PVTOL.xdot(x[0], u, w[0])
    h = 1e-6
    W_at = lambda z: np.einsum("k,kij->ij", basis.values(z), W_c)  # noqa: E731
    Wdot = (W_at(x[0] + h * xdot) - W_at(x[0] - h * xdot)) / (2 * h)
    A = np.asarray(PVTOL.casadi_functions["A"](x[0], u, w[0]))
    B, Bw = PVTOL.B(x[0]), PVTOL.Bw(x[0])
    top = A @ W + B @ Y
    direct = np.block([[top + top.T - Wdot + lam * W, Bw], [Bw.T, -mu * np.eye(1)]])
    assert np.allclose((linear[0] @ theta + constant[0]).reshape(7, 7), direct, atol=1e-6)


def test_coordinates_are_gridded_where_the_dual_inequality_is_not_affine():
    coordinates = classify_coordinates(PVTOL, make_basis(PVTOL, 2), 1.0, 1.2)
    assert coordinates.describe(PVTOL) == {"grid": ["phi", "vx"], "vertex": ["vz", "phidot", "w0"], "unused": []}
    points = grid_points(PVTOL, 3, 1.0, coordinates)
    assert len(points.x_grid) == 9 and len(points.x) == 9 * 8  # vertices of (vz, phidot, w)
    quadrotor = get_system("quadrotor")
    constant = classify_coordinates(quadrotor, make_basis(quadrotor, 0), 1.0, 1.0)
    # the attitude enters through sin and cos, f linearly; with a constant W and a constant Bw
    # neither v nor w enters C1d at all
    assert constant.describe(quadrotor) == {"grid": ["phi", "theta"], "vertex": ["f"], "unused": ["w0", "w1", "w2"]}


def test_solved_sdp_holds_on_its_grid_and_is_verified_off_it(small_model):
    search, model = small_model
    best = search.best
    assert best.status in ("optimal", "optimal_inaccurate") and 0 < best.alpha < 1.0
    data = build_problem(PVTOL, SMALL, best.lam)
    theta = np.concatenate(
        [
            np.stack([W[np.triu_indices(6)] for W in best.W_coefficients]).ravel(),
            best.Y_coefficients.ravel(),
            [best.mu, best.alpha],
        ]
    )
    # the symmetric packing of unpack(): upper triangle row by row
    W_back, _, _, _ = data.unpack(theta)
    assert np.allclose(W_back, best.W_coefficients)
    c1 = (np.einsum("pij,j->pi", data.c1_linear, theta) + data.c1_constant).reshape(-1, 7, 7)
    assert np.linalg.eigvalsh(c1).max() < 1e-6
    # uniform random samples off the grid (the falsifier finds worse points: see test_falsifier)
    report = verify(model, samples=4000, outputs=["position", "input"], falsifier=None, boundary_fraction=0.0)
    assert report["gain"] == "explicit"
    assert report["q_not_negative_fraction"] == 0.0
    tube = report["tubes"]["position"]["0.0"]
    # off the grid the certificate costs a little: within 25 % of the grid's alpha here
    assert best.alpha * 0.9 < tube["alpha"] < best.alpha * 1.25
    assert tube["c1_violation"] == 0.0 and tube["c2_violation"] == 0.0


def test_clenshaw_curtis_integrates_polynomials_exactly():
    s, weights = clenshaw_curtis(9)
    assert s[0] == pytest.approx(0.0) and s[-1] == pytest.approx(1.0)
    for k in range(9):
        assert weights @ s**k == pytest.approx(1.0 / (k + 1), abs=1e-12)
    T, dT = chebyshev_matrices(4, s)
    h = 1e-6
    Tp, _ = chebyshev_matrices(4, s + h)
    Tm, _ = chebyshev_matrices(4, s - h)
    assert np.allclose(dT, (Tp - Tm) / (2 * h), atol=1e-6)


def test_constant_metric_geodesic_is_the_straight_line():
    basis = make_basis(PVTOL, 0)
    rng = np.random.default_rng(2)
    root = rng.standard_normal((6, 6))
    W = root @ root.T + np.eye(6)
    Y = rng.standard_normal((2, 6))
    law = GeodesicController(PVTOL, basis, W[None], Y[None])
    x_ref = np.array([0.0, 0.0, 0.1, 0.5, 0.0, 0.0])
    x = x_ref + np.array([0.2, -0.1, 0.05, 0.1, -0.2, 0.1])
    u = law(x, x_ref, np.zeros(2))
    assert np.allclose(u, Y @ np.linalg.solve(W, x - x_ref), atol=1e-7)
    solution, energy = law.geodesic(x, x_ref)
    e = x - x_ref
    assert energy == pytest.approx(e @ np.linalg.solve(W, e), rel=1e-7)
    assert np.allclose(law.curve(solution, np.array([0.0, 0.5, 1.0])), [x_ref, (x + x_ref) / 2, x], atol=1e-8)


def test_geodesic_controller_on_the_solved_metric(small_model):
    _, model = small_model
    law = model.numpy_controller()
    x_ref = np.array([0.0, 0.0, 0.2, 1.0, 0.3, 0.1])
    u_ref = PVTOL.equilibrium_input()
    assert np.array_equal(law(x_ref, x_ref, u_ref), u_ref)
    x = x_ref + np.array([0.3, -0.3, 0.3, -0.4, 0.3, -0.3])
    solution, energy = law.geodesic(x, x_ref, row=5)
    assert np.allclose(law.curve(solution, np.array([0.0, 1.0])), [x_ref, x], atol=1e-7)
    straight = law.straight_line(x_ref, x)
    straight_energy = float(law._feedback(straight)[1])
    assert energy <= straight_energy + 1e-9  # a geodesic is no longer than the straight line
    batch = law(np.stack([x, x_ref]), np.stack([x_ref, x_ref]), np.stack([u_ref, u_ref]))
    assert batch.shape == (2, 2) and np.array_equal(batch[1], u_ref)
    assert law.stats.failures == 0


def test_control_hold_evaluates_the_controller_once_per_step():
    calls = []

    def counting(x, x_ref, u_ref):
        calls.append(1)
        return u_ref

    nominal = NominalInput(PVTOL.equilibrium_state, lambda t: PVTOL.equilibrium_input())
    zero = lambda t, x: np.zeros((x.shape[0], 1))  # noqa: E731
    simulate(PVTOL, counting, nominal, zero, 0.1, 0.01, control_hold=True)
    held = len(calls)
    calls.clear()
    simulate(PVTOL, counting, nominal, zero, 0.1, 0.01)
    assert held == 11 and len(calls) == 11 + 4 * 10


def test_rccm_model_round_trip_and_clear_errors(small_model, tmp_path):
    _, model = small_model
    path = tmp_path / "rccm.safetensors"
    save_model(path, model)
    back = load_model(path)
    assert isinstance(back, RCCMModel)
    x = torch.as_tensor(PVTOL.X.sample(np.random.default_rng(3), 4))
    assert torch.allclose(back.W(x), model.W(x)) and torch.allclose(back.gain(x), model.gain(x))
    broken = RCCMModel(PVTOL, model.metric, model.lam, 1.0, 1e-3, model_record(PVTOL, {"config": {"method": "rccm"}}))
    save_model(path, broken)
    record_path = tmp_path / "no_basis.safetensors"
    data = path.read_bytes().replace(b'\\"basis\\"', b'\\"bases\\"')  # same length: the header stays valid
    assert data != path.read_bytes()
    record_path.write_bytes(data)
    with pytest.raises(ModelFileError, match="without 'basis'"):
        load_model(record_path)


@pytest.mark.slow
def test_cli_train_rccm_writes_a_verified_model(tmp_path, capsys):
    out = tmp_path / "rccm.safetensors"
    code = main(
        [
            "train",
            "pvtol",
            "--method",
            "rccm",
            "--degree",
            "2",
            "--grid",
            "4",
            "--lambdas",
            "1.0",
            "1.2",
            "--verify-samples",
            "2000",
            "--falsifier-starts",
            "32",
            "--falsifier-iters",
            "5",
            "--out",
            str(out),
        ]
    )
    assert code == 0
    text = capsys.readouterr().out
    assert "lambda 1: " in text and "lambda 1.2: " in text and "explicit gain" in text
    model = load_model(out)
    assert model.record.sdp["chosen_lam"] in (1.0, 1.2)
    assert model.record.tube_budget == 0.0
    # the recorded claim is the cell certificate's over the continuum: finite only where it proves
    # the conditions (a 4 x 4 grid of degree 2 without margin is coarse; then the tube is infinite)
    continuum = model.record.verification.continuum
    position = model.tubes["position"]
    assert position.model_extra["basis"].startswith("continuum") and not position.statistical
    assert np.isfinite(position.alpha) == (continuum.certified and continuum.tubes["position"]["certified"])
    if np.isfinite(position.alpha):
        assert position.alpha == pytest.approx(continuum.tubes["position"]["alpha"])
    assert "cell certificate" in text


def test_c2_grid_imposes_c2_and_w_on_its_own_grid():
    config = SMALL.model_copy(update={"c2_grid": 7})
    data = build_problem(PVTOL, config, 1.0)
    coarse = build_problem(PVTOL, SMALL, 1.0)
    assert data.c2_linear.shape[0] == data.w_linear.shape[0] == 7**2
    assert data.c1_linear.shape == coarse.c1_linear.shape  # C1d stays on the grid times the vertices


def test_cli_rejects_options_of_the_other_methods(tmp_path, capsys):
    assert main(["train", "pvtol", "--method", "rccm", "--epochs", "3", "--out", str(tmp_path / "m")]) == 2
    assert "--epochs applies to the learned methods" in capsys.readouterr().err
    assert main(["train", "pvtol", "--degree", "3", "--out", str(tmp_path / "m")]) == 2
    assert "--degree applies to --method rccm only" in capsys.readouterr().err


def test_controller_benchmark_compares_rccm_and_learned_side_by_side(small_model, tmp_path, capsys):
    _, model = small_model
    path = tmp_path / "rccm.safetensors"
    save_model(path, model)
    assert (
        main(
            [
                "benchmark",
                "controller",
                "--model",
                "models/pvtol_nnrccm_position_input.safetensors",
                "--model",
                str(path),
                "--repeats",
                "40",
            ]
        )
        == 0
    )
    lines = [line for line in capsys.readouterr().out.splitlines() if "median" in line]
    # no torch or onnx row for the geodesic one
    assert len(lines) == 4 and str(path) in lines[1] and "(torch)" in lines[2] and "(onnx)" in lines[3]


def test_tube_table_lists_every_method_side_by_side(capsys):
    shipped = [
        "models/pvtol_nnrccm_position_input.safetensors",
        "models/pvtol_nnccm_position.safetensors",
        "models/pvtol_rccm_position_input.safetensors",
    ]
    assert main(["benchmark", "tubes", *[arg for path in shipped for arg in ("--model", path)]]) == 0
    text = capsys.readouterr().out
    rows = {line.split()[0]: line.split() for line in text.splitlines() if line.strip().startswith("models/")}
    assert [rows[path][1] for path in shipped] == ["nnrccm", "nnccm", "rccm"]
    recorded = load_model(shipped[2]).tubes["position"].alpha
    assert float(rows[shipped[2]][5]) == pytest.approx(recorded, rel=1e-3)  # the position column
    assert "its own CCM tube for all states" in text


def test_published_scenario_plans_with_the_shipped_rccm_model():
    from pathlib import Path

    from tubeplan.evaluate.plan_run import resolve_model_path, run_plan
    from tubeplan.files import load_scenario

    path = Path(__file__).resolve().parents[1] / "scenarios" / "zhao2022.yaml"
    scenario = load_scenario(path)
    model_path = resolve_model_path(scenario, path, None)
    model = load_model(model_path)
    assert isinstance(model, RCCMModel)
    record = run_plan(scenario, model, model_path, str(path), closed_loop=False)
    assert record.solved, record.reason
    assert record.nominal is not None
    u = np.array(record.nominal.u)
    bounds = record.bounds
    assert np.all(u >= np.array(bounds["u_low"]) - 1e-6) and np.all(u <= np.array(bounds["u_high"]) + 1e-6)
    assert record.min_clearance is not None and record.min_clearance >= record.tubes.position


@pytest.mark.slow
def test_geodesic_controller_keeps_the_shipped_rccm_tube_under_the_paper_protocol():
    from tubeplan.sim.disturbances import make_disturbance
    from tubeplan.sim.reference import sample_references

    model = load_model("models/pvtol_rccm_position_input.safetensors")
    nominal = sample_references(PVTOL, 2, horizon=1.5, dt=0.01, seed=3)
    noise = make_disturbance("paper", 2, 1, 1.0, 1.5, seed=4)
    result = simulate(PVTOL, model.numpy_controller(), nominal, noise, 1.5, 0.01)
    deviation = result.max_deviation(PVTOL.output("position"))
    assert np.all(deviation > 0) and np.all(deviation <= model.tubes["position"].alpha * model.sigma)
    inputs = result.max_deviation(PVTOL.output("input"))
    assert np.all(inputs <= model.tubes["input"].alpha * model.sigma)


def test_an_sdp_too_large_to_build_is_refused_before_it_is_allocated():
    from tubeplan.certify.rccm.sdp import RCCMConfig, build_problem

    with pytest.raises(ValueError, match=r"quadrotor: the gridded SDP would need about \d+ GiB.*lower --grid"):
        build_problem(get_system("quadrotor"), RCCMConfig(system="quadrotor"), 1.0)

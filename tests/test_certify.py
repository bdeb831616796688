"""The certificate: C1..C4 against slow per-sample references and finite differences, exact
tubes (scale invariance, brute-force agreement), model files and their errors."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from torch.autograd.functional import jacobian

from tubeplan.certify.certification.conditions import (
    annihilator,
    c1_matrix,
    c2_matrix,
    ccm_matrices,
    mu_requirement,
    output_requirement,
    sample_terms,
)
from tubeplan.certify.certification.tubes import certified_tube, draw_samples, requirements
from tubeplan.certify.learning.networks import DualMetric, TrackingController
from tubeplan.certify.models.model_file import LearnedModel, ModelFileError, load_model, save_model
from tubeplan.certify.models.values import model_record
from tubeplan.files import load_system
from tubeplan.systems import get_system

LAM = 0.5


@pytest.fixture(scope="module", params=["pvtol", "two_link_arm"])
def setup(request):
    system = load_system(request.param)
    torch.manual_seed(0)
    metric = DualMetric(system, 0.1, (16, 16)).double()
    controller = TrackingController(system, (16, 16)).double()
    samples = draw_samples(system, 6, np.random.default_rng(1))
    return system, metric, controller, samples


def reference_terms(system, metric, controller, x, x_ref, u_ref, w, lam):
    """Slow and obvious: one sample at a time, full Jacobians, explicit formulas."""
    u = controller(x, x_ref, u_ref)
    K = jacobian(lambda z: controller(z, x_ref, u_ref), x)
    A = jacobian(lambda z: system.xdot(z, u.detach(), w), x)
    xdot = system.xdot(x, u, w)
    dW = jacobian(metric, x)  # (n, n, n)
    Wdot = sum(dW[:, :, k] * xdot[k] for k in range(system.n))
    W = metric(x)
    M = torch.linalg.inv(W)
    Acl = A + system.B(x) @ K
    Q = Acl.T @ M + M @ Acl - M @ Wdot @ M + lam * M
    C1 = torch.zeros(system.n + system.p, system.n + system.p, dtype=x.dtype)
    C1[: system.n, : system.n] = Q
    C1[: system.n, system.n :] = M @ system.Bw(x)
    C1[system.n :, : system.n] = (M @ system.Bw(x)).T
    C1[system.n :, system.n :] = -1.0 * torch.eye(system.p)
    return dict(K=K, A=A, W=W, M=M, Wdot=Wdot, Q=Q, C1=C1)


def test_c1_terms_match_a_slow_reference(setup):
    system, metric, controller, s = setup
    terms = sample_terms(system, metric, controller, s.x, s.x_ref, s.u_ref, s.w, LAM)
    c1 = c1_matrix(terms, 1.0)
    for i in range(len(s)):
        ref = reference_terms(system, metric, controller, s.x[i], s.x_ref[i], s.u_ref[i], s.w[i], LAM)
        for key in ("K", "A", "W", "M", "Wdot", "Q"):
            torch.testing.assert_close(getattr(terms, key)[i], ref[key], atol=1e-10, rtol=1e-9)
        torch.testing.assert_close(c1[i], ref["C1"], atol=1e-10, rtol=1e-9)


def test_terms_match_finite_differences(setup):
    system, metric, controller, s = setup
    terms = sample_terms(system, metric, controller, s.x, s.x_ref, s.u_ref, s.w, LAM)
    h = 1e-6
    with torch.no_grad():
        for i in range(3):
            x, xr, ur, w = s.x[i], s.x_ref[i], s.u_ref[i], s.w[i]
            u = controller(x, xr, ur)
            xdot = system.xdot(x, u, w)
            Wdot_fd = (metric(x + h * xdot) - metric(x - h * xdot)) / (2 * h)
            torch.testing.assert_close(terms.Wdot[i], Wdot_fd, atol=1e-6, rtol=1e-6)
            for k in range(system.n):
                e = torch.zeros(system.n, dtype=x.dtype)
                e[k] = h
                K_fd = (controller(x + e, xr, ur) - controller(x - e, xr, ur)) / (2 * h)
                A_fd = (system.xdot(x + e, u, w) - system.xdot(x - e, u, w)) / (2 * h)
                torch.testing.assert_close(terms.K[i][:, k], K_fd, atol=1e-6, rtol=1e-6)
                torch.testing.assert_close(terms.A[i][:, k], A_fd, atol=1e-6, rtol=1e-6)


def test_ccm_conditions_match_a_slow_reference(setup):
    system, metric, controller, s = setup
    c3, c4 = ccm_matrices(system, metric, s.x, LAM)
    Bp = torch.as_tensor(annihilator(system))
    for i in range(len(s)):
        x = s.x[i]
        W = metric(x)
        dW = jacobian(metric, x)
        f = system.f(x)
        dfdx = jacobian(system.f, x)
        dfW = sum(dW[:, :, k] * f[k] for k in range(system.n))
        expected_c3 = Bp.T @ (-dfW + dfdx @ W + W @ dfdx.T + 2 * LAM * W) @ Bp
        torch.testing.assert_close(c3[i], expected_c3, atol=1e-9, rtol=1e-9)
        B = system.B(x)
        dB = jacobian(system.B, x)  # (n, m, n)
        for j in range(system.m):
            dbW = sum(dW[:, :, k] * B[k, j] for k in range(system.n))
            expected = Bp.T @ (dbW - dB[:, j, :] @ W - W @ dB[:, j, :].T) @ Bp
            torch.testing.assert_close(c4[i, j], expected, atol=1e-9, rtol=1e-9)


def test_c4_vanishes_by_construction_for_pvtol():
    system = get_system("pvtol")
    torch.manual_seed(3)
    metric = DualMetric(system, 0.1, (16,)).double()
    assert metric.structure.c4_by_construction
    samples = draw_samples(system, 50, np.random.default_rng(2))
    _, c4 = ccm_matrices(system, metric, samples.x, LAM)
    assert torch.count_nonzero(c4) == 0
    # and the metric ignores positions (translation invariance)
    shifted = samples.x.clone()
    shifted[:, :2] += 3.0
    torch.testing.assert_close(metric(shifted), metric(samples.x))


def test_metric_of_the_unactuated_states_only_ignores_vz_and_phidot(tmp_path):
    system = get_system("pvtol")
    torch.manual_seed(4)
    metric = DualMetric(system, 0.1, (16,), unactuated_only=True).double()
    samples = draw_samples(system, 20, np.random.default_rng(5))
    moved = samples.x.clone()
    moved[:, 4:] += 0.3  # vz, phidot: actuated
    torch.testing.assert_close(metric(moved), metric(samples.x))
    _, c4 = ccm_matrices(system, metric, samples.x, LAM)
    assert torch.count_nonzero(c4) == 0
    model = LearnedModel(
        system,
        metric,
        TrackingController(system, (16,)).double(),
        0.5,
        1.0,
        0.1,
        model_record(system, {"config": {"hidden": [16], "metric_unactuated_only": True}}),
    )
    save_model(tmp_path / "m.safetensors", model)
    torch.testing.assert_close(load_model(tmp_path / "m.safetensors").W(samples.x), metric(samples.x))


def test_metric_is_symmetric_and_bounded_below(setup):
    system, metric, _, s = setup
    W = metric(s.x)
    torch.testing.assert_close(W, W.transpose(-1, -2))
    assert torch.linalg.eigvalsh(W)[:, 0].min() >= 0.1 - 1e-12


def test_controller_returns_u_ref_at_zero_error(setup):
    system, _, controller, s = setup
    torch.testing.assert_close(controller(s.x_ref, s.x_ref, s.u_ref), s.u_ref)


def test_mu_requirement_is_the_schur_complement_threshold(setup):
    """C1 with mu = mu_i is singular-negative: lambda_max = 0 exactly at the threshold."""
    system, metric, controller, s = setup
    terms = sample_terms(system, metric, controller, s.x, s.x_ref, s.u_ref, s.w, LAM)
    # make Q negative definite by a large lambda so every sample has a finite mu_i
    from tubeplan.certify.certification.tubes import at_lambda

    terms = at_lambda(terms, LAM, -200.0)
    negative, mu = mu_requirement(terms)
    assert bool(negative.all())
    top = torch.linalg.eigvalsh(c1_matrix(terms, mu[:, None, None]))[..., -1]
    torch.testing.assert_close(top, torch.zeros_like(top), atol=1e-7, rtol=0)
    assert bool((torch.linalg.eigvalsh(c1_matrix(terms, 1.01 * mu[:, None, None]))[..., -1] < 0).all())


def test_output_requirement_is_the_c2_threshold(setup):
    system, metric, controller, s = setup
    terms = sample_terms(system, metric, controller, s.x, s.x_ref, s.u_ref, s.w, LAM)
    output = system.output("position,input")
    b = output_requirement(terms, output, LAM)
    at = torch.linalg.eigvalsh(c2_matrix(terms, output, LAM, b[:, None, None], 0.0))[..., 0]
    torch.testing.assert_close(at, torch.zeros_like(at), atol=1e-8, rtol=0)
    below = torch.linalg.eigvalsh(c2_matrix(terms, output, LAM, 0.99 * b[:, None, None], 0.0))[..., 0]
    assert bool((below < 0).all())


def test_exact_tube_is_invariant_to_metric_scale_and_beats_a_brute_force_search(setup):
    system, metric, controller, s = setup
    terms = sample_terms(system, metric, controller, s.x, s.x_ref, s.u_ref, s.w, LAM)
    from tubeplan.certify.certification.tubes import at_lambda

    terms = at_lambda(terms, LAM, -200.0)
    req = requirements(system, terms, ["position"], 1.0)
    tube = certified_tube(req, "position")
    # rescaling: mu -> c mu, b -> b / c leaves sqrt(mu* b*) unchanged
    for c in (0.1, 3.0):
        scaled = type(req)(req.lam, req.q_negative, c * req.mu, {"position": req.b["position"] / c}, req.q_max)
        assert certified_tube(scaled, "position").alpha == pytest.approx(tube.alpha, rel=1e-12)
    # brute force over scales: alpha(c) = max(c mu*, b*/c) is never below the closed form
    scales = np.geomspace(1e-3, 1e3, 20001)
    brute = np.max([scales * req.mu.max(), req.b["position"].max() / scales], axis=0).min()
    assert brute == pytest.approx(tube.alpha, rel=1e-3) and brute >= tube.alpha * (1 - 1e-12)


def test_tube_budget_and_uncertifiable_samples():
    from tubeplan.certify.certification.tubes import Requirements

    mu = np.array([0.5, 1.0, 2.0, np.inf])
    b = np.array([1.0, 1.0, 4.0, 1.0])
    req = Requirements(1.0, np.isfinite(mu), mu, {"z": b}, np.zeros(4))
    assert certified_tube(req, "z", 0.0).alpha == float("inf")
    tube = certified_tube(req, "z", 0.5)
    # the "higher" quantiles at 50%: mu* = 2 (one sample above), b* = 1 (one sample above)
    assert tube.alpha == pytest.approx(np.sqrt(2.0 * 1.0)) and tube.c1_violation == 0.25 and tube.c2_violation == 0.25
    assert certified_tube(req, "z", 0.5).q_not_negative == 0.25


# ---- model files ---------------------------------------------------------------------------
def _tiny_model():
    system = get_system("pvtol")
    torch.manual_seed(0)
    metric = DualMetric(system, 0.1, (8,)).double()
    controller = TrackingController(system, (8,)).double()
    return LearnedModel(
        system,
        metric,
        controller,
        0.5,
        1.0,
        0.1,
        model_record(system, {"config": {"hidden": [8], "error_box": 1.0}, "tubes": {"position": {"alpha": 1.0}}}),
    )


def test_model_round_trip_and_numpy_controller(tmp_path):
    model = _tiny_model()
    path = tmp_path / "m.safetensors"
    save_model(path, model)
    loaded = load_model(path)
    assert loaded.system.name == "pvtol" and loaded.lam == 0.5 and loaded.tubes["position"].alpha == 1.0
    samples = draw_samples(model.system, 20, np.random.default_rng(0))
    torch.testing.assert_close(loaded.W(samples.x), model.W(samples.x))
    torch.testing.assert_close(
        loaded.u(samples.x, samples.x_ref, samples.u_ref), model.u(samples.x, samples.x_ref, samples.u_ref)
    )
    fast = loaded.numpy_controller()
    np.testing.assert_allclose(
        fast(samples.x.numpy(), samples.x_ref.numpy(), samples.u_ref.numpy()),
        model.u(samples.x, samples.x_ref, samples.u_ref).detach().numpy(),
        atol=1e-12,
    )
    single = fast(samples.x[0].numpy(), samples.x_ref[0].numpy(), samples.u_ref[0].numpy())
    assert single.shape == (2,)


def test_bad_model_files_are_clear_errors(tmp_path):
    with pytest.raises(ModelFileError, match="not found"):
        load_model(tmp_path / "missing.safetensors")
    good = tmp_path / "m.safetensors"
    save_model(good, _tiny_model())
    truncated = tmp_path / "truncated.safetensors"
    truncated.write_bytes(good.read_bytes()[:100])
    with pytest.raises(ModelFileError, match="not a readable model file"):
        load_model(truncated)
    garbage = tmp_path / "garbage.safetensors"
    garbage.write_text("hello")
    with pytest.raises(ModelFileError, match="truncated|not a readable"):
        load_model(garbage)
    from safetensors.torch import save_file

    foreign = tmp_path / "foreign.safetensors"
    save_file({"a": torch.zeros(2)}, foreign)
    with pytest.raises(ModelFileError, match="not a tubeplan model"):
        load_model(foreign)


@pytest.mark.parametrize("objective", ["eigen", "paper", "tail"])
def test_training_reduces_the_loss_and_is_deterministic(objective):
    from tubeplan.certify.learning.trainer import TrainConfig, train

    config = TrainConfig(
        objective=objective,
        samples=512,
        batch_size=128,
        epochs=4,
        mining_samples=128,
        hidden=[16, 16],
        tube_warmup_epochs=0,
        seed=5,
    )
    first = train(config)
    losses = [entry["loss"] for entry in first.history]
    assert losses[-1] < losses[0]
    again = train(config)
    for p, q in zip(first.metric.parameters(), again.metric.parameters()):
        assert torch.equal(p, q)
    for p, q in zip(first.controller.parameters(), again.controller.parameters()):
        assert torch.equal(p, q)


def test_nnccm_baseline_trains_and_reports_the_ccm_tube():
    from tubeplan.certify.certification.verify import verify
    from tubeplan.certify.learning.trainer import TrainConfig, train

    config = TrainConfig(
        method="nnccm", samples=512, batch_size=128, epochs=3, mining_samples=0, hidden=[16, 16], seed=1
    )
    state = train(config)
    losses = [entry["loss"] for entry in state.history]
    assert losses[-1] < losses[0]
    model = LearnedModel(
        get_system("pvtol"),
        state.metric.double(),
        state.controller.double(),
        config.lam,
        config.sigma,
        config.w_lb,
        model_record(get_system("pvtol"), {"config": config.model_dump()}),
    )
    report = verify(model, samples=500, outputs=["position"], falsifier=None)
    ccm = report["ccm"]
    assert ccm["eps"] == pytest.approx(1.0)  # PVTOL's Bw has unit norm: eps = sigma
    assert ccm["tube_with_w_ub"] == pytest.approx(20.0)  # sqrt(10 / 0.1) / 0.5, the C3M defaults
    for tube in ccm["tubes"].values():
        certified = ccm["ccm_violation_fraction"] <= float(next(k for k, v in ccm["tubes"].items() if v is tube))
        expected = np.sqrt(tube["w_bar"] / 0.1) / 0.5 if certified else float("inf")
        assert tube["tube_all_states"] == pytest.approx(expected)


def test_lipschitz_grid_report_follows_proposition_one():
    from tubeplan.certify.certification.verify import lipschitz_report

    model = _tiny_model()
    report = lipschitz_report(model, samples=200)
    S, L, lam, mu = report["sup_norms"], report["lipschitz"], model.lam, report["mu"]
    expected = L["Mdot"] + 2 * (
        S["M"] * L["A"]
        + S["A"] * L["M"]
        + S["M"] * S["B"] * L["K"]
        + S["B"] * S["K"] * L["M"]
        + S["M"] * S["K"] * L["B"]
        + lam / 2 * L["M"]
        + S["M"] * L["M"] * S["Bw"] ** 2 / mu
    )
    assert report["lipschitz_c1"] == pytest.approx(expected)
    assert L["B"] == 0.0  # PVTOL's B is constant
    assert S["Bw"] == pytest.approx(1.0)
    if report["worst_margin"] <= 0:
        assert report["grid_spacing"] is None and "certifies nothing" in report["verdict"]
    else:
        assert report["grid_spacing"] == pytest.approx(report["worst_margin"] / report["lipschitz_c1"])


def test_lipschitz_grid_at_the_certificates_mu_has_a_margin_and_a_grid():
    # At the largest mu of its own samples the binding sample has zero margin by construction; at
    # a mu above every sample's (the verifier passes its budget-0 mu) a model whose Q < 0 there has
    # room at every sample, so the grid argument gives a spacing.
    from tubeplan.certify.certification.verify import lipschitz_report
    from tubeplan.certify.models.model_file import load_model

    model = load_model("models/pvtol_nnrccm_states_xcert.safetensors")
    own = lipschitz_report(model, samples=200)
    assert abs(own["worst_margin"]) <= 1e-9 and "certifies nothing" in own["verdict"]
    report = lipschitz_report(model, samples=200, budget_mu=1.5 * own["mu"])
    assert report["worst_margin"] > 0 and "would certify C1" in report["verdict"]
    assert report["grid_spacing"] == pytest.approx(report["worst_margin"] / report["lipschitz_c1"])


@pytest.mark.parametrize("lam_c2, binding", [(1.0, "C2: alpha = max b_i")])
def test_gradient_refinement_agrees_with_the_exact_tube(lam_c2, binding):
    """With the networks fixed, the paper's gradient refinement of (alpha, mu) converges to the
    exact closed form max(max mu_i, max b_i) (same metric, no rescaling) where C2 binds.  (Where
    C1 binds, alpha = mu = max mu_i, Adam on this loss stalls far above the optimum in a synthetic
    case: the exact computation is the one the product uses.)"""
    from tubeplan.certify.certification.tubes import at_lambda, exact_tube_fixed_metric, gradient_refinement

    system = get_system("pvtol")
    torch.manual_seed(0)
    metric = DualMetric(system, 0.1, (16,)).double()
    controller = TrackingController(system, (16,)).double()
    s = draw_samples(system, 64, np.random.default_rng(3))
    terms = sample_terms(system, metric, controller, s.x, s.x_ref, s.u_ref, s.w, LAM)
    terms = at_lambda(terms, LAM, -1000.0)  # a strongly contracting shift so that every Q < 0
    output = system.output("position")
    req = requirements(system, terms, ["position"], lam_c2)
    assert req.q_negative.all()
    exact = exact_tube_fixed_metric(req, "position")
    refined = gradient_refinement(terms, output, lam_c2, steps=400)
    assert refined["alpha"] == pytest.approx(exact, rel=0.03), binding
    assert refined["alpha"] >= exact * (1 - 1e-3)  # never below the exact minimum


@pytest.mark.parametrize("name", ["pvtol", "quadrotor", "neural_lander", "two_link_arm"])
def test_conditions_evaluate_in_float32_as_in_float64(name):
    """Training runs in float32: every system's terms must evaluate there (the arm's state-
    dependent B once tripped torch's dtype handling under vmap(jacfwd)) and agree with float64."""
    system = load_system(name)
    torch.manual_seed(0)
    metric, controller = DualMetric(system, 0.1, (16,)), TrackingController(system, (16,))
    s = draw_samples(system, 8, np.random.default_rng(2), dtype=torch.float32)
    single = sample_terms(system, metric, controller, s.x, s.x_ref, s.u_ref, s.w, LAM)
    metric64, controller64 = metric.double(), controller.double()
    double = sample_terms(
        system, metric64, controller64, s.x.double(), s.x_ref.double(), s.u_ref.double(), s.w.double(), LAM
    )
    assert single.Q.dtype == torch.float32 and single.A.dtype == torch.float32
    torch.testing.assert_close(single.A.double(), double.A, rtol=1e-4, atol=1e-4)
    torch.testing.assert_close(single.Q.double(), double.Q, rtol=2e-3, atol=2e-3)


def test_cosine_schedule_runs_from_lr_to_lr_final():
    from tubeplan.certify.learning.trainer import TrainConfig, learning_rate

    config = TrainConfig(lr=1e-3, lr_final=1e-5, lr_schedule="cosine", epochs=5)
    rates = [learning_rate(config, epoch) for epoch in range(5)]
    assert rates[0] == pytest.approx(1e-3) and rates[-1] == pytest.approx(1e-5)
    assert all(a > b for a, b in zip(rates, rates[1:]))
    assert rates[2] == pytest.approx(0.5 * (1e-3 + 1e-5))
    assert learning_rate(TrainConfig(lr=1e-3, epochs=5), 3) == 1e-3


def test_power_mean_is_a_smooth_maximum_that_does_not_overflow():
    from tubeplan.certify.learning.objectives import power_mean

    values = torch.tensor([1.0, 2.0, 4.0])
    assert float(power_mean(values, 8.0).detach()) == pytest.approx(float(values.pow(8).mean().pow(1 / 8)), rel=1e-6)
    huge = torch.tensor([3e5, 1e5, 2e5], dtype=torch.float32, requires_grad=True)
    result = power_mean(huge, 8.0)
    result.backward()
    assert torch.isfinite(result) and 2e5 < float(result.detach()) <= 3e5
    assert torch.isfinite(huge.grad).all()


def test_trained_mu_starts_at_the_starting_networks_requirement():
    from pathlib import Path

    from tubeplan.certify.learning.trainer import TrainConfig, train

    start = Path(__file__).resolve().parents[1] / "models" / "pvtol_nnrccm_position_input.safetensors"
    config = TrainConfig(
        samples=256,
        batch_size=128,
        epochs=0,
        mining_samples=0,
        train_mu=True,
        init_from=str(start),
        outputs=["position", "input"],
        seed=3,
    )
    start_model = load_model(start)
    fresh = train(config, init=start_model)  # zero epochs: only the initialisation
    system = get_system("pvtol")
    probe = draw_samples(
        system, 4096, np.random.default_rng([3, 104729]), 1.0, 1.0, dtype=torch.float32, clip_to_domain=True
    )
    terms = sample_terms(
        system,
        fresh.metric,
        fresh.controller,
        probe.x,
        probe.x_ref,
        probe.u_ref,
        probe.w,
        config.lam + config.lam_margin,
    )
    _, mu = mu_requirement(terms)
    mu = mu.detach()
    expected = torch.quantile(mu[torch.isfinite(mu)], 0.99)
    assert 0.1 < float(expected) < 10
    assert float(fresh.log_mu.detach().exp()) == pytest.approx(float(expected), rel=1e-4)
    trained = train(config.model_copy(update={"epochs": 1}), init=start_model)
    assert np.isfinite(trained.history[0]["loss"]) and trained.history[0]["mu"] > 0


def test_state_anchored_samples_put_more_states_near_the_boundary_of_the_domain():
    from tubeplan.certify.learning.trainer import TrainConfig, draw_training_samples

    system = get_system("pvtol")
    vz = system.state_index("vz")
    near_edge = {}
    for fraction in (0.0, 1.0):
        config = TrainConfig(samples=40_000, state_anchored_fraction=fraction)
        s = draw_training_samples(config, system, np.random.default_rng(0))
        assert len(s) == 40_000
        states = list(system.dynamics_states)
        x, x_ref = s.x.numpy(), s.x_ref.numpy()
        for pair in (x, x_ref):  # both ends of every pair inside X on the dynamics states
            assert np.all(pair[:, states] >= system.X.low[states] - 1e-6)
            assert np.all(pair[:, states] <= system.X.high[states] + 1e-6)
        assert np.abs(x - x_ref).max() <= 1.0 + 1e-6
        near_edge[fraction] = float(np.mean(np.abs(x[:, vz]) > 0.8))
    assert near_edge[1.0] == pytest.approx(0.2, abs=0.01)  # uniform in X = [-1, 1]
    assert near_edge[0.0] < 0.15


def test_non_finite_condition_matrices_stop_training_with_a_clear_error():
    from tubeplan.certify.learning.objectives import largest_eigenvalues as _largest_eigenvalues

    good = torch.diag(torch.tensor([1.0, -2.0])).expand(3, 2, 2).to(torch.float32)
    assert _largest_eigenvalues(good).dtype == torch.float32
    torch.testing.assert_close(_largest_eigenvalues(good), torch.ones(3))
    bad = good.clone()
    bad[1, 0, 0] = float("nan")
    with pytest.raises(RuntimeError, match="training diverged"):
        _largest_eigenvalues(bad)


def test_upper_tail_mean_is_the_mean_of_the_largest_share():
    from tubeplan.certify.learning.objectives import upper_tail_mean as _upper_tail_mean

    values = torch.arange(1.0, 101.0)  # 1..100
    assert float(_upper_tail_mean(values, 0.02)) == pytest.approx(99.5)
    assert float(_upper_tail_mean(values, 0.001)) == pytest.approx(100.0)  # at least one sample
    assert float(_upper_tail_mean(values, 1.0)) == pytest.approx(50.5)


def test_schur_mu_equals_the_verifier_requirement_and_has_its_gradient(setup):
    """The tail objective's mu_i is the verifier's mu_i where Q < 0, and d mu_i / d lambda matches
    finite differences (Q is affine in lambda: Q(lambda + s) = Q + s M)."""
    from dataclasses import replace

    from tubeplan.certify.certification.conditions import schur_mu

    system, metric, controller, s = setup
    terms = sample_terms(system, metric, controller, s.x, s.x_ref, s.u_ref, s.w, LAM)
    terms = replace(terms, **{k: getattr(terms, k).detach() for k in ("u", "K", "A", "B", "Bw", "W", "M", "Wdot", "Q")})
    shift = torch.tensor(-200.0, dtype=torch.float64, requires_grad=True)  # every Q negative definite
    shifted = replace(terms, Q=terms.Q + shift * terms.M)
    negative, reference = mu_requirement(shifted)
    assert bool(negative.all())
    mu = schur_mu(shifted, negative)
    torch.testing.assert_close(mu, reference)
    mu.sum().backward()
    step = 1e-4
    plus = mu_requirement(replace(terms, Q=terms.Q + (-200.0 + step) * terms.M))[1]
    minus = mu_requirement(replace(terms, Q=terms.Q + (-200.0 - step) * terms.M))[1]
    assert float(shift.grad) == pytest.approx(float((plus - minus).sum() / (2 * step)), rel=1e-5)
    # samples where Q is not (safely) negative definite are masked out, with mu_i = 0 there
    masked = schur_mu(terms, torch.zeros(len(s.x), dtype=torch.bool))
    assert bool((masked == 0).all())


def test_consistent_sigma_takes_the_tightest_of_domain_error_set_and_inputs():
    from tubeplan.certify.certification.tubes import consistent_sigma

    pvtol = get_system("pvtol")
    alphas = {"phi": 0.1, "vx": 0.5, "vz": 0.5, "phidot": 4.0, "input": 0.5}
    result = consistent_sigma(pvtol, alphas, error_box=1.0, clipped=True, sigma=1.0)
    # phidot: 0.75 * (pi / 3) / 4 keeps a quarter of X; its tube fits the +-1 box up to 1 / 4
    assert result["sigma_c"] == pytest.approx(0.75 * np.pi / 3 / 4)
    assert result["binding"].startswith("phidot: nominal keeps 25%")
    assert result["limits"]["phidot: tube inside the error set"] == pytest.approx(0.25)
    assert result["limits"]["vz: tube inside the error set"] == pytest.approx(1.0 / 0.5)
    # a box of +-2.5 around x* spans vz's whole range in X (width 2): its tube is always covered
    wide = consistent_sigma(pvtol, alphas, error_box=2.5, clipped=True, sigma=1.0)
    assert wide["limits"]["vz: tube inside the error set"] == float("inf")
    assert result["limits"]["input: nominal keeps 25% of U"] == pytest.approx(0.75 * 1.0 / 0.5)
    assert result["envelope_at_sigma"]["phidot"] == pytest.approx(np.pi / 3 - 4.0)
    small = consistent_sigma(pvtol, {k: 0.01 for k in alphas}, error_box=1.0, clipped=True, sigma=1.0)
    assert small["sigma_c"] == 1.0 and small["binding"] == "the certified sigma"


def test_counterexample_guided_training_replays_bounded_falsifier_points(tmp_path):
    import torch

    from tubeplan.certify.learning.trainer import TrainConfig, counterexamples, train
    from tubeplan.files import load_checkpoint, save_checkpoint

    config = TrainConfig(
        samples=512,
        batch_size=256,
        epochs=3,
        mining_samples=0,
        hidden=[16, 16],
        falsifier_starts=48,
        falsifier_iters=3,
        replay_size=100,
        boundary_fraction=0.3,
        seed=1,
    )
    state = train(config)
    assert len(state.replay) == 100  # 3 x 48 counterexamples, the newest 100 kept
    assert [h["samples"] for h in state.history] == [512 + 48, 512 + 96, 512 + 100]
    again = train(config)
    assert all(torch.equal(a, b) for a, b in zip(state.metric.parameters(), again.metric.parameters()))
    # the falsifier's points are worse for the networks than the random draws it starts from
    from tubeplan.certify.certification.conditions import sample_terms
    from tubeplan.certify.certification.tubes import draw_samples

    system = get_system("pvtol")
    found = counterexamples(config, system, state, seed=5)
    random = draw_samples(system, 48, np.random.default_rng(5), 1.0, 1.0, dtype=torch.float32, clip_to_domain=True)

    def q_max(samples):
        terms = sample_terms(
            system,
            state.metric,
            state.controller,
            samples.x,
            samples.x_ref,
            samples.u_ref,
            samples.w,
            config.lam + config.lam_margin,
        )
        return torch.linalg.eigvalsh(terms.Q.detach())[..., -1]

    assert float(torch.median(q_max(found))) > float(torch.median(q_max(random)))
    path = tmp_path / "state.ckpt"
    save_checkpoint(path, config, state)
    loaded = load_checkpoint(path, config)
    assert torch.equal(loaded.replay.x, state.replay.x)


def test_the_refine_round_restarts_the_tail_climbs_from_the_worst_points_found():
    from tubeplan.certify.certification.verify import requirements_in_chunks
    from tubeplan.certify.learning.trainer import TrainConfig, counterexamples, train
    from tubeplan.files import MODELS_DIR

    plain = TrainConfig(  # the shipped budget-0 model's networks: Q < 0 at the falsifier's points
        init_from=str(MODELS_DIR / "pvtol_nnrccm_states_cegis.safetensors"),
        samples=256,
        batch_size=128,
        epochs=0,
        mining_samples=0,
        lam_margin=0.0,  # the rate it was trained at, where its Q < 0
        outputs=["position", "input"],
        falsifier_starts=32,
        falsifier_tail_starts=16,
        falsifier_iters=3,
        seed=2,
    )
    with pytest.raises(ValueError, match="pass the model it names as init"):
        train(plain)  # the core reads no file
    state = train(plain, init=load_model(plain.init_from))
    system = get_system("pvtol")
    first = counterexamples(plain, system, state, seed=5)
    refined = counterexamples(plain.model_copy(update={"falsifier_refine": True}), system, state, seed=5)
    assert len(first) == 32 + 3 * 16 and len(refined) == len(first) + 3 * 16
    # the first round's points are kept as they were; the restarts only add to them
    assert torch.equal(refined.x[: len(first)], first.x)

    class View:
        metric, controller, lam, sigma, gain = state.metric.double(), state.controller.double(), plain.lam, 1.0, None

    View.system = system
    as64 = refined.subset(slice(0, len(refined)))
    as64 = type(as64)(*(t.double() for t in (as64.x, as64.x_ref, as64.u_ref, as64.w)))
    req = requirements_in_chunks(View, as64, (plain.lam,), ["position"])[0][plain.lam]
    first_b, restart_b = req.b["position"][: len(first)], req.b["position"][len(first) :]
    assert restart_b.max() >= first_b.max() - 1e-9  # restarted from the worst, they end no lower
    assert req.q_negative[: len(first)].any()  # so there was a point to restart from


def test_objectives_are_chosen_by_name_from_the_config():
    from tubeplan.certify.learning.objectives import OBJECTIVES, CCMObjective, objective_for
    from tubeplan.certify.learning.trainer import TrainConfig

    assert set(OBJECTIVES) == {"paper", "eigen", "tail", "distill"}
    for name in OBJECTIVES:
        assert objective_for(TrainConfig(objective=name)).name == name
    assert isinstance(objective_for(TrainConfig(method="nnccm", objective="tail")), CCMObjective)

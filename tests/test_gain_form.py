"""The gain form (NN-RCCM-P with an explicit differential gain): the gain is the network's output,
the controller is u* at x = x*, the torch geodesic agrees with the Ipopt one, model files round
trip, and the verifier's explicit-gain path gives the same conditions as for an RCCM-P model with
the same W and K."""

from __future__ import annotations

from pathlib import Path

import casadi as ca
import numpy as np
import pytest
import torch

from tubeplan.certify.certification.conditions import sample_terms
from tubeplan.certify.certification.tubes import draw_samples
from tubeplan.certify.learning.networks import DualMetric
from tubeplan.certify.models.model_file import load_model, save_model
from tubeplan.certify.models.values import model_record
from tubeplan.experimental.gain_form import (
    GainFeedback,
    GainFormConfig,
    GainFormModel,
    GainNetwork,
    StraightLineController,
    TorchGeodesicController,
    casadi_gain,
    casadi_metric,
    distill,
)
from tubeplan.systems import get_system

PVTOL = get_system("pvtol")
ROOT = Path(__file__).resolve().parents[1]


def _networks(seed: int = 0, parametrisation: str = "Y") -> tuple[DualMetric, GainNetwork]:
    torch.manual_seed(seed)
    metric = DualMetric(PVTOL, 0.01, (16, 16), unactuated_only=True).double()
    return metric, GainNetwork(PVTOL, (16, 16), parametrisation, metric).double()  # type: ignore[arg-type]


def _model(seed: int = 0, parametrisation: str = "Y") -> GainFormModel:
    metric, gain = _networks(seed, parametrisation)
    config = GainFormConfig(
        hidden=[16, 16], gain_hidden=[16, 16], teacher="t.safetensors", gain_parametrisation=parametrisation
    )  # type: ignore[arg-type]
    return GainFormModel(PVTOL, metric, gain, 1.0, 1.0, 0.01, model_record(PVTOL, {"config": config.model_dump()}))


X = np.array([-3.0, 0.5, 0.3, -0.7, 0.2, 0.4])
X_REF = np.array([-3.2, 0.3, 0.1, -0.5, 0.0, 0.1])
U_REF = np.array([2.0, 2.2])


def test_explicit_gain_is_the_network_output():
    model = _model(parametrisation="K")
    x = torch.as_tensor(np.stack([X, X_REF]))
    assert torch.equal(model.gain(x), model.gain_network.raw(x))
    dual = _model()  # K = Y W^-1
    assert torch.allclose(dual.gain(x) @ dual.W(x), dual.gain_network.raw(x))
    assert model.gain(x).shape == (2, PVTOL.m, PVTOL.n)
    # the first-order controller's gain is K(x), and at x = x* it returns u*
    u = model.controller(x, torch.as_tensor(np.stack([X_REF, X_REF])), torch.as_tensor(np.stack([U_REF, U_REF])))
    expected = U_REF + model.gain(x[:1])[0].detach().numpy() @ (X - X_REF)
    assert np.allclose(u[0].detach().numpy(), expected)
    assert np.allclose(u[1].detach().numpy(), U_REF + model.gain(x[1:])[0].detach().numpy() @ (X_REF - X_REF))


@pytest.mark.parametrize("path", ["geodesic", "line"])
def test_controller_at_the_reference_is_u_star(path):
    law = _model().numpy_controller(path=path)
    assert np.allclose(law(X_REF, X_REF, U_REF), U_REF)
    batch = law(np.stack([X_REF, X]), np.stack([X_REF, X_REF]), np.stack([U_REF, U_REF]))
    assert np.allclose(batch[0], U_REF) and not np.allclose(batch[1], U_REF)


def test_casadi_networks_match_torch():
    metric, gain = _networks(1, "K")
    z = ca.SX.sym("z", PVTOL.n)
    W = ca.Function("W", [z], [casadi_metric(metric, z)])
    K = ca.Function("K", [z], [casadi_gain(gain, z)])
    x = torch.as_tensor(X)
    assert np.allclose(np.asarray(W(X)), metric(x).detach().numpy(), atol=1e-12)
    assert np.allclose(np.asarray(K(X)), gain(x).detach().numpy(), atol=1e-12)


def test_straight_line_controller_is_the_integral_of_K():
    _, gain = _networks(2)
    law = StraightLineController(gain, points=6)
    s = np.linspace(0, 1, 2001)
    path = torch.as_tensor(X_REF + s[:, None] * (X - X_REF))
    K = gain(path).detach().numpy()
    integral = np.trapezoid(K, s, axis=0) if hasattr(np, "trapezoid") else np.trapz(K, s, axis=0)
    assert np.allclose(law(X, X_REF, U_REF), U_REF + integral @ (X - X_REF), atol=1e-6)


@pytest.mark.slow
@pytest.mark.parametrize("parametrisation", ["K", "Y"])
def test_torch_geodesic_matches_ipopt(parametrisation):
    model = _model(3, parametrisation)
    ipopt = model.numpy_controller(path="geodesic-ipopt")
    torch_law = model.numpy_controller()
    assert isinstance(torch_law, TorchGeodesicController)
    assert np.allclose(torch_law(X, X_REF, U_REF), ipopt(X, X_REF, U_REF), atol=1e-6)
    assert torch_law.stats.failures == 0


def test_geodesic_energy_not_above_the_straight_line():
    model = _model(4)
    law = TorchGeodesicController(PVTOL, model.metric, model.gain_network)
    x, x_ref = torch.as_tensor(X[None]), torch.as_tensor(X_REF[None])
    zero = torch.zeros(1, law._free, dtype=torch.float64)
    solved, converged = law.solve(x, x_ref, zero)
    with torch.no_grad():
        assert bool(converged.all())
        assert float(law._energy(solved, x_ref, x)[0]) <= float(law._energy(zero, x_ref, x)[0]) + 1e-12


def test_round_trip_through_a_model_file(tmp_path):
    model = _model(5)
    path = tmp_path / "gain.safetensors"
    save_model(path, model)
    loaded = load_model(path)
    assert isinstance(loaded, GainFormModel)
    x = torch.as_tensor(np.stack([X, X_REF]))
    assert torch.equal(loaded.gain(x), model.gain(x))
    assert loaded.gain_network.metric is loaded.metric
    assert torch.equal(loaded.W(x), model.W(x))
    assert loaded.record.config["method"] == "nnrccm_gain"


def test_old_model_files_still_load():
    model = load_model(ROOT / "models" / "pvtol_rccm_states.safetensors")
    assert model.gain is not None and not isinstance(model, GainFormModel)
    learned = load_model(ROOT / "models" / "pvtol_nnrccm_states_cegis.safetensors")
    assert learned.gain is None


class _Fixed(torch.nn.Module):
    """An RCCM-P-like metric: W(x) given, with gain K(x) = Y W^-1 (here: a network's K)."""

    def __init__(self, metric: DualMetric, gain: GainNetwork) -> None:
        super().__init__()
        self.metric, self.gain_network = metric, gain

    def forward(self, x):
        return self.metric(x)

    def gain(self, x):
        return self.gain_network(x)


def test_verifier_conditions_equal_an_rccm_p_model_with_the_same_w_and_k():
    """The explicit-gain path of sample_terms gives the same Q for the gain-form model as for an
    RCCM-P-style model (DifferentialGainController on the same W and K), whatever x*."""
    from tubeplan.certify.rccm.polynomial import DifferentialGainController

    model = _model(6)
    samples = draw_samples(PVTOL, 64, np.random.default_rng(0), 1.0, 1.0, clip_to_domain=True)
    fixed = _Fixed(model.metric, model.gain_network)
    reference = DifferentialGainController(fixed)  # type: ignore[arg-type]
    ours = sample_terms(
        PVTOL,
        model.metric,
        model.controller,
        samples.x,
        samples.x_ref,
        samples.u_ref,
        samples.w,
        model.lam,
        gain=model.gain,
    )
    theirs = sample_terms(
        PVTOL, fixed, reference, samples.x, samples.x_ref, samples.u_ref, samples.w, model.lam, gain=fixed.gain
    )
    assert torch.allclose(ours.Q, theirs.Q) and torch.allclose(ours.K, theirs.K)
    # independent of x*: the metric reads only (phi, vx) and K reads only x
    moved = sample_terms(
        PVTOL,
        model.metric,
        model.controller,
        samples.x,
        samples.x,
        samples.u_ref,
        samples.w,
        model.lam,
        gain=model.gain,
    )
    assert torch.allclose(ours.Q, moved.Q, atol=1e-10)


def test_distillation_fits_a_teacher():
    """A short distillation from a gain-form 'teacher' lowers the held-out errors."""
    teacher = _model(7)
    config = GainFormConfig(
        hidden=[16, 16],
        gain_hidden=[16, 16],
        distill_samples=2000,
        distill_steps=100,
        distill_batch=256,
        distill_lr=1e-2,
        teacher="t",
    )
    state = distill(config, PVTOL, teacher)
    history = state.distillation["history"]
    assert history[-1]["k_fit"] < history[0]["k_fit"] and history[-1]["w_fit"] < 0.5
    assert isinstance(GainFeedback(state.gain), torch.nn.Module)

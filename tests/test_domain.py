"""The certified domain X_cert, the error set and weighted output rows (issue 12): known answers
for the sets they describe, their validation messages, and their round trip through a model file
and the planner's end-to-end certification rule."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
import torch
from pydantic import ValidationError

from tubeplan.certify.certification.tubes import consistent_sigma, draw_samples, error_half_widths
from tubeplan.certify.learning.networks import DualMetric, TrackingController
from tubeplan.certify.learning.trainer import TrainConfig
from tubeplan.certify.models.model_file import LearnedModel, load_model, save_model
from tubeplan.certify.models.values import model_record
from tubeplan.evaluate.plan_run import plan_certification
from tubeplan.records import ModelRecord
from tubeplan.systems import get_system
from tubeplan.systems.pvtol import PVTOL

X_CERT = {"phi": [-0.85, 0.85], "vx": [-2.45, 2.45], "vz": [-1.4, 1.4], "phidot": [-1.85, 1.85]}


def test_with_domain_replaces_only_the_named_states():
    paper = get_system("pvtol")
    system = get_system("pvtol", X_CERT)
    for name, (low, high) in X_CERT.items():
        i = system.state_index(name)
        assert (system.X.low[i], system.X.high[i]) == (low, high)
    for name in ("px", "pz"):
        i = system.state_index(name)
        assert (system.X.low[i], system.X.high[i]) == (paper.X.low[i], paper.X.high[i])
    assert PVTOL.X.high[system.state_index("phidot")] == pytest.approx(np.pi / 3)  # the class is untouched
    assert system.domain_overrides == {k: [float(v) for v in b] for k, b in X_CERT.items()}
    assert paper.domain_overrides == {}
    assert system.describe()["X_overrides"] == system.domain_overrides
    # the dynamics are the same object's
    x = np.array([-3.0, 1.0, 0.3, 0.5, -0.2, 0.1])
    np.testing.assert_array_equal(system.f(x), paper.f(x))


@pytest.mark.parametrize(
    "bounds, message",
    [
        ({"phidot": [1.0, -1.0]}, "low < high"),
        ({"phidot": [0.0]}, "low < high"),
        ({"omega": [0.0, 1.0]}, "unknown state 'omega'"),
    ],
)
def test_with_domain_rejects_bad_intervals(bounds, message):
    with pytest.raises(ValueError, match=message):
        get_system("pvtol", bounds)


def test_weighted_output_scales_each_block():
    system = get_system("pvtol")
    out = system.output(["position", "input", "phidot"], {"phidot": 0.5, "input": 2.0})
    assert out.C.shape == (5, 6) and out.D.shape == (5, 2)
    np.testing.assert_array_equal(out.C[:2], system.output("position").C)
    np.testing.assert_array_equal(out.D[2:4], 2.0 * np.eye(2))
    np.testing.assert_array_equal(out.C[4], 0.5 * np.eye(6)[5])
    assert out.name == "position+2*input+0.5*phidot"
    assert system.output(["position"], {}).name == "position"
    with pytest.raises(ValueError, match="not among the outputs"):
        system.output(["position"], {"vz": 0.5})
    with pytest.raises(ValueError, match="positive and finite"):
        system.output(["position", "vz"], {"vz": 0.0})


def test_error_half_widths():
    system = get_system("pvtol", X_CERT)
    np.testing.assert_array_equal(error_half_widths(system, 0.5), np.full(6, 0.5))
    np.testing.assert_array_equal(error_half_widths(system, {"phidot": 2.0, "vz": 1.5}), [1.0, 1.0, 1.0, 1.0, 1.5, 2.0])
    np.testing.assert_allclose(error_half_widths(system, "full"), system.X.high - system.X.low)
    with pytest.raises(ValueError, match="positive"):
        error_half_widths(system, {"vz": -1.0})
    with pytest.raises(ValueError, match="'full'"):
        error_half_widths(system, "everything")


def test_samples_respect_a_per_state_error_set_and_x_cert():
    system = get_system("pvtol", X_CERT)
    half = error_half_widths(system, {"phidot": 2.0, "vz": 0.3})
    s = draw_samples(system, 20_000, np.random.default_rng(0), {"phidot": 2.0, "vz": 0.3}, clip_to_domain=True)
    error = (s.x - s.x_ref).abs().numpy()
    assert np.all(error <= half + 1e-12)
    assert error[:, 5].max() > 1.9 and error[:, 4].max() < 0.3 + 1e-12  # the box is used, per state
    states = list(system.dynamics_states)
    assert np.all(system.X.contains(s.x_ref.numpy()))
    inside = (s.x.numpy()[:, states] >= system.X.low[states]) & (s.x.numpy()[:, states] <= system.X.high[states])
    assert inside.all()


def test_consistent_sigma_with_a_per_state_error_set():
    system = get_system("pvtol")  # phidot half-width pi/3, vz 1, U half-width 1
    alphas = {"phi": 0.1, "vx": 0.1, "vz": 0.1, "phidot": 2.0, "input": 0.5}
    error = error_half_widths(system, {"phidot": 0.5})
    result = consistent_sigma(system, alphas, error, clipped=True, sigma=1.0)
    # phidot: inside the error set at 0.5 / 2 = 0.25; keeps 25% of X at 0.75 (pi/3) / 2 = 0.393
    assert result["sigma_c"] == pytest.approx(0.25)
    assert result["binding"] == "phidot: tube inside the error set"
    assert result["limits"]["input: nominal keeps 25% of U"] == pytest.approx(1.5)
    assert result["envelope_at_sigma_c"]["phidot"] == pytest.approx(np.pi / 3 - 0.5)


def test_train_config_validation():
    with pytest.raises(ValidationError, match="clip_to_domain"):
        TrainConfig(error_box="full", clip_to_domain=False)
    with pytest.raises(ValidationError, match="positive"):
        TrainConfig(error_box={"vz": 0.0})
    with pytest.raises(ValueError, match="not among the outputs"):
        TrainConfig(outputs=["position"], output_weights={"phidot": 0.5}).build_system()
    with pytest.raises(ValueError, match="low < high"):
        TrainConfig(certified_domain={"vz": (1.0, 1.0)}).build_system()
    system = TrainConfig(certified_domain={"vz": (-1.4, 1.4)}).build_system()
    assert system.X.high[system.state_index("vz")] == 1.4


def test_model_file_keeps_its_certified_domain(tmp_path):
    config = TrainConfig(certified_domain={k: tuple(v) for k, v in X_CERT.items()}, hidden=[8], error_box="full")
    system = config.build_system()
    torch.manual_seed(0)
    model = LearnedModel(
        system,
        DualMetric(system, 0.1, (8,)).double(),
        TrackingController(system, (8,)).double(),
        0.5,
        1.0,
        0.1,
        model_record(system, {"config": config.model_dump()}),
    )
    path = tmp_path / "m.safetensors"
    save_model(path, model)
    loaded = load_model(path)
    np.testing.assert_array_equal(loaded.system.X.low, system.X.low)
    np.testing.assert_array_equal(loaded.system.X.high, system.X.high)
    assert loaded.record.system_description["X_overrides"]["phidot"] == [-1.85, 1.85]


def _model_with(sigma_c: float | None, certified: bool = True, budget: float = 0.0):
    verification: dict = {"samples": 1000, "tubes": {}, "budget0": {"certified": certified}}
    if sigma_c is not None:
        verification["consistent_sigma"] = {
            "sigma_c": sigma_c,
            "binding": "phidot: nominal keeps 25% of X",
            "budget": budget,
        }
    metadata = ModelRecord.from_data(
        {"system": "pvtol", "tube_budget": 0.0 if certified else 0.01, "verification": verification}
    )
    return SimpleNamespace(metadata=metadata, verification=metadata.verification)


def test_plan_certification_rule():
    at = plan_certification(_model_with(0.5), 0.5, [])
    assert at.certified and at.reason.startswith("certified end to end")
    above = plan_certification(_model_with(0.5), 1.0, [])
    assert not above.certified
    assert "not certified: sigma above the model's consistent sigma" in above.reason
    assert "phidot" in above.reason and above.sigma_c == 0.5
    fallback = plan_certification(_model_with(0.5), 0.2, ["vz: tube radius ..."])
    assert not fallback.certified and "no room inside X_cert" in fallback.reason
    statistical = plan_certification(_model_with(0.5, certified=False), 0.2, [])
    assert not statistical.certified and "not a budget-0 certificate" in statistical.reason
    unrecorded = plan_certification(_model_with(None), 0.2, [])
    assert not unrecorded.certified and "no consistent sigma" in unrecorded.reason


def test_envelope_rows_read_the_recorded_certificate():
    from pathlib import Path

    from tubeplan.evaluate.envelope import EnvelopeRow, envelope_row, envelope_table

    models = Path(__file__).resolve().parents[1] / "models"
    budget0 = load_model(models / "pvtol_nnrccm_position_input_cegis.safetensors")
    row = envelope_row("b0", budget0)
    recorded = budget0.record.verification
    assert row.certificate == "budget 0"
    assert row.gains["position"] == recorded.tube("position", 0.0).alpha
    assert row.sigma_c == recorded.consistent_sigma.sigma_c
    assert EnvelopeRow.from_data(row.to_data()) == row == EnvelopeRow.from_json(row.to_json())
    rccm = envelope_row("sdp", load_model(models / "pvtol_rccm_position_input.safetensors"))
    assert rccm.certificate == "proven" and rccm.gains["position"] == pytest.approx(0.576, abs=5e-4)
    # phidot binds: its proven tube against 75% of X's half-width pi/3
    assert rccm.sigma_c == pytest.approx(0.75 * (np.pi / 3) / rccm.gains["phidot"])
    table = envelope_table([row, rccm], ("phi", "vx", "vz", "phidot"))
    assert table.splitlines()[0].startswith("| model | certificate | position | input | phi")
    assert "| sdp | proven | 0.576 |" in table


def test_a_learned_controller_needs_its_position_tube_inside_the_error_set():
    system = get_system("pvtol")
    alphas = {"px": 2.5, "pz": 1.0, "phi": 0.1, "vx": 0.1, "vz": 0.1, "phidot": 0.1, "input": 0.1}
    without = consistent_sigma(system, alphas, 1.0, clipped=True, sigma=1.0)
    learned = consistent_sigma(system, alphas, 1.0, clipped=True, sigma=1.0, error_states=tuple(range(6)))
    assert "px: tube inside the error set" not in without["limits"]
    assert learned["sigma_c"] == pytest.approx(0.4) and learned["binding"] == "px: tube inside the error set"

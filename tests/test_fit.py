"""tubeplan.fit: the library call that trains, chooses lambda, verifies and records a model."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch

import tubeplan
from tubeplan.certify.learning.trainer import TrainConfig
from tubeplan.certify.models.model_file import LearnedModel, load_model, save_model
from tubeplan.fitting import STATISTICAL_BUDGET, VerificationSettings, fit, lambda_candidates

TINY = dict(samples=256, batch_size=128, epochs=1, mining_samples=0, hidden=[16], outputs=["position", "input"])


def same(a, b) -> bool:
    """Equal records, NaN entries included (NaN != NaN in a plain comparison)."""
    return json.dumps(a, sort_keys=True) == json.dumps(b, sort_keys=True)


def tubes_data(model) -> dict:
    """A model's recorded tubes as the plain data its file holds."""
    return {name: row.to_data() for name, row in model.tubes.items()}


QUICK = VerificationSettings(samples=2000, falsifier=None, lambda_selection_samples=500)


def test_fit_returns_a_verified_recorded_model(tmp_path):
    messages: list[str] = []
    epochs: list[int] = []
    model = fit(
        TrainConfig(**TINY, seed=5),
        verification=QUICK,
        log=messages.append,
        on_epoch=lambda state: epochs.append(state.epoch),
    )
    assert isinstance(model, LearnedModel)
    assert epochs == [1]
    assert any("contraction rate" in m for m in messages)
    assert model.lam in lambda_candidates(TrainConfig(**TINY))
    report = model.record.verification
    assert report.samples == 2000 and report.falsifier is None
    # a 1-epoch model has no budget-0 tube, so the recorded tubes are the statistical 1% row
    expected_budget = 0.0 if report.budget0.certified else STATISTICAL_BUDGET
    assert model.record.tube_budget == expected_budget
    assert same(model.tubes["position"].to_data(), report.tube("position", expected_budget).to_data())
    path = tmp_path / "m.safetensors"
    save_model(path, model)
    assert same(tubes_data(load_model(path)), tubes_data(model))


def test_fit_is_deterministic_and_takes_its_start_from_init():
    config = TrainConfig(**TINY, seed=2)
    first, again = fit(config, verification=QUICK), fit(config, verification=QUICK)
    assert same(tubes_data(first), tubes_data(again))
    start = first
    refined = fit(config.model_copy(update={"epochs": 0}), verification=QUICK, init=start)
    for name, value in start.metric.state_dict().items():  # zero epochs: the starting networks
        np.testing.assert_allclose(refined.metric.state_dict()[name].numpy(), value.numpy(), rtol=1e-6, atol=1e-7)


def test_the_package_entry_builds_the_config_from_a_system_name():
    direct = fit(TrainConfig(**TINY, seed=4), verification=QUICK)
    entry = tubeplan.fit("pvtol", dict(TINY, seed=4), verification=QUICK)
    assert same(tubes_data(entry), tubes_data(direct))
    with pytest.raises(ValueError, match="the config is for 'pvtol'"):
        tubeplan.fit("quadrotor", TrainConfig(**TINY), verification=QUICK)
    with pytest.raises(ValueError, match="not among the outputs"):
        fit(TrainConfig(**TINY, output_weights={"vz": 0.5}), verification=QUICK)


@pytest.mark.slow
def test_distill_objective_fits_the_teacher_metric_and_gain():
    """A hundred steps of the distill objective cut the error of W (in the teacher's metric) and
    the relative error of K against an RCCM-P teacher (measured 0.83 -> 0.45 and 0.56 -> 0.08);
    without a teacher it is a clear error."""
    from tubeplan.certify.learning.trainer import train

    teacher = load_model(Path(__file__).resolve().parents[1] / "models" / "pvtol_rccm_position_input.safetensors")
    config = TrainConfig(
        objective="distill",
        teacher="models/pvtol_rccm_position_input.safetensors",
        metric_unactuated_only=True,
        samples=2048,
        batch_size=128,
        epochs=6,
        mining_samples=0,
        lr=3e-3,
        hidden=[32, 32],
        seed=1,
    )
    state = train(config, teacher=teacher)
    first, last = state.history[0], state.history[-1]
    assert last["w_fit"] < 0.7 * first["w_fit"] and last["k_fit"] < 0.3 * first["k_fit"]
    with pytest.raises(ValueError, match="needs a teacher with an explicit gain"):
        train(config.model_copy(update={"epochs": 1}), teacher=None)


def test_a_certificate_of_its_own_holds_the_controller_and_trains_the_metric():
    start = fit(TrainConfig(**TINY, seed=3), verification=QUICK)
    config = TrainConfig(**(TINY | {"outputs": ["position"], "epochs": 2}), seed=3, train_controller=False)
    own = fit(config, verification=QUICK, init=start)
    for name, value in start.controller.state_dict().items():  # the controller as it started
        assert torch.equal(own.controller.state_dict()[name], value)
    moved = [not torch.equal(own.metric.state_dict()[k], v) for k, v in start.metric.state_dict().items()]
    assert any(moved)  # the metric was trained
    assert set(own.tubes) >= {"position"}
    with pytest.raises(ValueError, match="train_controller false holds the controller"):
        fit(config, verification=QUICK)

"""The falsifier, the budget-0 verification, model integrity and the planner's claim check."""

from __future__ import annotations

import json
import shutil
from dataclasses import dataclass, field

import numpy as np
import pytest
import torch
import yaml
from safetensors.torch import load as load_tensors
from safetensors.torch import save as save_tensors

from tubeplan.certify.certification.falsifier import FalsifierSettings, SampleDomain, falsify
from tubeplan.certify.certification.verify import draw_verification_samples, requirements_in_chunks, verify
from tubeplan.certify.models.model_file import ModelFileError, load_model, save_model, tensors_digest
from tubeplan.cli import main
from tubeplan.files import MODELS_DIR
from tubeplan.records import ModelRecord
from tubeplan.systems.base import Box, ControlAffineSystem, as_float_array


class Planted(ControlAffineSystem):
    """xdot = -x + u + Bw w on [-1, 1]^2: with W = I and the gain K(x) = 3 g(x) I, Q = (-2 + 6 g(x)
    + lambda) I, so Q fails exactly where g(x) = 1 / (1 + |x - c|^2 / s^2) > 0.25 (lambda 0.5):
    a disc of radius s sqrt(3) around c."""

    name = "planted"
    description = "a test system with a planted failure of Q"
    state_names = ("x1", "x2")
    input_names = ("u1", "u2")
    disturbance_dim = 1
    position_states = ("x1", "x2")
    X = Box([-1.0, -1.0], [1.0, 1.0])
    U = Box([-1.0, -1.0], [1.0, 1.0])
    X0 = Box([0.0, 0.0], [0.0, 0.0])
    Xe0 = Box([-0.1, -0.1], [0.1, 0.1])
    equilibrium_state = as_float_array([0.0, 0.0])

    def _f(self, x, ops):
        return [-x[0], -x[1]]

    def _B(self, x, ops):
        return [[1.0, 0.0], [0.0, 1.0]]

    def _Bw(self, x, ops):
        return [[1.0], [0.0]]


CENTRE = torch.tensor([0.37, -0.52], dtype=torch.float64)
WIDTH = 0.005  # the failing disc has radius 0.0087: 6e-5 of X's area


class IdentityMetric(torch.nn.Module):
    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return torch.eye(2, dtype=x.dtype).expand(*x.shape[:-1], 2, 2) + 0.0 * x.sum(-1)[..., None, None]


def planted_gain(x: torch.Tensor) -> torch.Tensor:
    bump = 1.0 / (1.0 + ((x - CENTRE.to(x.dtype)) ** 2).sum(-1) / WIDTH**2)
    return 3.0 * bump[..., None, None] * torch.eye(2, dtype=x.dtype)


class GainController(torch.nn.Module):
    def forward(self, x, x_ref, u_ref):
        return u_ref + (planted_gain(x) @ (x - x_ref).unsqueeze(-1)).squeeze(-1)


@dataclass
class PlantedModel:
    system: ControlAffineSystem = field(default_factory=Planted)
    metric: torch.nn.Module = field(default_factory=IdentityMetric)
    controller: torch.nn.Module = field(default_factory=GainController)
    lam: float = 0.5
    sigma: float = 1.0
    w_lb: float = 1.0
    record: ModelRecord = field(
        default_factory=lambda: ModelRecord(system="planted", config={"error_box": 2.0, "clip_to_domain": True})
    )

    def gain(self, x: torch.Tensor) -> torch.Tensor:
        return planted_gain(x)


def test_falsifier_finds_a_planted_violation_that_sampling_misses():
    model = PlantedModel()
    samples, _ = draw_verification_samples(model, 10_000, seed=1)
    by_lam, _, _, _ = requirements_in_chunks(model, samples, (model.lam,), ["position"])
    assert by_lam[model.lam].q_negative.all()  # 10^4 samples, faces and corners included, miss it
    settings = FalsifierSettings(starts=64, mu_starts=16, output_starts=8, iters=60, final_step=0.0005, seed=3)
    found = falsify(model, ["q", "mu", "b:position"], settings)
    search = found.searches["q"]
    assert search.q_failures >= 1
    worst = search.points.x[search.worst_index]
    assert torch.linalg.norm(worst - CENTRE) < WIDTH * np.sqrt(3)
    # the reported value is the float64 re-evaluation: Q = (-2 + 6 g + lambda) I at that point
    g = 1.0 / (1.0 + float(((worst - CENTRE) ** 2).sum()) / WIDTH**2)
    assert search.values[search.worst_index] == pytest.approx(-1.5 + 6 * g, rel=1e-9)
    # mu is infinite where Q fails, so the mu search reports the failure too
    assert found.searches["mu"].q_failures >= 1 and found.q_failures >= 2
    # the budget-0 verification says there is no tube
    report = verify(model, samples=10_000, seed=1, outputs=["position"], budgets=(0.0, 0.01), falsifier=settings)
    assert not report["budget0"]["certified"] and report["budget0"]["q_failures_random"] == 0
    assert report["tubes"]["position"]["0.0"]["alpha"] == float("inf")
    assert np.isfinite(report["tubes"]["position"]["0.01"]["alpha"])
    assert report["tubes"]["position"]["0.01"]["statistical"]


def test_falsifier_is_deterministic_and_stays_in_the_domain():
    model = PlantedModel()
    settings = FalsifierSettings(starts=32, mu_starts=8, output_starts=8, iters=10, seed=7, method="adam")
    first = falsify(model, ["q", "b:x1"], settings)
    again = falsify(model, ["q", "b:x1"], settings)
    for name in first.searches:
        assert np.array_equal(first.searches[name].values, again.searches[name].values)
        assert torch.equal(first.searches[name].points.x, again.searches[name].points.x)
    domain = SampleDomain.of_model(model)
    points = first.points()
    low, high = domain.x_bounds(points.x_ref)
    assert bool(((points.x >= low - 1e-12) & (points.x <= high + 1e-12)).all())
    assert bool((points.w.norm(dim=-1) <= model.sigma + 1e-12).all())
    assert json.dumps(first.as_dict())  # plain data


def test_verify_samples_and_searches_the_error_set_it_is_given(monkeypatch):
    """An error set passed to verify() is the one its samples and falsifier use, not only the one
    sigma_c is checked against (the model's own is the default)."""
    import tubeplan.certify.certification.verify as verify_module

    model = PlantedModel()  # trained on an error box of 2.0, clipped to X
    small = SampleDomain.of_box(model.system, 0.05, True, model.sigma)
    samples, _ = draw_verification_samples(model, 4_000, seed=1, domain=small)
    assert float((samples.x - samples.x_ref).abs().max()) <= 0.05 + 1e-12
    wide, _ = draw_verification_samples(model, 4_000, seed=1)
    assert float((wide.x - wide.x_ref).abs().max()) > 0.5
    seen = []
    real_falsify = verify_module.falsify

    def spy(*args, **kwargs):
        seen.append(kwargs["domain"])
        return real_falsify(*args, **kwargs)

    import tubeplan.certify.certification.falsifier as falsifier_module

    monkeypatch.setattr(verify_module, "falsify", spy)  # the first round
    monkeypatch.setattr(falsifier_module, "falsify", spy)  # the restart round (restart_from_worst)
    settings = FalsifierSettings(starts=16, mu_starts=4, output_starts=4, iters=5, seed=3)
    report = verify(model, samples=2_000, outputs=["position"], budgets=(0.0,), error_box=0.05, falsifier=settings)
    assert len(seen) == 2  # the first round and the restart round
    assert all(np.allclose(domain.error, 0.05) for domain in seen) and report["error_box"] == 0.05


def test_verify_restarts_the_tail_climbs_from_the_worst_points_and_counts_them():
    model = PlantedModel()
    once = FalsifierSettings(starts=16, mu_starts=8, output_starts=4, iters=5, seed=3, refine_rounds=0)
    twice = FalsifierSettings(starts=16, mu_starts=8, output_starts=4, iters=5, seed=3, refine_rounds=1)
    plain = verify(model, samples=2_000, outputs=["position"], budgets=(0.0,), falsifier=once)
    refined = verify(model, samples=2_000, outputs=["position"], budgets=(0.0,), falsifier=twice)
    assert "refine" not in plain["falsifier"] and len(refined["falsifier"]["refine"]) == 1
    assert refined["falsifier"]["points"] == plain["falsifier"]["points"] + 8 + 4
    assert refined["budget0"]["points"] == plain["budget0"]["points"] + 8 + 4
    # more points can only raise the budget-0 maximum
    assert refined["tubes"]["position"]["0.0"]["alpha"] >= plain["tubes"]["position"]["0.0"]["alpha"]
    assert FalsifierSettings.from_dict({"starts": 5}).refine_rounds == 0  # records from before the round
    # with no tail climbs asked for there is nothing to restart (and no failure)
    q_only = FalsifierSettings(starts=8, mu_starts=0, output_starts=0, iters=3, seed=3)
    report = verify(model, samples=500, outputs=["position"], budgets=(0.0,), falsifier=q_only)
    assert "refine" not in report["falsifier"] and report["falsifier"]["points"] == 8


def test_boundary_samples_sit_on_faces():
    model = PlantedModel()
    samples, uniform = draw_verification_samples(model, 1000, seed=0, boundary_fraction=0.3)
    assert uniform.sum() == 1000 - 300 - 50
    on_face = np.isclose(np.abs(samples.x.numpy()), 1.0).any(axis=1)
    assert on_face[~uniform].mean() > 0.7 and on_face[uniform].mean() == 0.0
    assert np.allclose(samples.w.numpy()[~uniform] ** 2, 1.0)


SCENARIO = {
    "name": "s",
    "workspace": {"x": [-1.0, 9.0], "z": [-3.0, 3.0]},
    "start": {"position": [0.0, 0.0]},
    "goal": {"position": [8.0, 0.0], "tolerance": 0.1},
    "obstacles": [],
    "sigma": 0.2,
    "planner": {"knots": 20, "seed": 0},
    "closed_loop": {"runs": 0},
}


def _verified_copy(path):
    """The shipped model re-saved: its record has a verification, so the file carries a digest."""
    save_model(path, load_model(MODELS_DIR / "pvtol_nnrccm_position_input.safetensors", trust_unverified=True))


def _rewrite(path, tensors=None, edit=None):
    data = path.read_bytes()
    stored = load_tensors(data)
    header = json.loads(data[8 : 8 + int.from_bytes(data[:8], "little")])
    record = json.loads(header["__metadata__"]["tubeplan"])
    if edit:
        edit(record)
    path.write_bytes(save_tensors(tensors(stored) if tensors else stored, metadata={"tubeplan": json.dumps(record)}))


def test_tampered_tensors_are_refused(tmp_path, capsys):
    path = tmp_path / "model.safetensors"
    _verified_copy(path)
    model = load_model(path)
    assert model.tensors_sha256 == model.record.integrity["tensors_sha256"]

    def nudge(stored):
        name = sorted(stored)[0]
        stored[name] = stored[name].clone()
        stored[name].view(-1)[0] += 1e-6
        return stored

    _rewrite(path, tensors=nudge)
    with pytest.raises(ModelFileError, match="do not match the SHA-256 digest"):
        load_model(path)
    assert load_model(path, trust_unverified=True).tensors_sha256 != model.tensors_sha256
    scenario = tmp_path / "s.yaml"
    scenario.write_text(yaml.safe_dump(SCENARIO))
    assert main(["plan", str(scenario), "--model", str(path), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "edited or corrupted weights" in err


def test_digest_covers_names_dtypes_and_values():
    a = {"w": torch.zeros(3), "b": torch.ones(2)}
    assert tensors_digest(a) == tensors_digest(dict(reversed(list(a.items()))))
    assert tensors_digest(a) != tensors_digest({"w": torch.zeros(3, dtype=torch.float64), "b": torch.ones(2)})
    assert tensors_digest(a) != tensors_digest({"v": torch.zeros(3), "b": torch.ones(2)})


@pytest.mark.slow
def test_an_edited_claim_is_refused_and_the_true_one_backed(tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("TUBEPLAN_CACHE_DIR", str(tmp_path / "cache"))
    from tubeplan.evaluate.claims import ClaimNotBacked, backed_claims

    honest = tmp_path / "honest.safetensors"
    _verified_copy(honest)
    report = backed_claims(load_model(honest), str(honest))
    assert report.backed and {c.output for c in report.checks} >= {"position", "input"}
    assert len(list((tmp_path / "cache" / "claims").glob("*.json"))) == 1  # cached per digest and claim
    assert backed_claims(load_model(honest), str(honest)).as_dict() == report.as_dict()

    edited = tmp_path / "edited.safetensors"
    shutil.copy(honest, edited)
    _rewrite(edited, edit=lambda record: record["tubes"]["position"].update(alpha=0.01))
    model = load_model(edited)  # the tensors are untouched: the digest still matches
    with pytest.raises(ClaimNotBacked) as error:
        backed_claims(model, str(edited))
    message = str(error.value)
    true = next(c for c in report.checks if c.output == "position").backed_alpha
    assert "position tube 0.01" in message and f"the networks back {true:.4g}" in message
    scenario = tmp_path / "s.yaml"
    scenario.write_text(yaml.safe_dump(SCENARIO))
    assert main(["plan", str(scenario), "--model", str(edited), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "not backed by the model's networks" in err and "0.01" in err


def test_requirements_subset_and_concatenate_round_trip():
    model = PlantedModel()
    samples, _ = draw_verification_samples(model, 200, seed=2)
    req = requirements_in_chunks(model, samples, (model.lam,), ["x1"])[0][model.lam]
    mask = np.arange(200) < 120
    from tubeplan.certify.certification.tubes import Requirements

    joined = Requirements.concatenate([req.subset(mask), req.subset(~mask)])
    assert np.array_equal(joined.mu, req.mu) and np.array_equal(joined.b["x1"], req.b["x1"])


@pytest.mark.slow
def test_the_shipped_budget0_model_claim_is_backed_at_budget_zero(tmp_path, monkeypatch):
    monkeypatch.setenv("TUBEPLAN_CACHE_DIR", str(tmp_path / "cache"))
    from tubeplan.evaluate.claims import backed_claims

    model = load_model(MODELS_DIR / "pvtol_nnrccm_position_input_cegis.safetensors")
    assert model.record.tube_budget == 0.0 and model.record.verification.budget0.certified
    report = backed_claims(model, "budget0")
    assert report.backed and all(check.budget == 0.0 and check.allowed == 0.0 for check in report.checks)
    assert report.falsifier_q_failures == 0

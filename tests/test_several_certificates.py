"""Several certificates for one controller: each output's tube from the metric that bounds it best,
sigma_c from the combination, one file, the planner's gate per certificate, and the command."""

from __future__ import annotations

import copy

import numpy as np
import pytest
import torch

from tubeplan.certify.certification.several import CertificateMismatch, combined_verification
from tubeplan.certify.certification.tubes import error_half_widths
from tubeplan.certify.learning.networks import DualMetric, TrackingController
from tubeplan.certify.models.model_file import LearnedModel, load_model, save_model
from tubeplan.certify.models.values import model_record, tensors_digest, with_certificates
from tubeplan.cli import main
from tubeplan.evaluate import claims as gate
from tubeplan.records import ModelRecord
from tubeplan.systems import get_system

PVTOL = get_system("pvtol")
STATES = PVTOL.state_names


def verified_record(alphas: dict[str, float], *, error_box=1.0, sigma=1.0, certified=True, **config) -> dict:
    """A record as ``verify --record`` leaves it, with the budget-0 tubes ``alphas`` (the 1% row
    at 0.9 of them)."""
    tubes = {
        name: {
            "0.0": {"alpha": a, "c1_violation": 0.0, "c2_violation": 0.0, "statistical": False},
            "0.01": {"alpha": 0.9 * a, "c1_violation": 0.01, "c2_violation": 0.01, "statistical": True},
        }
        for name, a in alphas.items()
    }
    return {
        "system": "pvtol",
        "lam": 0.5,
        "sigma": sigma,
        "w_lb": 0.1,
        "config": {"hidden": [8], "method": "nnrccm", "error_box": error_box, "clip_to_domain": True} | config,
        "tubes": {name: rows["0.0"] | {"output": name} for name, rows in tubes.items()},
        "tube_budget": 0.0,
        "verification": {
            "samples": 1000,
            "sigma": sigma,
            "lam": 0.5,
            "tubes": tubes,
            "budget0": {"certified": certified, "worst_q_eigenvalue": -0.05, "points": 1100},
            "falsifier": {"settings": {"method": "adam"}, "points": 100, "seconds": 1.0},
        },
    }


SHARED = {"position": 0.8, "input": 1.1, "px": 0.7, "pz": 0.6, "phi": 0.36, "vx": 1.3, "vz": 0.9, "phidot": 1.0}
OWN_INPUT = {"position": 1.5, "input": 0.6, "px": 1.2, "pz": 1.1, "phi": 0.5, "vx": 2.0, "vz": 1.4, "phidot": 3.0}


def records(shared=SHARED, own=OWN_INPUT, **own_options) -> dict[str, ModelRecord]:
    return {
        "shared": ModelRecord.from_data(verified_record(shared)),
        "input": ModelRecord.from_data(verified_record(own, **own_options)),
    }


def test_each_output_takes_the_smallest_tube_with_the_certificate_it_comes_from():
    report = combined_verification(records(), PVTOL)
    for name in SHARED:
        row = report.tube(name, 0.0)
        expected = min(SHARED[name], OWN_INPUT[name])
        assert row.alpha == pytest.approx(expected)
        assert row.certificate == ("input" if OWN_INPUT[name] < SHARED[name] else "shared")
        assert report.tube(name, 0.01).alpha == pytest.approx(0.9 * expected)
    assert report.budget0.certified and report.budget0.points == 2200
    assert report.falsifier.points == 200


def test_sigma_c_of_the_combination_is_computed_from_the_smallest_tubes():
    """Alone, the shared certificate's sigma_c is bound by its input tube (0.75 x 1 N / 1.1 =
    0.682); with the input tube of 0.6 from the other, the next limit binds: vx's tube inside the
    error set, 1 / 1.3 = 0.769."""
    alone = combined_verification({"a": records()["shared"], "b": records()["shared"].model_copy()}, PVTOL)
    assert alone.consistent_sigma.sigma_c == pytest.approx(0.75 / 1.1)
    assert alone.consistent_sigma.binding == "input: nominal keeps 25% of U"
    report = combined_verification(records(), PVTOL)
    assert report.consistent_sigma.sigma_c == pytest.approx(1 / 1.3)
    assert report.consistent_sigma.binding == "vx: tube inside the error set"
    half = 0.5 * (PVTOL.X.high - PVTOL.X.low)
    u_half = float(np.min(PVTOL.U.half_width))
    error = error_half_widths(PVTOL, 1.0)
    alphas = {name: min(SHARED[name], OWN_INPUT[name]) for name in SHARED}
    limits = [0.75 * u_half / alphas["input"], 1.0]
    for i, name in enumerate(STATES):  # a learned controller reads x - x* in every state
        limits.append(error[i] / alphas[name])
        if i in PVTOL.dynamics_states:
            limits.append(0.75 * half[i] / alphas[name])
    assert report.consistent_sigma.sigma_c == pytest.approx(min(limits))
    assert report.consistent_sigma.budget == 0.0
    # the smallest error set counts: a certificate checked on a narrower one binds the combination
    narrow = combined_verification(records(error_box={"phidot": 0.5}), PVTOL)
    assert narrow.consistent_sigma.sigma_c == pytest.approx(0.5 / 1.0)


def test_budget_0_of_the_combination_needs_every_certificate():
    report = combined_verification(records(own=OWN_INPUT | {}, certified=False), PVTOL)
    assert not report.budget0.certified


@pytest.mark.parametrize(
    "change, reason",
    [
        ({"sigma": 0.5}, "differ in sigma"),
        ({"certified_domain": {"phi": [-0.5, 0.5]}}, "differ in the certified domain"),
        ({"clip_to_domain": False}, "differ in clip_to_domain"),
    ],
)
def test_certificates_of_other_settings_do_not_combine(change, reason):
    with pytest.raises(CertificateMismatch, match=reason):
        combined_verification(records(**change), PVTOL)


def test_a_lone_or_unverified_certificate_does_not_combine():
    with pytest.raises(CertificateMismatch, match="at least two"):
        combined_verification({"shared": records()["shared"]}, PVTOL)
    unverified = records()
    unverified["input"] = ModelRecord.from_data({"system": "pvtol", "config": {"hidden": [8]}})
    with pytest.raises(CertificateMismatch, match="'input' has no recorded verification"):
        combined_verification(unverified, PVTOL)


def learned(record: dict, controller: TrackingController, seed: int) -> LearnedModel:
    torch.manual_seed(seed)
    metric = DualMetric(PVTOL, 0.1, (8,)).double()
    return LearnedModel(PVTOL, metric, controller, 0.5, 1.0, 0.1, model_record(PVTOL, copy.deepcopy(record)))


@pytest.fixture
def two_certificates(tmp_path):
    torch.manual_seed(0)
    controller = TrackingController(PVTOL, (8,)).double()
    shared = learned(verified_record(SHARED), controller, 1)
    own = learned(verified_record(OWN_INPUT), copy.deepcopy(controller), 2)
    paths = {"shared": tmp_path / "shared.safetensors", "input": tmp_path / "input.safetensors"}
    save_model(paths["shared"], shared)
    save_model(paths["input"], own)
    return shared, own, paths


def test_a_model_with_several_certificates_is_one_file_with_one_controller(two_certificates, tmp_path):
    shared, own, paths = two_certificates
    path = tmp_path / "both.safetensors"
    save_model(path, with_certificates("shared", {"shared": shared, "input": own}))
    both = load_model(path)
    assert list(both.certificates) == ["shared", "input"]
    assert both.tubes["input"].alpha == pytest.approx(0.6) and both.tubes["input"].certificate == "input"
    assert both.tubes["position"].alpha == pytest.approx(0.8) and both.tubes["position"].certificate == "shared"
    assert both.certificates["shared"].metric is both.metric
    assert all(view.controller is both.controller for view in both.certificates.values())
    x = torch.zeros(3, PVTOL.n, dtype=torch.float64)
    assert torch.equal(both.certificates["input"].W(x), own.W(x))
    # each certificate's digest is that of its own file (the controller and that metric alone)
    for name, view in both.certificates.items():
        assert view.tensors_sha256 == load_model(paths[name]).tensors_sha256
    from safetensors import safe_open

    with safe_open(str(path), "pt") as handle:
        names = list(handle.keys())
    assert sum(n.startswith("certificates.input.metric.") for n in names) == len(own.metric.state_dict())
    assert not any(n.startswith("certificates.shared.") for n in names)  # the primary metric is stored once
    assert both.tensors_sha256 == tensors_digest({n: handle_tensor(path, n) for n in names})


def handle_tensor(path, name):
    from safetensors import safe_open

    with safe_open(str(path), "pt") as handle:
        return handle.get_tensor(name)


def test_certificates_of_another_controller_do_not_combine(two_certificates):
    shared, own, _ = two_certificates
    with torch.no_grad():
        next(iter(own.controller.parameters())).add_(1e-3)
    with pytest.raises(CertificateMismatch, match="'input' holds another controller than 'shared'"):
        with_certificates("shared", {"shared": shared, "input": own})


def test_the_gate_checks_each_tube_against_the_certificate_it_comes_from(two_certificates, tmp_path, monkeypatch):
    shared, own, _ = two_certificates
    path = tmp_path / "both.safetensors"
    save_model(path, with_certificates("shared", {"shared": shared, "input": own}))
    both = load_model(path)
    calls = []

    def fake_check(model, outputs):
        calls.append((model.tensors_sha256, list(outputs)))
        return gate.ClaimReport(model.tensors_sha256, 10, 0, 0, (), 0.0)

    monkeypatch.setattr(gate, "check_claims", fake_check)
    report = gate.backed_claims(both, str(path), use_cache=False)
    assert calls == [
        (both.certificates["shared"].tensors_sha256, ["position", *(s for s in STATES if SHARED[s] <= OWN_INPUT[s])]),
        (both.certificates["input"].tensors_sha256, ["input"]),
    ]
    assert report.samples == 20
    # a combined tube edited below its certificate's own claim is refused before any check
    edited = load_model(path)
    edited.record.tubes["input"] = edited.record.tubes["input"].model_copy(update={"alpha": 0.3})
    with pytest.raises(gate.ClaimNotBacked, match="the input tube 0.3 .from 'input'. is not the smallest"):
        gate.backed_claims(edited, str(path), use_cache=False)
    # so is a tube said to come from a certificate that does not give the smallest one
    edited = load_model(path)
    edited.record.tubes["position"] = (
        edited.certificates["input"].tubes["position"].model_copy(update={"certificate": "input"})
    )
    with pytest.raises(gate.ClaimNotBacked, match="the position tube 1.5 .from 'input'. is not the smallest"):
        gate.backed_claims(edited, str(path), use_cache=False)
    # and a recorded sigma_c above what the certificates' tubes give
    edited = load_model(path)
    edited.record.verification.consistent_sigma.sigma_c = 0.99
    with pytest.raises(gate.ClaimNotBacked, match="the recorded sigma_c 0.99 is above the 0.769"):
        gate.backed_claims(edited, str(path), use_cache=False)
    assert len(calls) == 2  # none of the edited records reached the networks' check


def test_the_combine_command_writes_the_model_and_says_where_each_tube_comes_from(two_certificates, tmp_path, capsys):
    _, _, paths = two_certificates
    out = tmp_path / "both.safetensors"
    code = main(
        [
            "combine",
            "--certificate",
            f"shared={paths['shared']}",
            "--certificate",
            f"input={paths['input']}",
            "--out",
            str(out),
        ]
    )
    printed = capsys.readouterr().out
    assert code == 0
    assert "input" in printed and "from 'input'" in printed and "from 'shared'" in printed
    assert "consistent sigma of the combination" in printed
    assert load_model(out).tubes["input"].certificate == "input"


def test_the_combine_command_refuses_bad_certificates_in_one_line(two_certificates, tmp_path, capsys):
    shared, own, paths = two_certificates
    out = tmp_path / "both.safetensors"
    assert main(["combine", "--certificate", str(paths["shared"]), "--out", str(out)]) == 2
    assert "expected NAME=MODEL_FILE" in capsys.readouterr().err
    with torch.no_grad():
        next(iter(own.controller.parameters())).add_(1e-3)
    other = tmp_path / "other.safetensors"
    save_model(other, own)
    code = main(
        ["combine", "--certificate", f"shared={paths['shared']}", "--certificate", f"input={other}", "--out", str(out)]
    )
    err = capsys.readouterr().err
    assert code == 2 and "holds another controller" in err and str(other) in err
    assert "Traceback" not in err and not out.exists()


def test_verify_checks_every_certificate_and_records_the_combination(two_certificates, tmp_path, capsys):
    shared, own, _ = two_certificates
    path = tmp_path / "both.safetensors"
    save_model(path, with_certificates("shared", {"shared": shared, "input": own}))
    code = main(["verify", str(path), "--samples", "400", "--falsifier-starts", "0", "--record"])
    printed = capsys.readouterr().out
    assert code == 0
    assert "certificate 'shared'" in printed and "certificate 'input'" in printed and "combined:" in printed
    again = load_model(path)
    for view in again.certificates.values():  # each certificate now carries its own fresh verification
        assert view.verification.samples == 400
    assert again.verification.samples == 400 and set(again.verification.certificates) == {"shared", "input"}


def test_refine_refuses_a_model_with_several_certificates(two_certificates, tmp_path, capsys):
    shared, own, _ = two_certificates
    path = tmp_path / "both.safetensors"
    save_model(path, with_certificates("shared", {"shared": shared, "input": own}))
    assert main(["refine", str(path), "--outputs", "position", "--samples", "100"]) == 2
    assert "several certificates (shared, input)" in capsys.readouterr().err


def test_the_gate_recomputes_the_sigma_c_of_a_model_with_one_metric(two_certificates, monkeypatch):
    """The record is not under the tensors' digest: a sigma_c edited above what the recorded tubes
    give (here 0.75 x 1 N / 1.1, bound by the input) is refused before the networks are checked."""
    from tubeplan.certify.certification.tubes import recorded_consistent_sigma
    from tubeplan.records import ConsistentSigma

    shared, _, _ = two_certificates
    derived = recorded_consistent_sigma(shared)
    assert derived["sigma_c"] == pytest.approx(0.75 / 1.1) and derived["binding"] == "input: nominal keeps 25% of U"
    shared.record.verification.consistent_sigma = ConsistentSigma.from_data(derived | {"budget": 0.0})
    calls = []
    monkeypatch.setattr(
        gate, "check_claims", lambda model, outputs: calls.append(outputs) or gate.ClaimReport(None, 1, 0, 0, (), 0.0)
    )
    gate.backed_claims(shared, "shared.safetensors", use_cache=False)
    shared.record.verification.consistent_sigma.sigma_c = 0.9
    with pytest.raises(gate.ClaimNotBacked, match=r"shared.safetensors: the recorded sigma_c 0.9 is above the 0.6818"):
        gate.backed_claims(shared, "shared.safetensors", use_cache=False)
    assert len(calls) == 1

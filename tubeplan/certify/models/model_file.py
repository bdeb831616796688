"""Model files: safetensors (no code runs on load) with a JSON metadata record.  This module
is the edge where models meet files; the models themselves are :mod:`tubeplan.certify.models.values`
(re-exported here, so ``from tubeplan.certify.models.model_file import LearnedModel`` keeps working).

The record ("tubeplan" key) holds: format, system, sets, lam, sigma, w_lb, network sizes, the
tubes per output, the verification report, the training config, seed, history and provenance.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import TYPE_CHECKING, Any

from safetensors import SafetensorError
from safetensors.torch import load as load_tensors
from safetensors.torch import save as save_tensors

from tubeplan.certify.learning.networks import DualMetric, TrackingController
from tubeplan.certify.methods import method_of_record
from tubeplan.certify.models.values import (
    LearnedModel,
    Model,
    NumpyController,
    RCCMModel,
    model_record,
    tensors_digest,
)
from tubeplan.certify.rccm.polynomial import PolynomialBasis, PolynomialMetric
from tubeplan.model_names import resolve_model_path
from tubeplan.records import json_safe
from tubeplan.storage import atomic_write_bytes, load_system
from tubeplan.systems.base import ControlAffineSystem

if TYPE_CHECKING:  # the experimental method's model: its row of certify.methods reads and writes it
    from tubeplan.experimental.gain_form import GainFormModel

FORMAT = "tubeplan-model/1"

__all__ = [
    "FORMAT",
    "LearnedModel",
    "Model",
    "ModelFileError",
    "NumpyController",
    "RCCMModel",
    "load_model",
    "save_model",
    "tensors_digest",
]


class ModelFileError(ValueError):
    """A model file that is missing, truncated, foreign or inconsistent."""


CERTIFICATE_PREFIX = "certificates."
"""Tensor names of a further certificate's metric: ``certificates.<name>.metric.<parameter>``."""


def _single_tensors(model: LearnedModel) -> dict[str, Any]:
    tensors = {f"metric.{k}": v.detach().contiguous() for k, v in model.metric.state_dict().items()}
    tensors.update({f"controller.{k}": v.detach().contiguous() for k, v in model.controller.state_dict().items()})
    return tensors


def learned_tensors(model: LearnedModel) -> tuple[dict[str, Any], dict[str, Any]]:
    """The tensors of a learned model (its metric and controller networks, and the metric of each
    further certificate), and its certificates' records with their own digests (each that of the
    file the controller and that metric alone would make)."""
    tensors = _single_tensors(model)
    if not model.certificates:
        return tensors, {}
    records = {}
    for name, view in model.certificates.items():
        own = _single_tensors(view)
        if view.metric is not model.metric:
            tensors.update({f"{CERTIFICATE_PREFIX}{name}.{k}": v for k, v in own.items() if k.startswith("metric.")})
        record = view.record.to_data()
        record.update(lam=view.lam, sigma=view.sigma, w_lb=view.w_lb, system=view.system.name)
        if view.record.verification is not None:
            record["integrity"] = {"algorithm": "sha256", "tensors_sha256": tensors_digest(own)}
        records[name] = record
    return tensors, {"certificates": records}


def rccm_tensors(model: RCCMModel) -> tuple[dict[str, Any], dict[str, Any]]:
    """The coefficient arrays of an RCCM-P model, and its polynomial basis for the record."""
    tensors = {
        "metric.W_coefficients": model.metric.W_coefficients.contiguous(),
        "metric.Y_coefficients": model.metric.Y_coefficients.contiguous(),
    }
    return tensors, {"basis": model.metric.basis.as_dict()}


def save_model(path: str | Path, model: LearnedModel | RCCMModel | GainFormModel) -> None:
    """Write the model atomically (its tensors as its method's row says, :mod:`tubeplan.certify.methods`)."""
    record = model.record.to_data()
    tensors, extra = method_of_record(record).part("tensors")(model)
    record.update(extra)
    record.update(
        format=FORMAT,
        system=model.system.name,
        lam=model.lam,
        sigma=model.sigma,
        w_lb=model.w_lb,
        system_description=model.system.describe(),
    )
    if "verification" in record:  # the weights this record's verification was computed with
        record["integrity"] = {"algorithm": "sha256", "tensors_sha256": tensors_digest(tensors)}
    else:
        record.pop("integrity", None)
    # strict JSON: a tube that does not exist is null (tubeplan.records.NoTubeIsInf reads it as inf)
    metadata = json.dumps(json_safe(record), allow_nan=False)
    atomic_write_bytes(path, save_tensors(tensors, metadata={"tubeplan": metadata}))


def load_model(path: str | Path, trust_unverified: bool = False) -> LearnedModel | RCCMModel | GainFormModel:
    """Read a model file; a missing, truncated or foreign file raises :class:`ModelFileError`,
    and so do tensors that do not match the digest recorded when the file was verified
    (edited or corrupted weights) unless ``trust_unverified``. A model's earlier name
    (:data:`tubeplan.model_names.ALIASES`) opens the file of its name now."""
    path = resolve_model_path(path)
    if not path.is_file():
        raise ModelFileError(f"{path}: model file not found")
    data = path.read_bytes()
    try:
        tensors = load_tensors(data)
        header_length = int.from_bytes(data[:8], "little")
        metadata = json.loads(data[8 : 8 + header_length]).get("__metadata__", {})
    except (SafetensorError, ValueError, UnicodeDecodeError) as error:
        raise ModelFileError(f"{path}: not a readable model file ({error})") from None
    if "tubeplan" not in metadata:
        raise ModelFileError(f"{path}: a safetensors file without tubeplan metadata (not a tubeplan model)")
    record = json.loads(metadata["tubeplan"])
    if record.get("format") != FORMAT:
        raise ModelFileError(f"{path}: format {record.get('format')!r}, expected {FORMAT!r}")
    digest = tensors_digest(tensors)
    recorded = record.get("integrity", {}).get("tensors_sha256")
    if recorded is not None and recorded != digest and not trust_unverified:
        raise ModelFileError(
            f"{path}: its tensors do not match the SHA-256 digest recorded when it was verified "
            "(edited or corrupted weights); --trust-unverified loads it anyway"
        )
    try:
        config = record.get("config", {})
        system = load_system(record["system"], config.get("certified_domain"), sets=config.get("sets"))
    except ValueError as error:
        raise ModelFileError(f"{path}: {error}") from None
    try:
        method = method_of_record(record)
    except ValueError as error:
        raise ModelFileError(f"{path}: field 'config.method': {error}") from None
    return method.part("load")(path, system, tensors, record, digest)


def load_learned(path: Path, system: ControlAffineSystem, tensors: dict, record: dict, digest: str) -> LearnedModel:
    """A learned model (NN-RCCM-P or NN-CCM) from a model file's parts."""
    hidden = tuple(record["config"]["hidden"])
    metric = DualMetric(
        system, record["w_lb"], hidden, bool(record["config"].get("metric_unactuated_only", False))
    ).double()
    controller = TrackingController(system, hidden).double()
    try:
        metric.load_state_dict({k[7:]: v.double() for k, v in tensors.items() if k.startswith("metric.")})
        controller.load_state_dict({k[11:]: v.double() for k, v in tensors.items() if k.startswith("controller.")})
    except RuntimeError as error:
        raise ModelFileError(f"{path}: weights do not match the recorded networks ({error})") from None
    metric.eval()
    controller.eval()
    views = {
        name: _certificate_view(path, system, metric, controller, tensors, name, data)
        for name, data in (record.get("certificates") or {}).items()
    }
    return LearnedModel(
        system,
        metric,
        controller,
        record["lam"],
        record["sigma"],
        record["w_lb"],
        model_record(system, record),
        digest,
        views,
    )


def _certificate_view(
    path: Path,
    system: ControlAffineSystem,
    primary_metric: DualMetric,
    controller: TrackingController,
    tensors: dict,
    name: str,
    record: dict,
) -> LearnedModel:
    """One certificate of a model with several: the shared controller and its own metric (the
    primary one's ``metric.*`` where it has no tensors of its own). Its digest is that of the
    file the controller and this metric alone would make; the file's own digest, checked on
    load, already binds every tensor, and the planner's gate re-checks each certificate's tubes."""
    prefix = f"{CERTIFICATE_PREFIX}{name}.metric."
    own = {k[len(prefix) :]: v for k, v in tensors.items() if k.startswith(prefix)}
    try:
        if own:
            hidden = tuple(record["config"]["hidden"])
            unactuated_only = bool(record["config"].get("metric_unactuated_only", False))
            metric = DualMetric(system, record["w_lb"], hidden, unactuated_only).double()
            metric.load_state_dict({k: v.double() for k, v in own.items()})
            metric.eval()
        else:  # the primary certificate: the file's own metric
            metric = primary_metric
            own = {k[7:]: v for k, v in tensors.items() if k.startswith("metric.")}
        view = LearnedModel(
            system, metric, controller, record["lam"], record["sigma"], record["w_lb"], model_record(system, record)
        )
    except (KeyError, RuntimeError, ValueError) as error:
        raise ModelFileError(f"{path}: field 'certificates.{name}': {error}") from None
    single = {f"metric.{k}": v for k, v in own.items()}
    single.update({k: v for k, v in tensors.items() if k.startswith("controller.")})
    view.tensors_sha256 = tensors_digest(single)
    return view


def load_rccm(path: Path, system: ControlAffineSystem, tensors: dict, record: dict, digest: str) -> RCCMModel:
    """An RCCM-P model from a model file's parts."""
    try:
        b = record["basis"]
        basis = PolynomialBasis(tuple(b["states"]), tuple(b["centre"]), tuple(b["half_width"]), int(b["degree"]))
        W, Y = tensors["metric.W_coefficients"], tensors["metric.Y_coefficients"]
    except KeyError as error:
        raise ModelFileError(f"{path}: RCCM model without {error.args[0]!r}") from None
    n, m = system.n, system.m
    if W.shape != (basis.size, n, n) or Y.shape != (basis.size, m, n):
        raise ModelFileError(
            f"{path}: coefficient shapes {tuple(W.shape)}, {tuple(Y.shape)} do not match a degree "
            f"{basis.degree} basis for {system.name}"
        )
    model = RCCMModel(
        system,
        PolynomialMetric(basis, W.double(), Y.double()),
        record["lam"],
        record["sigma"],
        record["w_lb"],
        model_record(system, record),
    )
    model.tensors_sha256 = digest
    return model


def load_fit_inputs(config, need_init: bool = True) -> dict[str, Any]:
    """What ``tubeplan.fitting.fit`` takes as values and a config names as files: ``system`` (with
    its learned parameters), ``init`` (the ``init_from`` model, unless ``need_init`` is false: a
    resumed training) and ``teacher``."""
    inputs: dict[str, Any] = {"system": load_system(config.system)}
    if need_init and getattr(config, "init_from", None):
        inputs["init"] = load_model(config.init_from)
    if getattr(config, "objective", None) == "distill" and getattr(config, "teacher", None):
        inputs["teacher"] = load_model(config.teacher)
    return inputs

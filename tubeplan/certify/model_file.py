"""Model files: safetensors (no code runs on load) with a JSON metadata record.

The record ("tubeplan" key) holds: format, system, sets, lam, sigma, w_lb, network sizes, the
tubes per output, the verification report, the training config, seed, history and provenance.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar, Protocol, runtime_checkable

import numpy as np
import torch
from safetensors import SafetensorError
from safetensors.torch import load as load_tensors
from safetensors.torch import save as save_tensors

from tubeplan.certify.geodesic import GeodesicController
from tubeplan.certify.networks import DualMetric, TrackingController
from tubeplan.certify.polynomial import DifferentialGainController, PolynomialBasis, PolynomialMetric
from tubeplan.files import atomic_write_bytes
from tubeplan.records import ModelRecord, VerificationReport
from tubeplan.systems.base import ControlAffineSystem

FORMAT = "tubeplan-model/1"


class ModelFileError(ValueError):
    """A model file that is missing, truncated, foreign or inconsistent."""


def tensors_digest(tensors: dict[str, torch.Tensor]) -> str:
    """SHA-256 of the named tensors exactly as stored: names, dtypes, shapes and bytes, in name
    order.  A tube is a property of exact weights; this is what a verification is bound to."""
    digest = hashlib.sha256()
    for name in sorted(tensors):
        tensor = tensors[name].detach().contiguous().cpu()
        digest.update(f"{name}|{tensor.dtype}|{tuple(tensor.shape)}|".encode())
        digest.update(tensor.numpy().tobytes())
    return digest.hexdigest()


@runtime_checkable
class Model(Protocol):
    """What the verifier, the planner, the simulator and the attack read from a model, whichever
    kind it is: the system (over its certified domain), the certified rate and disturbance bound,
    the recorded tubes and record, the metric W(x), the batched torch controller, a fast numpy
    controller for control loops, and ``gain``: the explicit differential gain K(x) of an
    RCCM-P model, or None where the gain is the controller's Jacobian (learned models)."""

    system: ControlAffineSystem
    lam: float
    sigma: float
    record: dict[str, Any]
    tensors_sha256: str | None
    gain: Callable[[torch.Tensor], torch.Tensor] | None

    @property
    def tubes(self) -> dict[str, dict[str, Any]]: ...

    @property
    def metadata(self) -> ModelRecord: ...

    @property
    def verification(self) -> VerificationReport | None: ...

    def W(self, x: torch.Tensor) -> torch.Tensor: ...

    def u(self, x: torch.Tensor, x_ref: torch.Tensor, u_ref: torch.Tensor) -> torch.Tensor: ...

    def numpy_controller(self) -> Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray]: ...


@dataclass
class LearnedModel:
    """A trained controller and dual metric with their certificate.

    ``controller(x, x_ref, u_ref)`` and ``metric(x)`` are batched torch callables;
    :meth:`numpy_controller` is the fast path for control loops.
    """

    system: ControlAffineSystem
    metric: DualMetric
    controller: TrackingController
    lam: float
    sigma: float
    w_lb: float
    record: dict[str, Any] = field(default_factory=dict)
    tensors_sha256: str | None = None
    """The digest of the tensors as loaded (None for a model built in memory)."""
    gain: ClassVar[None] = None
    """No explicit differential gain: the certificate uses the controller's Jacobian."""

    @property
    def tubes(self) -> dict[str, dict[str, Any]]:
        """Verified tubes per output name (alpha, radius = alpha sigma, violation fractions)."""
        return self.record.get("tubes", {})

    @property
    def metadata(self) -> ModelRecord:
        """The record as a typed value (a parse of ``record``, which stays the stored form)."""
        return ModelRecord.from_data({"system": self.system.name} | self.record)

    @property
    def verification(self) -> VerificationReport | None:
        """The recorded verification, typed (None for a model never verified)."""
        return self.metadata.verification

    def W(self, x: torch.Tensor) -> torch.Tensor:
        return self.metric(x)

    def u(self, x: torch.Tensor, x_ref: torch.Tensor, u_ref: torch.Tensor) -> torch.Tensor:
        return self.controller(x, x_ref, u_ref)

    def numpy_controller(self) -> NumpyController:
        return NumpyController.from_module(self.controller)


def _mlp_layers(sequential: torch.nn.Sequential) -> list[tuple[np.ndarray, np.ndarray]]:
    return [(m.weight.detach().double().numpy().copy(), m.bias.detach().double().numpy().copy())
            for m in sequential if isinstance(m, torch.nn.Linear)]


@dataclass
class NumpyController:
    """The tracking controller in numpy (float64, tanh MLPs): (batch, n) or (n,) arrays."""

    state_index: np.ndarray
    phi1: list[tuple[np.ndarray, np.ndarray]]
    phi2: list[tuple[np.ndarray, np.ndarray]]
    n: int
    m: int
    width: int

    @classmethod
    def from_module(cls, module: TrackingController) -> NumpyController:
        return cls(module.state_index.numpy().copy(), _mlp_layers(module.phi1), _mlp_layers(module.phi2),
                   module.n, module.m, module.width)

    def __post_init__(self) -> None:
        # phi1 and phi2 read the same features: their first layers are fused into one product;
        # the later layers stay separate (a block-diagonal product costs more than two halves).
        first = np.vstack([self.phi1[0][0], self.phi2[0][0]])  # (2H, k + n) on [x[state_index], e]
        # Read [x, e] directly: zero rows for the states the networks ignore (no gather per call).
        full = np.zeros((2 * self.n, first.shape[0]))
        full[self.state_index] = first[:, : len(self.state_index)].T
        full[self.n:] = first[:, len(self.state_index):].T
        self._first_t = full
        self._first_b = np.concatenate([self.phi1[0][1], self.phi2[0][1]])
        self._hidden = self.phi1[0][0].shape[0]
        self._rest1 = [(np.ascontiguousarray(w.T), b) for w, b in self.phi1[1:]]
        self._rest2 = [(np.ascontiguousarray(w.T), b) for w, b in self.phi2[1:]]

    @staticmethod
    def _tail(h, layers):
        for weight_t, bias in layers[:-1]:
            h = np.tanh(h @ weight_t + bias)
        weight_t, bias = layers[-1]
        return h @ weight_t + bias

    def _one_state(self, x: np.ndarray, x_ref: np.ndarray, u_ref: np.ndarray) -> np.ndarray:
        # The per-call overhead of numpy dominates at this size: no ellipsis reshapes, no
        # batch bookkeeping, just the matrix-vector products.
        error = x - x_ref
        h = np.tanh(np.concatenate((x, error)) @ self._first_t + self._first_b)
        h1, h2 = h[: self._hidden], h[self._hidden:]
        for weight_t, bias in self._rest1[:-1]:
            h1 = np.tanh(h1 @ weight_t + bias)
        for weight_t, bias in self._rest2[:-1]:
            h2 = np.tanh(h2 @ weight_t + bias)
        phi1 = (h1 @ self._rest1[-1][0] + self._rest1[-1][1]).reshape(self.width, self.n)
        phi2 = (h2 @ self._rest2[-1][0] + self._rest2[-1][1]).reshape(self.m, self.width)
        return u_ref + phi2 @ np.tanh(phi1 @ error)

    def __call__(self, x: np.ndarray, x_ref: np.ndarray, u_ref: np.ndarray) -> np.ndarray:
        if x.ndim == 1 and x_ref.ndim == 1:
            return self._one_state(x, x_ref, u_ref)
        error = x - x_ref
        h = np.tanh(np.concatenate([x, error], axis=-1) @ self._first_t + self._first_b)
        batch = x.shape[:-1]
        phi1 = self._tail(h[..., : self._hidden], self._rest1).reshape(*batch, self.width, self.n)
        phi2 = self._tail(h[..., self._hidden:], self._rest2).reshape(*batch, self.m, self.width)
        return u_ref + (phi2 @ np.tanh(phi1 @ error[..., None]))[..., 0]


def save_model(path: str | Path, model: LearnedModel | RCCMModel) -> None:
    """Write the model atomically."""
    record = dict(model.record)
    if isinstance(model, RCCMModel):
        tensors = {"metric.W_coefficients": model.metric.W_coefficients.contiguous(),
                   "metric.Y_coefficients": model.metric.Y_coefficients.contiguous()}
        record["basis"] = model.metric.basis.as_dict()
    else:
        tensors = {f"metric.{k}": v.detach().contiguous() for k, v in model.metric.state_dict().items()}
        tensors.update({f"controller.{k}": v.detach().contiguous() for k, v in model.controller.state_dict().items()})
    record.update(format=FORMAT, system=model.system.name, lam=model.lam, sigma=model.sigma, w_lb=model.w_lb,
                  system_description=model.system.describe())
    if "verification" in record:  # the weights this record's verification was computed with
        record["integrity"] = {"algorithm": "sha256", "tensors_sha256": tensors_digest(tensors)}
    else:
        record.pop("integrity", None)
    atomic_write_bytes(path, save_tensors(tensors, metadata={"tubeplan": json.dumps(record, allow_nan=True)}))


def load_model(path: str | Path, trust_unverified: bool = False) -> LearnedModel | RCCMModel:
    """Read a model file; a missing, truncated or foreign file raises :class:`ModelFileError`,
    and so do tensors that do not match the digest recorded when the file was verified
    (edited or corrupted weights) unless ``trust_unverified``."""
    path = Path(path)
    if not path.is_file():
        raise ModelFileError(f"{path}: model file not found")
    data = path.read_bytes()
    try:
        tensors = load_tensors(data)
        header_length = int.from_bytes(data[:8], "little")
        metadata = json.loads(data[8:8 + header_length]).get("__metadata__", {})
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
        raise ModelFileError(f"{path}: its tensors do not match the SHA-256 digest recorded when it was verified "
                             "(edited or corrupted weights); --trust-unverified loads it anyway")
    try:
        from tubeplan.files import load_system

        config = record.get("config", {})
        system = load_system(record["system"], config.get("certified_domain"), sets=config.get("sets"))
    except ValueError as error:
        raise ModelFileError(f"{path}: {error}") from None
    if record.get("config", {}).get("method") == "rccm":
        model = _load_rccm(path, system, tensors, record)
        model.tensors_sha256 = digest
        return model
    hidden = tuple(record["config"]["hidden"])
    metric = DualMetric(system, record["w_lb"], hidden,
                        bool(record["config"].get("metric_unactuated_only", False))).double()
    controller = TrackingController(system, hidden).double()
    try:
        metric.load_state_dict({k[7:]: v.double() for k, v in tensors.items() if k.startswith("metric.")})
        controller.load_state_dict({k[11:]: v.double() for k, v in tensors.items() if k.startswith("controller.")})
    except RuntimeError as error:
        raise ModelFileError(f"{path}: weights do not match the recorded networks ({error})") from None
    metric.eval()
    controller.eval()
    return LearnedModel(system, metric, controller, record["lam"], record["sigma"], record["w_lb"], record, digest)


def _load_rccm(path: Path, system: ControlAffineSystem, tensors: dict, record: dict) -> RCCMModel:
    try:
        b = record["basis"]
        basis = PolynomialBasis(tuple(b["states"]), tuple(b["centre"]), tuple(b["half_width"]), int(b["degree"]))
        W, Y = tensors["metric.W_coefficients"], tensors["metric.Y_coefficients"]
    except KeyError as error:
        raise ModelFileError(f"{path}: RCCM model without {error.args[0]!r}") from None
    n, m = system.n, system.m
    if W.shape != (basis.size, n, n) or Y.shape != (basis.size, m, n):
        raise ModelFileError(f"{path}: coefficient shapes {tuple(W.shape)}, {tuple(Y.shape)} do not match a degree "
                             f"{basis.degree} basis for {system.name}")
    return RCCMModel(system, PolynomialMetric(basis, W.double(), Y.double()), record["lam"], record["sigma"],
                     record["w_lb"], record)


@dataclass
class RCCMModel:
    """An RCCM-P model: polynomial dual metric W(x) and gain K(x) = Y(x) W(x)^-1 found by the SDP
    of :mod:`tubeplan.certify.rccm`, and the online geodesic controller.

    ``u(x, x_ref, u_ref)`` and :meth:`numpy_controller` solve the geodesic problem (CasADi/Ipopt)
    at every call; ``controller`` is the first-order form u* + K(x)(x - x*) that the verifier
    uses only through its gain.
    """

    system: ControlAffineSystem
    metric: PolynomialMetric
    lam: float
    sigma: float
    w_lb: float
    record: dict[str, Any] = field(default_factory=dict)
    tensors_sha256: str | None = None

    def __post_init__(self) -> None:
        self.controller = DifferentialGainController(self.metric)

    @property
    def tubes(self) -> dict[str, dict[str, Any]]:
        return self.record.get("tubes", {})

    @property
    def metadata(self) -> ModelRecord:
        """The record as a typed value (a parse of ``record``, which stays the stored form)."""
        return ModelRecord.from_data({"system": self.system.name} | self.record)

    @property
    def verification(self) -> VerificationReport | None:
        """The recorded verification, typed (None for a model never verified)."""
        return self.metadata.verification

    def gain(self, x: torch.Tensor) -> torch.Tensor:
        """K(x) = Y(x) W(x)^-1, (..., n) -> (..., m, n)."""
        return self.metric.gain(x)

    def W(self, x: torch.Tensor) -> torch.Tensor:
        return self.metric(x)

    def numpy_controller(self, **options) -> GeodesicController:
        """A fresh geodesic controller (it keeps warm starts per batch row)."""
        return GeodesicController(self.system, self.metric.basis, self.metric.W_coefficients.numpy(),
                                  self.metric.Y_coefficients.numpy(), **options)

    def u(self, x: torch.Tensor, x_ref: torch.Tensor, u_ref: torch.Tensor) -> torch.Tensor:
        law = self.numpy_controller()
        return torch.as_tensor(law(x.detach().double().numpy(), x_ref.detach().double().numpy(),
                                   u_ref.detach().double().numpy()))

"""The two kinds of certified model (learned NN-RCCM/NN-CCM, SDP-searched RCCM-P) as values:
their networks or polynomial metric, rate, disturbance bound and record. Reading and writing
model files is :mod:`tubeplan.certify.models.model_file`'s job (the edge); nothing here touches a file."""

from __future__ import annotations

import hashlib
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any, ClassVar, Protocol, runtime_checkable

import numpy as np
import torch

from tubeplan.certify.certification.several import CertificateMismatch, combined_record
from tubeplan.certify.learning.networks import DualMetric, TrackingController
from tubeplan.certify.rccm.geodesic import GeodesicController
from tubeplan.certify.rccm.polynomial import DifferentialGainController, PolynomialMetric
from tubeplan.records import ModelRecord, TubeRow, VerificationReport
from tubeplan.systems.base import ControlAffineSystem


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
    record: ModelRecord
    tensors_sha256: str | None
    gain: Callable[[torch.Tensor], torch.Tensor] | None

    @property
    def tubes(self) -> dict[str, TubeRow]: ...

    @property
    def metadata(self) -> ModelRecord: ...

    @property
    def verification(self) -> VerificationReport | None: ...

    def W(self, x: torch.Tensor) -> torch.Tensor: ...

    def u(self, x: torch.Tensor, x_ref: torch.Tensor, u_ref: torch.Tensor) -> torch.Tensor: ...

    def numpy_controller(self) -> Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray]: ...


def model_record(system: ControlAffineSystem, record: ModelRecord | dict[str, Any] | None) -> ModelRecord:
    """``record`` as a :class:`ModelRecord` of ``system`` (plain data is parsed; None is empty)."""
    if isinstance(record, ModelRecord):
        return record
    return ModelRecord.from_data({"system": system.name} | dict(record or {}))


class RecordViews:
    """What every kind of model derives from its ``record`` (a :class:`ModelRecord`; build one
    from plain data with :func:`model_record`): the tubes and the verification."""

    system: ControlAffineSystem
    record: ModelRecord

    @property
    def tubes(self) -> dict[str, TubeRow]:
        """Verified tubes per output name (alpha, radius = alpha sigma, violation fractions)."""
        return self.record.tubes

    @property
    def metadata(self) -> ModelRecord:
        """The record (the same value as ``record``; kept for code written before models held one)."""
        return self.record

    @property
    def verification(self) -> VerificationReport | None:
        """The recorded verification (None for a model never verified)."""
        return self.record.verification


@dataclass
class LearnedModel(RecordViews):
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
    record: ModelRecord
    tensors_sha256: str | None = None
    """The digest of the tensors as loaded (None for a model built in memory)."""
    certificates: dict[str, LearnedModel] = field(default_factory=dict)
    """Several certificates for this controller (:func:`with_certificates`): each a model of the
    same controller and its own metric and record, by name. Empty for a model with one metric;
    otherwise ``record`` holds their combination and ``metric`` is the primary one's."""
    gain: ClassVar[None] = None
    """No explicit differential gain: the certificate uses the controller's Jacobian."""

    def W(self, x: torch.Tensor) -> torch.Tensor:
        return self.metric(x)

    def u(self, x: torch.Tensor, x_ref: torch.Tensor, u_ref: torch.Tensor) -> torch.Tensor:
        return self.controller(x, x_ref, u_ref)

    def numpy_controller(self) -> NumpyController:
        return NumpyController.from_module(self.controller)


def with_certificates(primary: str, certificates: dict[str, LearnedModel]) -> LearnedModel:
    """One controller with several certificates: ``certificates`` are learned models of the same
    controller (equal weights; the model built here shares the primary's module) and their own
    verified metrics, by name; ``primary`` names the one whose metric was trained with the
    controller. The result's tubes are the smallest of theirs per output, each labelled with the
    certificate it comes from, and sigma_c is computed from those
    (:mod:`tubeplan.certify.certification.several`)."""
    if primary not in certificates:
        raise CertificateMismatch(f"the primary certificate {primary!r} is not among {', '.join(certificates)}")
    main = certificates[primary]
    reference = main.controller.state_dict()
    for name, view in certificates.items():
        weights = view.controller.state_dict()
        if set(weights) != set(reference) or any(not torch.equal(weights[k], reference[k]) for k in reference):
            raise CertificateMismatch(f"certificate {name!r} holds another controller than {primary!r}")
    views = {name: replace(view, controller=main.controller, certificates={}) for name, view in certificates.items()}
    record = combined_record(primary, {name: view.record for name, view in views.items()}, main.system)
    return LearnedModel(main.system, main.metric, main.controller, main.lam, main.sigma, main.w_lb, record, None, views)


def _mlp_layers(sequential: torch.nn.Sequential) -> list[tuple[np.ndarray, np.ndarray]]:
    return [
        (m.weight.detach().double().numpy().copy(), m.bias.detach().double().numpy().copy())
        for m in sequential
        if isinstance(m, torch.nn.Linear)
    ]


def _module_layers(module: TrackingController) -> tuple:
    """(state_index, phi1 layers, phi2 layers, n, m, width) of a TrackingController, float64 numpy."""
    return (
        module.state_index.numpy().copy(),
        _mlp_layers(module.phi1),
        _mlp_layers(module.phi2),
        module.n,
        module.m,
        module.width,
    )


def fast_tanh(a: np.ndarray) -> np.ndarray:
    """tanh through numpy's vectorised exp: (1 - e) / (1 + e) with e = exp(-2|a|), signed.
    Within 2 ulp of np.tanh and about twice as fast on the batches of a closed-loop simulation,
    where tanh, not the matrix products, dominated the controller's cost."""
    e = np.exp(-2.0 * np.abs(a))
    return np.copysign((1.0 - e) / (1.0 + e), a)


@dataclass(frozen=True)
class FusedLayers:
    """A TrackingController's weights (float64) with phi1's and phi2's first layers fused into
    one product on [x, x - x*]: phi1 and phi2 read the same features, so one (2n, 2H) product
    replaces two gathers and two products. The later layers stay separate (a block-diagonal
    product costs more than the two halves). The numpy controller and the attack's torch law are
    both built from this one fusion."""

    first_t: np.ndarray
    """(2n, 2H): rows for [x, e], zero rows for the states the networks ignore."""
    first_b: np.ndarray
    """(2H,)."""
    hidden: int
    rest1: list[tuple[np.ndarray, np.ndarray]]
    """phi1's later layers as (weight^T, bias), contiguous."""
    rest2: list[tuple[np.ndarray, np.ndarray]]
    n: int
    m: int
    width: int

    @classmethod
    def from_layers(
        cls,
        state_index: np.ndarray,
        phi1: list[tuple[np.ndarray, np.ndarray]],
        phi2: list[tuple[np.ndarray, np.ndarray]],
        n: int,
        m: int,
        width: int,
    ) -> FusedLayers:
        first = np.vstack([phi1[0][0], phi2[0][0]])  # (2H, k + n) on [x[state_index], e]
        full = np.zeros((2 * n, first.shape[0]))
        full[state_index] = first[:, : len(state_index)].T
        full[n:] = first[:, len(state_index) :].T
        return cls(
            full,
            np.concatenate([phi1[0][1], phi2[0][1]]),
            phi1[0][0].shape[0],
            [(np.ascontiguousarray(w.T), b) for w, b in phi1[1:]],
            [(np.ascontiguousarray(w.T), b) for w, b in phi2[1:]],
            n,
            m,
            width,
        )

    @classmethod
    def from_module(cls, module: TrackingController) -> FusedLayers:
        return cls.from_layers(*_module_layers(module))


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
        return cls(*_module_layers(module))

    def __post_init__(self) -> None:
        fused = FusedLayers.from_layers(self.state_index, self.phi1, self.phi2, self.n, self.m, self.width)
        self._first_t, self._first_b, self._hidden = fused.first_t, fused.first_b, fused.hidden
        self._rest1, self._rest2 = fused.rest1, fused.rest2

    @staticmethod
    def _tail(h, layers):
        for weight_t, bias in layers[:-1]:
            h = fast_tanh(h @ weight_t + bias)
        weight_t, bias = layers[-1]
        return h @ weight_t + bias

    def _one_state(self, x: np.ndarray, x_ref: np.ndarray, u_ref: np.ndarray) -> np.ndarray:
        # The per-call overhead of numpy dominates at this size: no ellipsis reshapes, no
        # batch bookkeeping, just the matrix-vector products.
        error = x - x_ref
        h = np.tanh(np.concatenate((x, error)) @ self._first_t + self._first_b)
        h1, h2 = h[: self._hidden], h[self._hidden :]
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
        h = fast_tanh(np.concatenate([x, error], axis=-1) @ self._first_t + self._first_b)
        batch = x.shape[:-1]
        phi1 = self._tail(h[..., : self._hidden], self._rest1).reshape(*batch, self.width, self.n)
        phi2 = self._tail(h[..., self._hidden :], self._rest2).reshape(*batch, self.m, self.width)
        return u_ref + (phi2 @ np.tanh(phi1 @ error[..., None]))[..., 0]


def fused_torch_controller(
    module: TrackingController,
) -> Callable[[torch.Tensor, torch.Tensor, torch.Tensor], torch.Tensor]:
    """The TrackingController's law on the fused layers of :class:`FusedLayers`, in torch on
    detached weights of the module's dtype: the same u to rounding, at about 3/4 of the module's
    cost per call (the attack's ascent calls it 4 times per RK4 step)."""
    fused = FusedLayers.from_module(module)
    first = module.phi1[0]
    assert isinstance(first, torch.nn.Linear)
    dtype = first.weight.dtype

    def tensor(a: np.ndarray) -> torch.Tensor:
        return torch.from_numpy(np.ascontiguousarray(a)).to(dtype)

    first_t, first_b = tensor(fused.first_t), tensor(fused.first_b)
    rest1 = [(tensor(w), tensor(b)) for w, b in fused.rest1]
    rest2 = [(tensor(w), tensor(b)) for w, b in fused.rest2]
    hidden, n, m, width = fused.hidden, fused.n, fused.m, fused.width

    def tail(h: torch.Tensor, layers: list[tuple[torch.Tensor, torch.Tensor]]) -> torch.Tensor:
        for weight_t, bias in layers[:-1]:
            h = torch.tanh(torch.addmm(bias, h, weight_t))
        weight_t, bias = layers[-1]
        return torch.addmm(bias, h, weight_t)

    def controller(x: torch.Tensor, x_ref: torch.Tensor, u_ref: torch.Tensor) -> torch.Tensor:
        error = x - x_ref
        h = torch.tanh(torch.addmm(first_b, torch.cat([x, error], dim=-1), first_t))
        phi1 = tail(h[:, :hidden], rest1).reshape(-1, width, n)
        phi2 = tail(h[:, hidden:], rest2).reshape(-1, m, width)
        return u_ref + (phi2 @ torch.tanh(phi1 @ error.unsqueeze(-1))).squeeze(-1)

    return controller


@dataclass
class RCCMModel(RecordViews):
    """An RCCM-P model: polynomial dual metric W(x) and gain K(x) = Y(x) W(x)^-1 found by the SDP
    of :mod:`tubeplan.certify.rccm.sdp`, and the online geodesic controller.

    ``u(x, x_ref, u_ref)`` and :meth:`numpy_controller` solve the geodesic problem (CasADi/Ipopt)
    at every call; ``controller`` is the first-order form u* + K(x)(x - x*) that the verifier
    uses only through its gain.
    """

    system: ControlAffineSystem
    metric: PolynomialMetric
    lam: float
    sigma: float
    w_lb: float
    record: ModelRecord
    tensors_sha256: str | None = None

    def __post_init__(self) -> None:
        self.controller = DifferentialGainController(self.metric)

    def gain(self, x: torch.Tensor) -> torch.Tensor:
        """K(x) = Y(x) W(x)^-1, (..., n) -> (..., m, n)."""
        return self.metric.gain(x)

    def W(self, x: torch.Tensor) -> torch.Tensor:
        return self.metric(x)

    def numpy_controller(self, **options) -> GeodesicController:
        """A fresh geodesic controller (it keeps warm starts per batch row)."""
        return GeodesicController(
            self.system,
            self.metric.basis,
            self.metric.W_coefficients.numpy(),
            self.metric.Y_coefficients.numpy(),
            **options,
        )

    def u(self, x: torch.Tensor, x_ref: torch.Tensor, u_ref: torch.Tensor) -> torch.Tensor:
        law = self.numpy_controller()
        return torch.as_tensor(
            law(x.detach().double().numpy(), x_ref.detach().double().numpy(), u_ref.detach().double().numpy())
        )

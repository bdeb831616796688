"""The explicit-gain controller form (NN-RCCM-P, gain form): a dual metric network W(x) and a
gain network K(x), both networks of x alone, with the online controller

    u = u* + integral_0^1 K(gamma(s)) dgamma/ds ds,   gamma the geodesic of M = W^-1 from x* to x,

the structure of RCCM-P (Manchester and Slotine 2017; :mod:`tubeplan.certify.rccm.geodesic`) with
networks in place of polynomials. The verifier checks C1 and C2 with the explicit gain
(A + B K(x)), as it does for an RCCM-P model: C3/C4 are not needed for an explicit gain. The
metric reads only the unactuated states (``metric_unactuated_only``) so that Wdot never involves
the input; with K a function of x alone the conditions are then independent of x*, and the
certificate over x in X_cert covers every pair (x*, x) joined by a geodesic inside X_cert.

What the tube theorem covers is the geodesic controller (:class:`NetworkGeodesicController`):
the differential feedback delta_u = K(x) delta_x integrated along a geodesic. The straight-line
path (``path="line"``) is offered as a faster approximation and is NOT covered by the certificate.

Training (:func:`train_gain_form`): the networks are initialised by distillation from an RCCM-P
(SDP) teacher -- W(x) fitted in the teacher's own geometry (its metric rescaled to clear w_lb,
which leaves every tube unchanged) and K(x) = Y(x) W(x)^-1 fitted by relative squared error on
samples of X_cert -- and then, for ``epochs`` > 0, fine-tuned by the tail objective with a Q hinge,
with the falsifier's counterexamples in a replay buffer (the NN-RCCM objective, with the explicit
gain in place of the controller's Jacobian). Core module: no files, no printing.
"""

from __future__ import annotations

import copy
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

import casadi as ca
import numpy as np
import torch
from pydantic import BaseModel, ConfigDict, Field, field_validator
from torch import nn

from tubeplan.certify.certification.conditions import output_requirement, sample_terms, schur_mu
from tubeplan.certify.certification.tubes import Samples, draw_samples
from tubeplan.certify.learning.networks import DualMetric, mlp
from tubeplan.certify.learning.objectives import largest_eigenvalues, upper_tail_mean
from tubeplan.certify.models.values import RecordViews, model_record
from tubeplan.certify.rccm.geodesic import (
    GeodesicController,
    GeodesicStatistics,
    chebyshev_matrices,
    clenshaw_curtis,
    geodesic_ipopt_options,
)
from tubeplan.records import ModelRecord
from tubeplan.systems import get_system
from tubeplan.systems.base import ControlAffineSystem
from tubeplan.systems.sets import set_names, with_sets

if TYPE_CHECKING:
    from tubeplan.fitting import VerificationSettings

METHOD: Literal["nnrccm_gain"] = "nnrccm_gain"
"""``config.method`` of a gain-form model file."""


class GainFormConfig(BaseModel):
    """Settings of the gain form: networks, the distillation that starts them and the fine-tuning."""

    model_config = ConfigDict(extra="forbid")

    system: str = "pvtol"
    method: Literal["nnrccm_gain"] = "nnrccm_gain"
    outputs: list[str] = Field(default_factory=lambda: ["position", "input"], min_length=1)
    """The stacked output z of the fine-tuning tube term (as in ``TrainConfig``)."""
    output_weights: dict[str, float] = Field(default_factory=dict)
    certified_domain: dict[str, tuple[float, float]] | None = None
    sets: str = "paper"
    teacher: str | None = None
    """The RCCM-P model file the networks are distilled from (needed unless ``init_from``)."""
    init_from: str | None = None
    """A gain-form model file whose networks start the fine-tuning (no distillation)."""
    lam: float | None = Field(None, gt=0)
    """The certified contraction rate; default the teacher's (or the init model's)."""
    lam_candidates: list[float] = Field(default_factory=list)
    """Rates the certificate may be evaluated at, chosen on a selection set (empty: ``lam`` only)."""
    sigma: float = Field(1.0, ge=0)
    w_lb: float = Field(0.01, gt=0)
    hidden: list[int] = Field(default_factory=lambda: [64, 64])
    """Hidden sizes of the metric networks (tanh)."""
    gain_hidden: list[int] = Field(default_factory=lambda: [64, 64])
    """Hidden sizes of the gain network (tanh), which reads the dynamics states of x."""
    gain_parametrisation: Literal["K", "Y"] = "Y"
    """Y: the network is Y(x) and K = Y W^-1 (RCCM-P's structure); K: the network is K(x)."""
    distill_samples: int = Field(60_000, ge=1)
    distill_steps: int = Field(4000, ge=0)
    distill_batch: int = Field(4096, ge=1)
    distill_lr: float = Field(3e-3, gt=0)
    distill_lr_final: float = Field(1e-5, ge=0)
    boundary_fraction: float = Field(0.3, ge=0, lt=1)
    """Share of the distillation states on faces of X_cert (where the SDP's margins are thin)."""
    distill_geometry: Literal["teacher", "absolute"] = "teacher"
    """teacher: errors in the teacher's geometry, ||W_t^-1/2 (W - W_t) W_t^-1/2||; absolute: against
    the median largest eigenvalue of W_t, as the dual condition (affine in W, Y, Wdot) sees them."""
    derivative_fit: bool = True
    """Fit dW/dx too (in the teacher's geometry, per unit half-width of each metric state):
    Wdot enters Q, and a fit of W alone leaves its derivatives off."""
    epochs: int = Field(0, ge=0)
    """Fine-tuning epochs (tail objective with the explicit gain); 0: distillation only."""
    samples: int = Field(60_000, ge=1)
    batch_size: int = Field(1024, ge=1)
    lr: float = Field(1e-4, gt=0)
    lr_final: float = Field(1e-6, ge=0)
    lam_margin: float = Field(0.05, ge=0)
    margin: float = Field(1e-3, ge=0)
    """The Q hinge relu(lambda_max(W Q W) / lambda_max(W) + margin), in the dual coordinates."""
    q_weight: float = Field(1000.0, ge=0)
    tube_weight: float = Field(1.0, ge=0)
    tail_fraction: float = Field(0.01, gt=0, le=1)
    anchor_weight: float = Field(0.0, ge=0)
    """Keep the fine-tuned networks near the distilled ones (the distillation loss, weighted)."""
    falsifier_starts: int = Field(0, ge=0)
    falsifier_tail_starts: int = Field(0, ge=0)
    falsifier_iters: int = Field(20, ge=1)
    replay_size: int = Field(20_000, ge=1)
    error_box: float | dict[str, float] | Literal["full"] = 1.0
    clip_to_domain: bool = True
    seed: int = 0

    @field_validator("clip_to_domain")
    @classmethod
    def _clipped(cls, value: bool) -> bool:
        if not value:
            raise ValueError("the gain form is certified over x in X_cert: clip_to_domain must be true")
        return value

    def build_system(self, system: ControlAffineSystem | None = None) -> ControlAffineSystem:
        """The system over X_cert (as ``TrainConfig.build_system``)."""
        if self.sets not in set_names(self.system):
            raise ValueError(f"{self.system}: unknown sets {self.sets!r}; known: {', '.join(set_names(self.system))}")
        if system is None:
            system = get_system(self.system)
        elif system.name != self.system:
            raise ValueError(f"the config is for {self.system!r}, the system given is {system.name!r}")
        domain = {k: list(v) for k, v in (self.certified_domain or {}).items()}
        system = with_sets(system, self.sets).with_domain(domain)
        system.output(self.outputs, self.output_weights)
        return system


class GainNetwork(nn.Module):
    """K(x), (..., n) -> (..., m, n), from a tanh MLP of the dynamics states of x: either the gain
    itself (``parametrisation="K"``) or, as RCCM-P does with polynomials, Y(x) with
    K(x) = Y(x) W(x)^-1 for the model's metric network W (``"Y"``; :meth:`bind` names the metric,
    which is not a submodule, so that the files keep one copy of it). In the dual coordinates
    of C1 (W Q W = A W + W A^T + B Y + Y^T B^T - Wdot + lambda W) the condition is affine in W and
    Y, so errors of a fit of Y cost margin in proportion; a fit of K itself is amplified by M."""

    state_index: torch.Tensor

    def __init__(
        self,
        system: ControlAffineSystem,
        hidden: tuple[int, ...] = (64, 64),
        parametrisation: Literal["K", "Y"] = "Y",
        metric: DualMetric | None = None,
    ) -> None:
        super().__init__()
        self.n, self.m = system.n, system.m
        self.parametrisation = parametrisation
        self.register_buffer("state_index", torch.tensor(system.dynamics_states), persistent=False)
        self.net = mlp(len(system.dynamics_states), hidden, self.m * self.n)
        self.__dict__["_metric"] = metric
        if parametrisation == "Y" and metric is None:
            raise ValueError("a Y-parametrised gain needs its metric network")

    def bind(self, metric: DualMetric | None) -> GainNetwork:
        self.__dict__["_metric"] = metric
        return self

    @property
    def metric(self) -> DualMetric | None:
        return self.__dict__["_metric"]

    def raw(self, x: torch.Tensor) -> torch.Tensor:
        """The network's output, K or Y, (..., m, n)."""
        return self.net(x[..., self.state_index]).reshape(*x.shape[:-1], self.m, self.n)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        out = self.raw(x)
        if self.parametrisation == "K":
            return out
        assert self.metric is not None
        return torch.linalg.solve(self.metric(x), out.transpose(-1, -2)).transpose(-1, -2)


class GainFeedback(nn.Module):
    """u = u* + K(x) (x - x*): the first-order form of the geodesic controller, whose
    differential gain is K(x). The verifier uses it only through ``gain`` (as for RCCM-P)."""

    def __init__(self, gain: GainNetwork) -> None:
        super().__init__()
        self.gain = gain

    def forward(self, x: torch.Tensor, x_ref: torch.Tensor, u_ref: torch.Tensor) -> torch.Tensor:
        return u_ref + (self.gain(x) @ (x - x_ref).unsqueeze(-1)).squeeze(-1)


# ---------------------------------------------------------------- the networks in CasADi and numpy


def _layers(sequential: nn.Sequential) -> list[tuple[np.ndarray, np.ndarray]]:
    return [
        (m.weight.detach().double().numpy().copy(), m.bias.detach().double().numpy().copy())
        for m in sequential
        if isinstance(m, nn.Linear)
    ]


def _casadi_tanh_mlp(inputs, layers: list[tuple[np.ndarray, np.ndarray]]):
    h = inputs
    for index, (weight, bias) in enumerate(layers):
        h = ca.mtimes(ca.DM(weight), h) + ca.DM(bias)
        if index < len(layers) - 1:
            h = ca.tanh(h)
    return h


def _row_major(vector, rows: int, cols: int):
    """A CasADi column of rows * cols entries read as a row-major (torch) matrix."""
    return ca.reshape(vector, cols, rows).T


def casadi_metric(metric: DualMetric, x):
    """W(x) of a :class:`DualMetric` as a CasADi expression of the column x (n, 1)."""
    n, nu = metric.n, metric.nu
    unactuated = [int(i) for i in metric.unactuated_index]
    top = _row_major(_casadi_tanh_mlp(ca.vertcat(*[x[i] for i in unactuated]), _layers(metric.top_net)), nu, nu)
    rows = ca.horzcat(top, ca.SX.zeros(nu, n - nu)) if n > nu else top
    if metric.bottom_net is not None:
        full = [int(i) for i in metric.full_index]
        bottom = _row_major(_casadi_tanh_mlp(ca.vertcat(*[x[i] for i in full]), _layers(metric.bottom_net)), n - nu, n)
        rows = ca.vertcat(rows, bottom)
    inverse = [int(i) for i in metric.inverse_order]
    factor = rows[inverse, :]
    return ca.mtimes(factor, factor.T) + metric.w_lb * ca.SX.eye(n)


def casadi_gain(gain: GainNetwork, x):
    """The network's output (K, or Y for a Y-parametrised gain) as a CasADi expression, (m, n)."""
    states = [int(i) for i in gain.state_index]
    return _row_major(_casadi_tanh_mlp(ca.vertcat(*[x[i] for i in states]), _layers(gain.net)), gain.m, gain.n)


class NetworkGeodesicController(GeodesicController):
    """The geodesic controller of :mod:`tubeplan.certify.rccm.geodesic` for network W(x) and K(x):
    the same Chebyshev pseudospectral NLP (v_j = M(gamma_j) dgamma_j tied by W(gamma_j) v_j =
    dgamma_j, so no symbolic inverse), with the feedback sum_j w_j K(gamma_j) dgamma_j. The
    curve's dynamics states are kept inside X_cert, where W and K are certified. Ipopt failures
    fall back to the straight line (counted in ``stats.failures``)."""

    def __init__(
        self,
        system: ControlAffineSystem,
        metric: DualMetric,
        gain: GainNetwork,
        degree: int = 4,
        nodes: int = 9,
        tol: float = 1e-8,
        max_iter: int = 100,
        hessian: str = "exact",
    ) -> None:
        self.system = system
        self.n, self.m = system.n, system.m
        self.degree = degree
        self.nodes = nodes
        n, m = self.n, self.m
        s, weights = clenshaw_curtis(nodes)
        T, dT = chebyshev_matrices(degree, s)
        self._T, self._dT = T, dT
        z = ca.SX.sym("z", n)
        self._W_function = ca.Function("W", [z], [casadi_metric(metric, z)])
        self._K_function = ca.Function("K", [z], [casadi_gain(gain, z)])
        coefficients = ca.SX.sym("c", n, degree + 1)
        v = ca.SX.sym("v", n, nodes)
        endpoints = ca.SX.sym("p", 2 * n)
        energy = 0
        feedback = ca.SX.zeros(m, 1)
        residuals, inside = [], []
        states = list(system.dynamics_states)
        for j in range(nodes):
            gamma = ca.mtimes(coefficients, ca.DM(T[j]))
            tangent = ca.mtimes(coefficients, ca.DM(dT[j]))
            W = self._W_function(gamma)
            residuals.append(ca.mtimes(W, v[:, j]) - tangent)
            inside.append(ca.vertcat(*[gamma[i] for i in states]))
            energy += weights[j] * ca.dot(tangent, v[:, j])
            # K dgamma, or Y W^-1 dgamma = Y v for a Y-parametrised gain
            feedback += weights[j] * (
                ca.mtimes(self._K_function(gamma), v[:, j])
                if gain.parametrisation == "Y"
                else ca.mtimes(self._K_function(gamma), tangent)
            )
        boundary = ca.vertcat(
            ca.mtimes(coefficients, ca.DM(T[0])) - endpoints[:n], ca.mtimes(coefficients, ca.DM(T[-1])) - endpoints[n:]
        )
        flat = ca.vertcat(ca.vec(coefficients), ca.vec(v))
        self._solver = ca.nlpsol(
            "geodesic_nn",
            "ipopt",
            {"x": flat, "p": endpoints, "f": energy, "g": ca.vertcat(boundary, *residuals, *inside)},
            geodesic_ipopt_options(tol, max_iter, **{"ipopt.hessian_approximation": hessian}),
        )
        self._feedback = ca.Function("feedback", [flat], [feedback, energy])
        equalities = 2 * n + n * nodes
        self._lbg = np.concatenate([np.zeros(equalities), np.tile(system.X.low[states], nodes)])
        self._ubg = np.concatenate([np.zeros(equalities), np.tile(system.X.high[states], nodes)])
        self._warm: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        self.stats = GeodesicStatistics()

    def straight_line(self, x_ref: np.ndarray, x: np.ndarray) -> np.ndarray:
        c = np.zeros((self.n, self.degree + 1))
        c[:, 0] = (x + x_ref) / 2
        if self.degree >= 1:
            c[:, 1] = (x - x_ref) / 2
        gamma = (c @ self._T.T).T
        tangent = (c @ self._dT.T).T
        v = np.stack([np.linalg.solve(np.asarray(self._W_function(g)), t) for g, t in zip(gamma, tangent)])
        return np.concatenate([c.ravel(order="F"), v.T.ravel(order="F")])


class TorchGeodesicController:
    """The geodesic controller for network W(x), K(x), solved in torch (batched, float64): the
    curve gamma(s) = sum_k c_k T_k(2 s - 1) of degree ``degree`` with its end points fixed (the
    free coefficients are a null-space parametrisation of the two end conditions), the energy
    sum_j w_j dgamma_j^T W(gamma_j)^-1 dgamma_j on Clenshaw-Curtis nodes (as
    :class:`~tubeplan.certify.rccm.geodesic.GeodesicController`), minimised by damped Newton steps
    (exact Hessian by torch.func, backtracking) warm-started per batch row; then
    u = u* + sum_j w_j K(gamma_j) dgamma_j. Unlike the Ipopt form it has no constraint keeping
    the curve in X_cert: a solved curve whose dynamics states leave X_cert (or a solve that does
    not converge) is replaced by the straight line, which stays inside (X_cert is a box), and
    counted in ``stats.failures`` (``outside`` counts the first kind)."""

    sample_and_hold = True

    def __init__(
        self,
        system: ControlAffineSystem,
        metric: DualMetric,
        gain: GainNetwork,
        degree: int = 4,
        nodes: int = 9,
        tol: float = 1e-9,
        max_iter: int = 50,
    ) -> None:
        self.system = system
        self.n, self.m = system.n, system.m
        self.metric, self.gain = metric, gain
        self.degree, self.tol, self.max_iter = degree, tol, max_iter
        s, weights = clenshaw_curtis(nodes)
        T, dT = chebyshev_matrices(degree, s)
        ends = np.stack([T[0], T[-1]])
        null = np.linalg.svd(ends)[2][2:].T  # (degree + 1, degree - 1), orthonormal
        self._T, self._dT = torch.as_tensor(T), torch.as_tensor(dT)
        self._weights = torch.as_tensor(weights)
        self._null = torch.as_tensor(null)
        self._free = self.n * (degree - 1)
        states = list(system.dynamics_states)
        self._states = states
        self._low = torch.as_tensor(system.X.low[states])
        self._high = torch.as_tensor(system.X.high[states])
        self._warm: dict[int, torch.Tensor] = {}
        self.stats = GeodesicStatistics()
        self.outside = 0

    def _curve(self, z: torch.Tensor, x_ref: torch.Tensor, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """gamma and dgamma/ds at the nodes, (B, nodes, n) each, for free coefficients z (B, free)."""
        rest = [torch.zeros_like(x)] * (self.degree - 1)
        c = torch.stack([(x + x_ref) / 2, (x - x_ref) / 2, *rest], dim=-1)
        c = c + z.reshape(len(x), self.n, self.degree - 1) @ self._null.T  # (B, n, degree + 1)
        return (c @ self._T.T).transpose(-1, -2), (c @ self._dT.T).transpose(-1, -2)

    def _energy(self, z, x_ref, x) -> tuple[torch.Tensor, torch.Tensor]:
        """(B,) energies and M at the nodes (B, nodes, n, n)."""
        gamma, tangent = self._curve(z, x_ref, x)
        M = torch.linalg.inv(self.metric(gamma))
        M = 0.5 * (M + M.transpose(-1, -2))
        return (self._weights * torch.einsum("bji,bjil,bjl->bj", tangent, M, tangent)).sum(-1), M

    def solve(self, x: torch.Tensor, x_ref: torch.Tensor, z: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Minimise the energy from ``z`` (B, free): the free coefficients and whether each row
        converged. Steps: the exact gradient (autograd) preconditioned by the Hessian of the
        energy with M held at the current nodes, 2 sum_j w_j (a_j a_j^T) kron M_j (positive
        definite), with backtracking; a Gauss-Newton-like iteration, linear near the minimum."""
        a = self._dT @ self._null  # (nodes, degree - 1): d tangent / d z per state
        converged = torch.zeros(len(x), dtype=torch.bool)
        failed = torch.zeros(len(x), dtype=torch.bool)
        for _ in range(self.max_iter):
            leaf = z.detach().requires_grad_(True)
            with torch.enable_grad():
                energy, M = self._energy(leaf, x_ref, x)
                (g,) = torch.autograd.grad(energy.sum(), leaf)
            energy, M = energy.detach(), M.detach()
            H = 2 * torch.einsum("j,bjil,jk,jq->biklq", self._weights, M, a, a).reshape(len(x), self._free, self._free)
            step = -torch.linalg.solve(H, g.unsqueeze(-1)).squeeze(-1)
            decrement = -(g * step).sum(-1)
            converged = converged | (decrement <= self.tol * (energy.abs() + 1e-300))
            self.stats.iterations.append(1)
            if bool(converged.all()):
                break
            alpha = torch.ones(len(x), dtype=x.dtype)
            accepted = converged.clone()
            with torch.no_grad():
                for _ in range(8):
                    trial = z + alpha[:, None] * step
                    trial_energy = self._energy(trial, x_ref, x)[0]
                    better = (~accepted) & torch.isfinite(trial_energy) & (trial_energy <= energy)
                    z = torch.where(better[:, None], trial, z)
                    accepted = accepted | better
                    if bool(accepted.all()):
                        break
                    alpha = torch.where(accepted, alpha, alpha / 4)
            # no descent left: at the minimum to rounding where the decrement is already small
            stalled = ~accepted
            converged = converged | (stalled & (decrement <= 1e-6 * (energy.abs() + 1e-300)))
            failed = failed | (stalled & ~converged)
            converged = converged | failed  # stop iterating those rows
        return z.detach(), converged & ~failed

    def _batch(self, x: np.ndarray, x_ref: np.ndarray, u_ref: np.ndarray) -> np.ndarray:
        B = len(x)
        self.stats.calls += B
        xt, xr = torch.tensor(x), torch.tensor(x_ref)
        moving = torch.as_tensor(np.abs(x - x_ref).max(axis=-1) > 1e-12)
        out = np.array(u_ref, dtype=float, copy=True)
        rows = torch.nonzero(moving).flatten().tolist()
        if not rows:
            return out
        start = torch.stack([self._warm.get(r, torch.zeros(self._free, dtype=torch.float64)) for r in rows])
        index = torch.as_tensor(rows)
        z, converged = self.solve(xt[index], xr[index], start)
        self.stats.solves += len(rows)
        with torch.no_grad():
            gamma, tangent = self._curve(z, xr[index], xt[index])  # (R, nodes, n)
            states = gamma[..., self._states]
            inside = ((states >= self._low - 1e-9) & (states <= self._high + 1e-9)).flatten(1).all(-1)
            good = converged & inside
            self.outside += int((~inside).sum())
            self.stats.failures += int((~good).sum())
            z = torch.where(good[:, None], z, torch.zeros_like(z))
            gamma, tangent = self._curve(z, xr[index], xt[index])
            K = self.gain(gamma)  # (R, nodes, m, n)
            feedback = torch.einsum("j,rjmn,rjn->rm", self._weights, K, tangent)
        for k, r in enumerate(rows):
            if bool(good[k]):
                self._warm[r] = z[k].detach()
            else:
                self._warm.pop(r, None)
        out[np.asarray(rows)] += feedback.numpy()
        return out

    def __call__(self, x: np.ndarray, x_ref: np.ndarray, u_ref: np.ndarray) -> np.ndarray:
        x, x_ref, u_ref = (np.asarray(a, dtype=float) for a in (x, x_ref, u_ref))
        if x.ndim == 1:
            return self._batch(x[None], np.broadcast_to(x_ref, x.shape)[None], np.asarray(u_ref)[None])[0]
        x_ref = np.broadcast_to(x_ref, x.shape)
        u_ref = np.broadcast_to(u_ref, (x.shape[0], self.m))
        return self._batch(x, x_ref, u_ref)


@dataclass
class StraightLineController:
    """u = u* + integral_0^1 K(x* + s (x - x*)) (x - x*) ds by Gauss-Legendre quadrature (torch,
    no graph). Fast, but NOT what the certificate covers (the tube theorem is for the geodesic)."""

    gain: GainNetwork
    points: int = 4
    sample_and_hold: bool = False

    def __post_init__(self) -> None:
        nodes, weights = np.polynomial.legendre.leggauss(self.points)
        self._s = torch.as_tensor((nodes + 1) / 2)
        self._w = torch.as_tensor(weights / 2)

    def __call__(self, x: np.ndarray, x_ref: np.ndarray, u_ref: np.ndarray) -> np.ndarray:
        x_t, x_ref_t = torch.as_tensor(np.asarray(x, dtype=float)), torch.as_tensor(np.asarray(x_ref, dtype=float))
        error = x_t - x_ref_t
        path = x_ref_t[..., None, :] + self._s[:, None] * error[..., None, :]  # (..., q, n)
        with torch.no_grad():
            K = torch.einsum("q,...qij->...ij", self._w, self.gain(path))
        return np.asarray(u_ref, dtype=float) + (K @ error[..., None])[..., 0].numpy()


# ---------------------------------------------------------------- training


@dataclass
class GainFormState:
    """The networks under training and what the record keeps of it."""

    metric: DualMetric
    gain: GainNetwork
    lam: float
    history: list[dict[str, float]] = field(default_factory=list)
    distillation: dict[str, Any] = field(default_factory=dict)
    replay: Samples | None = None


@dataclass
class _View:
    """The current networks as a model for the falsifier and the conditions."""

    system: ControlAffineSystem
    metric: DualMetric
    controller: GainFeedback
    lam: float
    sigma: float
    record: ModelRecord

    def gain(self, x: torch.Tensor) -> torch.Tensor:
        return self.controller.gain(x)

    def in_precision(self, dtype: torch.dtype) -> _View:
        metric = copy.deepcopy(self.metric).to(dtype)
        gain = copy.deepcopy(self.controller.gain).to(dtype).bind(metric)
        return _View(self.system, metric, GainFeedback(gain), self.lam, self.sigma, self.record)


def distillation_states(
    system: ControlAffineSystem, count: int, rng: np.random.Generator, boundary_fraction: float
) -> torch.Tensor:
    """States of X_cert (count, n): uniform, with a share having one dynamics state on a face."""
    x = system.X.sample(rng, count)
    faces = int(round(boundary_fraction * count))
    states = list(system.dynamics_states)
    which = rng.integers(0, len(states), faces)
    side = rng.integers(0, 2, faces)
    for k in range(faces):
        i = states[which[k]]
        x[k, i] = system.X.high[i] if side[k] else system.X.low[i]
    return torch.as_tensor(x, dtype=torch.float64)


def _teacher_targets(teacher, x: torch.Tensor, w_lb: float) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, float]:
    """The teacher's W (rescaled to lambda_min >= 2 w_lb: the tubes are invariant under W -> c W),
    its inverse square root (the teacher's geometry) and K, float64."""
    with torch.no_grad():
        W = teacher.W(x)
        scale = max(1.0, 2.0 * w_lb / float(torch.linalg.eigvalsh(W)[..., 0].min()))
        W = scale * W
        values, vectors = torch.linalg.eigh(W)
        root_inverse = (vectors * values.rsqrt().unsqueeze(-2)) @ vectors.transpose(-1, -2)
        K = teacher.gain(x)
    return W, root_inverse, K, scale


def _metric_derivatives(metric, x: torch.Tensor, states: list[int], scales: list[float]) -> torch.Tensor:
    """d W / d x_i times the state's half-width, for i in ``states``: (len(states), N, n, n)."""
    out = []
    for i, scale in zip(states, scales):
        direction = torch.zeros_like(x)
        direction[:, i] = scale
        out.append(torch.func.jvp(metric, (x,), (direction,))[1])
    return torch.stack(out)


def _fit_errors(
    metric, gain, x, root_inverse, K_target, W_target, dW_target=None, states=(), scales=()
) -> tuple[torch.Tensor, torch.Tensor]:
    """Per-sample errors of W (and dW/dx) as ||R (W - W_t) R||_F^2 / n, and of K (or Y), where R is
    the teacher's W_t^-1/2 (its own geometry) or a constant (absolute errors, the dual scale)."""
    w_error = (root_inverse @ (metric(x) - W_target) @ root_inverse).square().sum((-1, -2)) / x.shape[-1]
    if dW_target is not None:
        dW = _metric_derivatives(metric, x, list(states), list(scales))
        w_error = w_error + (root_inverse @ (dW - dW_target) @ root_inverse).square().sum((-1, -2)).sum(0) / x.shape[-1]
    if gain.parametrisation == "Y":  # K_target holds Y here; the error is measured as (Y - Y_t) W_t^-1/2
        difference = (gain.raw(x) - K_target) @ root_inverse
        norm = (K_target @ root_inverse).square().sum((-1, -2))
    else:
        difference, norm = gain(x) - K_target, K_target.square().sum((-1, -2))
    k_error = difference.square().sum((-1, -2)) / (1.0 + norm)
    return w_error, k_error


def _cosine(lr: float, final: float, step: int, steps: int) -> float:
    return final + 0.5 * (lr - final) * (1 + math.cos(math.pi * step / max(steps - 1, 1)))


def distill(
    config: GainFormConfig, system: ControlAffineSystem, teacher, log: Callable[[str], None] | None = None
) -> GainFormState:
    """Fit fresh networks (float64) to the teacher's metric and gain on states of X_cert."""
    say = log or (lambda message: None)
    began = time.perf_counter()
    torch.manual_seed(config.seed)
    # Fitted in float32 (twice as fast), held out and returned in float64.
    metric = DualMetric(system, config.w_lb, tuple(config.hidden), unactuated_only=True)
    gain = GainNetwork(system, tuple(config.gain_hidden), config.gain_parametrisation, metric)
    rng = np.random.default_rng([config.seed, 7001])
    x = distillation_states(system, config.distill_samples, rng, config.boundary_fraction)
    W_target, root_inverse, K_target, scale = _teacher_targets(teacher, x, config.w_lb)
    absolute = None
    if config.distill_geometry == "absolute":  # errors against the scale of W, as the dual condition sees them
        absolute = float(torch.linalg.eigvalsh(W_target)[..., -1].median()) ** -0.5
        root_inverse = absolute * torch.eye(system.n, dtype=x.dtype).expand_as(W_target)
    if config.gain_parametrisation == "Y":
        K_target = K_target @ W_target  # Y = K W (of the rescaled metric)
    states = [int(i) for i in metric.full_index]  # the metric's states (the unactuated ones here)
    scales = [float(system.X.high[i] - system.X.low[i]) / 2 for i in states]
    dW_target = None
    if config.derivative_fit:
        with torch.no_grad():
            dW_target = scale * _metric_derivatives(teacher.W, x, states, scales)
            dW_target = dW_target.float()
    x, root_inverse, K_target, W_target = x.float(), root_inverse.float(), K_target.float(), W_target.float()
    held = distillation_states(system, 20_000, np.random.default_rng([config.seed, 7002]), config.boundary_fraction)
    held_W, held_root, held_K, _ = _teacher_targets(teacher, held, config.w_lb)
    if absolute is not None:
        held_root = absolute * torch.eye(system.n, dtype=held.dtype).expand_as(held_W)
    if config.gain_parametrisation == "Y":
        held_K = held_K @ held_W
    optimiser = torch.optim.Adam(list(metric.parameters()) + list(gain.parameters()), lr=config.distill_lr)
    generator = torch.Generator().manual_seed(config.seed)
    history = []
    for step in range(config.distill_steps):
        for group in optimiser.param_groups:
            group["lr"] = _cosine(config.distill_lr, config.distill_lr_final, step, config.distill_steps)
        index = torch.randint(0, len(x), (config.distill_batch,), generator=generator)
        w_error, k_error = _fit_errors(
            metric,
            gain,
            x[index],
            root_inverse[index],
            K_target[index],
            W_target[index],
            None if dW_target is None else dW_target[:, index],
            states,
            scales,
        )
        loss = w_error.mean() + k_error.mean()
        optimiser.zero_grad()
        loss.backward()
        optimiser.step()
        if (step + 1) % max(1, config.distill_steps // 10) == 0 or step + 1 == config.distill_steps:
            with torch.no_grad():
                hw, hk = _fit_errors(metric.double(), gain.double(), held, held_root, held_K, held_W)
            metric.float()
            gain.float()
            history.append(
                {
                    "step": step + 1,
                    "w_fit": float(hw.mean()),
                    "k_fit": float(hk.mean()),
                    "w_fit_max": float(hw.max()),
                    "k_fit_max": float(hk.max()),
                }
            )
            say(
                f"  distill step {step + 1}: held-out W error {float(hw.mean()):.2e} (max {float(hw.max()):.2e}), "
                f"K error {float(hk.mean()):.2e} (max {float(hk.max()):.2e})"
            )
    metric.double()
    gain.double()
    lam = config.lam if config.lam is not None else float(teacher.lam)
    state = GainFormState(metric, gain, lam)
    state.distillation = {
        "teacher_lam": float(teacher.lam),
        "teacher_metric_scale": scale,
        "samples": config.distill_samples,
        "steps": config.distill_steps,
        "seconds": time.perf_counter() - began,
        "held_out": history[-1] if history else {},
        "history": history,
    }
    return state


def _tail_loss(
    config: GainFormConfig, system: ControlAffineSystem, state: GainFormState, batch: Samples, output
) -> tuple[torch.Tensor, dict[str, float]]:
    lam_train = state.lam + config.lam_margin
    controller = GainFeedback(state.gain)
    terms = sample_terms(
        system, state.metric, controller, batch.x, batch.x_ref, batch.u_ref, batch.w, lam_train, gain=state.gain
    )
    q_max = largest_eigenvalues(terms.Q)
    # The hinge in the dual coordinates: W Q W = A W + W A^T + B Y + Y^T B^T - Wdot + lambda W has
    # the sign pattern of Q (a congruence), is affine in W, Y and Wdot, and is scaled like W
    # (the primal Q is scaled like M = W^-1, which makes a badly conditioned metric's hinge stiff).
    dual = terms.W @ terms.Q @ terms.W
    dual_max = largest_eigenvalues(0.5 * (dual + dual.transpose(-1, -2)))
    w_scale = torch.linalg.eigvalsh(terms.W.detach())[..., -1]
    relative = dual_max / w_scale
    usable = relative.detach() < -config.margin
    mu_i = schur_mu(terms, usable)
    requirement = output_requirement(terms, output, state.lam)
    tube = (
        torch.sqrt(
            upper_tail_mean(mu_i[usable], config.tail_fraction) * upper_tail_mean(requirement, config.tail_fraction)
        )
        if usable.any()
        else torch.zeros(())
    )
    loss = config.q_weight * torch.relu(relative + config.margin).mean() + config.tube_weight * tube
    return loss, {
        "tube": float(tube.detach()),
        "q_viol": float((q_max.detach() >= 0).double().mean()),
        "q_hinge": float((~usable).double().mean()),
    }


def fine_tune(
    config: GainFormConfig, system: ControlAffineSystem, state: GainFormState, log: Callable[[str], None] | None = None
) -> GainFormState:
    """The tail objective with the explicit gain, Q hinged relative to M, counterexample-guided
    when ``falsifier_starts`` > 0; float64 throughout (the networks are small)."""
    from tubeplan.certify.certification.falsifier import FalsifierSettings, SampleDomain, falsify

    say = log or (lambda message: None)
    if config.epochs == 0:
        return state
    output = system.output(config.outputs, config.output_weights)
    rng = np.random.default_rng([config.seed, 9001])
    base = draw_samples(
        system, config.samples, rng, config.error_box, config.sigma, dtype=torch.float64, clip_to_domain=True
    )
    domain = SampleDomain.of_box(system, config.error_box, True, config.sigma)
    faces = domain.sample(
        system, config.samples // 2, rng, boundary_fraction=0.95, corner_fraction=0.05, dtype=torch.float64
    )
    base = base.cat(faces)
    anchor = None
    if config.anchor_weight > 0:
        anchor_metric = copy.deepcopy(state.metric).requires_grad_(False)
        anchor = (anchor_metric, copy.deepcopy(state.gain).requires_grad_(False).bind(anchor_metric))
    params = list(state.metric.parameters()) + list(state.gain.parameters())
    optimiser = torch.optim.Adam(params, lr=config.lr)
    generator = torch.Generator().manual_seed(config.seed)
    for epoch in range(config.epochs):
        began = time.perf_counter()
        if config.falsifier_starts or config.falsifier_tail_starts:
            view = _View(
                system,
                state.metric,
                GainFeedback(state.gain),
                state.lam + config.lam_margin,
                config.sigma,
                ModelRecord(system=system.name, config={"error_box": config.error_box, "clip_to_domain": True}),
            )
            tail = config.falsifier_tail_starts
            settings = FalsifierSettings(
                starts=config.falsifier_starts,
                mu_starts=tail,
                output_starts=tail,
                iters=config.falsifier_iters,
                worst_share=0.0,
                seed=config.seed * 1000 + epoch,
            )
            objectives = ["q"] + (["mu", *(f"b:{name}" for name in config.outputs)] if tail else [])
            found = falsify(view, objectives, settings, domain=domain).points()
            found = Samples(*(t.detach() for t in (found.x, found.x_ref, found.u_ref, found.w)))
            state.replay = found if state.replay is None else state.replay.cat(found)
            if len(state.replay) > config.replay_size:
                state.replay = state.replay.subset(slice(len(state.replay) - config.replay_size, None))
        data = base if state.replay is None else base.cat(state.replay)
        for group in optimiser.param_groups:
            group["lr"] = _cosine(config.lr, config.lr_final, epoch, config.epochs)
        order = torch.randperm(len(data), generator=generator)
        totals: dict[str, float] = {}
        batches = 0
        for start in range(0, len(data), config.batch_size):
            batch = data.subset(order[start : start + config.batch_size])
            loss, stats = _tail_loss(config, system, state, batch, output)
            if anchor is not None:
                with torch.no_grad():
                    W_ref = anchor[0](batch.x)
                    values, vectors = torch.linalg.eigh(W_ref)
                    root = (vectors * values.rsqrt().unsqueeze(-2)) @ vectors.transpose(-1, -2)
                    K_ref = anchor[1].raw(batch.x) if anchor[1].parametrisation == "Y" else anchor[1](batch.x)
                w_error, k_error = _fit_errors(state.metric, state.gain, batch.x, root, K_ref, W_ref)
                loss = loss + config.anchor_weight * (w_error.mean() + k_error.mean())
            optimiser.zero_grad()
            loss.backward()
            optimiser.step()
            batches += 1
            for key, value in stats.items():
                totals[key] = totals.get(key, 0.0) + value
        row = {
            "epoch": epoch + 1,
            "samples": len(data),
            "seconds": time.perf_counter() - began,
            **{k: v / max(batches, 1) for k, v in totals.items()},
        }
        state.history.append(row)
        say(
            f"  fine-tune epoch {epoch + 1}/{config.epochs}: tube {row.get('tube', float('nan')):.4g}, "
            f"Q hinge share {row.get('q_hinge', float('nan')):.3g}, {row['seconds']:.0f} s"
        )
    return state


def train_gain_form(
    config: GainFormConfig,
    system: ControlAffineSystem,
    teacher=None,
    init=None,
    log: Callable[[str], None] | None = None,
) -> GainFormState:
    """Distil from ``teacher`` (or start from ``init``, a gain-form model), then fine-tune."""
    if init is not None:
        if getattr(init, "gain_network", None) is None:
            raise ValueError(f"{config.init_from or 'init'}: not a gain-form model")
        metric = copy.deepcopy(init.metric).double()
        state = GainFormState(
            metric,
            copy.deepcopy(init.gain_network).double().bind(metric),
            config.lam if config.lam is not None else float(init.lam),
        )
        state.distillation = dict(init.record.distillation or {})
        state.history = list(init.record.history)
    else:
        if teacher is None or getattr(teacher, "gain", None) is None:
            raise ValueError(
                "the gain form starts from a teacher with an explicit gain (an RCCM-P model file, "
                "config.teacher) or from a gain-form model (init_from)"
            )
        if teacher.system.name != system.name:
            raise ValueError(f"{config.teacher}: a model of {teacher.system.name}, not {system.name}")
        state = distill(config, system, teacher, log)
    for p in list(state.metric.parameters()) + list(state.gain.parameters()):
        p.requires_grad_(True)
    state = fine_tune(config, system, state, log)
    state.metric.eval()
    state.gain.eval()
    return state


@dataclass
class GainFormModel(RecordViews):
    """A learned model with an explicit differential gain (NN-RCCM-P, gain form): a dual metric
    network W(x) and a gain network K(x), certified by C1/C2 with A + B K(x) (as RCCM-P), and the
    online geodesic controller u = u* + integral K(gamma) dgamma (:mod:`tubeplan.experimental.gain_form`).
    ``controller`` is the first-order form u* + K(x)(x - x*) that the verifier uses only through
    ``gain``."""

    system: ControlAffineSystem
    metric: DualMetric
    gain_network: GainNetwork
    lam: float
    sigma: float
    w_lb: float
    record: ModelRecord
    tensors_sha256: str | None = None

    def __post_init__(self) -> None:
        self.controller = GainFeedback(self.gain_network)

    def gain(self, x: torch.Tensor) -> torch.Tensor:
        """K(x), (..., n) -> (..., m, n): the gain network's output."""
        return self.gain_network(x)

    def W(self, x: torch.Tensor) -> torch.Tensor:
        return self.metric(x)

    def in_precision(self, dtype: torch.dtype) -> GainFormModel:
        """A shallow copy whose networks compute in ``dtype`` (the falsifier's search)."""
        search = copy.copy(self)
        search.metric = copy.deepcopy(self.metric).to(dtype)
        search.gain_network = copy.deepcopy(self.gain_network).to(dtype).bind(search.metric)
        search.controller = GainFeedback(search.gain_network)
        return search

    def numpy_controller(self, path: str = "geodesic", **options):
        """``geodesic`` (default; what the certificate covers): a fresh geodesic controller solved
        in torch (batched Newton-type steps, warm starts per batch row); ``geodesic-ipopt``: the
        same NLP in CasADi/Ipopt with the curve constrained to X_cert (exact, about ten times
        slower); ``line``: K integrated along the straight line from x* to x (numpy, fast, NOT
        covered by the certificate)."""
        if path == "line":
            return StraightLineController(self.gain_network, **options)
        if path == "geodesic-ipopt":
            return NetworkGeodesicController(self.system, self.metric, self.gain_network, **options)
        if path != "geodesic":
            raise ValueError(f"unknown controller path {path!r}: use geodesic, geodesic-ipopt or line")
        return TorchGeodesicController(self.system, self.metric, self.gain_network, **options)

    def u(self, x: torch.Tensor, x_ref: torch.Tensor, u_ref: torch.Tensor) -> torch.Tensor:
        law = self.numpy_controller()
        return torch.as_tensor(
            law(x.detach().double().numpy(), x_ref.detach().double().numpy(), u_ref.detach().double().numpy())
        )


def load_gain_form(path: Path, system: ControlAffineSystem, tensors: dict, record: dict, digest: str) -> GainFormModel:
    """A gain-form model from a model file's parts."""
    from tubeplan.certify.models.model_file import ModelFileError

    config = record["config"]
    metric = DualMetric(system, record["w_lb"], tuple(config["hidden"]), unactuated_only=True).double()
    gain = GainNetwork(system, tuple(config["gain_hidden"]), config.get("gain_parametrisation", "K"), metric).double()
    try:
        metric.load_state_dict({k[7:]: v.double() for k, v in tensors.items() if k.startswith("metric.")})
        gain.load_state_dict({k[5:]: v.double() for k, v in tensors.items() if k.startswith("gain.")})
    except RuntimeError as error:
        raise ModelFileError(f"{path}: weights do not match the recorded networks ({error})") from None
    metric.eval()
    gain.eval()
    return GainFormModel(
        system, metric, gain, record["lam"], record["sigma"], record["w_lb"], model_record(system, record), digest
    )


def gain_form_tensors(model: GainFormModel) -> tuple[dict[str, Any], dict[str, Any]]:
    """The tensors of a gain-form model (its metric and gain networks), no extra record fields."""
    tensors = {f"metric.{k}": v.detach().contiguous() for k, v in model.metric.state_dict().items()}
    tensors.update({f"gain.{k}": v.detach().contiguous() for k, v in model.gain_network.state_dict().items()})
    return tensors, {}


def fit_gain_form(
    config: GainFormConfig,
    *,
    verification: VerificationSettings,
    say: Callable[[str], None],
    provenance: dict[str, Any] | None,
    system: ControlAffineSystem | None,
    init=None,
    teacher=None,
    state=None,
    on_epoch=None,
) -> GainFormModel:
    """The gain form's fit (its row of :mod:`tubeplan.certify.methods`): distil from the RCCM-P teacher (or start from
    ``init``), fine-tune, choose lambda among ``lam_candidates``, verify, record."""
    import time

    from tubeplan.certify.certification.verify import select_lambda, verify
    from tubeplan.fitting import record_verification

    if config.init_from and init is None:
        raise ValueError(f"init_from names {config.init_from}: pass that model as init=")
    if not config.init_from and config.teacher and teacher is None:
        raise ValueError(f"teacher names {config.teacher}: pass that model as teacher=")
    system = config.build_system(system)
    began = time.perf_counter()
    state = train_gain_form(config, system, teacher=teacher, init=init, log=say)
    seconds = time.perf_counter() - began
    record: dict[str, Any] = {
        "config": config.model_dump(),
        "history": state.history,
        "distillation": state.distillation,
        "training_seconds": seconds,
        "initialisation": (
            f"distilled from the RCCM-P (SDP) teacher {config.teacher}"
            if not config.init_from
            else f"the networks of {config.init_from}"
        ),
    }
    if provenance is not None:
        record["provenance"] = provenance
    model = GainFormModel(
        system, state.metric, state.gain, state.lam, config.sigma, config.w_lb, model_record(system, record)
    )
    if config.lam_candidates:
        candidates = tuple(dict.fromkeys((state.lam, *config.lam_candidates)))
        best, scores = select_lambda(
            model, candidates, config.outputs, budget=0.0, samples=verification.lambda_selection_samples
        )
        model.record.lambda_selection = {"trained_at": state.lam, "scores": scores, "chosen": best}
        model.lam = best
        say(f"contraction rate for the certificate: {best:g} (selection set)")
    say(f"trained in {seconds:.0f} s; verifying on {verification.samples:,} samples")
    report = verify(model, samples=verification.samples, falsifier=verification.falsifier)
    record_verification(model, report, verification.budget)
    return model

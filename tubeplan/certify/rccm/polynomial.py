"""Polynomial dual metrics W(x) = sum_k m_k(x) W_k and gains Y(x) = sum_k m_k(x) Y_k (RCCM-P).

The monomials m_k are products of powers of a few states (the metric states), each first mapped
to [-1, 1] over the certified domain so that the coefficients are well scaled.  One basis
serves numpy (the SDP and the geodesic controller), torch (the verifier) and CasADi (the
geodesic problem).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from typing import TypeVar

import casadi as ca
import numpy as np
import torch
from torch import nn

_Symbolic = TypeVar("_Symbolic", ca.SX, ca.MX)


@dataclass(frozen=True)
class PolynomialBasis:
    """All monomials of total degree <= ``degree`` in the scaled metric states.

    states: indices into x; centre, half_width: the affine map s = (x[states] - centre) / half_width;
    exponents (K, d), the first row all zeros (the constant monomial).
    """

    states: tuple[int, ...]
    centre: tuple[float, ...]
    half_width: tuple[float, ...]
    degree: int

    @property
    def exponents(self) -> np.ndarray:
        d = len(self.states)
        rows = [
            e
            for total in range(self.degree + 1)
            for e in itertools.product(range(total + 1), repeat=d)
            if sum(e) == total
        ]
        return np.array(rows, dtype=int).reshape(-1, d)

    @property
    def size(self) -> int:
        return self.exponents.shape[0]

    def _scaled(self, x):
        return [(x[..., i] - c) / h for i, c, h in zip(self.states, self.centre, self.half_width)]

    def values(self, x: np.ndarray) -> np.ndarray:
        """(..., n) -> (..., K)."""
        s = self._scaled(np.asarray(x, dtype=float))
        powers = [np.stack([si**k for k in range(self.degree + 1)], axis=-1) for si in s]
        return np.prod([powers[j][..., self.exponents[:, j]] for j in range(len(s))], axis=0)

    def gradient(self, x: np.ndarray) -> np.ndarray:
        """d m_k / d x_{states[j]}: (..., n) -> (..., K, d)."""
        s = self._scaled(np.asarray(x, dtype=float))
        e = self.exponents
        powers = [np.stack([si**k for k in range(self.degree + 1)], axis=-1) for si in s]
        columns = []
        for j in range(len(s)):
            factors = []
            for i in range(len(s)):
                if i == j:
                    # d/ds s^e = e s^(e - 1); e = 0 gives 0 (index clipped, then multiplied by 0)
                    factors.append(e[:, i] * powers[i][..., np.maximum(e[:, i] - 1, 0)] / self.half_width[i])
                else:
                    factors.append(powers[i][..., e[:, i]])
            columns.append(np.prod(factors, axis=0))
        return np.stack(columns, axis=-1)

    def torch_values(self, x: torch.Tensor) -> torch.Tensor:
        """(..., n) -> (..., K); differentiable (powers by repeated products, no pow at 0)."""
        out = None
        for j, s in enumerate(self._scaled(x)):
            # 0 * s + 1 rather than ones_like(s): exactly 1, but on x's graph, so that a metric of
            # degree 0 (W constant) still has a (zero) gradient for the falsifier's ascent
            powers = [0 * s + 1]
            for _ in range(self.degree):
                powers.append(powers[-1] * s)
            stacked = torch.stack(powers, dim=-1)[..., torch.as_tensor(self.exponents[:, j])]
            out = stacked if out is None else out * stacked
        if out is None:
            raise ValueError("PolynomialBasis.torch_values: the basis has no metric states")
        return out

    def casadi_values(self, x: _Symbolic) -> list:
        """CasADi column (n, 1) -> list of K scalar expressions."""
        s = [(x[i] - c) / h for i, c, h in zip(self.states, self.centre, self.half_width)]
        out = []
        for row in self.exponents:
            term: float | _Symbolic = 1
            for sj, k in zip(s, row):
                for _ in range(int(k)):
                    term = term * sj
            out.append(term)
        return out

    def as_dict(self) -> dict:
        return {
            "states": list(self.states),
            "centre": list(self.centre),
            "half_width": list(self.half_width),
            "degree": self.degree,
        }


class PolynomialMetric(nn.Module):
    """W(x) = sum_k m_k(x) W_k and the differential gain K(x) = Y(x) W(x)^-1.

    forward: (..., n) -> (..., n, n); gain: (..., n) -> (..., m, n).
    """

    # buffers, registered in __init__
    W_coefficients: torch.Tensor
    Y_coefficients: torch.Tensor

    def __init__(self, basis: PolynomialBasis, W_coefficients: torch.Tensor, Y_coefficients: torch.Tensor) -> None:
        super().__init__()
        self.basis = basis
        self.register_buffer("W_coefficients", torch.as_tensor(W_coefficients, dtype=torch.float64))
        self.register_buffer("Y_coefficients", torch.as_tensor(Y_coefficients, dtype=torch.float64))
        self.n = self.W_coefficients.shape[-1]

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        monomials = self.basis.torch_values(x).to(self.W_coefficients.dtype)
        return torch.einsum("...k,kij->...ij", monomials, self.W_coefficients).to(x.dtype)

    def Y(self, x: torch.Tensor) -> torch.Tensor:
        monomials = self.basis.torch_values(x).to(self.Y_coefficients.dtype)
        return torch.einsum("...k,kij->...ij", monomials, self.Y_coefficients).to(x.dtype)

    def gain(self, x: torch.Tensor) -> torch.Tensor:
        # K = Y W^-1 = (W^-1 Y^T)^T, W symmetric
        return torch.linalg.solve(self(x), self.Y(x).transpose(-1, -2)).transpose(-1, -2)


class DifferentialGainController(nn.Module):
    """u = u* + K(x) (x - x*) with K(x) = Y(x) W(x)^-1: the first-order form of the geodesic
    controller, whose Jacobian du/dx at x* = x is the RCCM gain.  The verifier uses it only
    through that gain (``gain`` argument of :func:`tubeplan.certify.certification.conditions.sample_terms`)."""

    def __init__(self, metric: PolynomialMetric) -> None:
        super().__init__()
        self.metric = metric

    def forward(self, x: torch.Tensor, x_ref: torch.Tensor, u_ref: torch.Tensor) -> torch.Tensor:
        return u_ref + (self.metric.gain(x) @ (x - x_ref).unsqueeze(-1)).squeeze(-1)

"""Array backends for the single symbolic definition of each system.

A system writes its dynamics once, as arithmetic on a list of state *components*
(one entry per state).  A backend turns those components into the arrays of one
library: a component is an array of shape ``batch`` in numpy and torch, and a
scalar symbol in CasADi.  Only the handful of primitives that the dynamics need
are exposed, so a new system stays backend-agnostic by construction.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, Protocol

import casadi as ca
import numpy as np
import torch


class Backend(Protocol):
    """The primitives a system's dynamics may use."""

    def sin(self, a: Any) -> Any: ...

    def cos(self, a: Any) -> Any: ...

    def vector(self, entries: Sequence[Any], like: Any) -> Any:
        """Stack scalar-like entries (floats allowed) into a vector, batch shape of ``like``."""
        ...

    def matrix(self, rows: Sequence[Sequence[Any]], like: Any) -> Any:
        """Stack rows of scalar-like entries into a matrix, batch shape of ``like``."""
        ...

    def relu_mlp(self, inputs: Sequence[Any], layers: Sequence[tuple[np.ndarray, np.ndarray]]) -> list[Any]:
        """Evaluate a ReLU multilayer perceptron (no activation after the last layer)."""
        ...


# The numpy, torch and CasADi backends also provide, outside the protocol (the interval backend of
# tubeplan.certify.certification.continuum does not, so a system using them has no continuum certificate):
#   tanh_mlp(inputs, layers): a tanh multilayer perceptron (no activation after the last layer);
#   solve(rows, rhs, like): the components of x with A x = b, A given as rows of components.


class NumpyBackend:
    """Components are float64 arrays of a common batch shape (possibly ``()``)."""

    sin = staticmethod(np.sin)
    cos = staticmethod(np.cos)

    def vector(self, entries: Sequence[Any], like: Any) -> np.ndarray:
        # one preallocated array, each entry assigned (and broadcast) in place: a batched
        # closed-loop simulation calls this at every RK4 stage, where stacking broadcast views
        # cost more than the arithmetic
        out = np.empty(np.shape(like) + (len(entries),))
        for index, entry in enumerate(entries):
            out[..., index] = entry
        return out

    def matrix(self, rows: Sequence[Sequence[Any]], like: Any) -> np.ndarray:
        out = np.empty(np.shape(like) + (len(rows), len(rows[0]) if rows else 0))
        for i, row in enumerate(rows):
            for j, entry in enumerate(row):
                out[..., i, j] = entry
        return out

    def relu_mlp(self, inputs, layers):
        h = np.stack([np.asarray(c, dtype=float) for c in np.broadcast_arrays(*inputs)], axis=-1)
        for index, (weight, bias) in enumerate(layers):
            h = h @ weight.T + bias
            if index < len(layers) - 1:
                h = np.maximum(h, 0.0)
        return [h[..., k] for k in range(h.shape[-1])]

    def tanh_mlp(self, inputs, layers):
        h = np.stack([np.asarray(c, dtype=float) for c in np.broadcast_arrays(*inputs)], axis=-1)
        for index, (weight, bias) in enumerate(layers):
            h = h @ weight.T + bias
            if index < len(layers) - 1:
                h = np.tanh(h)
        return [h[..., k] for k in range(h.shape[-1])]

    def solve(self, rows, rhs, like):
        a = self.matrix(rows, like)
        b = self.vector(rhs, like)
        x = np.linalg.solve(a, b[..., None])[..., 0]
        return [x[..., k] for k in range(x.shape[-1])]


class TorchBackend:
    """Components are tensors of a common batch shape; autograd and ``torch.func`` safe."""

    sin = staticmethod(torch.sin)
    cos = staticmethod(torch.cos)

    @staticmethod
    def _as_component(entry: Any, like: torch.Tensor) -> torch.Tensor:
        if isinstance(entry, torch.Tensor):
            return entry.expand_as(like) if entry.shape != like.shape else entry
        # zeros_like keeps dtype, device and vmap batching of the reference component.
        return torch.zeros_like(like) + float(entry)

    def vector(self, entries, like):
        return torch.stack([self._as_component(e, like) for e in entries], dim=-1)

    def matrix(self, rows, like):
        return torch.stack([self.vector(row, like) for row in rows], dim=-2)

    def relu_mlp(self, inputs, layers):
        h = torch.stack(torch.broadcast_tensors(*inputs), dim=-1)
        for index, (weight, bias) in enumerate(layers):
            w = torch.as_tensor(weight, dtype=h.dtype, device=h.device)
            b = torch.as_tensor(bias, dtype=h.dtype, device=h.device)
            h = h @ w.T + b
            if index < len(layers) - 1:
                h = torch.relu(h)
        return [h[..., k] for k in range(h.shape[-1])]

    def tanh_mlp(self, inputs, layers):
        h = torch.stack(torch.broadcast_tensors(*inputs), dim=-1)
        for index, (weight, bias) in enumerate(layers):
            w = torch.as_tensor(weight, dtype=h.dtype, device=h.device)
            b = torch.as_tensor(bias, dtype=h.dtype, device=h.device)
            h = h @ w.T + b
            if index < len(layers) - 1:
                h = torch.tanh(h)
        return [h[..., k] for k in range(h.shape[-1])]

    def solve(self, rows, rhs, like):
        # Not torch.linalg.solve (nor lu_solve): in torch 2.13 their forward-mode derivative under
        # vmap(jacfwd(.)), which the conditions use, is wrong by O(1) while jacrev and unbatched
        # jacfwd are right (tests/test_systems.py checks every system's batched Jacobian).  The
        # systems that call this solve small, well-conditioned mass matrices, where inv is exact enough.
        # In float64 whatever the state's dtype: in float32, inv's forward-mode derivative under vmap
        # makes a float64 tangent and the product fails ("expected scalar type Double but found Float").
        a, b = self.matrix(rows, like), self.vector(rhs, like)
        x = (torch.linalg.inv(a.double()) @ b.double().unsqueeze(-1)).squeeze(-1).to(like.dtype)
        return list(x.unbind(-1))


class CasadiBackend:
    """Components are scalar CasADi expressions (SX or MX); vectors are columns."""

    sin = staticmethod(ca.sin)
    cos = staticmethod(ca.cos)

    @staticmethod
    def _like(result, like):
        # All-constant rows come out as DM; keep the symbolic type of the state.
        return type(like)(result) if isinstance(result, ca.DM) and like is not None else result

    def vector(self, entries, like):
        return self._like(ca.vertcat(*entries), like)

    def matrix(self, rows, like):
        return self._like(ca.vertcat(*[ca.horzcat(*row) for row in rows]), like)

    def relu_mlp(self, inputs, layers):
        h = ca.vertcat(*inputs)
        for index, (weight, bias) in enumerate(layers):
            h = ca.mtimes(ca.DM(weight), h) + ca.DM(bias)
            if index < len(layers) - 1:
                h = ca.fmax(h, 0)
        return [h[k] for k in range(h.shape[0])]

    def tanh_mlp(self, inputs, layers):
        h = ca.vertcat(*inputs)
        for index, (weight, bias) in enumerate(layers):
            h = ca.mtimes(ca.DM(weight), h) + ca.DM(bias)
            if index < len(layers) - 1:
                h = ca.tanh(h)
        return [h[k] for k in range(h.shape[0])]

    def solve(self, rows, rhs, like):
        x = ca.solve(self.matrix(rows, like), self.vector(rhs, like))
        return [x[k] for k in range(x.shape[0])]


NUMPY = NumpyBackend()
TORCH = TorchBackend()
CASADI = CasadiBackend()

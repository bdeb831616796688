"""Control-affine systems with bounded disturbances, defined once for every backend.

    xdot = f(x) + B(x) u + Bw(x) w,     ||w|| <= sigma,     z = C x + D u.

A subclass writes ``_f``, ``_B`` and ``_Bw`` on a list of state components (see
:mod:`tubeplan.systems.backends`) together with its names and sets.  Everything else
(batched numpy and torch evaluation with autograd, symbolic CasADi functions,
Jacobians, equilibrium inputs, named outputs) is derived here, so the trainer, the
planner and the simulator all use the same dynamics.
"""

from __future__ import annotations

import copy
import functools
from abc import ABC, abstractmethod
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, ClassVar

import casadi as ca
import numpy as np
import torch
from numpy.typing import ArrayLike

from tubeplan.systems.backends import CASADI, NUMPY, TORCH, Backend


@dataclass(frozen=True)
class Box:
    """Axis-aligned box ``low <= x <= high`` (arrays of shape (n,))."""

    low: np.ndarray
    high: np.ndarray

    # Written out (rather than generated) so that the bounds may be any array-like, e.g. lists.
    def __init__(self, low: ArrayLike, high: ArrayLike) -> None:
        low = np.asarray(low, dtype=float)
        high = np.asarray(high, dtype=float)
        if low.shape != high.shape or low.ndim != 1:
            raise ValueError(f"box bounds must be vectors of one shape, got {low.shape} and {high.shape}")
        if np.any(low > high):
            raise ValueError(f"box has low > high: {low} > {high}")
        low.setflags(write=False)
        high.setflags(write=False)
        object.__setattr__(self, "low", low)
        object.__setattr__(self, "high", high)

    @property
    def dim(self) -> int:
        return self.low.shape[0]

    @property
    def center(self) -> np.ndarray:
        return 0.5 * (self.low + self.high)

    @property
    def half_width(self) -> np.ndarray:
        return 0.5 * (self.high - self.low)

    def contains(self, x: np.ndarray, tol: float = 0.0) -> np.ndarray:
        """(..., n) -> (...) bool: whether each point lies in the box (inflated by ``tol``)."""
        x = np.asarray(x, dtype=float)
        return np.all((x >= self.low - tol) & (x <= self.high + tol), axis=-1)

    def sample(self, rng: np.random.Generator, count: int) -> np.ndarray:
        """Uniform samples, shape (count, n)."""
        return self.low + (self.high - self.low) * rng.random((count, self.dim))

    def shrink(self, margin: np.ndarray | float) -> Box:
        """The box with every face moved inwards by ``margin`` (empty sides raise)."""
        return Box(self.low + margin, self.high - margin)

    def as_dict(self) -> dict[str, list[float]]:
        return {"low": self.low.tolist(), "high": self.high.tolist()}


@dataclass(frozen=True)
class OutputMap:
    """A named output z = C x + D u with C (k, n) and D (k, m)."""

    name: str
    C: np.ndarray
    D: np.ndarray

    @property
    def dim(self) -> int:
        return self.C.shape[0]

    def evaluate(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """(..., n), (..., m) -> (..., k)."""
        return x @ self.C.T + u @ self.D.T


class SystemInputError(ValueError):
    """A state, input or disturbance handed to a system has the wrong shape or is not finite."""


class ControlAffineSystem(ABC):
    """Base class: subclasses define the dynamics once on components.

    Subclass contract (class attributes):
        name, state_names, input_names, disturbance_dim, X, U, X0, Xe0,
        equilibrium_state, position_states (names of the position-like states).
    and the three methods ``_f``, ``_B``, ``_Bw`` taking ``(x, ops)`` where ``x`` is a
    list of n components and returning a list (``_f``) or list of rows.
    """

    name: ClassVar[str]
    description: ClassVar[str]
    state_names: ClassVar[tuple[str, ...]]
    input_names: ClassVar[tuple[str, ...]]
    disturbance_dim: ClassVar[int]
    position_states: ClassVar[tuple[str, ...]]
    X: ClassVar[Box]
    U: ClassVar[Box]
    X0: ClassVar[Box]
    Xe0: ClassVar[Box]
    equilibrium_state: ClassVar[np.ndarray]
    sigma: ClassVar[float] = 1.0
    """Disturbance bound of the paper's experiments: W = {w : ||w||_2 <= sigma}."""

    # ---- the one definition -------------------------------------------------------------
    @abstractmethod
    def _f(self, x: list[Any], ops: Backend) -> list[Any]: ...

    @abstractmethod
    def _B(self, x: list[Any], ops: Backend) -> list[list[Any]]: ...

    @abstractmethod
    def _Bw(self, x: list[Any], ops: Backend) -> list[list[Any]]: ...

    # ---- dimensions ---------------------------------------------------------------------
    @property
    def n(self) -> int:
        return len(self.state_names)

    @property
    def m(self) -> int:
        return len(self.input_names)

    @property
    def p(self) -> int:
        return self.disturbance_dim

    # ---- evaluation, dispatched on the array type ---------------------------------------
    def f(self, x):
        """Drift. numpy/torch (..., n) -> (..., n); CasADi (n, 1) -> (n, 1)."""
        return self._evaluate("_f", x, matrix=False)

    def B(self, x):
        """Input matrix. numpy/torch (..., n) -> (..., n, m); CasADi -> (n, m)."""
        return self._evaluate("_B", x, matrix=True)

    def Bw(self, x):
        """Disturbance matrix. numpy/torch (..., n) -> (..., n, p); CasADi -> (n, p)."""
        return self._evaluate("_Bw", x, matrix=True)

    def xdot(self, x, u, w=None):
        """f(x) + B(x) u + Bw(x) w with batch shapes (..., n), (..., m), (..., p)."""
        if isinstance(x, (ca.SX, ca.MX, ca.DM)):
            self._check_casadi(u, self.m, "input")
            rhs = self.f(x) + ca.mtimes(self.B(x), u)
            if w is None:
                return rhs
            self._check_casadi(w, self.p, "disturbance")
            return rhs + ca.mtimes(self.Bw(x), w)
        if isinstance(x, torch.Tensor):
            self._check_torch(x, self.n, "state")
            self._check_torch(u, self.m, "input")
            # Broadcast-and-sum rather than @: under vmap(jacfwd(.)) torch 2.13 gives some
            # tangents float64 (scalar arithmetic), which matmul refuses and sum promotes.
            rhs = self.f(x) + (self.B(x) * u.unsqueeze(-2)).sum(-1)
            if w is not None:
                self._check_torch(w, self.p, "disturbance")
                rhs = rhs + (self.Bw(x) * w.unsqueeze(-2)).sum(-1)
            return rhs
        x = self._check_numpy(x, self.n, "state")
        u = self._check_numpy(u, self.m, "input")
        rhs = self.f(x) + np.einsum("...ij,...j->...i", self.B(x), u)
        if w is not None:
            w = self._check_numpy(w, self.p, "disturbance")
            rhs = rhs + np.einsum("...ij,...j->...i", self.Bw(x), w)
        return rhs

    def _evaluate(self, method: str, x, matrix: bool):
        backend: Backend
        components: list[Any]
        if isinstance(x, (ca.SX, ca.MX, ca.DM)):
            self._check_casadi(x, self.n, "state")
            backend, components = CASADI, [x[i] for i in range(self.n)]
        elif isinstance(x, torch.Tensor):
            self._check_torch(x, self.n, "state")
            backend, components = TORCH, list(x.unbind(-1))
        else:
            x = self._check_numpy(x, self.n, "state")
            backend, components = NUMPY, [x[..., i] for i in range(self.n)]
        out = getattr(self, method)(components, backend)
        return backend.matrix(out, components[0]) if matrix else backend.vector(out, components[0])

    def _check_numpy(self, a, size: int, what: str) -> np.ndarray:
        a = np.asarray(a, dtype=float)
        if a.ndim not in (1, 2) or a.shape[-1] != size:
            raise SystemInputError(f"{self.name}: {what} must have shape ({size},) or (batch, {size}), got {a.shape}")
        if not np.all(np.isfinite(a)):
            raise SystemInputError(f"{self.name}: {what} contains NaN or infinite entries")
        return a

    def _check_casadi(self, a, size: int, what: str) -> None:
        shape = getattr(a, "shape", None)
        if shape != (size, 1):
            raise SystemInputError(f"{self.name}: CasADi {what} must be ({size}, 1), got {shape}")

    def _check_torch(self, a, size: int, what: str) -> None:
        if not isinstance(a, torch.Tensor):
            raise SystemInputError(f"{self.name}: {what} must be a torch tensor like the state")
        if a.ndim < 1 or a.shape[-1] != size:
            raise SystemInputError(f"{self.name}: {what} must have shape (..., {size}), got {tuple(a.shape)}")

    # ---- CasADi ---------------------------------------------------------------------------
    @functools.cached_property
    def casadi_functions(self) -> dict[str, ca.Function]:
        """SX functions ``f(x)``, ``B(x)``, ``Bw(x)``, ``xdot(x, u, w)`` and their Jacobians.

        ``A(x, u, w)`` is d xdot / dx with u and w held fixed.
        """
        x = ca.SX.sym("x", self.n)
        u = ca.SX.sym("u", self.m)
        w = ca.SX.sym("w", self.p)
        xdot = self.xdot(x, u, w)
        return {
            "f": ca.Function("f", [x], [self.f(x)], ["x"], ["f"]),
            "B": ca.Function("B", [x], [self.B(x)], ["x"], ["B"]),
            "Bw": ca.Function("Bw", [x], [self.Bw(x)], ["x"], ["Bw"]),
            "xdot": ca.Function("xdot", [x, u, w], [xdot], ["x", "u", "w"], ["xdot"]),
            "A": ca.Function("A", [x, u, w], [ca.jacobian(xdot, x)], ["x", "u", "w"], ["A"]),
        }

    @functools.cached_property
    def dynamics_states(self) -> tuple[int, ...]:
        """Indices of the states on which f, B or Bw depend (from the CasADi graph)."""
        x = ca.SX.sym("x", self.n)
        expr = ca.vertcat(ca.vec(self.f(x)), ca.vec(self.B(x)), ca.vec(self.Bw(x)))
        return tuple(i for i in range(self.n) if ca.depends_on(expr, x[i]))

    @functools.cached_property
    def actuated_states(self) -> tuple[int, ...]:
        """Indices of states whose row of B(x) is not structurally zero."""
        x = ca.SX.sym("x", self.n)
        B = self.B(x)
        return tuple(i for i in range(self.n) if any(not B[i, j].is_zero() for j in range(self.m)))

    @property
    def input_matrix_is_constant(self) -> bool:
        x = ca.SX.sym("x", self.n)
        return not ca.depends_on(ca.vec(self.B(x)), x)

    # ---- equilibria -----------------------------------------------------------------------
    def equilibrium_input(self, x: np.ndarray | None = None, tol: float = 1e-9) -> np.ndarray:
        """Input u with f(x) + B(x) u = 0 (least squares); raises if x is not an equilibrium.

        (n,) -> (m,). Defaults to the system's ``equilibrium_state``.
        """
        x = self.equilibrium_state if x is None else self._check_numpy(x, self.n, "state")
        if x.ndim != 1:
            raise SystemInputError(f"{self.name}: equilibrium_input takes one state of shape ({self.n},)")
        f, B = self.f(x), self.B(x)
        u, *_ = np.linalg.lstsq(B, -f, rcond=None)
        residual = np.linalg.norm(f + B @ u)
        if residual > tol * max(1.0, float(np.linalg.norm(f))):
            raise ValueError(f"{self.name}: no input holds the state {x.tolist()} (residual {residual:.3g})")
        return u

    # ---- outputs --------------------------------------------------------------------------
    @functools.cached_property
    def outputs(self) -> dict[str, OutputMap]:
        """Named outputs: ``position``, ``input``, ``all`` and every state by name."""
        eye_n, eye_m = np.eye(self.n), np.eye(self.m)
        zeros_nm = np.zeros((self.n, self.m))
        table = {
            "position": OutputMap(
                "position",
                eye_n[[self.state_names.index(s) for s in self.position_states]],
                np.zeros((len(self.position_states), self.m)),
            ),
            "input": OutputMap("input", np.zeros((self.m, self.n)), eye_m),
            "all": OutputMap("all", eye_n, np.zeros((self.n, self.m))),
        }
        for i, state in enumerate(self.state_names):
            table[state] = OutputMap(state, eye_n[[i]], zeros_nm[[i]])
        return table

    def output(self, names: str | Sequence[str], weights: dict[str, float] | None = None) -> OutputMap:
        """One named output, or several stacked (``"position,input"`` or a list), each block's rows
        multiplied by its ``weights`` entry (default 1): the tube of the stacked output bounds
        weight x the tube of each block, so a weight below 1 lets a block's tube be larger."""
        if isinstance(names, str):
            names = [part.strip() for part in names.split(",") if part.strip()]
        if not names:
            raise ValueError(f"{self.name}: no output named")
        unknown = [name for name in names if name not in self.outputs]
        if unknown:
            raise ValueError(
                f"{self.name}: unknown output {', '.join(map(repr, unknown))}; known: {', '.join(self.outputs)}"
            )
        weights = weights or {}
        stray = sorted(set(weights) - set(names))
        if stray:
            raise ValueError(
                f"{self.name}: output weights for {', '.join(map(repr, stray))}, which is not among "
                f"the outputs {', '.join(names)}"
            )
        bad = {k: v for k, v in weights.items() if not (np.isfinite(v) and v > 0)}
        if bad:
            raise ValueError(f"{self.name}: output weights must be positive and finite, got {bad}")
        maps = [self.outputs[name] for name in names]
        if len(maps) == 1 and names[0] not in weights:
            return maps[0]
        scale = [float(weights.get(name, 1.0)) for name in names]
        label = "+".join(name if name not in weights else f"{scale[i]:g}*{name}" for i, name in enumerate(names))
        return OutputMap(
            label, np.vstack([w * o.C for w, o in zip(scale, maps)]), np.vstack([w * o.D for w, o in zip(scale, maps)])
        )

    def state_index(self, name: str) -> int:
        try:
            return self.state_names.index(name)
        except ValueError:
            raise ValueError(f"{self.name}: unknown state {name!r}; known: {', '.join(self.state_names)}") from None

    # ---- certified domain ---------------------------------------------------------------------
    def with_domain(self, bounds: Mapping[str, Sequence[float]] | None) -> ControlAffineSystem:
        """The same dynamics with X replaced on the named states by ``[low, high]`` (the certified
        domain X_cert: the set the certificate is claimed on, and the set the planner keeps the
        actual state in). ``None`` or an empty mapping returns the system itself."""
        if not bounds:
            return self
        low, high = self.X.low.copy(), self.X.high.copy()
        for name, interval in bounds.items():
            i = self.state_index(name)
            values = np.asarray(interval, dtype=float)
            if values.shape != (2,) or not np.all(np.isfinite(values)) or values[0] >= values[1]:
                raise ValueError(
                    f"{self.name}: certified domain of {name!r} must be [low, high] with low < high, "
                    f"got {list(interval)}"
                )
            low[i], high[i] = values
        # A shallow copy keeps the cached CasADi functions (none depends on X); the instance
        # attribute shadows the class's X.
        domain = copy.copy(self)
        domain.X = Box(low, high)  # type: ignore[misc]
        return domain

    @property
    def domain_overrides(self) -> dict[str, list[float]]:
        """The states whose interval in X differs from the paper's (the class's X)."""
        base = type(self).X
        return {
            name: [float(self.X.low[i]), float(self.X.high[i])]
            for i, name in enumerate(self.state_names)
            if self.X.low[i] != base.low[i] or self.X.high[i] != base.high[i]
        }

    # ---- description ------------------------------------------------------------------------
    def describe(self) -> dict[str, Any]:
        """Plain-data summary: dimensions, sets, disturbance bound and outputs."""
        summary: dict[str, Any] = {
            "name": self.name,
            "description": self.description,
            "n": self.n,
            "m": self.m,
            "p": self.p,
            "states": list(self.state_names),
            "inputs": list(self.input_names),
            "X": self.X.as_dict(),
            "X_overrides": self.domain_overrides,
            "U": self.U.as_dict(),
            "X0": self.X0.as_dict(),
            "Xe0": self.Xe0.as_dict(),
            "sigma": self.sigma,
            "equilibrium_state": self.equilibrium_state.tolist(),
            "outputs": list(self.outputs),
        }
        try:
            summary["equilibrium_input"] = self.equilibrium_input().tolist()
        except ValueError:
            summary["equilibrium_input"] = None
        return summary


def as_float_array(values: Sequence[float]) -> np.ndarray:
    array = np.asarray(values, dtype=float)
    array.setflags(write=False)
    return array

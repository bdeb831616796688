"""Interval enclosures and second-order jets over intervals, vectorised over batches of boxes.

:class:`Interval` holds elementwise bounds ``lo <= hi`` (numpy arrays of one common shape) and
encloses the result of ``+``, ``-``, ``*``, ``@``, ``sin``, ``cos`` and integer powers for every
choice of points in its operands.  :class:`Jet2` carries a value, its gradient and its Hessian
with respect to ``d`` chosen variables; its entries are Intervals (enclosures over a box) or
plain float arrays (a point), so one definition of the dynamics, written on components with an
``ops`` object (:class:`JetOps`), yields both the point derivatives and their enclosures.

The bounds are those of exact arithmetic on the floating-point inputs: rounding is not directed,
so callers that need a certificate add a relative slack far above the rounding error (see
:mod:`tubeplan.certify.certification.continuum`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

TWO_PI = 2.0 * math.pi


class Interval:
    """Elementwise intervals [lo, hi]; lo and hi are float arrays of one shape (broadcast on
    construction).  Binary operations take Intervals, floats or arrays and broadcast."""

    # ndarray <op> Interval must defer to Interval's reflected operators, not make object arrays.
    __array_ufunc__ = None

    def __init__(self, lo: Any, hi: Any | None = None) -> None:
        lo = np.asarray(lo, dtype=float)
        hi = lo if hi is None else np.asarray(hi, dtype=float)
        lo, hi = np.broadcast_arrays(lo, hi)
        if np.any(lo > hi):
            raise ValueError("interval with lo > hi")
        self.lo = lo
        self.hi = hi

    # ---- construction and views ------------------------------------------------------------
    @classmethod
    def from_mid_rad(cls, mid: Any, rad: Any) -> Interval:
        mid, rad = np.asarray(mid, dtype=float), np.asarray(rad, dtype=float)
        return cls(mid - rad, mid + rad)

    @property
    def shape(self) -> tuple[int, ...]:
        return self.lo.shape

    @property
    def ndim(self) -> int:
        return self.lo.ndim

    @property
    def mid(self) -> np.ndarray:
        return 0.5 * (self.lo + self.hi)

    @property
    def rad(self) -> np.ndarray:
        return 0.5 * (self.hi - self.lo)

    @property
    def mag(self) -> np.ndarray:
        """max |x| over the interval."""
        return np.maximum(np.abs(self.lo), np.abs(self.hi))

    def contains(self, x: Any, tol: float = 0.0) -> np.ndarray:
        """Elementwise: whether lo - tol <= x <= hi + tol."""
        x = np.asarray(x, dtype=float)
        return (x >= self.lo - tol) & (x <= self.hi + tol)

    def __getitem__(self, index) -> Interval:
        return Interval(self.lo[index], self.hi[index])

    def reshape(self, *shape) -> Interval:
        return Interval(self.lo.reshape(*shape), self.hi.reshape(*shape))

    def transpose(self, *axes: int) -> Interval:
        """Permute axes; without arguments, swap the last two (matrix transpose of a batch)."""
        if not axes:
            return Interval(np.swapaxes(self.lo, -1, -2), np.swapaxes(self.hi, -1, -2))
        return Interval(self.lo.transpose(*axes), self.hi.transpose(*axes))

    @property
    def mT(self) -> Interval:
        return self.transpose()

    def sum(self, axis=None) -> Interval:
        return Interval(self.lo.sum(axis=axis), self.hi.sum(axis=axis))

    def __repr__(self) -> str:
        return f"Interval(lo={self.lo!r}, hi={self.hi!r})"

    # ---- arithmetic ------------------------------------------------------------------------
    def __add__(self, other: Any) -> Interval:
        if isinstance(other, Interval):
            return Interval(self.lo + other.lo, self.hi + other.hi)
        other = np.asarray(other, dtype=float)
        return Interval(self.lo + other, self.hi + other)

    __radd__ = __add__

    def __neg__(self) -> Interval:
        return Interval(-self.hi, -self.lo)

    def __sub__(self, other: Any) -> Interval:
        if isinstance(other, Interval):
            return Interval(self.lo - other.hi, self.hi - other.lo)
        other = np.asarray(other, dtype=float)
        return Interval(self.lo - other, self.hi - other)

    def __rsub__(self, other: Any) -> Interval:
        return (-self) + other

    def __mul__(self, other: Any) -> Interval:
        if isinstance(other, Interval):
            products = (self.lo * other.lo, self.lo * other.hi, self.hi * other.lo, self.hi * other.hi)
            return Interval(np.minimum.reduce(products), np.maximum.reduce(products))
        other = np.asarray(other, dtype=float)
        a, b = self.lo * other, self.hi * other
        return Interval(np.minimum(a, b), np.maximum(a, b))

    __rmul__ = __mul__

    def __truediv__(self, other: Any) -> Interval:
        if isinstance(other, Interval):
            raise NotImplementedError("division by an interval is not needed here")
        return self * (1.0 / np.asarray(other, dtype=float))

    def __pow__(self, exponent: int) -> Interval:
        """Integer power >= 0, exact (even powers of an interval around 0 start at 0)."""
        if not isinstance(exponent, (int, np.integer)) or exponent < 0:
            raise ValueError("only integer powers >= 0 are supported")
        if exponent == 0:
            return Interval(np.ones_like(self.lo))
        a, b = self.lo**exponent, self.hi**exponent
        if exponent % 2 == 1:
            return Interval(a, b)
        straddles = (self.lo < 0) & (self.hi > 0)
        return Interval(np.where(straddles, 0.0, np.minimum(a, b)), np.maximum(a, b))

    def __matmul__(self, other: Any) -> Interval:
        """Batched matrix product (..., i, k) @ (..., k, j) in midpoint-radius form: for
        a = ma +- ra, b = mb +- rb, a b lies in ma mb +- (|ma| rb + ra |mb| + ra rb)."""
        if isinstance(other, Interval):
            mid = self.mid @ other.mid
            rad = np.abs(self.mid) @ other.rad + self.rad @ (np.abs(other.mid) + other.rad)
            return Interval.from_mid_rad(mid, rad)
        other = np.asarray(other, dtype=float)
        return Interval.from_mid_rad(self.mid @ other, self.rad @ np.abs(other))

    def __rmatmul__(self, other: Any) -> Interval:
        other = np.asarray(other, dtype=float)
        return Interval.from_mid_rad(other @ self.mid, np.abs(other) @ self.rad)

    # ---- elementary functions --------------------------------------------------------------
    def sin(self) -> Interval:
        """Exact range of sin: 1 where the interval contains pi/2 + 2 k pi, -1 where it contains
        -pi/2 + 2 k pi, [-1, 1] for widths of 2 pi or more."""
        return self._periodic(np.sin, 0.5 * math.pi, -0.5 * math.pi)

    def cos(self) -> Interval:
        """Exact range of cos: 1 at 2 k pi, -1 at pi + 2 k pi."""
        return self._periodic(np.cos, 0.0, math.pi)

    def _periodic(self, function, peak: float, trough: float) -> Interval:
        a, b = function(self.lo), function(self.hi)
        lo, hi = np.minimum(a, b), np.maximum(a, b)
        hi = np.where(_contains_periodic(self.lo, self.hi, peak), 1.0, hi)
        lo = np.where(_contains_periodic(self.lo, self.hi, trough), -1.0, lo)
        wide = (self.hi - self.lo) >= TWO_PI
        return Interval(np.where(wide, -1.0, lo), np.where(wide, 1.0, hi))


def _contains_periodic(lo: np.ndarray, hi: np.ndarray, phase: float) -> np.ndarray:
    """Whether [lo, hi] contains phase + 2 k pi for some integer k."""
    k = np.ceil((lo - phase) / TWO_PI)
    return phase + TWO_PI * k <= hi


Number = Interval | np.ndarray | float
Array = Interval | np.ndarray
"""What the batched helpers below return: an Interval or a float array, never a bare float."""


# ---- operations on Intervals or plain arrays alike ----------------------------------------------
def sin(a: Number) -> Number:
    return a.sin() if isinstance(a, Interval) else np.sin(a)


def cos(a: Number) -> Number:
    return a.cos() if isinstance(a, Interval) else np.cos(a)


def power(a: Number, exponent: int) -> Number:
    return a**exponent if isinstance(a, Interval) else np.asarray(a, dtype=float) ** exponent


def swap_last(a: Number) -> Array:
    """Matrix transpose of a batch (..., i, j) -> (..., j, i)."""
    return a.transpose() if isinstance(a, Interval) else np.swapaxes(a, -1, -2)


def expand(a: Number, axis: int) -> Array:
    """Insert a unit axis (np.expand_dims) in an Interval or an array."""
    if isinstance(a, Interval):
        return Interval(np.expand_dims(a.lo, axis), np.expand_dims(a.hi, axis))
    return np.expand_dims(np.asarray(a, dtype=float), axis)


def einsum_const(subscripts: str, a: Number, constant: np.ndarray) -> Array:
    """``np.einsum(subscripts, a, constant)`` with a fixed real array: the exact enclosure of a
    linear map of an Interval is mid -> map(mid), rad -> |map|(rad)."""
    constant = np.asarray(constant, dtype=float)
    if isinstance(a, Interval):
        return Interval.from_mid_rad(
            np.einsum(subscripts, a.mid, constant), np.einsum(subscripts, a.rad, np.abs(constant))
        )
    return np.einsum(subscripts, np.asarray(a, dtype=float), constant)


def stack(items: Sequence[Number], axis: int = 0) -> Array:
    """Stack Intervals (any mixed with arrays become degenerate Intervals) or plain arrays."""
    if any(isinstance(item, Interval) for item in items):
        parts = [item if isinstance(item, Interval) else Interval(item) for item in items]
        shape = np.broadcast_shapes(*(p.shape for p in parts))
        return Interval(
            np.stack([np.broadcast_to(p.lo, shape) for p in parts], axis=axis),
            np.stack([np.broadcast_to(p.hi, shape) for p in parts], axis=axis),
        )
    arrays = [np.asarray(item, dtype=float) for item in items]
    shape = np.broadcast_shapes(*(a.shape for a in arrays))
    return np.stack([np.broadcast_to(a, shape) for a in arrays], axis=axis)


def zeros_like_number(a: Number, shape: tuple[int, ...]) -> Array:
    """Zeros of ``shape``, an Interval when ``a`` is one."""
    return Interval(np.zeros(shape)) if isinstance(a, Interval) else np.zeros(shape)


def bounds(a: Number) -> tuple[np.ndarray, np.ndarray]:
    """(lo, hi) of an Interval, (a, a) of an array."""
    if isinstance(a, Interval):
        return a.lo, a.hi
    a = np.asarray(a, dtype=float)
    return a, a


# ---- second-order jets ------------------------------------------------------------------------
def _outer(u: Number, v: Number) -> Number:
    """(..., d), (..., d) -> (..., d, d): u_i v_j."""
    return expand(u, -1) * expand(v, -2)


class Jet2:
    """A value (...), its gradient (..., d) and Hessian (..., d, d) with respect to d variables;
    entries are Intervals (enclosures over a box) or float arrays (a point).

    Supports +, -, * (with Jet2 or float constants), integer powers, sin and cos by the product
    and chain rules carried out in the entries' arithmetic."""

    __array_ufunc__ = None

    def __init__(self, value: Number, grad: Number, hess: Number) -> None:
        self.value = value
        self.grad = grad
        self.hess = hess

    @property
    def d(self) -> int:
        return np.shape(bounds(self.grad)[0])[-1]

    @classmethod
    def variables(cls, values: Sequence[Number]) -> list[Jet2]:
        """One jet per variable: the value given (shape (...)), unit gradient e_j, zero Hessian."""
        d = len(values)
        jets = []
        for j, value in enumerate(values):
            shape = np.shape(bounds(value)[0])
            grad = np.zeros((*shape, d))
            grad[..., j] = 1.0
            interval = isinstance(value, Interval)
            jets.append(cls(value, Interval(grad) if interval else grad, zeros_like_number(value, (*shape, d, d))))
        return jets

    @classmethod
    def constant(cls, value: Number, d: int) -> Jet2:
        """A jet with zero derivatives (its shape is that of ``value``)."""
        shape = np.shape(bounds(value)[0])
        value = value if isinstance(value, Interval) else np.asarray(value, dtype=float)
        return cls(value, zeros_like_number(value, (*shape, d)), zeros_like_number(value, (*shape, d, d)))

    def __add__(self, other: Any) -> Jet2:
        if isinstance(other, Jet2):
            return Jet2(self.value + other.value, self.grad + other.grad, self.hess + other.hess)
        return Jet2(self.value + other, self.grad, self.hess)

    __radd__ = __add__

    def __neg__(self) -> Jet2:
        return Jet2(-self.value, -self.grad, -self.hess)

    def __sub__(self, other: Any) -> Jet2:
        return self + (-other)

    def __rsub__(self, other: Any) -> Jet2:
        return (-self) + other

    def __mul__(self, other: Any) -> Jet2:
        if isinstance(other, Jet2):
            u, v = self, other
            value = u.value * v.value
            grad = u.grad * expand(v.value, -1) + expand(u.value, -1) * v.grad
            hess = (
                u.hess * expand(expand(v.value, -1), -1)
                + _outer(u.grad, v.grad)
                + _outer(v.grad, u.grad)
                + expand(expand(u.value, -1), -1) * v.hess
            )
            return Jet2(value, grad, hess)
        if isinstance(other, Interval):
            return self * Jet2.constant(other, self.d)
        c = np.asarray(other, dtype=float)
        return Jet2(self.value * c, self.grad * c[..., None], self.hess * c[..., None, None])

    __rmul__ = __mul__

    def __truediv__(self, other: float) -> Jet2:
        if isinstance(other, (Jet2, Interval)):
            raise NotImplementedError("division by a jet or an interval is not needed here")
        return self * (1.0 / float(other))

    def __pow__(self, exponent: int) -> Jet2:
        """u^k with (u^k)' = k u^(k-1) u' and (u^k)'' = k u^(k-1) u'' + k (k-1) u^(k-2) u' u'^T;
        the powers of the value are exact interval powers."""
        if not isinstance(exponent, (int, np.integer)) or exponent < 0:
            raise ValueError("only integer powers >= 0 are supported")
        k = int(exponent)
        if k == 0:
            return Jet2.constant(power(self.value, 0), self.d)
        if k == 1:
            return self
        first = power(self.value, k - 1) * float(k)
        second = power(self.value, k - 2) * float(k * (k - 1))
        grad = expand(first, -1) * self.grad
        hess = expand(expand(first, -1), -1) * self.hess + expand(expand(second, -1), -1) * _outer(self.grad, self.grad)
        return Jet2(power(self.value, k), grad, hess)

    def sin(self) -> Jet2:
        s, c = sin(self.value), cos(self.value)
        return Jet2(
            s,
            expand(c, -1) * self.grad,
            expand(expand(c, -1), -1) * self.hess - expand(expand(s, -1), -1) * _outer(self.grad, self.grad),
        )

    def cos(self) -> Jet2:
        s, c = sin(self.value), cos(self.value)
        return Jet2(
            c,
            -(expand(s, -1) * self.grad),
            -(expand(expand(s, -1), -1) * self.hess) - expand(expand(c, -1), -1) * _outer(self.grad, self.grad),
        )


class JetOps:
    """The ``ops`` of a system's one definition (tubeplan.systems.backends) for Jet2 components:
    sin and cos; floats pass through (a system's constant entries)."""

    @staticmethod
    def sin(a: Any) -> Any:
        return a.sin() if isinstance(a, (Jet2, Interval)) else np.sin(a)

    @staticmethod
    def cos(a: Any) -> Any:
        return a.cos() if isinstance(a, (Jet2, Interval)) else np.cos(a)

    def vector(self, entries, like):
        return list(entries)

    def matrix(self, rows, like):
        return [list(row) for row in rows]

    def relu_mlp(self, inputs, layers):
        raise NotImplementedError(
            "relu_mlp: a ReLU network has no second derivative; the jet enclosure "
            "needs smooth dynamics (sin, cos and polynomials)"
        )


JET_OPS = JetOps()


def as_jet(entry: Any, d: int, shape: tuple[int, ...], interval: bool) -> Jet2:
    """A system's entry (a Jet2 or a plain float) as a Jet2 of batch shape ``shape``."""
    if isinstance(entry, Jet2):
        return entry
    value = np.full(shape, float(entry))
    return Jet2.constant(Interval(value) if interval else value, d)


def stack_jets(entries: Sequence[Jet2], axis: int = -1) -> Jet2:
    """Stack jets of one batch shape along a new batch axis (counted in the value's axes)."""
    ndim = np.ndim(bounds(entries[0].value)[0])
    axis = axis % (ndim + 1)
    return Jet2(
        stack([e.value for e in entries], axis),
        stack([e.grad for e in entries], axis),
        stack([e.hess for e in entries], axis),
    )

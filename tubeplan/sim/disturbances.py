"""Bounded disturbance signals w(t) for batched closed-loop runs; every one obeys ||w|| <= sigma.

A disturbance is called as ``w(t, x)`` with a time and the current batch of states
(batch, n) and returns (batch, p).  Signals are drawn once at construction from a seed,
so a run is reproducible and a signal can be evaluated at any time (RK4 stage times
included).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


def random_unit_vectors(rng: np.random.Generator, count: int, dim: int) -> np.ndarray:
    """Directions uniform on the unit sphere in R^dim, shape (count, dim)."""
    vectors = rng.standard_normal((count, dim))
    norms = np.linalg.norm(vectors, axis=1, keepdims=True)
    while np.any(norms == 0.0):  # measure zero, but keep the bound exact
        vectors = np.where(norms == 0.0, rng.standard_normal((count, dim)), vectors)
        norms = np.linalg.norm(vectors, axis=1, keepdims=True)
    return vectors / norms


def _check_bound(sigma: float) -> float:
    sigma = float(sigma)
    if not np.isfinite(sigma) or sigma < 0:
        raise ValueError(f"disturbance bound sigma must be finite and >= 0, got {sigma}")
    return sigma


def _clip_to_ball(w: np.ndarray, sigma: float) -> np.ndarray:
    # Rounding can put a norm a few ulps above sigma; scale those back so the bound is exact.
    norms = np.linalg.norm(w, axis=-1, keepdims=True)
    scale = np.where(norms > sigma, sigma / np.maximum(norms, np.finfo(float).tiny), 1.0)
    return w * scale


@dataclass
class ZeroDisturbance:
    """w = 0."""

    runs: int
    dim: int
    sigma: float = 0.0

    def __call__(self, t: float, x: np.ndarray) -> np.ndarray:
        return np.zeros((self.runs, self.dim))


@dataclass
class PaperProtocolDisturbance:
    """The paper's protocol: piecewise constant; each piece lasts U[0, max_piece] s, has norm
    U[min_norm, sigma] and a direction uniform on the sphere (a random sign when p = 1)."""

    runs: int
    dim: int
    sigma: float
    horizon: float
    seed: int = 0
    max_piece: float = 1.0
    min_norm: float = 0.1
    starts: np.ndarray = field(init=False, repr=False)
    """(runs, pieces) start time of each piece, padded with +inf."""
    values: np.ndarray = field(init=False, repr=False)
    """(runs, pieces, p) value of each piece."""

    def __post_init__(self) -> None:
        self.sigma = _check_bound(self.sigma)
        if self.min_norm < 0:
            raise ValueError(f"min_norm must be >= 0, got {self.min_norm}")
        # Below the protocol's floor of 0.1 the norms are drawn from [0, sigma].
        self.min_norm = min(self.min_norm, self.sigma)
        if self.max_piece <= 0 or self.horizon <= 0:
            raise ValueError("max_piece and horizon must be positive")
        rng = np.random.default_rng(self.seed)
        starts: list[np.ndarray] = []
        durations: list[np.ndarray] = []
        covered = np.zeros(self.runs)
        while np.any(covered <= self.horizon):
            duration = rng.uniform(0.0, self.max_piece, self.runs)
            starts.append(covered.copy())
            durations.append(duration)
            covered = covered + duration
        self.starts = np.stack(starts, axis=1)
        pieces = self.starts.shape[1]
        norms = rng.uniform(self.min_norm, self.sigma, (self.runs, pieces, 1))
        directions = random_unit_vectors(rng, self.runs * pieces, self.dim).reshape(self.runs, pieces, self.dim)
        self.values = _clip_to_ball(norms * directions, self.sigma)
        self.durations = np.stack(durations, axis=1)

    def __call__(self, t: float, x: np.ndarray) -> np.ndarray:
        index = np.sum(self.starts <= t, axis=1) - 1
        return self.values[np.arange(self.runs), np.maximum(index, 0)]


@dataclass
class ConstantDisturbance:
    """A constant push of norm ``sigma``: along ``direction`` for every run, or along a random
    direction per run when ``direction`` is None."""

    runs: int
    dim: int
    sigma: float
    direction: np.ndarray | None = None
    seed: int = 0

    def __post_init__(self) -> None:
        self.sigma = _check_bound(self.sigma)
        if self.direction is None:
            directions = random_unit_vectors(np.random.default_rng(self.seed), self.runs, self.dim)
        else:
            direction = np.asarray(self.direction, dtype=float).reshape(self.dim)
            norm = np.linalg.norm(direction)
            if not np.isfinite(norm) or norm == 0:
                raise ValueError("constant disturbance direction must be finite and non-zero")
            directions = np.broadcast_to(direction / norm, (self.runs, self.dim))
        self.value = _clip_to_ball(self.sigma * directions, self.sigma)

    def __call__(self, t: float, x: np.ndarray) -> np.ndarray:
        return self.value.copy()


@dataclass
class SinusoidalWind:
    """A gusting wind w(t) = sigma d (mean + (1 - mean) sin(2 pi frequency t + phase)), with d a
    random unit direction and phase per run; ``mean`` in [0, 1] is the steady part, so
    ||w(t)|| <= sigma at all times."""

    runs: int
    dim: int
    sigma: float
    frequency: float = 0.5
    mean: float = 0.5
    seed: int = 0

    def __post_init__(self) -> None:
        self.sigma = _check_bound(self.sigma)
        if not 0.0 <= self.mean <= 1.0:
            raise ValueError(f"wind mean fraction must lie in [0, 1], got {self.mean}")
        if not np.isfinite(self.frequency) or self.frequency < 0:
            raise ValueError(f"wind frequency must be finite and >= 0, got {self.frequency}")
        rng = np.random.default_rng(self.seed)
        self.directions = random_unit_vectors(rng, self.runs, self.dim)
        self.phases = rng.uniform(0.0, 2 * np.pi, self.runs)

    def __call__(self, t: float, x: np.ndarray) -> np.ndarray:
        gust = self.mean + (1.0 - self.mean) * np.sin(2 * np.pi * self.frequency * t + self.phases)
        return _clip_to_ball(self.sigma * gust[:, None] * self.directions, self.sigma)


DISTURBANCE_KINDS = ("paper", "constant", "wind", "none")


def make_disturbance(kind: str, runs: int, dim: int, sigma: float, horizon: float, seed: int = 0):
    """Build a disturbance by name: ``paper``, ``constant``, ``wind`` or ``none``."""
    if kind == "paper":
        return PaperProtocolDisturbance(runs, dim, sigma, horizon, seed=seed)
    if kind == "constant":
        return ConstantDisturbance(runs, dim, sigma, seed=seed)
    if kind == "wind":
        return SinusoidalWind(runs, dim, sigma, seed=seed)
    if kind == "none":
        return ZeroDisturbance(runs, dim)
    raise ValueError(f"unknown disturbance {kind!r}; known: {', '.join(DISTURBANCE_KINDS)}")

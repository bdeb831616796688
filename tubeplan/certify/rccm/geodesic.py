"""The online RCCM controller: a geodesic from x* to x under M(x) = W(x)^-1, then
u = u* + integral over s of K(gamma(s)) dgamma/ds, K = Y W^-1 (Manchester and Slotine 2017,
Zhao et al. 2022).

The geodesic is a Chebyshev pseudospectral NLP (Leung and Manchester 2017): gamma(s) =
sum_k c_k T_k(2 s - 1) of degree D, energy by Clenshaw-Curtis quadrature on Chebyshev-Gauss-Lobatto
nodes, endpoints as linear constraints, solved by CasADi/Ipopt and warm-started from the previous
call of the same batch row.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

from tubeplan.certify.rccm.polynomial import PolynomialBasis
from tubeplan.systems.base import ControlAffineSystem


def clenshaw_curtis(nodes: int) -> tuple[np.ndarray, np.ndarray]:
    """Chebyshev-Gauss-Lobatto nodes s_j in [0, 1] (ascending) and Clenshaw-Curtis weights
    (exact for polynomials of degree <= nodes - 1)."""
    N = nodes - 1
    theta = np.pi * np.arange(nodes) / N
    t = -np.cos(theta)  # ascending on [-1, 1]
    weights = np.zeros(nodes)
    for j in range(nodes):
        total = 0.0
        for k in range(0, N // 2 + 1):
            b = 1.0 if k in (0, N / 2) else 2.0
            total += b / (1 - 4 * k * k) * np.cos(2 * k * theta[j])
        c = 1.0 if j in (0, N) else 2.0
        weights[j] = c / N * total
    return (t + 1) / 2, weights / 2  # map to s in [0, 1]


def chebyshev_matrices(degree: int, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """T_k(2 s - 1) and d/ds T_k(2 s - 1) at the nodes: (len(s), degree + 1) each."""
    t = 2 * s - 1
    T = np.zeros((len(s), degree + 1))
    dT = np.zeros_like(T)  # d/dt
    T[:, 0] = 1.0
    if degree >= 1:
        T[:, 1] = t
        dT[:, 1] = 1.0
    for k in range(2, degree + 1):
        T[:, k] = 2 * t * T[:, k - 1] - T[:, k - 2]
        dT[:, k] = 2 * T[:, k - 1] + 2 * t * dT[:, k - 1] - dT[:, k - 2]
    return T, 2 * dT


def geodesic_ipopt_options(tol: float, max_iter: int, **extra: Any) -> dict[str, Any]:
    """Ipopt options of a geodesic solve: quiet, warm-started from the previous call's curve
    (a small initial barrier and bound pushes keep the warm start where it was)."""
    return {
        "ipopt.print_level": 0,
        "print_time": False,
        "ipopt.sb": "yes",
        "ipopt.tol": tol,
        "ipopt.max_iter": max_iter,
        "ipopt.warm_start_init_point": "yes",
        "ipopt.mu_init": 1e-4,
        "ipopt.warm_start_bound_push": 1e-9,
        "ipopt.warm_start_slack_bound_push": 1e-9,
        "ipopt.warm_start_mult_bound_push": 1e-9,
        **extra,
    }


@dataclass
class GeodesicStatistics:
    calls: int = 0
    solves: int = 0
    failures: int = 0
    """Solves where Ipopt did not converge; the straight line is used instead."""
    iterations: list[int] = field(default_factory=list)


class GeodesicController:
    """u(x, x*, u*) with x, x* (n,) or (batch, n) and u* (m,) or (batch, m)."""

    sample_and_hold = True
    """One geodesic per control period: the simulator holds u over each step (a digital
    controller at the simulation rate), as RCCM controllers run in practice."""
    closed_form = False
    _constant_gain: np.ndarray | None = None

    def __init__(
        self,
        system: ControlAffineSystem,
        basis: PolynomialBasis,
        W_coefficients: np.ndarray,
        Y_coefficients: np.ndarray,
        degree: int = 4,
        nodes: int = 9,
        tol: float = 1e-8,
        max_iter: int = 100,
        solve_constant_metric: bool = False,
    ) -> None:
        self.system = system
        self.n, self.m = system.n, system.m
        self.degree = degree
        s, weights = clenshaw_curtis(nodes)
        T, dT = chebyshev_matrices(degree, s)
        n, m = self.n, self.m
        self.nodes = nodes
        self._T, self._dT = T, dT
        self._basis = basis
        self._W_coefficients = np.asarray(W_coefficients, dtype=float)
        self._Y_coefficients = np.asarray(Y_coefficients, dtype=float)
        # Decision variables: the curve's coefficients and, per node, v_j = M(gamma_j) dgamma_j,
        # tied to the curve by the polynomial constraint W(gamma_j) v_j = dgamma_j.  This keeps
        # every expression polynomial (a symbolic W^-1 makes Ipopt's Hessian ten times dearer).
        coefficients = ca.SX.sym("c", n, degree + 1)
        v = ca.SX.sym("v", n, nodes)
        endpoints = ca.SX.sym("p", 2 * n)  # [x*, x]
        energy = 0
        feedback = ca.SX.zeros(m, 1)
        residuals, inside = [], []
        for j in range(nodes):
            gamma = ca.mtimes(coefficients, ca.DM(T[j]))
            tangent = ca.mtimes(coefficients, ca.DM(dT[j]))
            monomials = basis.casadi_values(gamma)
            W = sum(mk * ca.DM(Wk) for mk, Wk in zip(monomials, self._W_coefficients))
            Y = sum(mk * ca.DM(Yk) for mk, Yk in zip(monomials, self._Y_coefficients))
            residuals.append(ca.mtimes(W, v[:, j]) - tangent)
            inside.append(ca.vertcat(*[gamma[i] for i in basis.states]))
            energy += weights[j] * ca.dot(tangent, v[:, j])
            feedback += weights[j] * ca.mtimes(Y, v[:, j])  # K dgamma = Y W^-1 dgamma
        T0, T1 = ca.DM(T[0]), ca.DM(T[-1])
        boundary = ca.vertcat(ca.mtimes(coefficients, T0) - endpoints[:n], ca.mtimes(coefficients, T1) - endpoints[n:])
        flat = ca.vertcat(ca.vec(coefficients), ca.vec(v))
        self._solver = ca.nlpsol(
            "geodesic",
            "ipopt",
            {"x": flat, "p": endpoints, "f": energy, "g": ca.vertcat(boundary, *residuals, *inside)},
            geodesic_ipopt_options(tol, max_iter),
        )
        self._feedback = ca.Function("feedback", [flat], [feedback, energy])
        # Equalities, then the metric states of the curve kept inside X (where W is certified).
        equalities = 2 * n + n * nodes
        low = system.X.low[list(basis.states)]
        high = system.X.high[list(basis.states)]
        self._lbg = np.concatenate([np.zeros(equalities), np.tile(low, nodes)])
        self._ubg = np.concatenate([np.zeros(equalities), np.tile(high, nodes)])
        self._warm: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        self.stats = GeodesicStatistics()
        self.closed_form = basis.degree == 0 and not solve_constant_metric
        """A constant metric (degree 0): its geodesic is the straight line, so u = u* + Y W^-1 (x - x*)
        exactly, without the NLP (``solve_constant_metric=True`` solves it anyway, to time it)."""
        self._constant_gain = (
            np.linalg.solve(self._W_coefficients[0], self._Y_coefficients[0].T).T if basis.degree == 0 else None
        )

    def straight_line(self, x_ref: np.ndarray, x: np.ndarray) -> np.ndarray:
        """The NLP's variables for x* + s (x - x*): Chebyshev coefficients and v_j = M dgamma_j."""
        c = np.zeros((self.n, self.degree + 1))
        c[:, 0] = (x + x_ref) / 2
        if self.degree >= 1:
            c[:, 1] = (x - x_ref) / 2
        gamma = (c @ self._T.T).T  # (nodes, n)
        tangent = (c @ self._dT.T).T
        W = np.einsum("jk,kab->jab", self._basis.values(gamma), self._W_coefficients)
        v = np.linalg.solve(W, tangent[..., None])[..., 0]
        return np.concatenate([c.ravel(order="F"), v.T.ravel(order="F")])

    def geodesic(self, x: np.ndarray, x_ref: np.ndarray, row: int = 0) -> tuple[np.ndarray, float]:
        """The NLP's solution for the geodesic from x_ref to x (coefficients, then v) and its energy."""
        warm = self._warm.get(row)
        if warm is None:
            guess, multipliers = self.straight_line(x_ref, x), np.zeros(len(self._lbg))
        else:
            guess, multipliers = warm
        solution = self._solver(
            x0=guess, lam_g0=multipliers, p=np.concatenate([x_ref, x]), lbg=self._lbg, ubg=self._ubg
        )
        self.stats.solves += 1
        info = self._solver.stats()
        self.stats.iterations.append(int(info.get("iter_count", -1)))
        if info.get("success", False):
            flat = np.asarray(solution["x"]).ravel()
            self._warm[row] = (flat, np.asarray(solution["lam_g"]).ravel())
        else:
            self.stats.failures += 1
            flat = self.straight_line(x_ref, x)
            self._warm.pop(row, None)
        energy = float(self._feedback(flat)[1])
        return flat, energy

    def _one(self, x: np.ndarray, x_ref: np.ndarray, u_ref: np.ndarray, row: int) -> np.ndarray:
        self.stats.calls += 1
        if np.allclose(x, x_ref, rtol=0.0, atol=1e-12):
            return np.array(u_ref, dtype=float)
        if self.closed_form:
            assert self._constant_gain is not None
            return u_ref + self._constant_gain @ (x - x_ref)
        solution, _ = self.geodesic(x, x_ref, row)
        return u_ref + np.asarray(self._feedback(solution)[0]).ravel()

    def curve(self, solution: np.ndarray, s: np.ndarray) -> np.ndarray:
        """gamma(s) (len(s), n) from a solution of :meth:`geodesic`."""
        c = solution[: self.n * (self.degree + 1)].reshape(self.n, self.degree + 1, order="F")
        return (c @ chebyshev_matrices(self.degree, np.asarray(s, dtype=float))[0].T).T

    def __call__(self, x: np.ndarray, x_ref: np.ndarray, u_ref: np.ndarray) -> np.ndarray:
        x, x_ref, u_ref = (np.asarray(a, dtype=float) for a in (x, x_ref, u_ref))
        if x.ndim == 1:
            return self._one(x, x_ref, u_ref, 0)
        x_ref = np.broadcast_to(x_ref, x.shape)
        u_ref = np.broadcast_to(u_ref, (x.shape[0], self.m))
        return np.stack([self._one(x[i], x_ref[i], u_ref[i], i) for i in range(x.shape[0])])

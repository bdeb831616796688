"""An NLP written as a sum of small local terms, with its derivatives assembled from theirs.

A trajectory optimisation is a sum of terms that each read a few decision variables: one
interval's dynamics reads x_k, u_k, its time scale and x_k+1; an obstacle constraint reads one
point's position (and its dual multipliers).  Differentiating the whole problem symbolically
(CasADi SX) costs seconds to build for a few hundred knots; differentiating an MX graph of
mapped functions builds fast but evaluates its Hessian several times slower per Ipopt
iteration.  Here each kind of term is differentiated once, as a small SX function of its local
variables; the gradient, the Jacobian and the (upper-triangular) Hessian of the Lagrangian are
then assembled from the terms' own derivatives at their variables' global indices: an MX graph
of a few mapped SX functions and constant sparse summations.  Building costs little more than
writing the constraints down, and an evaluation costs about as much as the expanded SX
problem's.

A term is ``fun(v, d) -> (r,)``: ``v`` its local variables (a row of ``indices``, global
positions in the decision vector, no index twice), ``d`` constant data of the instance (a row
of ``data``).  Constraint terms stack their rows instance after instance; objective terms add
the sum of their outputs to the cost.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import cast

import casadi as ca
import numpy as np


@dataclass
class _Term:
    fun: ca.Function
    indices: np.ndarray  # (K, nv)
    data: np.ndarray  # (K, nd)
    rows: int  # outputs per instance
    offset: int = 0  # first g row (constraint terms)


def _sx_nonzeros(expr: ca.SX) -> list[ca.SX]:
    """The nonzeros of ``expr``; casadi's stubs type them as SXElem, which its vertcat accepts at
    runtime but whose overloads do not list, so this casts (the stubs are narrower than the API)."""
    return cast(list[ca.SX], expr.nonzeros())


def _local_derivatives(
    fun: ca.Function, nv: int, nd: int, rows: int, hessian: bool
) -> tuple[ca.Function, np.ndarray, np.ndarray, ca.Function | None, np.ndarray, np.ndarray]:
    """The nonzeros of d fun / d v (with their (row, var) positions) and of the upper triangle of
    the Hessian of sigma^T fun (with their (var, var) positions), as functions of (v, d[, sigma])."""
    v, d, sigma = ca.SX.sym("v", nv), ca.SX.sym("d", nd), ca.SX.sym("sigma", rows)
    out = fun(v, d)
    jac = ca.jacobian(out, v)
    jac_rows, jac_cols = jac.sparsity().get_triplet()
    jac_fun = ca.Function("local_jac", [v, d], [ca.vertcat(*_sx_nonzeros(jac)) if jac.nnz() else ca.SX(0, 1)])
    if not hessian:
        return (
            jac_fun,
            np.array(jac_rows, dtype=int),
            np.array(jac_cols, dtype=int),
            None,
            np.zeros(0, int),
            np.zeros(0, int),
        )
    hess = ca.triu(ca.hessian(ca.dot(sigma, out), v)[0])
    hess_rows, hess_cols = hess.sparsity().get_triplet()
    hess_fun = ca.Function(
        "local_hess", [v, d, sigma], [ca.vertcat(*_sx_nonzeros(hess)) if hess.nnz() else ca.SX(0, 1)]
    )
    return (
        jac_fun,
        np.array(jac_rows, dtype=int),
        np.array(jac_cols, dtype=int),
        hess_fun,
        np.array(hess_rows, dtype=int),
        np.array(hess_cols, dtype=int),
    )


def _gather(w: ca.MX, indices: np.ndarray) -> ca.MX:
    """The (nv, K) matrix of w[indices[k, :]] as its columns."""
    K, nv = indices.shape
    return ca.reshape(w[indices.ravel().tolist()], nv, K)


def _summed(rows: np.ndarray, cols: np.ndarray, values: ca.MX, shape: tuple[int, int]) -> ca.MX:
    """A sparse matrix from triplets with symbolic values, duplicates summed: a constant sparse
    summation matrix maps the values onto the unique (row, col) pairs in column-major order,
    the order of the matrix's nonzeros."""
    if len(rows) == 0:
        return ca.MX(*shape)
    keys = cols.astype(np.int64) * shape[0] + rows
    unique, inverse = np.unique(keys, return_inverse=True)
    summing = ca.DM(
        ca.Sparsity.triplet(len(unique), len(keys), inverse.tolist(), list(range(len(keys)))), np.ones(len(keys))
    )
    sparsity = ca.Sparsity.triplet(shape[0], shape[1], (unique % shape[0]).tolist(), (unique // shape[0]).tolist())
    return ca.MX(sparsity, ca.mtimes(summing, values))


class LocalNLP:
    """Collects constraint and objective terms over a decision vector of ``size`` entries."""

    def __init__(self, size: int):
        self.size = size
        self.w = ca.MX.sym("w", size)
        self._constraints: list[_Term] = []
        self._objectives: list[_Term] = []
        self.rows = 0

    def constraint(self, fun: ca.Function, indices: np.ndarray, data: np.ndarray | None = None) -> slice:
        """Add ``fun`` at every row of ``indices``; returns the g rows it fills (instance-major)."""
        term = self._term(fun, indices, data)
        term.offset = self.rows
        self._constraints.append(term)
        self.rows += term.rows * len(term.indices)
        return slice(term.offset, self.rows)

    def objective(self, fun: ca.Function, indices: np.ndarray, data: np.ndarray | None = None) -> None:
        """Add the sum of ``fun``'s outputs at every row of ``indices`` to the cost."""
        self._objectives.append(self._term(fun, indices, data))

    @staticmethod
    def _term(fun: ca.Function, indices: np.ndarray, data: np.ndarray | None) -> _Term:
        indices = np.atleast_2d(np.asarray(indices, dtype=int))
        data = np.zeros((len(indices), 0)) if data is None else np.atleast_2d(np.asarray(data, dtype=float))
        if len(data) != len(indices):
            raise ValueError("one data row per instance")
        return _Term(fun, indices, data, int(fun.size1_out(0)))

    def build(self) -> dict[str, ca.MX | ca.Function]:
        """f, g (MX expressions over mapped local functions) and the functions Ipopt's interface
        takes: grad_f (x, p) -> (f, grad), jac_g (x, p) -> (g, jac), hess_lag (x, p, lam_f,
        lam_g) -> triu(Hessian)."""
        w, n = self.w, self.size
        p = ca.MX.sym("p", 0)
        lam_f, lam_g = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", self.rows)
        g_parts, jac_rows, jac_cols, jac_values = [], [], [], []
        hess_rows, hess_cols, hess_values = [], [], []
        for term in self._constraints:
            K, nv = term.indices.shape
            V, D = _gather(w, term.indices), ca.DM(term.data.T)
            g_parts.append(ca.vec(term.fun.map(K)(V, D)))
            jfun, jr, jc, hfun, hr, hc = _local_derivatives(term.fun, nv, term.data.shape[1], term.rows, True)
            instance = np.arange(K)[:, None]
            if len(jr):
                jac_values.append(ca.vec(jfun.map(K)(V, D)))
                jac_rows.append((term.offset + instance * term.rows + jr[None, :]).ravel())
                jac_cols.append(term.indices[:, jc].ravel())
            if len(hr):
                # _local_derivatives returns a Hessian function whenever hessian=True (as above)
                assert hfun is not None
                sigma = ca.reshape(lam_g[term.offset : term.offset + K * term.rows], term.rows, K)
                hess_values.append(ca.vec(hfun.map(K)(V, D, sigma)))
                hess_rows.append(term.indices[:, hr].ravel())
                hess_cols.append(term.indices[:, hc].ravel())
        f = ca.MX(0)
        grad_cols, grad_values = [], []
        for term in self._objectives:
            K, nv = term.indices.shape
            V, D = _gather(w, term.indices), ca.DM(term.data.T)
            f += ca.sum2(ca.sum1(term.fun.map(K)(V, D)))
            vs, ds = ca.SX.sym("v", nv), ca.SX.sym("d", term.data.shape[1])
            summed = ca.Function("summed", [vs, ds], [ca.sum1(term.fun(vs, ds))])
            jfun, _, jc, hfun, hr, hc = _local_derivatives(summed, nv, term.data.shape[1], 1, True)
            if len(jc):
                grad_values.append(ca.vec(jfun.map(K)(V, D)))
                grad_cols.append(term.indices[:, jc].ravel())
            if len(hr):
                # _local_derivatives returns a Hessian function whenever hessian=True (as above)
                assert hfun is not None
                hess_values.append(ca.vec(hfun.map(K)(V, D, ca.repmat(lam_f, 1, K))))
                hess_rows.append(term.indices[:, hr].ravel())
                hess_cols.append(term.indices[:, hc].ravel())
        g = ca.vertcat(*g_parts) if g_parts else ca.MX(0, 1)

        def stacked(parts: list) -> ca.MX:
            return ca.vertcat(*parts) if parts else ca.MX(0, 1)

        def joined(parts: list) -> np.ndarray:
            return np.concatenate(parts) if parts else np.zeros(0, dtype=int)

        jac = _summed(joined(jac_rows), joined(jac_cols), stacked(jac_values), (self.rows, n))
        grad = _summed(joined(grad_cols), np.zeros(len(joined(grad_cols)), dtype=int), stacked(grad_values), (n, 1))
        rows, cols = joined(hess_rows), joined(hess_cols)
        upper_rows, upper_cols = np.minimum(rows, cols), np.maximum(rows, cols)
        hess = _summed(upper_rows, upper_cols, stacked(hess_values), (n, n))
        return {
            "f": f,
            "g": g,
            # Ipopt's interface reads the gradient as a dense vector
            "grad_f": ca.Function("grad_f", [w, p], [f, ca.densify(grad)]),
            "jac_g": ca.Function("jac_g", [w, p], [g, jac]),
            "hess_lag": ca.Function("hess_lag", [w, p, lam_f, lam_g], [hess]),
        }


__all__ = ["LocalNLP"]

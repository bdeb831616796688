"""The certificate's matrix conditions C1..C4 (docs/design.md section 4), batched with torch.func.

Per sample (x, x*, u*, w):  u = controller(x, x*, u*), K = du/dx, A = d/dx [f + B u + Bw w]
with u and w held fixed, Acl = A + B K, Ccl = C + D K, Wdot = dW/dx . xdot, M = W^-1,
Mdot = -M Wdot M, and

    C1 = [[Acl^T M + M Acl + Mdot + lambda M, M Bw], [Bw^T M, -mu I]]          (<= 0)
    C2 = [[lambda M - Ccl^T Ccl / alpha, 0], [0, (alpha - mu) I]]               (>= 0)
    C3 = Bp^T (-d_f W + df/dx W + W df/dx^T + 2 lambda W) Bp                     (< 0)
    C4_j = Bp^T (d_bj W - dbj/dx W - W dbj/dx^T) Bp                             (= 0)

and the exact per-sample quantities of section 5: Q (the C1 block), mu_i = lambda_max(Bw^T M
(-Q)^-1 M Bw) where Q < 0, and b_i = lambda_max(Ccl W Ccl^T) / lambda.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from torch.func import jacfwd, jacrev, jvp, vmap

from tubeplan.systems.base import ControlAffineSystem, OutputMap


def annihilator(system: ControlAffineSystem) -> np.ndarray:
    """B_perp (n, n - m): the unit vectors of the unactuated states.

    Valid when B's non-zero rows form an invertible m x m block (true for the paper's
    systems); then B_perp^T B(x) = 0 for every x.
    """
    actuated = system.actuated_states
    if len(actuated) != system.m:
        raise NotImplementedError(f"{system.name}: B has {len(actuated)} non-zero rows for {system.m} inputs")
    unactuated = [i for i in range(system.n) if i not in actuated]
    return np.eye(system.n)[:, unactuated]


@dataclass
class SampleTerms:
    """Batched per-sample quantities, batch shape (N,)."""

    u: torch.Tensor  # (N, m)
    K: torch.Tensor  # (N, m, n)
    A: torch.Tensor  # (N, n, n)
    B: torch.Tensor  # (N, n, m)
    Bw: torch.Tensor  # (N, n, p)
    W: torch.Tensor  # (N, n, n)
    M: torch.Tensor  # (N, n, n)
    Wdot: torch.Tensor  # (N, n, n)
    Q: torch.Tensor  # (N, n, n): Acl^T M + M Acl + Mdot + lambda M

    @property
    def Acl(self) -> torch.Tensor:
        return self.A + self.B @ self.K


def _sym(a: torch.Tensor) -> torch.Tensor:
    return 0.5 * (a + a.transpose(-1, -2))


def sample_terms(system, metric, controller, x, x_ref, u_ref, w, lam: float, gain=None) -> SampleTerms:
    """Evaluate the closed-loop quantities at a batch of samples (N, n), (N, n), (N, m), (N, p).

    K is du/dx of ``controller`` by autograd, or ``gain(x)`` (n,) -> (m, n) where the
    controller's differential gain is given directly (RCCM-P: K(x) = Y(x) W(x)^-1 along the
    geodesic, whatever x*).
    """

    def per_sample(xi, xri, uri, wi):
        if gain is None:

            def control(z):
                u = controller(z, xri, uri)
                return u, u

            K, u = jacrev(control, has_aux=True)(xi)
        else:
            K, u = gain(xi), controller(xi, xri, uri)

        def closed_rate(z):  # u and w held fixed: A = d xdot / dx
            rate = system.xdot(z, u, wi)
            return rate, rate

        A, xdot = jacfwd(closed_rate, has_aux=True)(xi)
        A = A.to(xi.dtype)  # jacfwd returns float64 for rows that are constant in x
        W, Wdot = jvp(metric, (xi,), (xdot,))  # directional derivative along the closed loop
        return u, K, A, system.B(xi), system.Bw(xi), W, Wdot

    u, K, A, B, Bw, W, Wdot = vmap(per_sample)(x, x_ref, u_ref, w)
    M = torch.linalg.inv(W)
    M = _sym(M)
    Mdot = -M @ Wdot @ M
    Acl = A + B @ K
    Q = _sym(Acl.transpose(-1, -2) @ M + M @ Acl + Mdot + lam * M)
    return SampleTerms(u=u, K=K, A=A, B=B, Bw=Bw, W=W, M=M, Wdot=Wdot, Q=Q)


def c1_matrix(terms: SampleTerms, mu: torch.Tensor | float) -> torch.Tensor:
    """(N, n + p, n + p); must be <= 0."""
    MBw = terms.M @ terms.Bw
    p = terms.Bw.shape[-1]
    eye = torch.eye(p, dtype=terms.M.dtype, device=terms.M.device).expand(terms.M.shape[0], p, p)
    top = torch.cat([terms.Q, MBw], dim=-1)
    bottom = torch.cat([MBw.transpose(-1, -2), -mu * eye], dim=-1)
    return torch.cat([top, bottom], dim=-2)


def closed_loop_output(terms: SampleTerms, output: OutputMap) -> torch.Tensor:
    """Ccl = C + D K, (N, k, n)."""
    C = torch.as_tensor(output.C, dtype=terms.K.dtype)
    D = torch.as_tensor(output.D, dtype=terms.K.dtype)
    return C + D @ terms.K


def c2_matrix(terms: SampleTerms, output: OutputMap, lam: float, alpha, mu) -> torch.Tensor:
    """(N, n + p, n + p); must be >= 0 (D_cl = 0 for state feedback)."""
    Ccl = closed_loop_output(terms, output)
    N, n = terms.M.shape[0], terms.M.shape[-1]
    p = terms.Bw.shape[-1]
    top_left = lam * terms.M - Ccl.transpose(-1, -2) @ Ccl / alpha
    eye = torch.eye(p, dtype=terms.M.dtype).expand(N, p, p)
    zeros = torch.zeros(N, n, p, dtype=terms.M.dtype)
    top = torch.cat([top_left, zeros], dim=-1)
    bottom = torch.cat([zeros.transpose(-1, -2), (alpha - mu) * eye], dim=-1)
    return _sym(torch.cat([top, bottom], dim=-2))


def ccm_matrices(system: ControlAffineSystem, metric, x: torch.Tensor, lam: float) -> tuple[torch.Tensor, torch.Tensor]:
    """C3 (N, r, r) (must be < 0) and C4 (N, m, r, r) (must be 0), r = n - m."""
    Bp = torch.as_tensor(annihilator(system), dtype=x.dtype)

    def per_sample(xi):
        f = system.f(xi)
        B = system.B(xi)
        W, dfW = jvp(metric, (xi,), (f,))
        dfdx = jacfwd(system.f)(xi).to(xi.dtype)
        dBdx = jacfwd(system.B)(xi).to(xi.dtype)  # (n, m, n)
        c3 = Bp.T @ (-dfW + dfdx @ W + W @ dfdx.T + 2 * lam * W) @ Bp
        c4 = []
        for j in range(B.shape[-1]):
            dbj = dBdx[:, j, :]
            dbW = jvp(metric, (xi,), (B[:, j],))[1]
            c4.append(Bp.T @ (dbW - dbj @ W - W @ dbj.T) @ Bp)
        return _sym(c3), torch.stack(c4)

    return vmap(per_sample)(x)


def schur_mu(terms: SampleTerms, usable: torch.Tensor) -> torch.Tensor:
    """mu_i = lambda_max(Bw^T M (-Q)^-1 M Bw), differentiable, (N,), at the samples where the (N,)
    mask ``usable`` says Q is negative definite; 0 elsewhere (Q is replaced by -I there so that
    the solve stays finite)."""
    eye = torch.eye(terms.Q.shape[-1], dtype=terms.Q.dtype)
    safe_Q = torch.where(usable[:, None, None], terms.Q, -eye)
    MBw = terms.M @ terms.Bw
    inner = MBw.transpose(-1, -2) @ torch.linalg.solve(-safe_Q, MBw)
    mu = torch.linalg.eigvalsh(_sym(inner))[..., -1]
    return torch.where(usable, mu, torch.zeros_like(mu))


def mu_requirement(terms: SampleTerms) -> tuple[torch.Tensor, torch.Tensor]:
    """Per sample: (Q negative definite?, mu_i = lambda_max(Bw^T M (-Q)^-1 M Bw), inf where not)."""
    negative = torch.linalg.eigvalsh(terms.Q)[..., -1] < 0
    mu = schur_mu(terms, negative)
    return negative, torch.where(negative, mu, torch.full_like(mu, float("inf")))


def output_requirement(terms: SampleTerms, output: OutputMap, lam: float) -> torch.Tensor:
    """Per sample b_i = lambda_max(Ccl W Ccl^T) / lambda, (N,)."""
    Ccl = closed_loop_output(terms, output)
    return torch.linalg.eigvalsh(_sym(Ccl @ terms.W @ Ccl.transpose(-1, -2)))[..., -1] / lam

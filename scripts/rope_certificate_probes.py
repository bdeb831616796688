#!/usr/bin/env python
"""What any contraction certificate of the rope must overcome (issue 15, docs/rope.md), measured
before any network is trained:

    .venv/bin/python scripts/rope_certificate_probes.py linear      # constant metric + LQR gain, boxes about hanging
    .venv/bin/python scripts/rope_certificate_probes.py variation   # ||A(x) - A(hanging)||, true rope and learned model
    .venv/bin/python scripts/rope_certificate_probes.py modes       # open-loop modes, PBH controllability, LQR decay

Boxes are ``s * X`` about the hanging state (s the share of X's half-widths); Jacobians are the
CasADi ones of the systems' single definition; seed 0 throughout.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import scipy.linalg

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from tubeplan.files import load_system  # noqa: E402


def jacobians(system, states: np.ndarray) -> np.ndarray:
    """(N, n) -> (N, n, n): df/dx at each state (CasADi)."""
    A = system.casadi_functions["A"]
    zero_u, zero_w = np.zeros(system.m), np.zeros(system.p)
    return np.stack([np.array(A(x, zero_u, zero_w)) for x in states])


def box_samples(system, share: float, count: int, rng: np.random.Generator) -> np.ndarray:
    return system.X.center + share * rng.uniform(-1, 1, (count, system.n)) * system.X.half_width


def linear() -> None:
    rope = load_system("rope")
    x0 = rope.equilibrium_state
    A0, B = jacobians(rope, x0[None])[0], rope.B(x0)
    P = scipy.linalg.solve_continuous_are(A0, B, 10 * np.eye(rope.n), np.eye(rope.m))
    K = -B.T @ P
    closed = A0 + B @ K
    M = scipy.linalg.solve_continuous_lyapunov(closed.T, -np.eye(rope.n))
    lam = 0.25 * 0.5 / np.linalg.eigvalsh(M).max()  # a quarter of the rate M certifies at hanging
    print(f"learned rope, LQR (Q = 10 I, R = I), constant Lyapunov metric, lambda {lam:.4f}")
    rng = np.random.default_rng(0)
    for share in (0.0, 0.005, 0.01, 0.02, 0.05):
        A = jacobians(rope, box_samples(rope, share, 500, rng))
        Q = np.einsum("ij,bjk->bik", M, A + B @ K)
        Q = Q + Q.transpose(0, 2, 1) + 2 * lam * M
        worst = np.linalg.eigvalsh(Q)[:, -1]
        print(f"  box {share:.1%} of X: Q negative definite at {np.mean(worst < 0):.1%} of 500 samples")


def variation() -> None:
    rng = np.random.default_rng(0)
    for name in ("rope_true", "rope"):
        system = load_system(name)
        A0 = jacobians(system, system.equilibrium_state[None])[0]
        for share in (0.005, 0.02, 0.05, 0.2):
            A = jacobians(system, box_samples(system, share, 200, rng))
            gap = np.linalg.norm(A - A0, 2, axis=(1, 2))
            print(
                f"{name}: box {share:.1%} of X: ||A - A(hanging)|| median {np.median(gap):.3g}, max {gap.max():.3g}"
                f" (||A(hanging)|| {np.linalg.norm(A0, 2):.3g})"
            )


def modes() -> None:
    for name in ("rope_true", "rope"):
        system = load_system(name)
        x0 = system.equilibrium_state
        A0, B = jacobians(system, x0[None])[0], system.B(x0)
        values, left = scipy.linalg.eig(A0, left=True, right=False)
        reach = np.linalg.norm(left.conj().T @ B, axis=1) / np.linalg.norm(left, axis=0)
        print(f"{name}: open-loop modes (real, imag, |w' B|)")
        for i in np.argsort(values.real):
            print(f"  {values[i].real:9.4f} {values[i].imag:+9.3f}j  {reach[i]:.2e}")
        for q, r in ((1.0, 1.0), (10.0, 1.0), (100.0, 1.0), (1.0, 0.01)):
            P = scipy.linalg.solve_continuous_are(A0, B, q * np.eye(system.n), r * np.eye(system.m))
            decay = -np.linalg.eigvals(A0 - B @ B.T @ P / r).real.max()
            print(f"  LQR Q = {q:g} I, R = {r:g} I: slowest closed-loop decay {decay:.4f} 1/s")


def main(argv: list[str]) -> int:
    probes = {"linear": linear, "variation": variation, "modes": modes}
    if len(argv) != 1 or argv[0] not in probes:
        print(__doc__)
        return 2
    probes[argv[0]]()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))

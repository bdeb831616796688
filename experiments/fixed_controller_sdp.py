#!/usr/bin/env python
"""A metric solved, not trained, for one output of a learned model's controller held fixed
(issue 27, deliverable 3; docs/verification.md, "A metric solved for the controller", session 17).

With the controller fixed, the closed loop's Jacobian Acl = A + B K is known at every sample pair
(x, x*, u*, w), and C1 multiplied by diag(W, I) on both sides,

    [[Acl W + W Acl^T - Wdot + lambda W, Bw], [Bw^T, -mu I]] <= -margin I,

is linear in a polynomial dual metric W(x) = sum_k m_k(x) W_k and in mu, and so is the output's
C2 normalised to b <= 1 (lambda I - Ccl W Ccl^T >= 0). The sampled SDP minimises mu, so the
output's tube on the SDP's points is sqrt(mu). Each round then draws fresh samples (25% on faces
and corners), measures the solved metric with the verifier's own per-sample requirements, and
adds the worst points (Q not negative definite, or mu or b above the SDP's) as cuts. The figures
printed are sampled: a metric that helped would then go through `tubeplan verify`.

    .venv/bin/python experiments/fixed_controller_sdp.py MODEL OUTPUT [--states 2,3,4,5] [--degree 2]
        [--points 1500] [--margin 0.01] [--rounds 3]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402
import torch  # noqa: E402

from tubeplan.certify.certification.conditions import closed_loop_output, sample_terms  # noqa: E402
from tubeplan.certify.certification.verify import (  # noqa: E402
    certified_tube,
    draw_verification_samples,
    requirements_in_chunks,
)
from tubeplan.certify.models.model_file import load_model  # noqa: E402
from tubeplan.certify.rccm.cutting import triangle_rows, triangle_vector  # noqa: E402
from tubeplan.certify.rccm.polynomial import PolynomialBasis, PolynomialMetric  # noqa: E402
from tubeplan.certify.rccm.problem import symmetric_basis  # noqa: E402

MEASURED = ("position", "input", "vx", "phidot")
W_FLOOR = 1e-3


class FixedControllerSDP:
    """The conic rows of the sampled SDP for one output: unknowns theta = (W coefficients, mu)."""

    def __init__(self, model, output: str, basis: PolynomialBasis, margin: float) -> None:
        self.model, self.output, self.basis, self.margin = model, model.system.output(output), basis, margin
        self.E = symmetric_basis(model.system.n)  # (S, n, n)
        self.unknowns = basis.size * self.E.shape[0] + 1
        self.A: list = []
        self.b: list[np.ndarray] = []
        self.cones: list[int] = []

    def add(self, samples) -> None:
        """C1 (with the margin), C2 (b <= 1) and W >= W_FLOOR I at each sample, (N,) samples."""
        system, lam, n = self.model.system, self.model.lam, self.model.system.n
        terms = sample_terms(
            system, self.model.metric, self.model.controller, samples.x, samples.x_ref, samples.u_ref, samples.w, lam
        )
        Acl, Bw = terms.Acl.detach().numpy(), terms.Bw.detach().numpy()
        xdot = torch.vmap(system.xdot)(samples.x, terms.u, samples.w).detach().numpy()
        Ccl = closed_loop_output(terms, self.output).detach().numpy()
        x, count, p, k, V = samples.x.numpy(), len(samples.x), Bw.shape[-1], Ccl.shape[1], self.unknowns - 1
        states = list(self.basis.states)
        rate = np.einsum("nkd,nd->nk", self.basis.gradient(x), xdot[:, states])  # d m_k / dt along the loop
        W = np.einsum("nk,sij->nijks", self.basis.values(x), self.E).reshape(count, n, n, V)
        Wdot = np.einsum("nk,sij->nijks", rate, self.E).reshape(count, n, n, V)
        AW = np.einsum("nab,nbcv->nacv", Acl, W)
        size = n + p
        c1 = np.zeros((count, size, size, self.unknowns))
        c1[:, :n, :n, :V] = AW + AW.transpose(0, 2, 1, 3) - Wdot + lam * W
        c1[:, n:, n:, -1] = -1.0
        constant = np.zeros((count, size, size))
        constant[:, :n, n:], constant[:, n:, :n] = Bw, Bw.transpose(0, 2, 1)
        eye = triangle_vector(np.eye(size).reshape(1, -1), size)
        self._cone(
            triangle_rows(c1.reshape(count, -1, self.unknowns), size),
            -triangle_vector(constant.reshape(count, -1), size) - self.margin * np.tile(eye, count),
            size,
            count,
        )
        c2 = np.zeros((count, k, k, self.unknowns))
        c2[..., :V] = np.einsum("nab,nbcv,ndc->nadv", Ccl, W, Ccl)
        self._cone(
            triangle_rows(c2.reshape(count, -1, self.unknowns), k),
            lam * np.tile(triangle_vector(np.eye(k).reshape(1, -1), k), count),
            k,
            count,
        )
        floor = np.zeros((count, n, n, self.unknowns))
        floor[..., :V] = W
        self._cone(
            -triangle_rows(floor.reshape(count, -1, self.unknowns), n),
            -W_FLOOR * np.tile(triangle_vector(np.eye(n).reshape(1, -1), n), count),
            n,
            count,
        )

    def _cone(self, A, b: np.ndarray, size: int, count: int) -> None:
        self.A.append(A)
        self.b.append(b)
        self.cones.extend([size] * count)

    def solve(self) -> tuple[str, PolynomialMetric, float]:
        """Clarabel on the rows so far: the status, the metric and mu."""
        import clarabel
        from scipy import sparse

        q = np.zeros(self.unknowns)
        q[-1] = 1.0
        settings = clarabel.DefaultSettings()
        settings.verbose = False
        settings.direct_solve_method = "faer"
        settings.max_threads = 1
        cones = [clarabel.PSDTriangleConeT(size) for size in self.cones]
        A = sparse.vstack(self.A).tocsc()
        solution = clarabel.DefaultSolver(
            sparse.csc_matrix((self.unknowns,) * 2), q, A, np.concatenate(self.b), cones, settings
        ).solve()
        theta = np.asarray(solution.x)
        coefficients = np.einsum("ks,sij->kij", theta[:-1].reshape(self.basis.size, -1), self.E)
        n, m = self.model.system.n, self.model.system.m
        metric = PolynomialMetric(self.basis, torch.as_tensor(coefficients), torch.zeros(self.basis.size, m, n))
        return str(solution.status), metric, float(theta[-1])


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="experiments/fixed_controller_sdp.py", description=__doc__.splitlines()[0])
    parser.add_argument("model")
    parser.add_argument("output")
    parser.add_argument("--states", default="2,3,4,5", help="the states W depends on (indices)")
    parser.add_argument("--degree", type=int, default=2)
    parser.add_argument("--points", type=int, default=1500, help="the first round's samples (half on faces)")
    parser.add_argument("--margin", type=float, default=0.01)
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--check", type=int, default=30000, help="fresh samples per round")
    parser.add_argument("--cuts", type=int, default=400, help="the most points a round adds")
    if not argv:
        print(__doc__)
        return 2
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    model = load_model(args.model)
    system, trained = model.system, model.metric
    states = tuple(int(s) for s in args.states.split(","))
    low, high = system.X.low, system.X.high
    basis = PolynomialBasis(
        states,
        tuple(float(low[i] + high[i]) / 2 for i in states),
        tuple(float(high[i] - low[i]) / 2 for i in states),
        args.degree,
    )
    sdp = FixedControllerSDP(model, args.output, basis, args.margin)
    sdp.add(draw_verification_samples(model, args.points, 11, 0.5)[0])
    print(
        f"{Path(args.model).stem}, {args.output}: W of degree {args.degree} in states {states} "
        f"({sdp.unknowns} unknowns), margin {args.margin}, lambda {model.lam}; per unit sigma"
    )
    check = draw_verification_samples(model, args.check, 999, 0.25)[0]
    trained_requirements = requirements_in_chunks(model, check, (model.lam,), list(MEASURED))[0][model.lam]
    print(
        "  the trained metric on the round-0 check samples: "
        + ", ".join(f"{o} {certified_tube(trained_requirements, o).alpha:.4f}" for o in MEASURED)
    )
    for round_number in range(args.rounds + 1):
        began = time.perf_counter()
        status, metric, mu = sdp.solve()
        if round_number > 0:
            check = draw_verification_samples(model, args.check, 1000 + round_number, 0.25)[0]
        model.metric = metric
        requirements = requirements_in_chunks(model, check, (model.lam,), list(MEASURED))[0][model.lam]
        model.metric = trained
        not_negative = ~requirements.q_negative
        tubes = ", ".join(f"{o} {certified_tube(requirements, o).alpha:.4f}" for o in MEASURED)
        print(
            f"  round {round_number}: {status}, {len(sdp.cones) // 3} points, SDP tube {np.sqrt(max(mu, 0.0)):.4f}; "
            f"{args.check} fresh samples: Q not negative definite at {np.mean(not_negative):.3%}, budget-0 {tubes}; "
            f"1% {args.output} {certified_tube(requirements, args.output, 0.01).alpha:.4f} "
            f"({time.perf_counter() - began:.0f} s)",
            flush=True,
        )
        if round_number == args.rounds:
            break
        score = np.where(
            not_negative, np.inf, np.maximum(requirements.mu / max(mu, 1e-12), requirements.b[args.output])
        )
        worst = np.argsort(-score)[: args.cuts]
        worst = worst[score[worst] > 1.0]
        if len(worst) == 0:
            break
        sdp.add(check.subset(torch.as_tensor(worst)))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))

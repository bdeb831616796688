#!/usr/bin/env python
"""How much of a learned model's tube its controller sets, across the certified domain rather than
at hover alone (docs/verification.md, "The controller's frozen bound", session 17).

At each sample pair (x, x*, u*, w) of the verifier's domain, the closed loop's Jacobian Acl is
frozen, and the smallest tube that a metric constant near that point can certify at rate lambda
is sqrt(lambda_max(C G C^T) / lambda), with G the controllability Gramian of (Acl + lambda/2 I, Bw):
every W satisfying C1 there with Wdot = 0 is at least G. This is not a lower bound on a
certificate (a metric that varies along the flow, Wdot != 0, can do better at a point), but where
its maximum over the domain sits near a certified tube, another metric buys little: the controller
is what must change. Points where Acl + lambda/2 I is not stable are counted apart.

    .venv/bin/python experiments/frozen_bounds.py MODEL [--samples N] [--lams 0.5,0.75]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402
import torch  # noqa: E402
from scipy.linalg import solve_continuous_lyapunov  # noqa: E402

from tubeplan.certify.certification.conditions import closed_loop_output, sample_terms  # noqa: E402
from tubeplan.certify.certification.verify import draw_verification_samples  # noqa: E402
from tubeplan.certify.models.model_file import load_model  # noqa: E402

OUTPUTS = ("position", "input", "vx", "vz", "phidot")


def frozen_tubes(Acl: np.ndarray, Bw: np.ndarray, Ccl: np.ndarray, lam: float) -> np.ndarray:
    """(N, n, n), (N, n, p), (N, k, n) -> (N,) the frozen tube per sample; inf where Acl + lam/2 I
    is not stable."""
    out = np.full(len(Acl), np.inf)
    shift = 0.5 * lam * np.eye(Acl.shape[-1])
    for i, (A, B, C) in enumerate(zip(Acl, Bw, Ccl)):
        if np.max(np.linalg.eigvals(A + shift).real) < 0:
            G = solve_continuous_lyapunov(A + shift, -B @ B.T)
            out[i] = np.sqrt(max(np.linalg.eigvalsh(C @ G @ C.T)[-1], 0.0) / lam)
    return out


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="experiments/frozen_bounds.py", description=__doc__.splitlines()[0])
    parser.add_argument("model")
    parser.add_argument("--samples", type=int, default=20000)
    parser.add_argument("--lams", default="0.5,0.75", help="rates, comma-separated")
    parser.add_argument("--seed", type=int, default=5)
    if not argv:
        print(__doc__)
        return 2
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    model = load_model(args.model)
    samples, _ = draw_verification_samples(model, args.samples, args.seed, 0.25)
    terms = sample_terms(
        model.system, model.metric, model.controller, samples.x, samples.x_ref, samples.u_ref, samples.w, model.lam
    )
    Acl, Bw = terms.Acl.detach().numpy(), terms.Bw.detach().numpy()
    names = [o for o in OUTPUTS if o in model.system.state_names or o in ("position", "input")]
    print(f"{Path(args.model).stem}: frozen tubes at {args.samples} samples (25% on faces and corners), per unit sigma")
    print("| lambda | output | certified tube | frozen max | frozen 99% | frozen median | not lambda/2-stable |")
    print("|---:|---|---:|---:|---:|---:|---:|")
    for lam in (float(v) for v in args.lams.split(",")):
        for name in names:
            Ccl = closed_loop_output(terms, model.system.output(name)).detach().numpy()
            tubes = frozen_tubes(Acl, Bw, Ccl, lam)
            stable = np.isfinite(tubes)
            tube = model.tubes[name].alpha if name in model.tubes else None
            print(
                f"| {lam:g} | {name} | {'none' if tube is None else f'{tube:.3g}'} | {np.max(tubes[stable]):.3g} | "
                f"{np.quantile(tubes[stable], 0.99):.3g} | {np.median(tubes[stable]):.3g} | {np.mean(~stable):.3%} |"
            )
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))

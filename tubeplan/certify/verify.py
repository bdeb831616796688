"""Verification of a trained model on fresh samples (float64) and its exact tubes.

The report (plain data) holds, for each output and each violation budget, the smallest
certified tube with the fractions of samples that violate C1 and C2 at that tube; the
fraction where Q is not negative definite (uncertifiable points); the C3 violation fraction
and the largest |C4| entry; a lambda sweep; and whether the sampled error box covers the
region the per-state tubes allow (DESIGN.md section 5: otherwise the check argues in a circle).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch

from tubeplan.certify.conditions import ccm_matrices, sample_terms
from tubeplan.certify.tubes import Samples, at_lambda, certified_tube, draw_samples, requirements

DEFAULT_BUDGETS = (0.0, 0.001, 0.01)


def _terms_in_chunks(model, samples: Samples, lam: float, chunk: int = 4096):
    """Concatenated SampleTerms over chunks (float64, no graph)."""
    from tubeplan.certify.conditions import SampleTerms

    parts = []
    c3_max, c4_max = [], []
    for start in range(0, len(samples), chunk):
        part = samples.subset(slice(start, start + chunk))
        terms = sample_terms(model.system, model.metric, model.controller, part.x, part.x_ref, part.u_ref, part.w, lam)
        c3, c4 = ccm_matrices(model.system, model.metric, part.x, lam)
        with torch.no_grad():
            parts.append(SampleTerms(*(t.detach() for t in (terms.u, terms.K, terms.A, terms.B, terms.Bw, terms.W,
                                                             terms.M, terms.Wdot, terms.Q))))
            c3_max.append(torch.linalg.eigvalsh(c3)[..., -1])
            c4_max.append(c4.abs().flatten(1).max(dim=1).values)
    joined = SampleTerms(*(torch.cat([getattr(p, name) for p in parts]) for name in
                           ("u", "K", "A", "B", "Bw", "W", "M", "Wdot", "Q")))
    return joined, torch.cat(c3_max).numpy(), torch.cat(c4_max).numpy()


def verify(
    model,
    samples: int = 100_000,
    seed: int = 2024,
    outputs: list[str] | None = None,
    budgets: tuple[float, ...] = DEFAULT_BUDGETS,
    error_box: float | None = None,
    lambdas: tuple[float, ...] = (),
) -> dict[str, Any]:
    """Check the conditions on ``samples`` fresh samples (seed distinct from training)."""
    system = model.system
    outputs = outputs or ["position", "input", *system.state_names]
    config = model.record.get("config", {})
    error_box = float(config.get("error_box", 1.0)) if error_box is None else error_box
    clip = bool(config.get("clip_to_domain", False))
    rng = np.random.default_rng([seed, 7919])  # never the training stream
    fresh = draw_samples(system, samples, rng, error_box, model.sigma, dtype=torch.float64, clip_to_domain=clip)
    with torch.enable_grad():
        terms, c3_max, c4_max = _terms_in_chunks(model, fresh, model.lam)
    req = requirements(system, terms, outputs, model.lam)
    m_scale = torch.linalg.eigvalsh(terms.M)[..., -1].numpy()
    tubes = {name: {str(b): certified_tube(req, name, b).as_dict() for b in budgets} for name in outputs}
    sweep = {}
    for lam in lambdas:
        other = requirements(system, at_lambda(terms, model.lam, lam), outputs, lam)
        sweep[str(lam)] = {name: certified_tube(other, name, budgets[-1]).alpha for name in outputs}
    state_radii = {s: tubes[s][str(budgets[-1])]["alpha"] * model.sigma for s in system.state_names if s in tubes}
    # The sampled pairs cover a state's tube when the box is at least the tube radius, or (with
    # samples drawn inside X) when the box spans that state's whole range in X.
    width = system.X.high - system.X.low
    covered = {s: bool(r <= error_box or (clip and error_box >= width[system.state_index(s)]))
               for s, r in state_radii.items()}
    report_ccm = None
    if config.get("method") == "nnccm":
        report_ccm = ccm_report(model, fresh, budgets)
    return {
        "ccm": report_ccm,
        "samples": samples,
        "seed": seed,
        "error_box": error_box,
        "clip_to_domain": clip,
        "lam": model.lam,
        "sigma": model.sigma,
        "q_not_negative_fraction": float(np.mean(~req.q_negative)),
        "worst_q_eigenvalue": float(np.max(req.q_max)),
        "worst_q_relative_to_m": float(np.max(req.q_max / m_scale)),
        "c3_violation_fraction": float(np.mean(c3_max >= 0)),
        "c4_max_abs": float(np.max(c4_max)),
        "tubes": tubes,
        "lambda_sweep": sweep,
        "error_box_covers_state_tubes": covered,
    }


def select_lambda(
    model,
    candidates: tuple[float, ...],
    outputs: list[str],
    samples: int = 20_000,
    seed: int = 99,
    budget: float = 0.01,
) -> tuple[float, dict[str, float]]:
    """The contraction rate among ``candidates`` whose largest tube over ``outputs`` is smallest,
    judged on a selection set of its own (seed distinct from training and verification), so the
    verification that follows stays on samples that played no part in the choice."""
    system = model.system
    config = model.record.get("config", {})
    rng = np.random.default_rng([seed, 104729])
    selection = draw_samples(system, samples, rng, float(config.get("error_box", 1.0)), model.sigma,
                             dtype=torch.float64, clip_to_domain=bool(config.get("clip_to_domain", False)))
    with torch.enable_grad():
        terms, _, _ = _terms_in_chunks(model, selection, model.lam)
    scores = {}
    for lam in candidates:
        req = requirements(system, at_lambda(terms, model.lam, lam), outputs, lam)
        scores[lam] = max(certified_tube(req, name, budget).alpha for name in outputs)
    best = min(scores, key=lambda lam: scores[lam])
    return best, {str(k): v for k, v in scores.items()}


def ccm_report(model, samples: Samples, budgets: tuple[float, ...]) -> dict[str, Any]:
    """The NN-CCM certificate: the CCM condition at rate 2 lambda without disturbance, and the
    tube for all states sqrt(w_bar / w_lb) eps / lambda with eps = sigma max ||Bw(x)|| and w_bar
    the largest eigenvalue of W over the samples (at each budget) and the training bound w_ub."""
    zero = Samples(samples.x, samples.x_ref, samples.u_ref, torch.zeros_like(samples.w))
    with torch.enable_grad():
        terms, _, _ = _terms_in_chunks(model, zero, model.lam)
    with torch.no_grad():
        ccm_max = torch.linalg.eigvalsh(terms.Q + model.lam * terms.M)[..., -1].numpy()
        w_max = torch.linalg.eigvalsh(terms.W)[..., -1].numpy()
        bw_norm = torch.linalg.matrix_norm(terms.Bw, ord=2).numpy()
    eps = model.sigma * float(np.max(bw_norm))
    w_ub = float(model.record.get("config", {}).get("w_ub", np.nan))
    violation = float(np.mean(ccm_max >= 0))
    tubes = {}
    for budget in budgets:
        w_bar = float(np.quantile(w_max, 1 - budget, method="higher")) if budget > 0 else float(np.max(w_max))
        # Where the CCM condition fails at more than the budget of samples, nothing is certified.
        tube = float(np.sqrt(w_bar / model.w_lb) * eps / model.lam) if violation <= budget else float("inf")
        tubes[str(budget)] = {"w_bar": w_bar, "tube_all_states": tube, "w_violation": float(np.mean(w_max > w_bar))}
    return {
        "ccm_violation_fraction": violation,
        "eps": eps,
        "tube_with_w_ub": float(np.sqrt(w_ub / model.w_lb) * eps / model.lam) if np.isfinite(w_ub) else None,
        "tubes": tubes,
    }

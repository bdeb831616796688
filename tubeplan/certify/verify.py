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

from tubeplan.certify.conditions import ccm_matrices, mu_requirement, sample_terms
from tubeplan.certify.tubes import Samples, at_lambda, certified_tube, draw_samples, requirements

DEFAULT_BUDGETS = (0.0, 0.001, 0.01)


def _terms_in_chunks(model, samples: Samples, lam: float, chunk: int = 4096):
    """Concatenated SampleTerms over chunks (float64, no graph)."""
    from tubeplan.certify.conditions import SampleTerms

    parts = []
    c3_max, c4_max = [], []
    for start in range(0, len(samples), chunk):
        part = samples.subset(slice(start, start + chunk))
        terms = sample_terms(model.system, model.metric, model.controller, part.x, part.x_ref, part.u_ref, part.w, lam,
                             gain=getattr(model, "gain", None))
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
    # A gain that depends on x alone (RCCM-P) makes the conditions independent of x*: then
    # every pair is covered once x ranges over X, whatever the box of x - x*.
    reference_free = getattr(model, "gain", None) is not None and clip
    covered = {s: bool(reference_free or r <= error_box or (clip and error_box >= width[system.state_index(s)]))
               for s, r in state_radii.items()}
    report_ccm = None
    if config.get("method") == "nnccm":
        report_ccm = ccm_report(model, fresh, budgets)
    return {
        "gain": "explicit" if getattr(model, "gain", None) is not None else "autograd",
        "ccm": report_ccm,
        "lipschitz_grid": lipschitz_report(model, samples=min(samples, 2000), seed=seed),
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


def lipschitz_report(model, samples: int = 2000, seed: int = 31, step: float = 1e-4,
                     budget_mu: float | None = None) -> dict[str, Any]:
    """The grid argument of the paper's Proposition 1, with its constants estimated on samples.

    Sup norms S and Lipschitz constants L of M, Mdot, A, B, Bw and K are estimated as the
    largest norms and largest finite-difference slopes (random unit directions in the joint
    space of x, x*, u*, w) seen on ``samples`` points: these are lower bounds of the true
    constants, so the grid that results is optimistic.  With mu = ``budget_mu`` (default: the
    largest mu_i where Q < 0), C1 holds on the whole box if lambda_max(C1) < -L tau at every grid
    point of spacing tau; the report gives the margin, L_C1, the spacing that margin allows
    and the number of grid points it would take.
    """
    system = model.system
    config = model.record.get("config", {})
    rng = np.random.default_rng([seed, 15485863])
    base = draw_samples(system, samples, rng, float(config.get("error_box", 1.0)), model.sigma,
                        dtype=torch.float64, clip_to_domain=bool(config.get("clip_to_domain", False)))
    dims = 2 * system.n + system.m + system.p
    direction = torch.as_tensor(rng.standard_normal((samples, dims)))
    direction = direction / direction.norm(dim=1, keepdim=True)
    n, m = system.n, system.m
    moved = Samples(base.x + step * direction[:, :n], base.x_ref + step * direction[:, n:2 * n],
                    base.u_ref + step * direction[:, 2 * n:2 * n + m], base.w + step * direction[:, 2 * n + m:])
    with torch.enable_grad():
        t0, _, _ = _terms_in_chunks(model, base, model.lam)
        t1, _, _ = _terms_in_chunks(model, moved, model.lam)
    Mdot0 = -t0.M @ t0.Wdot @ t0.M
    Mdot1 = -t1.M @ t1.Wdot @ t1.M

    def sup(a):
        return float(torch.linalg.matrix_norm(a, ord=2).max())

    def lip(a, b):
        return float((torch.linalg.matrix_norm(b - a, ord=2) / step).max())

    S = {"M": sup(t0.M), "A": sup(t0.A), "B": sup(t0.B), "Bw": sup(t0.Bw), "K": sup(t0.K)}
    L = {"M": lip(t0.M, t1.M), "Mdot": lip(Mdot0, Mdot1), "A": lip(t0.A, t1.A), "B": lip(t0.B, t1.B),
         "Bw": lip(t0.Bw, t1.Bw), "K": lip(t0.K, t1.K)}
    negative, mu_i = mu_requirement(t0)
    finite = mu_i[negative]
    mu = float(budget_mu) if budget_mu is not None else (float(finite.max()) if len(finite) else float("inf"))
    L_c1 = L["Mdot"] + 2 * (S["M"] * L["A"] + S["A"] * L["M"] + S["M"] * S["B"] * L["K"] + S["B"] * S["K"] * L["M"]
                            + S["M"] * S["K"] * L["B"] + model.lam / 2 * L["M"] + S["M"] * L["M"] * S["Bw"] ** 2 / mu)
    from tubeplan.certify.conditions import c1_matrix

    if np.isfinite(mu):
        with torch.no_grad():
            top = torch.linalg.eigvalsh(c1_matrix(t0, mu))[..., -1]
        margin = float(-top.max())
    else:  # Q is negative definite at no sample: no mu makes C1 hold anywhere
        margin = float("-inf")
    # the box the grid has to cover: dynamics states of x, the error box, U and W
    states = list(system.dynamics_states)
    widths = np.concatenate([(system.X.high - system.X.low)[states],
                             np.full(system.n, 2 * float(config.get("error_box", 1.0))),
                             system.U.high - system.U.low, np.full(system.p, 2 * model.sigma)])
    if margin > 0 and np.isfinite(L_c1) and L_c1 > 0:
        tau = margin / L_c1
        log10_points = float(np.sum(np.log10(np.maximum(widths / tau, 1.0))))
        verdict = (f"a grid of spacing {tau:.3g} (about 10^{log10_points:.0f} points) would certify C1 on the box, "
                   "with these optimistic constants")
    else:
        tau, log10_points = None, None
        verdict = "C1 fails or has no margin at sampled points, so the grid argument certifies nothing"
    return {"samples": samples, "sup_norms": S, "lipschitz": L, "mu": mu, "lipschitz_c1": L_c1,
            "worst_margin": margin, "grid_spacing": tau, "log10_grid_points": log10_points,
            "grid_dimensions": int(widths.size), "verdict": verdict,
            "note": "constants estimated on samples (lower bounds of the true ones): the grid is optimistic"}

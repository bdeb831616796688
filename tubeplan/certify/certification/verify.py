"""Verification of a trained model on fresh samples (float64) and its exact tubes.

The report (plain data) holds, for each output and each violation budget, the smallest
certified tube with the fractions of samples that violate C1 and C2 at that tube; the
fraction where Q is not negative definite (uncertifiable points); the C3 violation fraction
and the largest |C4| entry; a lambda sweep; and whether the sampled error box covers the
region the per-state tubes allow (docs/design.md section 5: otherwise the check argues in a circle).

The budget-0 row is the certificate: it must hold at every fresh sample (a share of them on
the faces and corners of the domain, where the failures live) AND at every point the gradient
falsifier (:mod:`tubeplan.certify.certification.falsifier`) ends at.  A point where Q is not negative
definite, found by either, means there is no tube at budget 0.  Rows at a positive budget are
statistical statements about random samples only, and are labelled so.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np
import torch

from tubeplan.certify.certification.conditions import SampleTerms, ccm_matrices, mu_requirement, sample_terms
from tubeplan.certify.certification.falsifier import FalsifierSettings, SampleDomain, falsify, restart_from_worst
from tubeplan.certify.certification.tubes import (
    ErrorSet,
    Requirements,
    Samples,
    at_lambda,
    certified_tube,
    consistent_sigma,
    draw_samples,
    error_half_widths,
    reads_the_reference,
    requirements,
)

DEFAULT_BUDGETS = (0.0, 0.001, 0.01)


def _terms_in_chunks(model, samples: Samples, lam: float, chunk: int = 4096):
    """Concatenated SampleTerms over chunks (float64, no graph); for small sample sets."""
    parts = []
    for start in range(0, len(samples), chunk):
        part = samples.subset(slice(start, start + chunk))
        with torch.enable_grad():
            terms = sample_terms(
                model.system,
                model.metric,
                model.controller,
                part.x,
                part.x_ref,
                part.u_ref,
                part.w,
                lam,
                gain=model.gain,
            )
        parts.append(_detached(terms))
    return SampleTerms(
        *(torch.cat([getattr(p, name) for p in parts]) for name in ("u", "K", "A", "B", "Bw", "W", "M", "Wdot", "Q"))
    )


DEFAULT_SAMPLES = 1_000_000
CCM_CHECK_SAMPLES = 100_000
"""C3 and C4 are not part of the tube argument (reported for comparison): judged on this many."""


def requirements_in_chunks(
    model, samples: Samples, lams: tuple[float, ...], outputs: list[str], chunk: int = 4096, ccm_samples: int = 0
) -> tuple[dict[float, Requirements], np.ndarray, np.ndarray, np.ndarray]:
    """Per-sample requirements at each rate of ``lams`` (Q is affine in lambda), the largest
    eigenvalue of M (N,), and C3's largest eigenvalue and |C4|'s largest entry on the first
    ``ccm_samples`` samples; only per-sample scalars are kept, so 10^6 samples fit in memory."""
    system = model.system
    by_lam: dict[float, list[Requirements]] = {lam: [] for lam in lams}
    m_scale, c3_max, c4_max = [], [], []
    gain = model.gain
    for start in range(0, len(samples), chunk):
        part = samples.subset(slice(start, start + chunk))
        with torch.enable_grad():
            terms = sample_terms(
                system, model.metric, model.controller, part.x, part.x_ref, part.u_ref, part.w, model.lam, gain=gain
            )
        terms = _detached(terms)
        for lam in lams:
            by_lam[lam].append(requirements(system, at_lambda(terms, model.lam, lam), outputs, lam))
        with torch.no_grad():
            m_scale.append(torch.linalg.eigvalsh(terms.M)[..., -1].numpy())
        if start < ccm_samples:
            with torch.enable_grad():
                c3, c4 = ccm_matrices(system, model.metric, part.x, model.lam)
            if c3.shape[-1] == 0:  # fully actuated: B_perp is empty and C3, C4 hold vacuously
                c3_max.append(np.full(len(part), -np.inf))
                c4_max.append(np.zeros(len(part)))
                continue
            with torch.no_grad():
                c3_max.append(torch.linalg.eigvalsh(c3.detach())[..., -1].numpy())
                c4_max.append(c4.detach().abs().flatten(1).max(dim=1).values.numpy())
    joined = {lam: Requirements.concatenate(parts) for lam, parts in by_lam.items()}
    empty = np.zeros(0)
    return (
        joined,
        np.concatenate(m_scale),
        np.concatenate(c3_max) if c3_max else empty,
        np.concatenate(c4_max) if c4_max else empty,
    )


def _detached(terms: SampleTerms) -> SampleTerms:
    return SampleTerms(
        *(t.detach() for t in (terms.u, terms.K, terms.A, terms.B, terms.Bw, terms.W, terms.M, terms.Wdot, terms.Q))
    )


def draw_verification_samples(
    model,
    count: int,
    seed: int,
    boundary_fraction: float = 0.25,
    chunk: int = 65536,
    domain: SampleDomain | None = None,
) -> tuple[Samples, np.ndarray]:
    """``count`` fresh float64 samples of ``domain`` (default: the model's own,
    :meth:`SampleDomain.of_model`; never the training stream) and a mask (count,) of the uniform
    ones: a ``boundary_fraction`` share sits on faces and corners (see SampleDomain.sample).  The
    uniform ones measure violation fractions (a budget is a share of the domain's volume); all of
    them search for the worst case."""
    domain = domain or SampleDomain.of_model(model)
    parts, masks = [], []
    for index, start in enumerate(range(0, count, chunk)):
        rng = np.random.default_rng([seed, 7919, index])
        size = min(chunk, count - start)
        parts.append(domain.sample(model.system, size, rng, boundary_fraction=boundary_fraction))
        uniform = domain.split(size, boundary_fraction)[0]
        masks.append(np.arange(size) < uniform)
    out = parts[0]
    for part in parts[1:]:
        out = out.cat(part)
    return out, np.concatenate(masks)


def verify(
    model,
    samples: int = DEFAULT_SAMPLES,
    seed: int = 2024,
    outputs: list[str] | None = None,
    budgets: tuple[float, ...] = DEFAULT_BUDGETS,
    error_box: ErrorSet | None = None,
    lambdas: tuple[float, ...] = (),
    falsifier: FalsifierSettings | None = FalsifierSettings(),
    boundary_fraction: float = 0.25,
) -> dict[str, Any]:
    """Check the conditions on ``samples`` fresh samples (seed distinct from training) and, unless
    ``falsifier`` is None, at the end points of the gradient falsifier; see the module docstring."""
    system = model.system
    outputs = outputs or ["position", "input", *system.state_names]
    config = model.record.config
    error_box = config.get("error_box", 1.0) if error_box is None else error_box
    error = error_half_widths(system, error_box)
    clip = bool(config.get("clip_to_domain", False))
    # the error set the samples and the falsifier search is the one sigma_c is checked against
    domain = SampleDomain.of_box(system, error_box, clip, model.sigma)
    began = time.perf_counter()
    fresh, uniform = draw_verification_samples(model, samples, seed, boundary_fraction, domain=domain)
    lams = tuple(dict.fromkeys((model.lam, *lambdas)))
    by_lam, m_scale, c3_max, c4_max = requirements_in_chunks(
        model, fresh, lams, outputs, ccm_samples=min(samples, CCM_CHECK_SAMPLES)
    )
    req = by_lam[model.lam]
    measure = req.subset(uniform)  # the statistical rows: shares of the uniform measure
    sampling_seconds = time.perf_counter() - began
    falsifier_report = None
    certificate_req = req
    points = fresh.subset(slice(0, 0))
    if falsifier is not None:
        objectives = ["q", "mu", *(f"b:{name}" for name in outputs)]
        found = falsify(model, objectives, falsifier, domain=domain, pool=fresh, pool_requirements=req)
        points = found.points()
        point_req, _, _, _ = requirements_in_chunks(model, points, (model.lam,), outputs)
        certificate_req = Requirements.concatenate([req, point_req[model.lam]])
        falsifier_report = found.as_dict()
        searched = fresh.cat(points)
        rounds = []
        for round_index in range(falsifier.refine_rounds):
            again = restart_from_worst(
                model, objectives, falsifier, searched, certificate_req, falsifier.seed + 1 + round_index, domain
            )
            if again is None:
                break
            more = again.points()
            more_req, _, _, _ = requirements_in_chunks(model, more, (model.lam,), outputs)
            points, searched = points.cat(more), searched.cat(more)
            certificate_req = Requirements.concatenate([certificate_req, more_req[model.lam]])
            rounds.append(again.as_dict())
        if rounds:
            falsifier_report["refine"] = rounds
            falsifier_report["points"] += sum(r["points"] for r in rounds)
            falsifier_report["q_failures"] += sum(r["q_failures"] for r in rounds)
            falsifier_report["seconds"] += sum(r["seconds"] for r in rounds)
            for entry in rounds:
                if entry["worst_q_eigenvalue"] > falsifier_report["worst_q_eigenvalue"]:
                    falsifier_report["worst_q_eigenvalue"] = entry["worst_q_eigenvalue"]
                    falsifier_report["worst_q_point"] = entry["worst_q_point"]
    tubes: dict[str, dict[str, Any]] = {}
    for name in outputs:
        tubes[name] = {}
        for b in budgets:
            # Budget 0 is the certificate (samples and falsifier points); the others are statistics.
            row = certified_tube(certificate_req if b == 0 else measure, name, b).as_dict()
            row["statistical"] = b > 0
            tubes[name][str(b)] = row
    sweep = {}
    for lam in lambdas:
        sweep[str(lam)] = {
            name: certified_tube(by_lam[lam].subset(uniform), name, budgets[-1]).alpha for name in outputs
        }
    state_radii = {s: tubes[s][str(budgets[-1])]["alpha"] * model.sigma for s in system.state_names if s in tubes}
    # The sampled pairs cover a state's tube when the box is at least the tube radius, or (with
    # samples drawn inside X) when the box spans that state's whole range in X.
    width = system.X.high - system.X.low
    # A gain that depends on x alone (RCCM-P) makes the conditions independent of x*: then
    # every pair is covered once x ranges over X, whatever the box of x - x*.
    reference_free = not reads_the_reference(model, clip)
    covered = {
        s: bool(
            reference_free
            or r <= error[system.state_index(s)]
            or (clip and error[system.state_index(s)] >= width[system.state_index(s)])
        )
        for s, r in state_radii.items()
    }
    # Which tubes are the model's: the budget-0 ones where they exist, else the statistical row.
    claim_budget = (
        0.0 if all(np.isfinite(tubes[n]["0.0"]["alpha"]) for n in tubes if "0.0" in tubes[n]) else budgets[-1]
    )
    consistency = consistent_sigma(
        system,
        {n: tubes[n][str(claim_budget)]["alpha"] for n in tubes},
        error,
        clip,
        model.sigma,
        error_states=None if reference_free else tuple(range(system.n)),
    )
    consistency["budget"] = claim_budget
    report_ccm = None
    if config.get("method") == "nnccm":
        # a statistical check (shares of samples): on the uniform ones
        index = torch.as_tensor(np.flatnonzero(uniform)[:CCM_CHECK_SAMPLES])
        report_ccm = ccm_report(model, fresh.subset(index), budgets)
    q_failed_random = int(np.sum(~req.q_negative))
    q_failed_points = int(np.sum(~certificate_req.q_negative)) - q_failed_random
    worst = int(np.argmax(certificate_req.q_max))
    worst_point_samples, worst_index = (fresh, worst) if worst < len(req) else (points, worst - len(req))
    budget0 = {
        "certified": bool(q_failed_random + q_failed_points == 0),
        "q_failures_random": q_failed_random,
        "q_failures_falsifier": q_failed_points,
        "worst_q_eigenvalue": float(certificate_req.q_max[worst]),
        "worst_q_point": {
            "x": worst_point_samples.x[worst_index].tolist(),
            "x_ref": worst_point_samples.x_ref[worst_index].tolist(),
            "u_ref": worst_point_samples.u_ref[worst_index].tolist(),
            "w": worst_point_samples.w[worst_index].tolist(),
        },
        "points": len(certificate_req),
    }
    return {
        "gain": "explicit" if model.gain is not None else "autograd",
        "ccm": report_ccm,
        "lipschitz_grid": lipschitz_report(
            model,
            samples=min(samples, 2000),
            seed=seed,
            error_box=error_box,
            # The certificate's mu (over every fresh sample and falsifier point), not the largest of
            # the grid's own samples: at that one the margin would be zero by construction.
            budget_mu=float(np.max(certificate_req.mu)) if budget0["certified"] else None,
        ),
        "samples": samples,
        "boundary_fraction": boundary_fraction,
        "boundary_samples": int(round(boundary_fraction * samples)),
        "c3_c4_samples": int(len(c3_max)),
        "seed": seed,
        "error_box": error_box,
        "error_half_widths": error.tolist(),
        "certified_domain": system.X.as_dict(),
        "clip_to_domain": clip,
        "lam": model.lam,
        "sigma": model.sigma,
        "uniform_samples": int(np.sum(uniform)),
        "q_not_negative_fraction": float(np.mean(~measure.q_negative)),
        "q_not_negative_fraction_boundary": float(np.mean(~req.q_negative[~uniform])) if np.any(~uniform) else None,
        "worst_q_eigenvalue": float(np.max(req.q_max)),
        "worst_q_relative_to_m": float(np.max(req.q_max / m_scale)),
        "c3_violation_fraction": float(np.mean(c3_max >= 0)) if len(c3_max) else None,
        "c4_max_abs": float(np.max(c4_max)) if len(c4_max) else None,
        "tubes": tubes,
        "budget0": budget0,
        "falsifier": falsifier_report,
        "seconds": {
            "sampling": sampling_seconds,
            "falsifier": falsifier_report["seconds"] if falsifier_report else 0.0,
            "total": time.perf_counter() - began,
        },
        "lambda_sweep": sweep,
        "error_box_covers_state_tubes": covered,
        "consistent_sigma": consistency,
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
    config = model.record.config
    rng = np.random.default_rng([seed, 104729])
    selection = draw_samples(
        system,
        samples,
        rng,
        config.get("error_box", 1.0),
        model.sigma,
        dtype=torch.float64,
        clip_to_domain=bool(config.get("clip_to_domain", False)),
    )
    by_lam, _, _, _ = requirements_in_chunks(model, selection, tuple(candidates), outputs)
    scores = {lam: max(certified_tube(by_lam[lam], name, budget).alpha for name in outputs) for lam in candidates}
    best = min(scores, key=lambda lam: scores[lam])
    return best, {str(k): v for k, v in scores.items()}


def ccm_report(model, samples: Samples, budgets: tuple[float, ...]) -> dict[str, Any]:
    """The NN-CCM certificate: the CCM condition at rate 2 lambda without disturbance, and the
    tube for all states sqrt(w_bar / w_lb) eps / lambda with eps = sigma max ||Bw(x)|| and w_bar
    the largest eigenvalue of W over the samples (at each budget) and the training bound w_ub."""
    zero = Samples(samples.x, samples.x_ref, samples.u_ref, torch.zeros_like(samples.w))
    with torch.enable_grad():
        terms = _terms_in_chunks(model, zero, model.lam)
    with torch.no_grad():
        ccm_max = torch.linalg.eigvalsh(terms.Q + model.lam * terms.M)[..., -1].numpy()
        w_max = torch.linalg.eigvalsh(terms.W)[..., -1].numpy()
        bw_norm = torch.linalg.matrix_norm(terms.Bw, ord=2).numpy()
    eps = model.sigma * float(np.max(bw_norm))
    w_ub = float(model.record.config.get("w_ub", np.nan))
    violation = float(np.mean(ccm_max >= 0))
    tubes = {}
    for budget in budgets:
        w_bar = float(np.quantile(w_max, 1 - budget, method="higher")) if budget > 0 else float(np.max(w_max))
        # Where the CCM condition fails at more than the budget of samples, nothing is certified.
        tube = float(np.sqrt(w_bar / model.w_lb) * eps / model.lam) if violation <= budget else float("inf")
        tubes[str(budget)] = {"w_bar": w_bar, "tube_all_states": tube, "w_violation": float(np.mean(w_max > w_bar))}
    return {
        "samples": len(samples),
        "ccm_violation_fraction": violation,
        "eps": eps,
        "tube_with_w_ub": float(np.sqrt(w_ub / model.w_lb) * eps / model.lam) if np.isfinite(w_ub) else None,
        "tubes": tubes,
    }


def lipschitz_report(
    model,
    samples: int = 2000,
    seed: int = 31,
    step: float = 1e-4,
    budget_mu: float | None = None,
    error_box: ErrorSet | None = None,
) -> dict[str, Any]:
    """The grid argument of the paper's Proposition 1, with its constants estimated on samples.

    Sup norms S and Lipschitz constants L of M, Mdot, A, B, Bw and K are estimated as the
    largest norms and largest finite-difference slopes (random unit directions in the joint
    space of x, x*, u*, w) seen on ``samples`` points: these are lower bounds of the true
    constants, so the grid that results is optimistic.  With mu = ``budget_mu`` (the verifier
    passes its budget-0 mu, the largest mu_i over all its samples and falsifier points, when budget 0
    holds; default: the largest mu_i of these samples where Q < 0, whose binding sample then has no
    margin by construction), C1 holds on the whole box if lambda_max(C1) < -L tau at every grid
    point of spacing tau; the report gives the margin, L_C1, the spacing that margin allows
    and the number of grid points it would take.
    """
    system = model.system
    config = model.record.config
    rng = np.random.default_rng([seed, 15485863])
    base = draw_samples(
        system,
        samples,
        rng,
        config.get("error_box", 1.0) if error_box is None else error_box,
        model.sigma,
        dtype=torch.float64,
        clip_to_domain=bool(config.get("clip_to_domain", False)),
    )
    dims = 2 * system.n + system.m + system.p
    direction = torch.as_tensor(rng.standard_normal((samples, dims)))
    direction = direction / direction.norm(dim=1, keepdim=True)
    n, m = system.n, system.m
    moved = Samples(
        base.x + step * direction[:, :n],
        base.x_ref + step * direction[:, n : 2 * n],
        base.u_ref + step * direction[:, 2 * n : 2 * n + m],
        base.w + step * direction[:, 2 * n + m :],
    )
    with torch.enable_grad():
        t0 = _terms_in_chunks(model, base, model.lam)
        t1 = _terms_in_chunks(model, moved, model.lam)
    Mdot0 = -t0.M @ t0.Wdot @ t0.M
    Mdot1 = -t1.M @ t1.Wdot @ t1.M

    def sup(a):
        return float(torch.linalg.matrix_norm(a, ord=2).max())

    def lip(a, b):
        return float((torch.linalg.matrix_norm(b - a, ord=2) / step).max())

    S = {"M": sup(t0.M), "A": sup(t0.A), "B": sup(t0.B), "Bw": sup(t0.Bw), "K": sup(t0.K)}
    L = {
        "M": lip(t0.M, t1.M),
        "Mdot": lip(Mdot0, Mdot1),
        "A": lip(t0.A, t1.A),
        "B": lip(t0.B, t1.B),
        "Bw": lip(t0.Bw, t1.Bw),
        "K": lip(t0.K, t1.K),
    }
    negative, mu_i = mu_requirement(t0)
    finite = mu_i[negative]
    mu = float(budget_mu) if budget_mu is not None else (float(finite.max()) if len(finite) else float("inf"))
    L_c1 = L["Mdot"] + 2 * (
        S["M"] * L["A"]
        + S["A"] * L["M"]
        + S["M"] * S["B"] * L["K"]
        + S["B"] * S["K"] * L["M"]
        + S["M"] * S["K"] * L["B"]
        + model.lam / 2 * L["M"]
        + S["M"] * L["M"] * S["Bw"] ** 2 / mu
    )
    from tubeplan.certify.certification.conditions import c1_matrix

    if np.isfinite(mu):
        with torch.no_grad():
            top = torch.linalg.eigvalsh(c1_matrix(t0, mu))[..., -1]
        margin = float(-top.max())
    else:  # Q is negative definite at no sample: no mu makes C1 hold anywhere
        margin = float("-inf")
    # the box the grid has to cover: dynamics states of x, the error box, U and W
    states = list(system.dynamics_states)
    widths = np.concatenate(
        [
            (system.X.high - system.X.low)[states],
            2 * error_half_widths(system, config.get("error_box", 1.0)),
            system.U.high - system.U.low,
            np.full(system.p, 2 * model.sigma),
        ]
    )
    if margin > 0 and np.isfinite(L_c1) and L_c1 > 0:
        tau = margin / L_c1
        log10_points = float(np.sum(np.log10(np.maximum(widths / tau, 1.0))))
        verdict = (
            f"a grid of spacing {tau:.3g} (about 10^{log10_points:.0f} points) would certify C1 on the box, "
            "with these optimistic constants"
        )
    else:
        tau, log10_points = None, None
        verdict = "C1 fails or has no margin at sampled points, so the grid argument certifies nothing"
    return {
        "samples": samples,
        "sup_norms": S,
        "lipschitz": L,
        "mu": mu,
        "lipschitz_c1": L_c1,
        "worst_margin": margin,
        "grid_spacing": tau,
        "log10_grid_points": log10_points,
        "grid_dimensions": int(widths.size),
        "verdict": verdict,
        "note": "constants estimated on samples (lower bounds of the true ones): the grid is optimistic",
    }

"""Several certificates for one controller: each output's tube from the metric that bounds it best.

A certificate here is a metric with its verification: C1 and C2 hold, for the one controller, at
every verification sample and falsifier point of the certified domain. Each certificate bounds
the tracking error by its own tube under every disturbance with ||w|| <= sigma, so the error lies
in all of them at once, and each output's tube is the smallest of theirs.

That needs every certificate in force together. Certificate k covers the pairs (x, x*) with x in
X_cert and x - x* in its error set E_k. Up to the first moment any of them stops covering, the
error lies in every tube, hence in the box whose half-width in each state is the smallest of the
certificates' radii. If that box lies inside every E_k and leaves the nominal room in X_cert, no
certificate stops. So sigma_c of the combination is computed from the smallest tubes against the
smallest error set (:func:`combined_verification`), not taken from any one certificate.

Pure: records in, records out.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from tubeplan.certify.certification.tubes import consistent_sigma, error_half_widths
from tubeplan.records import Budget0, ConsistentSigma, FalsifierReport, ModelRecord, TubeRow, VerificationReport
from tubeplan.systems.base import ControlAffineSystem


class CertificateMismatch(ValueError):
    """Certificates that cannot be combined (another system, domain, sigma or budget, or none)."""


def _same(records: Mapping[str, ModelRecord], what: str, value_of) -> None:
    values = {name: value_of(record) for name, record in records.items()}
    if len({repr(v) for v in values.values()}) > 1:
        listed = ", ".join(f"{name}: {value!r}" for name, value in values.items())
        raise CertificateMismatch(f"the certificates differ in {what} ({listed})")


def check_combinable(records: Mapping[str, ModelRecord]) -> float:
    """Raise :class:`CertificateMismatch` unless the records certify the same system over the same
    domain and sets at the same sigma, each with a verification and its tubes at one budget;
    returns that budget."""
    if len(records) < 2:
        raise CertificateMismatch(f"several certificates need at least two, got {len(records)}")
    for name, record in records.items():
        if record.verification is None or record.tube_budget is None:
            raise CertificateMismatch(f"certificate {name!r} has no recorded verification")
        if record.certificates:
            raise CertificateMismatch(
                f"certificate {name!r} is itself a combination of {', '.join(record.certificates)}"
            )
    _same(records, "the system", lambda r: r.system)
    _same(records, "the certified domain", lambda r: sorted((r.config.get("certified_domain") or {}).items()))
    _same(records, "the sets", lambda r: r.config.get("sets", "paper"))
    _same(records, "sigma", lambda r: r.sigma)
    _same(records, "the budget of the recorded tubes", lambda r: r.tube_budget)
    _same(records, "clip_to_domain", lambda r: bool(r.config.get("clip_to_domain", False)))
    return float(next(iter(records.values())).tube_budget or 0.0)


def smallest(rows: Mapping[str, TubeRow]) -> TubeRow:
    """The row with the smallest alpha, labelled with the certificate it comes from (the first
    named wins a tie)."""
    name = min(rows, key=lambda k: float(rows[k].alpha))
    return rows[name].model_copy(update={"certificate": name})


def combined_verification(records: Mapping[str, ModelRecord], system: ControlAffineSystem) -> VerificationReport:
    """The verification of the combination: per output and budget the smallest tube of the
    certificates that report it; budget 0 holds where it holds for every certificate (their
    samples and falsifier points together); sigma_c from the smallest tubes against the
    smallest error set (see the module docstring). ``system``: the one over the common X_cert."""
    budget = check_combinable(records)
    reports = {name: record.verification for name, record in records.items() if record.verification is not None}
    first = next(iter(reports.values()))
    outputs = list(dict.fromkeys(o for report in reports.values() for o in report.tubes))
    tubes: dict[str, dict[float, TubeRow]] = {}
    for output in outputs:
        have = {name: report.tubes[output] for name, report in reports.items() if output in report.tubes}
        budgets = set.intersection(*(set(rows) for rows in have.values()))
        tubes[output] = {b: smallest({name: rows[b] for name, rows in have.items()}) for b in sorted(budgets)}
    zeros = [report.budget0 for report in reports.values() if report.budget0 is not None]
    budget0 = None
    if len(zeros) == len(reports):
        worst = max(zeros, key=lambda z: -np.inf if z.worst_q_eigenvalue is None else z.worst_q_eigenvalue)
        budget0 = Budget0(
            certified=all(z.certified for z in zeros),
            q_failures_random=sum(z.q_failures_random for z in zeros),
            q_failures_falsifier=sum(z.q_failures_falsifier for z in zeros),
            worst_q_eigenvalue=worst.worst_q_eigenvalue,
            worst_q_point=worst.worst_q_point,
            points=sum(z.points or 0 for z in zeros),
        )
    falsifiers = [report.falsifier for report in reports.values() if report.falsifier is not None]
    falsifier = None
    if len(falsifiers) == len(reports):
        falsifier = FalsifierReport(
            settings=falsifiers[0].settings,
            points=sum(f.points for f in falsifiers),
            seconds=sum(f.seconds for f in falsifiers),
        )
    errors = [
        error_half_widths(system, record.config.get("error_box", 1.0))
        for record in records.values()  # the smallest error set: every certificate must cover the tubes
    ]
    alphas = {output: float(rows[budget].alpha) for output, rows in tubes.items() if budget in rows}
    clip = bool(next(iter(records.values())).config.get("clip_to_domain", False))
    consistency = consistent_sigma(
        system, alphas, np.min(errors, axis=0), clip, float(first.sigma or 1.0), error_states=tuple(range(system.n))
    )
    return VerificationReport(
        gain=first.gain,
        samples=min(report.samples for report in reports.values()),
        seed=first.seed,
        lam=first.lam,
        sigma=first.sigma,
        boundary_fraction=min(report.boundary_fraction for report in reports.values()),
        tubes=tubes,
        budget0=budget0,
        falsifier=falsifier,
        consistent_sigma=ConsistentSigma.from_data(consistency | {"budget": budget}),
        q_not_negative_fraction=max((r.q_not_negative_fraction or 0.0) for r in reports.values()),
        worst_q_eigenvalue=max(
            (r.worst_q_eigenvalue for r in reports.values() if r.worst_q_eigenvalue is not None), default=None
        ),
        certificates=list(records),
    )


def combined_record(primary: str, records: Mapping[str, ModelRecord], system: ControlAffineSystem) -> ModelRecord:
    """The record of a model with several certificates: ``primary``'s record (its config, lam,
    history and provenance: the metric trained with the controller) with the combined
    verification and tubes, and every certificate's own record under ``certificates``."""
    if primary not in records:
        raise CertificateMismatch(f"the primary certificate {primary!r} is not among {', '.join(records)}")
    verification = combined_verification(records, system)
    budget = float(records[primary].tube_budget or 0.0)
    tubes = {output: rows[budget] for output, rows in verification.tubes.items() if budget in rows}
    base = records[primary].model_copy(deep=True)
    base.verification = verification
    base.tubes = tubes
    base.tube_budget = budget
    base.integrity = None
    base.certificates = {name: records[name] for name in [primary, *(n for n in records if n != primary)]}
    return base

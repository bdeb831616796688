"""The planner's gate: a model's tube claim is re-checked against its networks before it is
planned with (:func:`tubeplan.certify.certification.claims.check_claims`), and the result is cached per tensor
digest and claim in the user's cache directory (``$TUBEPLAN_CACHE_DIR``, else
``$XDG_CACHE_HOME/tubeplan``, else ``~/.cache/tubeplan``)."""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

import tubeplan
from tubeplan.certify.certification.claims import QUICK_FALSIFIER, QUICK_SAMPLES, ClaimReport, check_claims
from tubeplan.files import atomic_write_json

PLANNING_OUTPUTS = ("position", "input")


class ClaimNotBacked(ValueError):
    """The record's tube is not what its networks support."""


def cache_dir() -> Path:
    explicit = os.environ.get("TUBEPLAN_CACHE_DIR")
    if explicit:
        return Path(explicit)
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "tubeplan"


def _cache_key(model, outputs: list[str]) -> str:
    claim = {
        "digest": model.tensors_sha256,
        "lam": model.lam,
        "sigma": model.sigma,
        "budget": model.record.tube_budget,
        "tubes": {k: model.tubes[k].to_data() if k in model.tubes else None for k in outputs},
        "samples": QUICK_SAMPLES,
        "falsifier": QUICK_FALSIFIER.as_dict(),
        "version": tubeplan.__version__,
    }
    return hashlib.sha256(json.dumps(claim, sort_keys=True, default=str).encode()).hexdigest()


def backed_claims(model, source: str, outputs: list[str] | None = None, use_cache: bool = True) -> ClaimReport:
    """The claim check of the tubes the planner uses (position, input and the recorded states),
    from the cache when this digest and claim were checked before; raises
    :class:`ClaimNotBacked` naming ``source`` with the claimed and the backed figures."""
    names = list(outputs or [*PLANNING_OUTPUTS, *(s for s in model.system.state_names if s in model.tubes)])
    if getattr(model, "certificates", None):
        return _backed_by_each(model, source, names, use_cache)
    _refuse_an_inflated_sigma_c(model, source)
    path = cache_dir() / "claims" / f"{_cache_key(model, names)}.json"
    report = None
    if use_cache and model.tensors_sha256 and path.is_file():
        try:
            report = ClaimReport.from_dict(json.loads(path.read_text()))
        except (ValueError, KeyError, TypeError):
            report = None  # a damaged cache entry is recomputed
    if report is None:
        report = check_claims(model, names)
        if use_cache and model.tensors_sha256:
            try:
                atomic_write_json(path, report.as_dict())
            except OSError:
                pass  # an unwritable cache costs only the time of the next check
    if not report.backed:
        first = report.failures()[0]
        raise ClaimNotBacked(
            f"{source}: the recorded tube is not backed by the model's networks: {first.describe(model.sigma)}"
        )
    return report


def _refuse_an_inflated_sigma_c(model, source: str) -> None:
    """The recorded sigma_c (what the planner compares sigma with) must be what the recorded tubes
    give against the recorded error set and domain: the tensors' digest does not cover the record,
    and the tubes themselves are checked below, so an edited sigma_c is the one figure left."""
    from tubeplan.certify.certification.tubes import recorded_consistent_sigma

    recorded = model.verification.consistent_sigma if model.verification is not None else None
    if recorded is None:
        return
    derived = float(recorded_consistent_sigma(model)["sigma_c"])  # type: ignore[arg-type]
    if recorded.sigma_c > derived * (1 + 1e-9):
        raise ClaimNotBacked(
            f"{source}: the recorded sigma_c {recorded.sigma_c:.4g} is above the {derived:.4g} its recorded "
            "tubes give against its error set and certified domain"
        )


def _backed_by_each(model, source: str, names: list[str], use_cache: bool) -> ClaimReport:
    """A model with several certificates: its combined tubes and sigma_c must be the combination of
    its certificates' own records (recomputed here), and each tube is checked against the
    certificate it comes from (its own metric and claim); the reports are joined."""
    from tubeplan.certify.certification.several import CertificateMismatch, combined_verification

    try:
        again = combined_verification({name: view.record for name, view in model.certificates.items()}, model.system)
    except CertificateMismatch as error:
        raise ClaimNotBacked(f"{source}: {error}") from None
    budget = float(model.record.tube_budget or 0.0)
    for output in names:
        row = model.tubes.get(output)
        if row is None:
            continue
        own = again.tube(output, budget)
        view = model.certificates.get(row.certificate or "")
        claimed = None if view is None else view.tubes.get(output)  # what the check below checks
        if (
            own is None
            or own.alpha != row.alpha
            or own.certificate != row.certificate
            or claimed is None
            or claimed.alpha != row.alpha
        ):
            raise ClaimNotBacked(
                f"{source}: the {output} tube {row.alpha * model.sigma:.4g} (from {row.certificate!r}) is not the "
                "smallest of its certificates' own claims "
                f"({'none' if own is None else f'{own.alpha * model.sigma:.4g} from {own.certificate!r}'})"
            )
    recorded = model.verification.consistent_sigma if model.verification is not None else None
    derived = again.consistent_sigma
    if recorded is not None and derived is not None and recorded.sigma_c > derived.sigma_c * (1 + 1e-9):
        raise ClaimNotBacked(
            f"{source}: the recorded sigma_c {recorded.sigma_c:.4g} is above the {derived.sigma_c:.4g} its "
            "certificates' tubes give"
        )
    reports = []
    for name, view in model.certificates.items():
        mine = [o for o in names if o in model.tubes and model.tubes[o].certificate == name]
        if mine:
            reports.append(backed_claims(view, f"{source} (certificate {name!r})", mine, use_cache))
    return ClaimReport(
        model.tensors_sha256,
        sum(r.samples for r in reports),
        sum(r.falsifier_points for r in reports),
        sum(r.falsifier_q_failures for r in reports),
        tuple(check for r in reports for check in r.checks),
        sum(r.seconds for r in reports),
    )

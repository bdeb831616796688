"""The paper's figures and the labels its tables use, and the formatting helpers of the report."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, TypeVar

if TYPE_CHECKING:
    from tubeplan.records import ModelRecord

METHOD_LABELS: dict[str, str] = {"nnccm": "NN-CCM", "nnrccm": "NN-RCCM-P", "rccm": "RCCM-P"}


"""The paper's column names, keyed by the ``method`` a model's recorded config carries."""


METHODS: tuple[str, ...] = ("nnccm", "nnrccm", "rccm")


PAPER_SYSTEMS: dict[str, str] = {"pvtol": "PVTOL", "quadrotor": "Quad.", "neural_lander": "NL", "two_link_arm": "TLPRA"}


"""tubeplan's system names and the paper's row labels (Table 2)."""


PAPER_TABLE2: dict[str, dict[str, tuple[float, float] | None]] = {
    "pvtol": {"nnccm": (0.074, 0.047), "nnrccm": (0.064, 0.042), "rccm": (0.10, 0.05)},
    "quadrotor": {"nnccm": (0.051, 0.026), "nnrccm": (0.032, 0.015), "rccm": (0.16, 0.03)},
    "neural_lander": {"nnccm": (0.008, 0.003), "nnrccm": (0.007, 0.002), "rccm": None},
    "two_link_arm": {"nnccm": (0.034, 0.017), "nnrccm": (0.030, 0.013), "rccm": None},
}


"""The paper's Table 2: total position tracking error, mean and std over 100 runs; None = "NA"
in the paper (RCCM-P is not applicable to NL and TLPRA)."""


PAPER_CONTROLLER_RATIO = 50.0


"""The paper's Fig. 5: NN-RCCM's controller about 50 times cheaper than RCCM-P's."""


DEFAULT_LAMBDAS: tuple[float, ...] = (0.5, 0.75, 1.0, 1.25, 1.5, 1.75, 2.0)


"""The paper's range for the tube-size figures (error bars over lambda in [0.5, 2.0])."""


SWEEP_BUDGET = 0.01


"""The lambda sweep's budget: a statistical tube (1% of the uniform samples may violate C1/C2)."""


KNOWN_GAPS: dict[tuple[str, str], str] = {
    ("quadrotor", "rccm"): "no RCCM-P model file: the dense gridded SDP for the quadrotor needs about 4 TB; "
    "recipes/quadrotor_rccm_position_input.yaml makes one by cutting planes (issue 14 item 3)",
    ("neural_lander", "rccm"): "NA in the paper too: RCCM-P needs polynomial dynamics (the ground-effect "
    "network is not)",
    ("two_link_arm", "rccm"): "NA in the paper too: RCCM-P needs polynomial dynamics",
}


"""Why a (system, method) cell has no model, where the project knows; else a generic reason."""


KNOWN_REFUSALS: dict[str, str] = {
    "two_link_arm": "the paper's X0 is a single state on the boundary of X and the equilibrium torque lies on "
    "U's boundary, so no reference of the paper's sets stays inside X and U (models/README.md; "
    "corrected sets: issue 14 item 2)",
}


"""What the project knows about a system whose paper protocol refuses (appended to the reason)."""


DOCUMENTED_TRAINING_S: dict[str, tuple[float, str]] = {
    "pvtol_nnccm_position": (600.0, "models/README.md: about 10 minutes"),
    "pvtol_nnrccm_position_input": (
        (8.4 + 7.5 + 4.0 + 4.0 + 4.5) * 60,
        "models/README.md: 8.4, 7.5, 4.0, 4.0, 4.5 min",
    ),
    "pvtol_nnrccm_position": ((6.1 + 5.6 + 4.0 + 4.0) * 60, "models/README.md: 6.1, 5.6, 4.0, 4.0 min"),
    "pvtol_nnrccm_position_input_cegis": (
        ((8.4 + 7.5 + 4.0 + 4.0 + 4.5) + (5.7 + 10.1 + 10 + 11.5)) * 60,
        "README.md: the 5 pvtol_nnrccm_position_input stages, then 5.7, 10.1, 10, 11.5 min",
    ),
    "pvtol_nnrccm_position_input_short": (600.0, "models/README.md: about 10 minutes on both cores"),
    "neural_lander_nnccm_position": (180.0, "models/README.md: under 3 minutes"),
    "neural_lander_nnrccm_position": (360.0, "models/README.md: under 3 minutes per stage, 2 stages"),
    "quadrotor_nnccm_position": (300.0, "models/README.md: about 5 minutes"),
    "quadrotor_nnrccm_position": (240.0, "models/README.md: about 4 minutes"),
    "two_link_arm_nnccm_position": (360.0, "models/README.md: about 6 minutes"),
    "two_link_arm_nnrccm_position": (120.0, "models/README.md: about 2 minutes"),
    "pvtol_nnrccm_states_xcert": (
        (21 + 25 + 29 + 2.7) * 60,
        "recipes/README.md: 21, 25, 29 min (shared machine), then 2.7 min for the certification stage",
    ),
}


"""Documented training wall times (2-core machine) of the recipes whose model records do not carry
one (the learned methods record epochs, not seconds).  Used for the full-run *estimate* only."""


T = TypeVar("T")


def finite(value: Any) -> float | None:
    """A float for JSON, or None for a missing, infinite or NaN value ("none")."""
    if value is None:
        return None
    value = float(value)
    return value if math.isfinite(value) else None


def budget_label(budget: float | None, record: ModelRecord | None = None) -> str:
    """A tube's basis in words: budget 0 is the certificate (proven over the continuum where the
    record's cell certificate says so), a positive budget is statistical."""
    if budget is None:
        return "unverified"
    if float(budget) == 0:
        verification = None if record is None else record.verification
        continuum = None if verification is None else verification.continuum
        if continuum is not None and continuum.certified:
            return "budget 0, proven over the continuum"
        return "budget 0 (every sample and falsifier point; no proof)"
    return f"{100 * float(budget):g}% statistical"


def paper_figure(system: str, method: str) -> tuple[float | None, float | None, str | None]:
    """The paper's Table 2 cell: (mean, std, note); note "NA" or "not in the paper"."""
    if system not in PAPER_TABLE2:
        return None, None, "not in the paper"
    cell = PAPER_TABLE2[system].get(method)
    return (None, None, "NA") if cell is None else (cell[0], cell[1], None)


def fmt(value: float | None, digits: int = 3) -> str:
    if value is None:
        return "none"
    return f"{value:.{digits}g}"


def plus_minus(mean: float | None, std: float | None) -> str:
    if mean is None:
        return "none"
    return f"{mean:.3g} +- {std:.2g}" if std is not None else f"{mean:.3g}"


def minutes_text(seconds: float | None) -> str:
    return "unknown" if seconds is None else f"{seconds / 60:.1f} min"


@dataclass(frozen=True)
class PaperClaim:
    """One claim of the paper as the report words it: ``claim`` (what is claimed) and ``paper``
    (what the paper reports), templates whose fields (``{system}``, ...) a section fills in."""

    claim: str
    paper: str


PAPER_CLAIMS: dict[str, PaperClaim] = {
    "public_checkpoint_tube": PaperClaim(
        "PVTOL NN-RCCM-P position tube 0.788 (the paper's public code checkpoint)",
        "0.788",
    ),
    "tubes_for_all_states": PaperClaim(
        "learned tubes hold for all states (the paper's certificate from pointwise training)",
        "a tube for every learned model",
    ),
    "table2_cell": PaperClaim(
        "Table 2, {system} {label}",
        "{paper_mean:g} +- {paper_std:g}",
    ),
    "lander_inside_sets": PaperClaim(
        "Neural Lander {method} tracking inside the paper's sets",
        "X and U of the paper's appendix",
    ),
    "tubes_over_lambda": PaperClaim(
        "{system} NN-RCCM-P position tubes over lambda in [0.5, 2.0]",
        "a tube at every lambda (error bars over the range)",
    ),
    "controller_cost": PaperClaim(
        "{system}: NN-RCCM controller about 50 times cheaper than RCCM-P's geodesic controller",
        "about 50x (i7-1065G7)",
    ),
    "tube_smaller_than_ccm": PaperClaim(
        "{system}: NN-RCCM-P's position tube much smaller than NN-CCM's tube",
        "much smaller (its Fig. 3)",
    ),
    "ccm_no_input_tube": PaperClaim(
        "{system}: NN-CCM cannot provide control (input) tubes",
        "no input tube for NN-CCM",
    ),
    "breach_frequency": PaperClaim(
        "{system}: NN-RCCM-P breaches its inequalities about as often as NN-CCM",
        "almost the same frequency of certificate breaches (its Fig. 6)",
    ),
    "inside_tubes": PaperClaim(
        "the tracking error stays inside the tubes",
        "within the pre-computed bounds",
    ),
    "planning_fig7": PaperClaim(
        "PVTOL planning: NN-CCM's tube makes the goal unsafe, NN-RCCM-P plans and flies",
        "its Fig. 7",
    ),
    "zhao_tubes": PaperClaim(
        "PVTOL RCCM-P tubes (Zhao et al. 2022, SOS on polynomial-approximated dynamics)",
        "0.571 / 0.569 (position / input)",
    ),
}
"""The claims of the paper that the report measures, by key; :mod:`tubeplan.paper.claims` measures
each and gives it a verdict."""


def paper_claim(key: str, **fields: Any) -> dict[str, str]:
    """The ``claim`` and ``paper`` texts of claim ``key`` with ``fields`` filled in."""
    entry = PAPER_CLAIMS[key]
    return {"claim": entry.claim.format(**fields), "paper": entry.paper.format(**fields)}

"""The trade-off table of issue 12: for each model, its certified tube gains (position, input and
each dynamics state), its consistent sigma and the nominal's envelope inside X_cert, as data.

Rows come from the verification a model file records (``tubeplan verify MODEL --record``): the
budget-0 row where the verifier certified one (or the RCCM-P continuum certificate), else the
statistical row the record's tubes were taken at, labelled so.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, field
from typing import Any

from tubeplan.records import figure, json_safe


@dataclass(frozen=True)
class EnvelopeRow:
    """One model: gains per unit sigma (alpha), sigma_c and the envelope (half-width left to the
    nominal inside X_cert per dynamics state; negative: none) at sigma_c and at ``sigma``."""

    model: str
    method: str
    certificate: str
    """"budget 0", "proven" (continuum), "statistical 1.0%" (no budget-0 tube) or "none"."""
    gains: dict[str, float]
    sigma_c: float | None
    binding: str | None
    envelope_at_sigma_c: dict[str, float] = field(default_factory=dict)
    envelope_at_sigma: dict[str, float] = field(default_factory=dict)
    sigma: float = 1.0
    x_cert: dict[str, list[float]] = field(default_factory=dict)
    """The states whose interval differs from the paper's X."""

    def to_data(self) -> dict[str, Any]:
        """Plain data; a gain or envelope that does not exist is None (strict JSON)."""
        return json_safe(asdict(self))

    @classmethod
    def from_data(cls, data: dict[str, Any]) -> EnvelopeRow:
        """The row of :meth:`to_data`'s data: a None gain is inf (no tube), a None envelope -inf (no room)."""
        values = dict(data)
        values["gains"] = {k: figure(v) for k, v in data.get("gains", {}).items()}
        for key in ("envelope_at_sigma_c", "envelope_at_sigma"):
            values[key] = {k: figure(v, -math.inf) for k, v in data.get(key, {}).items()}
        return cls(**values)

    def to_json(self, indent: int | None = 2) -> str:
        return json.dumps(self.to_data(), indent=indent, allow_nan=False)

    @classmethod
    def from_json(cls, text: str | bytes) -> EnvelopeRow:
        return cls.from_data(json.loads(text))


def envelope_row(name: str, model) -> EnvelopeRow:
    """The row of one loaded model (its record's verification and tubes)."""
    record = model.metadata
    verification = record.verification
    names = ("position", "input", *model.system.state_names)
    consistency = None if verification is None else verification.consistent_sigma
    source: dict[str, float] = {}
    if verification is None:
        kind = "none"
    elif verification.continuum is not None:
        kind = "proven" if verification.continuum.certified else "none"
        source = {k: row.alpha for k, row in record.tubes.items()}
    else:
        budget = (
            consistency.budget
            if consistency is not None and consistency.budget is not None
            else (0.01 if record.tube_budget is None else record.tube_budget)
        )
        kind = "budget 0" if budget == 0 and verification.certified else f"statistical {budget:.1%}"
        source = {k: rows[budget].alpha for k, rows in verification.tubes.items() if budget in rows}
    gains = {k: float(v) for k, v in source.items() if k in names and math.isfinite(float(v))}
    # for a proven model the record's sigma_c is that of the continuum certificate's tubes
    kept = consistency if consistency is not None and kind != "none" else None
    return EnvelopeRow(
        model=name,
        method=record.method,
        certificate=kind,
        gains=gains,
        sigma_c=None if kept is None else kept.sigma_c,
        binding=None if kept is None else kept.binding,
        envelope_at_sigma_c={} if kept is None else dict(kept.envelope_at_sigma_c),
        envelope_at_sigma={} if kept is None else dict(kept.envelope_at_sigma),
        sigma=float(model.sigma),
        x_cert=model.system.domain_overrides,
    )


def envelope_table(rows: list[EnvelopeRow], states: tuple[str, ...]) -> str:
    """A Markdown table of the rows (the README's trade-off table)."""
    head = [
        "model",
        "certificate",
        "position",
        "input",
        *states,
        "sigma_c",
        "envelope at sigma_c",
        "envelope at sigma 1",
    ]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]

    def gain(row: EnvelopeRow, key: str) -> str:
        return f"{row.gains[key]:.3g}" if key in row.gains else "none"

    def envelope(values: dict[str, float]) -> str:
        return ", ".join(f"{k} {v:.2f}" if v > 0 else f"{k} none" for k, v in values.items()) or "none"

    for row in rows:
        cells = [
            row.model,
            row.certificate,
            gain(row, "position"),
            gain(row, "input"),
            *(gain(row, s) for s in states),
            "none" if row.sigma_c is None else f"{row.sigma_c:.3f}",
            envelope(row.envelope_at_sigma_c),
            envelope(row.envelope_at_sigma),
        ]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)

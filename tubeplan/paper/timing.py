"""Controller execution time: an NN model and an RCCM-P geodesic model side by side."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from tubeplan.paper.data import PAPER_CONTROLLER_RATIO
from tubeplan.paper.models import ModelEntry
from tubeplan.records import TableRecord, table_record_from_data


@dataclass
class TimingRow(TableRecord):
    label: str
    model: str
    kind: str
    median_s: float | None
    p10_s: float | None
    p90_s: float | None
    note: str | None = None

    @classmethod
    def from_data(cls, data: dict[str, Any]) -> TimingRow:
        return table_record_from_data(cls, data)


@dataclass
class ControllerTiming(TableRecord):
    """Seconds per controller call, measured side by side in one run
    (:func:`tubeplan.evaluate.benchmarks.controller_cost`), and the geodesic controller's median
    over each NN row's (``ratio_numpy``, ``ratio_torch``) against the paper's 50."""

    system: str
    calls: int
    rows: list[TimingRow]
    ratio_numpy: float | None
    ratio_torch: float | None
    paper_ratio: float = PAPER_CONTROLLER_RATIO
    reason: str | None = None

    @classmethod
    def from_data(cls, data: dict[str, Any]) -> ControllerTiming:
        timing = table_record_from_data(cls, data)
        timing.rows = [TimingRow.from_data(r) if isinstance(r, dict) else r for r in timing.rows]
        return timing

    CSV_COLUMNS = ("system", "label", "model", "kind", "median_s", "p10_s", "p90_s", "note")

    def csv_rows(self) -> list[list[Any]]:
        return [[self.system, r.label, r.model, r.kind, r.median_s, r.p10_s, r.p90_s, r.note] for r in self.rows]


def controller_timing(
    nn_model, nn_entry: ModelEntry, rccm_model, rccm_entry: ModelEntry, repeats: int = 2000
) -> ControllerTiming:
    """NN numpy, NN torch (and ONNX where onnxruntime is installed) and the RCCM-P geodesic
    controller on the same states, taking turns in blocks (one run: the same machine state)."""
    from tubeplan.evaluate.benchmarks import controller_cost

    result = controller_cost({nn_entry.name: nn_model, rccm_entry.name: rccm_model}, repeats=repeats)
    rows = []
    for key, kind, label, name in (
        (nn_entry.name, "numpy", f"{nn_entry.label} (numpy)", nn_entry.name),
        (f"{nn_entry.name} (torch)", "torch", f"{nn_entry.label} (torch)", nn_entry.name),
        (f"{nn_entry.name} (onnx)", "onnx", f"{nn_entry.label} (ONNX)", nn_entry.name),
        (rccm_entry.name, "geodesic", f"{rccm_entry.label} (geodesic)", rccm_entry.name),
    ):
        row = result.get(key)
        if row is None:
            continue
        if "unavailable" in row:
            rows.append(TimingRow(label, name, kind, None, None, None, note=str(row["unavailable"])))
            continue
        rows.append(TimingRow(label, name, kind, float(row["median_s"]), float(row["p10_s"]), float(row["p90_s"])))
    by_kind = {r.kind: r.median_s for r in rows}
    geodesic = by_kind.get("geodesic")

    def ratio(kind: str) -> float | None:
        other = by_kind.get(kind)
        return None if geodesic is None or not other else geodesic / other

    return ControllerTiming(
        system=nn_entry.system,
        calls=int(result["calls"]),
        rows=rows,
        ratio_numpy=ratio("numpy"),
        ratio_torch=ratio("torch"),
    )

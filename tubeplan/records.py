"""Typed records of what tubeplan produces: a plan, a verification, a model's metadata, a batch.

Each record is a pydantic model that reads and writes the JSON the files hold
(``from_json`` / ``to_json``; ``from_data`` / ``to_data`` for the parsed form).  Fields that
code reads are typed; anything else a file carries (older or newer keys) is kept as is
(``extra="allow"``), so every file written by an earlier release still loads and a round trip
loses nothing.  Budgets are floats (``0.0`` is the certificate), statuses are enums, and the
records people look at have ``.plot()``, which returns a matplotlib figure.

The schemas of the files are documented in docs/records.md.
"""

from __future__ import annotations

import dataclasses
import json
import math
from enum import StrEnum
from typing import Annotated, Any, Self, TypeVar

import numpy as np
from pydantic import BaseModel, BeforeValidator, ConfigDict, Field, field_validator

from tubeplan.scenario import Scenario


class Record(BaseModel):
    """A JSON-backed record: typed fields plus whatever else the file carries."""

    model_config = ConfigDict(extra="allow", populate_by_name=True)

    @classmethod
    def from_data(cls, data: dict[str, Any]) -> Self:
        """The record of parsed JSON (a dict); a field of the wrong type raises ``ValueError``."""
        return cls.model_validate(data)

    @classmethod
    def from_json(cls, text: str | bytes) -> Self:
        return cls.from_data(json.loads(text))

    def to_data(self) -> dict[str, Any]:
        """Plain data (dicts, lists, numbers, strings, None) in the file's layout; a figure that
        does not exist (an infinite or NaN number: an uncertified tube) is None."""
        return json_safe(_plain(self.model_dump(mode="python", by_alias=True, exclude_unset=True)))

    def to_json(self, indent: int | None = 2) -> str:
        """Strict JSON text (``null`` where a figure does not exist)."""
        return json.dumps(self.to_data(), indent=indent, allow_nan=False)


def _plain(value: Any) -> Any:
    """Float dict keys (budgets) back to the strings the files use; enums to their values."""
    if isinstance(value, dict):
        return {(str(float(k)) if isinstance(k, float) else k): _plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    if isinstance(value, StrEnum):
        return value.value
    return value


def figure(value: Any, absent: float = math.inf) -> float:
    """A float read from a file where ``null`` means "no figure": ``absent`` (``inf`` for a tube or
    bound that does not exist, ``-inf`` for a maximum over nothing)."""
    return absent if value is None else float(value)


NoTubeIsInf = Annotated[float, BeforeValidator(lambda value: figure(value, math.inf))]
"""A tube gain, radius or bound in memory: ``inf`` where there is none, so that comparisons and
``math.isfinite`` say "uncertified". Files hold ``null`` there (strict JSON); files written
before that rule hold JSON's ``Infinity``, and both read back as ``inf``."""


NoRoomIsMinusInf = Annotated[float, BeforeValidator(lambda value: figure(value, -math.inf))]
"""The room a nominal keeps inside X: ``-inf`` in memory where a state has no tube (so no room is
certified), ``null`` in the files."""


# ------------------------------------------------------------------------ table rows


T = TypeVar("T")


def table_record_from_data(cls: type[T], data: dict[str, Any]) -> T:
    """A dataclass from ``to_json`` data (unknown keys ignored, so older files still load)."""
    names = {f.name for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
    return cls(**{k: v for k, v in data.items() if k in names})


def json_safe(value: Any) -> Any:
    """``value`` with every infinite or NaN float replaced by None ("none"): the files are strict JSON."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    if isinstance(value, np.generic):
        return json_safe(value.item())
    return value


class TableRecord:
    """A dataclass row of the paper's tables and of the feedback frontier, with the interface of
    :class:`Record`: ``to_data`` / ``from_data`` (plain data: lists, dicts, floats, strings, None;
    an infinite or NaN figure is None, so the files are strict JSON) and ``to_json`` /
    ``from_json`` (the text). Subclasses with nested rows override ``from_data``."""

    def to_data(self) -> dict[str, Any]:
        return json_safe(dataclasses.asdict(self))  # type: ignore[call-overload]

    def to_json(self, indent: int | None = 2) -> str:
        return json.dumps(self.to_data(), indent=indent, allow_nan=False)

    @classmethod
    def from_data(cls, data: dict[str, Any]) -> Any:
        return table_record_from_data(cls, data)

    @classmethod
    def from_json(cls, text: str | bytes) -> Any:
        return cls.from_data(json.loads(text))


# ----------------------------------------------------------------------------------- tubes


class TubeRow(Record):
    """One certified tube: gain alpha (radius alpha sigma) for an output at a budget."""

    output: str | None = None
    lam: float | None = None
    alpha: NoTubeIsInf
    mu: NoTubeIsInf | None = None
    scale: NoTubeIsInf | None = None
    c1_violation: float | None = None
    c2_violation: float | None = None
    q_not_negative: float | None = None
    statistical: bool | None = None
    certificate: str | None = None
    """For a model with several certificates: the one (metric) this tube comes from."""

    @property
    def certified(self) -> bool:
        return math.isfinite(self.alpha)


class Budget0(Record):
    """The budget-0 check: Q negative definite at every fresh sample and every falsifier point."""

    certified: bool
    q_failures_random: int = 0
    q_failures_falsifier: int = 0
    worst_q_eigenvalue: float | None = None
    worst_q_point: dict[str, list[float]] | None = None
    points: int | None = None


class ConsistentSigma(Record):
    """sigma_c: the largest disturbance bound at which the tubes fit their own certified domain."""

    sigma_c: NoTubeIsInf
    binding: str | None = None
    limits: dict[str, NoTubeIsInf] = Field(default_factory=dict)
    envelope_at_sigma_c: dict[str, NoRoomIsMinusInf] = Field(default_factory=dict)
    envelope_at_sigma: dict[str, NoRoomIsMinusInf] = Field(default_factory=dict)
    budget: float | None = None


class CCMTube(Record):
    w_bar: NoTubeIsInf
    tube_all_states: NoTubeIsInf
    w_violation: float | None = None


class CCMReport(Record):
    """The NN-CCM certificate: the CCM condition without disturbance and its tube for all states."""

    samples: int | None = None
    ccm_violation_fraction: float
    eps: float | None = None
    tube_with_w_ub: float | None = None
    tubes: dict[float, CCMTube] = Field(default_factory=dict)

    def tube_all_states(self, budget: float | None) -> float | None:
        """The CCM tube for all states at ``budget`` (0.01 where None), or None where there is none."""
        row = self.tubes.get(0.01 if budget is None else float(budget))
        return None if row is None or not math.isfinite(row.tube_all_states) else row.tube_all_states


class FalsifierReport(Record):
    """What the gradient falsifier ran (``settings``) and how many end points it left."""

    settings: dict[str, Any] = Field(default_factory=dict)
    points: int = 0
    seconds: float = 0.0


class LipschitzGrid(Record):
    """The grid argument of the paper's Proposition 1, with sample-estimated constants."""

    samples: int
    lipschitz_c1: NoTubeIsInf
    worst_margin: NoTubeIsInf
    verdict: str


class ContinuumReport(Record):
    """RCCM-P's certificate over the continuum (``tubeplan.certify.certification.continuum``):
    whether every cell bound holds, the mu it certifies, and per condition (C1, W, each output's
    C2) the refinement's report, kept as the plain data the certificate writes."""

    certified: bool
    mu: float | None = None
    mu_sampled: float | None = None
    lam: float | None = None
    sigma: float | None = None
    c1: dict[str, Any] = Field(default_factory=dict)
    w: dict[str, Any] = Field(default_factory=dict)
    tubes: dict[str, dict[str, Any]] = Field(default_factory=dict)
    """Per output: the C2 refinement's report, with ``alpha`` the certified gain."""
    c1_bound: float | None = None
    w_bound: float | None = None
    coordinates: dict[str, list[str]] = Field(default_factory=dict)
    seconds: float | dict[str, float] | None = None


class VerificationReport(Record):
    """What ``tubeplan verify`` found (the ``verification`` entry of a model file)."""

    gain: str | None = None
    samples: int
    seed: int | None = None
    lam: float | None = None
    sigma: float | None = None
    boundary_fraction: float = 0.0
    c3_c4_samples: int | None = None
    tubes: dict[str, dict[float, TubeRow]]
    budget0: Budget0 | None = None
    falsifier: FalsifierReport | None = None
    consistent_sigma: ConsistentSigma | None = None
    continuum: ContinuumReport | None = None
    ccm: CCMReport | None = None
    lipschitz_grid: LipschitzGrid | None = None
    q_not_negative_fraction: float | None = None
    q_not_negative_fraction_boundary: float | None = None
    worst_q_eigenvalue: float | None = None
    c3_violation_fraction: float | None = None
    c4_max_abs: float | None = None
    seconds: dict[str, float] = Field(default_factory=dict)
    certificates: list[str] = Field(default_factory=list)
    """For a model with several certificates: the names of those this verification combines."""

    @property
    def certified(self) -> bool:
        """Budget 0 holds at every sample and falsifier point (a sampled certificate; see
        ``continuum`` for a proof over the continuum where one was run)."""
        return self.budget0 is not None and self.budget0.certified

    @property
    def budgets(self) -> list[float]:
        return sorted({b for rows in self.tubes.values() for b in rows})

    def tube(self, output: str, budget: float) -> TubeRow | None:
        return self.tubes.get(output, {}).get(float(budget))

    def plot(self, ax=None):
        """Tube gains per output at each budget (log scale; none where uncertified)."""
        from tubeplan.plots.record_figures import verification_figure

        return verification_figure(self, ax)


class ModelRecord(Record):
    """The metadata a model file carries beside its tensors (see tubeplan.certify.models.model_file)."""

    format: str | None = None
    system: str
    lam: float | None = None
    """The certified contraction rate lambda."""
    sigma: float | None = None
    """The disturbance bound the tubes are certified for (radius = alpha sigma)."""
    w_lb: float | None = None
    config: dict[str, Any] = Field(default_factory=dict)
    history: list[dict[str, Any]] = Field(default_factory=list)
    tubes: dict[str, TubeRow] = Field(default_factory=dict)
    tube_budget: float | None = None
    verification: VerificationReport | None = None
    provenance: dict[str, Any] | None = None
    integrity: dict[str, Any] | None = None
    lambda_selection: dict[str, Any] | None = None
    system_description: dict[str, Any] | None = None
    basis: dict[str, Any] | None = None
    """RCCM-P: the polynomial basis of W(x) and Y(x)."""
    sdp: dict[str, Any] | None = None
    """RCCM-P: the SDP line search (solves, chosen lambda, grid alpha and mu)."""
    distillation: dict[str, Any] | None = None
    refinements: list[dict[str, Any]] = Field(default_factory=list)
    """``tubeplan verify --record`` of tubes for further outputs, one report per run."""
    certificates: dict[str, ModelRecord] = Field(default_factory=dict)
    """Several certificates for one controller: each metric's own record, by name (the record a
    model file of the controller and that metric alone would carry: its config, rate, tubes,
    verification and tensor digest). Empty for a model with one metric. Where it is not empty,
    ``tubes`` and ``verification`` are their combination (``certify.certification.several``)."""

    @property
    def method(self) -> str:
        return str(self.config.get("method", "nnrccm"))

    def plot(self, ax=None):
        """The training history: violation fractions per epoch (log scale)."""
        from tubeplan.plots.record_figures import history_figure

        return history_figure(self, ax)


# ------------------------------------------------------------------------------------ plans


class PlanStatus(StrEnum):
    """How planning one scenario ended (``solved`` or why not)."""

    SOLVED = "solved"
    INFEASIBLE = "infeasible"
    NO_SEED_PATH = "no_seed_path"
    SOLVER_FAILED = "solver_failed"
    TUBE_TOO_LARGE = "tube_too_large"
    CLOSED_LOOP_DIVERGED = "closed_loop_diverged"


class RowStatus(StrEnum):
    """A batch row's status: a plan status, or why the pair gave no plan."""

    SOLVED = "solved"
    INFEASIBLE = "infeasible"
    NO_SEED_PATH = "no_seed_path"
    SOLVER_FAILED = "solver_failed"
    TUBE_TOO_LARGE = "tube_too_large"
    CLOSED_LOOP_DIVERGED = "closed_loop_diverged"
    CLAIM_NOT_BACKED = "claim_not_backed"
    INVALID_INPUT = "invalid_input"
    TIMEOUT = "timeout"
    CRASHED = "crashed"


class PlanModel(Record):
    path: str
    method: str | None = None
    tube_budget: float | None = None
    certificate: str | None = None
    claim_check: dict[str, Any] | str | None = None
    """The re-check of the model's tube claim against its networks (or why it was skipped)."""


class PlanTubes(Record):
    position: float
    input: float
    states: dict[str, float] = Field(default_factory=dict)


class PlanCertification(Record):
    certified: bool
    sigma: float
    sigma_c: float | None = None
    binding: str | None = None
    reason: str


class Nominal(Record):
    """The planned trajectory: knot times (N+1,), states (N+1, n), inputs (N, m) held per interval."""

    t: list[float]
    x: list[list[float]]
    u: list[list[float]]
    final_time: float
    cost: float | None = None
    substeps: int = 1


class DeviationTrace(Record):
    """Deviations from the nominal along a whole flight: at each window end ``t`` (s), the largest
    position and input deviation over the runs and over that window (so no peak is thinned away)."""

    t: list[float]
    position: list[float]
    input: list[float]


class ClosedLoopKind(Record):
    """The runs of one disturbance kind flown on the plan."""

    max_position_deviation: float
    position_tube: float
    position_tube_exits: int
    max_input_deviation: float
    input_tube: float
    input_tube_exits: int
    collisions: int = 0
    min_clearance: float | None = None
    domain_exits: int = 0
    domain_exits_by_state: dict[str, int] = Field(default_factory=dict)
    max_state_deviation: dict[str, float] = Field(default_factory=dict)
    input_limit_exits: int | None = None
    trajectories: list[list[list[float]]] = Field(default_factory=list)
    """The first few runs' positions, thinned (runs, points, 2)."""
    trace: DeviationTrace | None = None
    """The deviations along the whole flight (largest over the runs, per window of time)."""

    @property
    def tube_exits(self) -> int:
        return self.position_tube_exits + self.input_tube_exits


class ClosedLoop(Record):
    runs_per_kind: int
    dt: float
    diverged: bool = False
    reason: str | None = None
    kinds: dict[str, ClosedLoopKind] = Field(default_factory=dict)
    all_inside_tubes: bool = False
    collisions: int = 0
    domain_exits: int = 0


class PlanRecord(Record):
    """One plan (``plan.json``): the scenario, the model and tubes it used, the outcome, the
    nominal trajectory and the closed-loop check."""

    scenario: Scenario
    scenario_file: str
    model: PlanModel
    tubes: PlanTubes
    certification: PlanCertification | None = None
    status: PlanStatus
    reason: str = ""
    proof: str | None = None
    timings: dict[str, float] = Field(default_factory=dict)
    smoothness: dict[str, int | float] = Field(default_factory=dict)
    bounds: dict[str, Any] = Field(default_factory=dict)
    horizon: dict[str, Any] = Field(default_factory=dict)
    attempts: list[dict[str, Any]] = Field(default_factory=list)
    domain_notes: list[str] = Field(default_factory=list)
    min_clearance: float | None = None
    seed_path: list[list[float]] | None = None
    nominal: Nominal | None = None
    closed_loop: ClosedLoop | None = None
    provenance: dict[str, Any] | None = None

    @field_validator("bounds", "horizon", "smoothness", mode="before")
    @classmethod
    def _none_is_empty(cls, value: Any) -> Any:
        return {} if value is None else value

    @property
    def solved(self) -> bool:
        return self.status == PlanStatus.SOLVED

    def to_data(self) -> dict[str, Any]:
        data = super().to_data()
        data["scenario"] = self.scenario.model_dump(mode="json")
        return data

    def plot(self, ax=None):
        """The workspace: obstacles, seed path, nominal with its position tube, closed-loop runs
        (a matplotlib figure)."""
        from tubeplan.plots.plan_figures import workspace_figure

        return workspace_figure(self, ax).figure


# ------------------------------------------------------------------------------------ batch


class BatchRow(Record):
    """One (scenario, model) pair of a batch (a line of rows.jsonl; columns of results.csv)."""

    scenario: str
    scenario_file: str
    model: str
    model_file: str
    status: RowStatus
    reason: str = ""
    kind: str | None = None
    difficulty: int | float | None = None
    expect: str | None = None
    seed_s: float | None = None
    solve_s: float | None = None
    check_s: float | None = None
    planning_s: float | None = None
    final_time: float | None = None
    cost: float | None = None
    min_clearance: float | None = None
    position_tube: float | None = None
    input_tube: float | None = None
    max_position_deviation: float | None = None
    max_input_deviation: float | None = None
    tube_exits: int | None = None
    collisions: int | None = None
    domain_exits: int | None = None
    closed_loop_runs: int | None = None
    proof: str | None = None
    knots: int | None = None
    solves: int | None = None


class ModelSummary(Record):
    """Per model of a batch: how many pairs it solved and how fast."""

    model: str
    pairs: int
    solved: int
    feasibility_rate: float
    planning_median_s: float | None = None
    planning_p90_s: float | None = None
    tube_exits: int = 0
    collisions: int = 0
    statuses: dict[str, int] = Field(default_factory=dict)


class BatchResult(Record):
    """A batch's results (``results.json``): the column list, the rows and the per-model summary
    (also in ``summary.json``; a results.json written before the summary was added gets it computed)."""

    columns: list[str] = Field(default_factory=list)
    rows: list[BatchRow]
    summary: list[ModelSummary] = Field(default_factory=list)

    def plot(self, ax=None):
        """Feasibility rate per model, failures stacked by status."""
        from tubeplan.plots.batch_figures import feasibility_figure

        return feasibility_figure(self, ax).figure

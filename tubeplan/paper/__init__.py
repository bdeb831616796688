"""The paper's evaluation (NN-RCCM, ICML 2024, section 5) regenerated from tubeplan, one module per
section, as typed records (schemas in docs/reproduce.md). Every section is a function of loaded
models, scenarios and records: no file is read or written and nothing is printed here;
:mod:`tubeplan.commands.reproduce` runs the sections and writes their files, and
:mod:`tubeplan.plots.reproduce_figures` draws them. Each section's names are re-exported here."""

from __future__ import annotations

from tubeplan.paper.claims import (  # noqa: F401
    Claim,
    _feedback_reason,
    unreproduced_claims,
)
from tubeplan.paper.data import (  # noqa: F401
    DEFAULT_LAMBDAS,
    DOCUMENTED_TRAINING_S,
    KNOWN_GAPS,
    KNOWN_REFUSALS,
    METHOD_LABELS,
    METHODS,
    PAPER_CLAIMS,
    PAPER_CONTROLLER_RATIO,
    PAPER_SYSTEMS,
    PAPER_TABLE2,
    SWEEP_BUDGET,
    PaperClaim,
    T,
    budget_label,
    finite,
    fmt,
    minutes_text,
    paper_claim,
    paper_figure,
    plus_minus,
)
from tubeplan.paper.estimate import (  # noqa: F401
    FullRunEstimate,
    RecipeEstimate,
    _sample_epochs,
    full_run_estimate,
    recipe_order,
    recipes_by_name,
)
from tubeplan.paper.feedback import (  # noqa: F401
    FeedbackFrontier,
    FeedbackRow,
    clipped_to,
    feedback_rows,
    frontier_sets,
    full_state_lqr,
)
from tubeplan.paper.models import (  # noqa: F401
    ModelEntry,
    _preference,
    certificate_of,
    missing_reason,
    model_entry,
    primary_models,
    reported_systems,
)
from tubeplan.paper.planning import (  # noqa: F401
    PlanningFigure,
    PlanningRow,
    ccm_planning_row,
    ccm_tube,
    planning_ccm_entry,
    planning_row,
)
from tubeplan.paper.report import (  # noqa: F401
    FigureFile,
    ReproduceReport,
    _share,
    feedback_markdown,
    render_report,
    table2_markdown,
    table2_text,
)
from tubeplan.paper.table2 import (  # noqa: F401
    Curve,
    Table2,
    TrackingRow,
    _paper_design,
    cell_models,
    choose_cells,
    controller_seconds_per_call,
    paper_references,
    references_key,
    table2_row,
)
from tubeplan.paper.timing import (  # noqa: F401
    ControllerTiming,
    TimingRow,
    controller_timing,
)
from tubeplan.paper.tube_sweeps import (  # noqa: F401
    TubeFigure,
    TubeSweep,
    tube_sweep,
)
from tubeplan.paper.violations import (  # noqa: F401
    ViolationRecord,
    violation_record,
)

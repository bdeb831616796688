"""The linear-feedback frontier of Table 2's protocol (tubeplan.paper.feedback)."""

from __future__ import annotations

import json

import numpy as np
import scipy.linalg

from tubeplan import paper as rp
from tubeplan.files import load_system
from tubeplan.paper.feedback import (
    FeedbackFrontier,
    FeedbackRow,
    clipped_to,
    feedback_rows,
    frontier_sets,
    full_state_lqr,
)
from tubeplan.sim.reference import sample_references


def test_lqr_gain_solves_the_riccati_equation_and_stabilises_the_equilibrium():
    pvtol = load_system("pvtol")
    x_eq, u_eq = pvtol.equilibrium_state, pvtol.equilibrium_input()
    A = np.array(pvtol.casadi_functions["A"](x_eq, u_eq, np.zeros(pvtol.p)))
    B = pvtol.B(x_eq)
    K = full_state_lqr(pvtol, 10.0, 0.5)
    assert K.shape == (pvtol.m, pvtol.n)
    Q = np.diag([10.0, 10.0, 1.0, 1.0, 1.0, 1.0])
    P = scipy.linalg.solve_continuous_are(A, B, Q, 0.5 * np.eye(pvtol.m))
    np.testing.assert_allclose(K, -B.T @ P / 0.5, rtol=1e-10)
    assert np.linalg.eigvals(A + B @ K).real.max() < 0
    # the positions weigh more: a larger position weight gives a larger gain
    assert np.abs(full_state_lqr(pvtol, 100.0, 0.5)).max() > np.abs(K).max()


def test_clipped_law_never_leaves_u():
    pvtol = load_system("pvtol")
    law = clipped_to(pvtol.U, lambda x, x_ref, u_ref: u_ref + 100.0 * (x - x_ref)[..., :2])
    rng = np.random.default_rng(0)
    x, x_ref = pvtol.X.sample(rng, 50), pvtol.X.sample(rng, 50)
    u = law(x, x_ref, pvtol.U.sample(rng, 50))
    assert np.all(pvtol.U.contains(u))


def test_frontier_flies_each_gain_unclipped_and_clipped_on_the_same_references():
    pvtol = load_system("pvtol")
    references = sample_references(pvtol, 3, horizon=1.0, dt=0.01, seed=0)
    rows = feedback_rows(pvtol, references, seed=0, weights=((1.0, 1.0), (1000.0, 0.01)), horizon=1.0)
    assert [(r.position_weight, r.clipped) for r in rows] == [
        (1.0, False),
        (1.0, True),
        (1000.0, False),
        (1000.0, True),
    ]
    for row in rows:
        assert row.runs == 3 and row.system == "pvtol" and row.sets == "paper"
        if row.clipped:  # a clipped feedback stays inside U by construction
            assert row.inputs_inside == 1.0 and row.steps_outside == 0.0
    # the stiff unclipped gain overflows within the second: a row without figures, not made-up shares
    stiff = rows[2]
    assert stiff.mean is None and "diverged" in stiff.reason
    assert stiff.inputs_inside is None and stiff.steps_outside is None and stiff.inside_domain is None
    section = "\n".join(rp.feedback_markdown(FeedbackFrontier(rows, seed=0), None))
    assert "| pvtol | paper | 1000 / 0.01 | 224 | none (diverged" in section and "| - | - |" in section
    low, low_clipped = rows[0], rows[1]
    if low.steps_outside == 0.0:  # a gain that never leaves U is unchanged by the clipping
        assert low.mean == low_clipped.mean
    again = feedback_rows(pvtol, references, seed=0, weights=((1.0, 1.0), (1000.0, 0.01)), horizon=1.0)
    assert [r.to_data() for r in again] == [r.to_data() for r in rows]  # deterministic for a seed


def _row(gain: float, clipped: bool, mean: float | None, outside: float = 0.0) -> FeedbackRow:
    return FeedbackRow(
        system="quadrotor",
        sets="paper",
        position_weight=gain,
        input_weight=1.0,
        gain=gain,
        clipped=clipped,
        runs=100,
        mean=mean,
        std=None if mean is None else 0.1 * mean,
        inputs_inside=1.0 if clipped or outside == 0 else 0.0,
        steps_outside=outside,
        inside_domain=1.0,
    )


def test_explanation_says_whether_a_feedback_inside_u_reaches_the_paper():
    frontier = FeedbackFrontier(
        [_row(5, False, 0.27), _row(5, True, 0.27), _row(100, False, 0.024, 0.35), _row(100, True, 1.7)], seed=0
    )
    assert frontier.best_inside_u("quadrotor").gain == 5
    assert frontier.smallest_gain_reaching("quadrotor", 0.032).gain == 100
    text = frontier.explain("quadrotor", 0.032)
    assert "reaches 0.032 at |K| 100" in text and "35% of the steps" in text and "above the paper's figure" in text
    assert frontier.explain("pvtol", 0.064) is None  # no rows for that system
    assert "no LQR gain tried reaches 0.001" in frontier.explain("quadrotor", 0.001)
    back = FeedbackFrontier.from_data(json.loads(json.dumps(frontier.to_data())))
    assert back == frontier and len(back.csv_rows()) == 4


def test_a_table2_claim_behind_the_paper_carries_the_frontier_reason():
    cell = rp.table2_row("quadrotor", "nnrccm", reason="stand-in")  # the paper's figures, no model flown
    cell.model, cell.runs, cell.mean, cell.std, cell.reason = "q", 100, 0.04, 0.006, None
    cell.inputs_inside_fraction = 0.2
    table = rp.Table2(rows=[cell], seed=0, horizon=10, dt=0.01, sigma=1)
    frontier = FeedbackFrontier([_row(5, False, 0.27), _row(5, True, 0.16), _row(100, False, 0.024, 0.35)], seed=0)
    claims = {c.claim: c for c in rp.unreproduced_claims(table, None, [], [], [], feedback=frontier)}
    reason = claims["Table 2, Quad. NN-RCCM-P"].reason
    assert "no linear feedback that stays inside U reaches the paper's figure" in reason
    assert "inside U in 20% of the runs" in reason
    # without the frontier the claim keeps the generic reason
    plain = {c.claim: c for c in rp.unreproduced_claims(table, None, [], [], [])}
    assert "issue 14 item 2" in plain["Table 2, Quad. NN-RCCM-P"].reason
    section = "\n".join(rp.feedback_markdown(frontier, table))
    assert "## Linear feedback on the same protocol" in section and "| quadrotor | paper | 5 / 1 | 5 |" in section


def test_systems_with_corrected_sets_fly_them():
    assert frontier_sets("two_link_arm") == "corrected" and frontier_sets("neural_lander") == "corrected"
    assert frontier_sets("pvtol") == "paper" and frontier_sets("quadrotor") == "paper"

"""`tubeplan reproduce` (tubeplan/paper/, tubeplan/plots/reproduce_figures.py,
tubeplan/commands/reproduce.py): known answers with tiny run counts."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

from tubeplan import paper as rp
from tubeplan.evaluate.model_table import load_recipes, read_record
from tubeplan.files import MODELS_DIR, PROJECT_ROOT
from tubeplan.records import ModelRecord

LANDER = MODELS_DIR / "neural_lander_nnrccm_position.safetensors"


def _record(method: str, outputs: list[str], budget: float | None = 0.01, **extra) -> ModelRecord:
    return ModelRecord.from_data(_record_data(method, outputs, budget, **extra))


def _record_data(method: str, outputs: list[str], budget: float | None = 0.01, **extra) -> dict:
    return {
        "system": "pvtol",
        "lam": 0.5,
        "sigma": 1.0,
        "tube_budget": budget,
        "config": {"method": method, "outputs": outputs},
        "tubes": {"position": {"alpha": 0.5}, "input": {"alpha": 0.6}},
        **extra,
    }


def _tube_sweep() -> rp.TubeSweep:
    """A PVTOL position sweep at two rates, the second without a tube."""
    return rp.TubeSweep(
        system="pvtol",
        method="nnrccm",
        label="NN-RCCM-P",
        model="m",
        quantity="position",
        lambdas=[0.5, 1.0],
        radii=[0.4, None],
        budget=0.01,
        samples=10,
        seed=1,
        recorded_lam=0.5,
        recorded_radius=0.45,
        recorded_basis="1% statistical",
    )


def test_table2_paper_column_and_missing_models_give_none_rows_with_reasons():
    row = rp.table2_row("pvtol", "nnrccm", reason="no NN-RCCM-P model of pvtol in /nowhere")
    assert (row.paper_mean, row.paper_std) == (0.064, 0.042)
    assert row.mean is None and row.runs == 0 and row.reason == "no NN-RCCM-P model of pvtol in /nowhere"
    assert rp.table2_row("quadrotor", "rccm", reason=rp.missing_reason("quadrotor", "rccm", "m")).paper_mean == 0.16
    assert "4 TB" in rp.missing_reason("quadrotor", "rccm", "m")
    lander = rp.table2_row("neural_lander", "rccm", reason=rp.missing_reason("neural_lander", "rccm", "m"))
    assert lander.paper_mean is None and lander.paper_note == "NA" and "NA in the paper" in lander.reason
    assert rp.paper_figure("rope", "nnrccm") == (None, None, "not in the paper")
    assert rp.missing_reason("pvtol", "nnccm", "DIR") == "no NN-CCM model of pvtol in DIR"
    # every cell of the paper's Table 2 is in the paper column
    assert rp.PAPER_TABLE2["quadrotor"]["nnrccm"] == (0.032, 0.015)
    assert rp.PAPER_TABLE2["two_link_arm"]["nnccm"] == (0.034, 0.017)


def test_model_entries_from_records_and_the_paper_design_stands_in_table2():
    both = rp.model_entry("pvtol_nnrccm_position_input", "a", _record("nnrccm", ["position", "input"]))
    position = rp.model_entry("pvtol_nnrccm_position", "b", _record("nnrccm", ["position"]))
    position_b0 = rp.model_entry("pvtol_nnrccm_position_cegis", "c", _record("nnrccm", ["position"], budget=0.0))
    rccm = rp.model_entry(
        "pvtol_rccm_position_input",
        "d",
        _record(
            "rccm",
            ["position", "input"],
            budget=0.0,
            verification={"samples": 10, "tubes": {}, "continuum": {"certified": True}},
        ),
    )
    assert rp.model_entry("ground_effect", "e", ModelRecord(system="neural_lander", config={})) is None
    primary = rp.primary_models([both, position_b0, position, rccm])
    assert primary[("pvtol", "nnrccm")].name == "pvtol_nnrccm_position"  # z = positions, the base recipe
    assert primary[("pvtol", "rccm")].name == "pvtol_rccm_position_input"
    assert rccm.certificate.startswith("budget 0, proven over the continuum")
    assert both.certificate.startswith("statistical") and both.position_tube == 0.5 and both.input_tube == 0.6
    assert rp.budget_label(0.01) == "1% statistical"
    assert (
        rp.budget_label(
            0.0,
            _record("rccm", ["position"], verification={"samples": 1, "tubes": {}, "continuum": {"certified": True}}),
        )
        == "budget 0, proven over the continuum"
    )


def _measured_row(
    model: str, outputs: list[str], mean: float | None, runs: int = 100, method: str = "nnrccm", sets: str = "paper"
):
    row = rp.table2_row("neural_lander", method, reason="stand-in", seed=0)
    row.model, row.outputs, row.mean, row.std, row.runs, row.reason = model, outputs, mean, 0.001, runs, None
    row.sets = sets
    return row


def test_each_table2_cell_is_its_lowest_full_protocol_row_of_the_paper_design():
    rows = [
        _measured_row("base", ["position"], 0.0184),
        _measured_row("tight", ["position"], 0.0070),
        _measured_row("corrected", ["position"], 0.0063, sets="corrected"),  # other sets, other references
        _measured_row("few_runs", ["position"], 0.0010, runs=5),  # not the full protocol
        _measured_row("with_inputs", ["position", "input"], 0.0050),  # not the paper's NN-RCCM-P design
        _measured_row("failed", ["position"], None),
        _measured_row("ccm_a", ["position", "input"], 0.05, method="nnccm"),
        _measured_row("ccm_b", ["position", "input"], 0.03, method="nnccm"),
    ]
    table = rp.Table2(rows=rp.choose_cells(rows), seed=0, horizon=10.0, dt=0.01, sigma=1.0)
    cell = table.cell("neural_lander", "nnrccm")
    # the lowest of the paper's design on the paper's sets: not few_runs (5 runs), with_inputs
    # (z = positions and inputs) or corrected (lower, but flown on the corrected sets' references)
    assert cell is not None and cell.model == "tight" and cell.mean == 0.0070
    note = cell.note or ""
    assert "lowest of 2" in note and "paper's design" in note and "corrected sets" in note
    assert [r.model for r in rows if r.primary] == ["tight", "ccm_b"]
    assert len(table.rows) == 8  # every measured model stays in the table, below the cell
    # with no row on the paper's sets, the corrected one stands in the cell
    only_corrected = rp.choose_cells([_measured_row("corrected", ["position"], 0.0063, sets="corrected")])
    assert only_corrected[0].primary


def test_systems_outside_the_paper_are_reported_only_with_a_model():
    rope = rp.model_entry("rope_nnrccm_position_input", "r", _record("nnrccm", ["position"], system="rope"))
    assert rope is not None
    names = ["pvtol", "two_link_arm", "rope_true", "rope"]
    assert rp.reported_systems(names, [rope]) == ["pvtol", "two_link_arm", "rope"]


def test_a_cell_without_any_measured_row_keeps_its_provisional_row():
    rows = [_measured_row("first", ["position"], None), _measured_row("second", ["position"], None)]
    rows[0].primary, rows[1].primary = False, True
    assert [r.primary for r in rp.choose_cells(rows)] == [False, True]


def test_every_section_names_the_model_the_table_chose():
    base = rp.model_entry("neural_lander_nnrccm_position", "a", _record("nnrccm", ["position"], system="neural_lander"))
    tight = rp.model_entry(
        "neural_lander_nnrccm_position_tail", "b", _record("nnrccm", ["position"], system="neural_lander")
    )
    assert base is not None and tight is not None
    assert rp.cell_models([base, tight])[("neural_lander", "nnrccm")].name == base.name  # provisional
    rows = rp.choose_cells(
        [_measured_row(base.name, ["position"], 0.0184), _measured_row(tight.name, ["position"], 0.0070)]
    )
    table = rp.Table2(rows=rows, seed=0, horizon=10.0, dt=0.01, sigma=1.0)
    assert rp.cell_models([base, tight], table)[("neural_lander", "nnrccm")].name == tight.name


def test_shipped_records_are_discovered_with_system_and_method():
    entry = rp.model_entry(LANDER.stem, str(LANDER), ModelRecord.from_data(read_record(LANDER)))
    assert entry is not None
    assert (entry.system, entry.method, entry.outputs) == ("neural_lander", "nnrccm", ["position"])
    assert entry.tube_budget == 0.01 and "statistical" in entry.certificate
    violations = rp.violation_record(entry, ModelRecord.from_data(read_record(LANDER)))
    assert len(violations.epochs) == len(violations.train_c1) > 0
    assert violations.budget0_certified is False and violations.q_failures_falsifier > 0
    assert violations.test_c1 == pytest.approx(0.01, abs=1e-3)  # the 1% statistical row: C1 at its budget


def test_table2_row_is_the_tracking_experiment_and_deterministic_for_a_seed():
    from tubeplan.certify.models.model_file import load_model
    from tubeplan.evaluate.tracking import run_tracking_experiment

    model = load_model(LANDER)
    entry = rp.model_entry(LANDER.stem, str(LANDER), model.record)
    row = rp.table2_row("neural_lander", "nnrccm", model, entry, runs=3, seed=5, horizon=2.0)
    again = rp.table2_row("neural_lander", "nnrccm", model, entry, runs=3, seed=5, horizon=2.0)
    reference = run_tracking_experiment("neural_lander", model=model, runs=3, seed=5, horizon=2.0)
    assert row.mean == pytest.approx(reference["summary"]["tracking_error_mean"], rel=1e-12)
    assert row.std == pytest.approx(reference["summary"]["tracking_error_std"], rel=1e-12)
    first, second = row.to_data(), again.to_data()
    first.pop("seconds"), second.pop("seconds")
    assert first == second
    assert row.curve is not None and row.curve.t[0] == 0.0 and row.curve.mean[0] == 0.0  # x(0) = x*(0)
    assert row.tube_radii["position"] == pytest.approx(entry.position_tube)
    # a failing simulation is a row with its reason, not an exception
    failed = rp.table2_row("neural_lander", "nnrccm", model, entry, runs=3, sigma=5.0)
    assert failed.mean is None and "exceeds the disturbance bound" in failed.reason
    assert 0 < rp.controller_seconds_per_call(model, calls=3) < 0.05  # a learned controller: microseconds
    refused = rp.table2_row(
        "neural_lander", "nnrccm", model, entry, runs=3, references=RuntimeError("no reference inside X")
    )
    assert refused.mean is None and refused.reason == "RuntimeError: no reference inside X"


def test_records_round_trip_through_json():
    row = rp.TrackingRow(
        system="pvtol",
        method="nnrccm",
        label="NN-RCCM-P",
        model="m",
        primary=True,
        runs=2,
        mean=0.1,
        std=0.01,
        paper_mean=0.064,
        paper_std=0.042,
        curve=rp.Curve(t=[0.0, 1.0], mean=[0.0, 0.1], std=[0.0, 0.02]),
        tube_radii={"position": 0.5},
    )
    table = rp.Table2(
        rows=[row, rp.table2_row("pvtol", "rccm", reason="none here")], seed=3, horizon=10, dt=0.01, sigma=1.0
    )
    data = json.loads(json.dumps(table.to_data(), allow_nan=False))
    assert rp.Table2.from_data(data) == table
    sweep = _tube_sweep()
    tubes = rp.TubeFigure(sweeps=[sweep])
    assert rp.TubeFigure.from_data(json.loads(json.dumps(tubes.to_data()))) == tubes
    assert sweep.mean == 0.4 and sweep.std == 0.0 and sweep.available == [0.4]
    # no tube (an infinite radius) or a diverged run is null in the files, which stay strict JSON
    diverged = rp.TrackingRow(
        system="rope",
        method="nnccm",
        label="NN-CCM",
        model="r",
        primary=True,
        runs=1,
        mean=float("inf"),
        std=float("nan"),
        paper_mean=None,
        paper_std=None,
    )
    assert json.loads(json.dumps(diverged.to_data(), allow_nan=False))["mean"] is None
    timing = rp.ControllerTiming(
        system="pvtol",
        calls=5,
        rows=[rp.TimingRow("a", "m", "numpy", 1e-5, 1e-5, 2e-5)],
        ratio_numpy=200.0,
        ratio_torch=None,
    )
    assert rp.ControllerTiming.from_data(json.loads(json.dumps(timing.to_data()))) == timing
    report = rp.ReproduceReport(
        mode="quick",
        systems=["pvtol"],
        seed=0,
        models_dir="models",
        entries=[],
        table2=table,
        tubes=tubes,
        timing=[timing],
        violations=[],
        planning=None,
        claims=[],
        estimate=None,
        figures=[rp.FigureFile("t", ["a.png"], "cmd", "Fig. 1")],
        seconds={"total": 1.0},
    )
    loaded = rp.ReproduceReport.from_data(json.loads(json.dumps(report.to_data(), allow_nan=False)))
    assert loaded == report
    text = rp.render_report(report)
    assert "| PVTOL | - | - | 0.064 +- 0.042 | 0.1 +- 0.01 (2 runs) | 0.1 +- 0.05 | none |" in text
    assert "RCCM-P: none (none here)" in text


def test_claims_keep_what_is_not_reproduced_with_the_reason():
    above = rp.TrackingRow(
        system="quadrotor",
        method="nnrccm",
        label="NN-RCCM-P",
        model="q",
        primary=True,
        runs=100,
        mean=0.073,
        std=0.012,
        paper_mean=0.032,
        paper_std=0.015,
    )
    close = rp.TrackingRow(
        system="pvtol",
        method="nnrccm",
        label="NN-RCCM-P",
        model="p",
        primary=True,
        runs=100,
        mean=0.0635,
        std=0.04,
        paper_mean=0.064,
        paper_std=0.042,
    )
    table = rp.Table2(rows=[above, close], seed=0, horizon=10, dt=0.01, sigma=1)
    entries = [rp.model_entry("pvtol_nnrccm_position", "p", _record("nnrccm", ["position"]))]
    claims = rp.unreproduced_claims(table, None, [], [], entries)
    by_claim = {c.claim: c for c in claims}
    assert by_claim["Table 2, Quad. NN-RCCM-P"].verdict == "not reproduced"
    assert "Table 2, PVTOL NN-RCCM-P" not in by_claim  # within 10% of the paper
    checkpoint = by_claim["PVTOL NN-RCCM-P position tube 0.788 (the paper's public code checkpoint)"]
    assert checkpoint.verdict == "not reproduced" and "96%" in checkpoint.reason
    assert checkpoint.tubeplan.startswith("0.5 (pvtol_nnrccm_position: 1% statistical")
    above.tube_radii, above.tube_exits = {"position": 0.9}, {"position": 1}
    planning = rp.PlanningFigure(
        scenario_file="s.yaml",
        scenario={},
        sigma=1.0,
        rows=[
            rp.PlanningRow(
                label="NN-CCM (CCM tube for all states)",
                model="c",
                tube_kind="-",
                position_tube=19.9,
                status="goal_unsafe",
                reason="goal inside",
                certificate="-",
            ),
            rp.PlanningRow(
                label="NN-RCCM-P (position tube)",
                model="n",
                tube_kind="-",
                position_tube=0.65,
                status="solved",
                reason=None,
                certificate="-",
                tube_exits=0,
                closed_loop_runs=8,
            ),
        ],
    )
    by_claim = {c.claim: c for c in rp.unreproduced_claims(table, None, [], [], entries, planning=planning)}
    assert by_claim["the tracking error stays inside the tubes"].verdict == "not reproduced"
    assert (
        by_claim["PVTOL planning: NN-CCM's tube makes the goal unsafe, NN-RCCM-P plans and flies"].verdict
        == "reproduced"
    )


def test_full_run_estimate_orders_recipes_and_uses_recorded_times():
    recipes = rp.recipes_by_name(load_recipes(PROJECT_ROOT / "recipes", PROJECT_ROOT))
    order = rp.recipe_order(recipes)
    assert order.index("pvtol_nnccm_position") < order.index("pvtol_nnrccm_position_input")
    assert order.index("quadrotor_nnccm_position") < order.index("quadrotor_nnrccm_position")
    records = {p.stem: ModelRecord.from_data(r) for p in MODELS_DIR.glob("*.safetensors") if (r := read_record(p))}
    estimate = rp.full_run_estimate(recipes, records, geodesic_rows=2, geodesic_seconds_per_run=10.0)
    by_name = {r.recipe: r for r in estimate.recipes}
    assert by_name["pvtol_rccm_position_input"].basis.startswith("recorded SDP solve seconds")
    assert by_name["pvtol_nnccm_position"].training_s == 600.0 and by_name["pvtol_nnccm_position"].verification_s > 0
    assert estimate.evaluation_s == 2 * 100 * 10.0
    assert estimate.total_s > estimate.evaluation_s


def test_nnccm_tube_makes_the_published_goal_unsafe():
    from tubeplan.files import load_scenario

    path = MODELS_DIR / "pvtol_nnccm_position.safetensors"
    record = ModelRecord.from_data(read_record(path))
    entry = rp.model_entry(path.stem, str(path), record)
    scenario = load_scenario(PROJECT_ROOT / "scenarios" / "zhao2022_nnrccm.yaml")
    row = rp.ccm_planning_row(scenario, "zhao2022_nnrccm.yaml", entry, record)
    assert row.status == "goal_unsafe" and row.position_tube > 10 and "goal.position" in row.reason


def test_figures_draw_records_without_pyplot_state():
    import matplotlib.pyplot as plt

    from tubeplan.plots import reproduce_figures as figures

    before = plt.get_fignums()
    row = rp.TrackingRow(
        system="pvtol",
        method="nnrccm",
        label="NN-RCCM-P",
        model="m",
        primary=True,
        runs=2,
        mean=0.1,
        std=0.01,
        paper_mean=0.064,
        paper_std=0.042,
        curve=rp.Curve(t=[0.0, 1.0, 2.0], mean=[0.0, 0.1, 0.2], std=[0.0, 0.02, 0.03]),
    )
    table = rp.Table2(rows=[row, rp.table2_row("pvtol", "rccm", reason="none")], seed=0, horizon=2, dt=0.01, sigma=1.0)
    sweep = _tube_sweep()
    timing = rp.ControllerTiming(
        system="pvtol",
        calls=5,
        rows=[
            rp.TimingRow("nn", "m", "numpy", 1e-5, 9e-6, 2e-5),
            rp.TimingRow("geo", "r", "geodesic", 4e-3, 3e-3, 5e-3),
        ],
        ratio_numpy=400.0,
        ratio_torch=None,
    )
    made = [
        figures.tracking_error_figure(table),
        figures.tube_figure(rp.TubeFigure([sweep]), "position"),
        figures.tube_figure(rp.TubeFigure([sweep]), "input"),
        figures.controller_time_figure([timing]),
        figures.controller_time_figure([]),
    ]
    assert all(len(f.axes) >= 1 for f in made)
    assert plt.get_fignums() == before
    ax = made[0].axes[0]
    assert ax.get_yscale() == "log" and "paper 0.064" in ax.get_legend().get_texts()[0].get_text()


@pytest.mark.slow
def test_reproduce_command_writes_every_file_and_a_none_row_for_a_missing_model(tmp_path, capsys):
    from tubeplan.cli import main

    models = tmp_path / "models"
    models.mkdir()
    shutil.copy(LANDER, models / LANDER.name)
    out = tmp_path / "repro"
    code = main(
        [
            "reproduce",
            "--quick",
            "--out",
            str(out),
            "--systems",
            "neural_lander",
            "--runs",
            "2",
            "--sweep-samples",
            "300",
            "--models-dir",
            str(models),
            "--skip",
            "planning",
        ]
    )
    assert code == 0
    for name in (
        "REPORT.md",
        "report.json",
        "table2.json",
        "table2.csv",
        "tracking_error.png",
        "tracking_error.csv",
        "tube_position.png",
        "tube_input.png",
        "tubes.json",
        "tubes.csv",
        "controller_time.png",
        "violations.png",
        "violations.json",
        "violations.csv",
        "claims.json",
        "full_run_estimate.json",
        "feedback.json",
        "feedback.csv",
        "feedback.png",
    ):
        assert (out / name).is_file(), name
    table = rp.Table2.from_data(json.loads((out / "table2.json").read_text()))
    nnccm = table.cell("neural_lander", "nnccm")
    assert nnccm.mean is None and nnccm.reason == f"no NN-CCM model of neural_lander in {models}"
    assert nnccm.paper_mean == 0.008
    nn = table.cell("neural_lander", "nnrccm")
    assert nn.runs == 2 and np.isfinite(nn.mean) and nn.paper_mean == 0.007
    report = (out / "REPORT.md").read_text()
    assert "| NL | 0.008 +- 0.003 | none |" in report and "0.007 +- 0.002" in report
    assert "## Claims of the paper that tubeplan does not reproduce" in report
    assert "## Linear feedback on the same protocol" in report and "| neural_lander | corrected |" in report
    printed = capsys.readouterr().out
    assert "Table 2: total position tracking error" in printed
    sweeps = rp.TubeFigure.from_data(json.loads((out / "tubes.json").read_text())).sweeps
    assert [s.quantity for s in sweeps] == ["position", "input"] and sweeps[0].samples == 300


def test_full_run_rewrites_recipes_to_start_from_the_retrained_models(tmp_path):
    import yaml

    from tubeplan.commands.reproduce import retrain_recipe

    recipes = rp.recipes_by_name(load_recipes(PROJECT_ROOT / "recipes", PROJECT_ROOT))
    produced = {recipe.model.split("/")[-1] for recipe in recipes.values()}
    data = yaml.safe_load((PROJECT_ROOT / "recipes" / "pvtol_nnrccm_position_input.yaml").read_text())
    rewritten = retrain_recipe(data, tmp_path, produced)
    assert rewritten["model"] == str(tmp_path.resolve() / "pvtol_nnrccm_position_input.safetensors")
    assert rewritten["stages"][0]["init_from"] == str(tmp_path.resolve() / "pvtol_nnccm_position.safetensors")
    assert data["stages"][0]["init_from"] == "models/pvtol_nnccm_position.safetensors"  # the input is not changed
    assert all(stage.get("init_from", "previous") == "previous" for stage in rewritten["stages"][1:])


def test_a_cell_matched_only_without_a_certificate_says_so():
    uncertified = "none: the conditions fail at more than 1.0% of the samples, so there is no tube at any budget"
    rows = [
        _measured_row("nl_fast", ["position"], 0.0356, method="nnccm"),
        _measured_row("nl_lambda8", ["position"], 0.0081, method="nnccm"),
    ]
    rows[1].certificate = uncertified
    chosen = next(r for r in rp.choose_cells(rows) if r.primary)
    assert chosen.model == "nl_lambda8" and uncertified in chosen.note
    table = rp.Table2(rows=rows, seed=0, horizon=10, dt=0.01, sigma=1)
    claims = {c.claim: c for c in rp.unreproduced_claims(table, None, [], [], [])}
    claim = claims["Table 2, NL NN-CCM"]
    assert claim.verdict == "reproduced" and "without a certificate" in claim.reason


def test_the_planning_figure_uses_an_nnccm_model_that_has_a_ccm_tube():
    def ccm(tube: float | None) -> dict:
        tubes = {"0.01": {"w_bar": 1.0, "tube_all_states": tube}}
        return {"samples": 10, "tubes": {}, "ccm": {"ccm_violation_fraction": 0.0, "tubes": tubes}}

    with_tube = _record("nnccm", ["position"], verification=ccm(19.9))
    without = _record("nnccm", ["position"], verification=ccm(None))
    records = {"pvtol_nnccm_position": with_tube, "pvtol_nnccm_position_rate2": without}
    entries = [
        rp.ModelEntry(name, name, "pvtol", "nnccm", ["position"], 0.5, 0.01, "-", None, None) for name in records
    ]
    fast = next(e for e in entries if e.name == "pvtol_nnccm_position_rate2")
    assert rp.planning_ccm_entry(entries, records, fast).name == "pvtol_nnccm_position"  # the cell has no tube
    base = next(e for e in entries if e.name == "pvtol_nnccm_position")
    assert rp.planning_ccm_entry(entries, records, base) is base
    assert rp.ccm_tube(base, with_tube) == 19.9 and rp.ccm_tube(fast, without) is None


def test_the_ccm_claim_reads_the_nnccm_record_tube_at_its_budget():
    def ccm(tube: float | None) -> dict:
        tubes = {"0.01": {"w_bar": 1.0, "tube_all_states": tube}}
        return {"samples": 10, "tubes": {}, "ccm": {"ccm_violation_fraction": 0.0, "tubes": tubes}}

    entries = [
        rp.ModelEntry("pvtol_nnrccm_position", "p", "pvtol", "nnrccm", ["position"], 0.5, 0.01, "-", 0.5, None),
        rp.ModelEntry("pvtol_nnccm_position", "c", "pvtol", "nnccm", ["position"], 0.5, 0.01, "-", None, None),
    ]
    table = rp.Table2(rows=[], seed=0, horizon=10, dt=0.01, sigma=1)

    def claim(tube: float | None):
        records = {"pvtol_nnccm_position": _record("nnccm", ["position"], verification=ccm(tube))}
        found = rp.unreproduced_claims(table, None, [], [], entries, records=records)
        return [c for c in found if "CCM tube for all states" in (c.tubeplan or "")]

    (smaller,) = claim(19.9)
    assert "0.5 (pvtol_nnrccm_position" in smaller.tubeplan and "states 19.9 (pvtol_nnccm_position" in smaller.tubeplan
    assert smaller.verdict == "reproduced"
    (larger,) = claim(0.3)
    assert larger.verdict == "not reproduced"
    assert claim(None) == []  # no CCM tube recorded: no claim to compare


def test_the_reproduction_runs_numpy_blas_on_one_thread(monkeypatch):
    # OpenBLAS moves results in the last bit with its thread count: the report must not depend on
    # the machine's cores, so the command runs its sections with BLAS limited to one thread
    from threadpoolctl import threadpool_info

    from tubeplan.commands import reproduce as command

    seen = []
    monkeypatch.setattr(
        command,
        "_reproduce",
        lambda args: seen.extend(i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas") or 0,
    )
    assert command.cmd_reproduce(None) == 0
    assert seen and set(seen) == {1}

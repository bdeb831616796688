"""The command line: help, version, systems listing, simulate, and errors without tracebacks."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

import tubeplan
from tubeplan.cli import main


def run_cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "tubeplan", *args], capture_output=True, text=True, timeout=120)


def test_help_and_version_from_a_real_process():
    help_run = run_cli("--help")
    assert help_run.returncode == 0
    for verb in ("systems", "simulate", "fit-ground-effect"):
        assert verb in help_run.stdout
    version_run = run_cli("--version")
    assert version_run.returncode == 0 and version_run.stdout.strip() == f"tubeplan {tubeplan.__version__}"


def test_systems_lists_every_system_with_dimensions_and_sets(capsys):
    assert main(["systems"]) == 0
    out = capsys.readouterr().out
    for name, dims in [("pvtol", "n=6"), ("quadrotor", "n=10"), ("neural_lander", "n=6"), ("two_link_arm", "n=4")]:
        assert f"{name}:" in out
    assert "n=6 states  px, pz, phi, vx, vz, phidot" in out
    assert "u = [2.3838, 2.3838]" in out  # PVTOL hover thrusts m g / 2


def test_systems_json_is_data(capsys):
    assert main(["systems", "pvtol", "--json"]) == 0
    [pvtol] = json.loads(capsys.readouterr().out)
    assert pvtol["n"] == 6 and pvtol["m"] == 2 and pvtol["p"] == 1
    assert pvtol["U"]["low"] == pytest.approx([0.486 * 9.81 / 2 - 1] * 2)
    assert "position" in pvtol["outputs"] and "phidot" in pvtol["outputs"]


def test_unknown_system_is_one_line_and_exit_2():
    result = run_cli("systems", "helicopter")
    assert result.returncode == 2
    assert result.stderr.strip().splitlines() == [
        "tubeplan: error: unknown system 'helicopter'; known systems: pvtol, quadrotor, neural_lander, two_link_arm"
    ]
    assert "Traceback" not in result.stderr


def test_simulate_reports_and_writes_json(tmp_path, capsys):
    out = tmp_path / "report.json"
    code = main(["simulate", "pvtol", "--runs", "3", "--horizon", "2", "--dt", "0.02", "--seed", "4",
                 "--out", str(out)])
    assert code == 0
    text = capsys.readouterr().out
    assert "total position tracking error" in text
    report = json.loads(out.read_text())
    assert report["config"]["runs"] == 3 and len(report["runs"]) == 3
    assert report["summary"]["inside_domain_fraction"] == 1.0
    assert report["provenance"]["seed"] == 4 and report["provenance"]["versions"]["torch"]
    # same seed, same numbers
    main(["simulate", "pvtol", "--runs", "3", "--horizon", "2", "--dt", "0.02", "--seed", "4", "--json"])
    again = json.loads(capsys.readouterr().out)
    assert again["summary"] == report["summary"]


def test_simulate_bad_arguments_are_clear_errors(capsys):
    assert main(["simulate", "pvtol", "--runs", "0"]) == 2
    assert "runs must be at least 1" in capsys.readouterr().err
    assert main(["simulate", "pvtol", "--horizon", "1", "--dt", "0.3"]) == 2
    assert "whole number of steps" in capsys.readouterr().err

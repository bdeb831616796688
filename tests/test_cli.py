"""The command line: help, version, systems listing, simulate, and errors without tracebacks."""

from __future__ import annotations

import argparse
import json
import subprocess
import sys

import pytest
import torch

import tubeplan
from tubeplan.cli import build_parser, main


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
    lines = out.splitlines()
    for name, dims in [("pvtol", "n=6"), ("quadrotor", "n=10"), ("neural_lander", "n=6"), ("two_link_arm", "n=4")]:
        header = next(i for i, line in enumerate(lines) if line.startswith(f"{name}:"))
        assert lines[header + 1].strip().startswith(f"{dims} states")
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
        "tubeplan: error: unknown system 'helicopter'; known systems: pvtol, quadrotor, neural_lander, two_link_arm, "
        "rope_true, rope"
    ]
    assert "Traceback" not in result.stderr


def test_simulate_reports_and_writes_json(tmp_path, capsys):
    out = tmp_path / "report.json"
    code = main(
        ["simulate", "pvtol", "--runs", "3", "--horizon", "2", "--dt", "0.02", "--seed", "4", "--out", str(out)]
    )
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


@pytest.mark.slow
def test_train_verify_and_resume_tiny(tmp_path, capsys):
    out = tmp_path / "model.safetensors"
    args = [
        "train",
        "pvtol",
        "--output",
        "position,input",
        "--samples",
        "512",
        "--epochs",
        "2",
        "--verify-samples",
        "2000",
        "--falsifier-starts",
        "32",
        "--falsifier-iters",
        "5",
        "--seed",
        "3",
        "--out",
        str(out),
    ]
    config = tmp_path / "train.yaml"
    config.write_text("batch_size: 256\nmining_samples: 256\nhidden: [16, 16]\n")
    assert main(args + ["--config", str(config)]) == 0
    text = capsys.readouterr().out
    assert "verification on 2,000 fresh samples" in text
    # the tube table has a position row with its budget columns
    position_row = next(line for line in text.splitlines() if line.strip().startswith("position "))
    assert len(position_row.split()) >= 4
    assert out.exists() and out.with_suffix(".ckpt").exists()
    from tubeplan.certify.models.model_file import load_model

    model = load_model(out)
    assert model.record.config["outputs"] == ["position", "input"]
    assert set(model.tubes) >= {"position", "input", "phi"}
    assert model.record.verification.samples == 2000
    # the verifier's JSON is data, and the same seed gives the same report
    quick = ["--falsifier-starts", "32", "--falsifier-iters", "5"]
    assert main(["verify", str(out), "--samples", "1000", "--json", *quick]) == 0

    def without_timings(report):
        report.pop("seconds"), report["falsifier"].pop("seconds")
        for refine_round in report["falsifier"].get("refine", []):
            refine_round.pop("seconds")
        return report

    first = without_timings(json.loads(capsys.readouterr().out))
    assert main(["verify", str(out), "--samples", "1000", "--json", *quick]) == 0
    again = without_timings(json.loads(capsys.readouterr().out))
    assert again == first
    # resume from the checkpoint to 3 epochs gives the same weights as training 3 epochs at once
    assert main(args[:-2] + ["--config", str(config), "--epochs", "3", "--resume", "--out", str(out)]) == 0
    straight = tmp_path / "straight.safetensors"
    assert main(args[:-2] + ["--config", str(config), "--epochs", "3", "--out", str(straight)]) == 0
    capsys.readouterr()
    a, b = load_model(out), load_model(straight)
    for (name, p), (_, q) in zip(a.metric.state_dict().items(), b.metric.state_dict().items()):
        assert torch.equal(p, q), name


def test_train_config_errors_name_the_file_and_field(tmp_path, capsys):
    bad = tmp_path / "bad.yaml"
    bad.write_text("lam: -1\n")
    assert main(["train", "pvtol", "--config", str(bad), "--out", str(tmp_path / "m")]) == 2
    err = capsys.readouterr().err
    assert str(bad) in err and "'lam'" in err
    bad.write_text("learning_rate: 0.1\n")
    assert main(["train", "pvtol", "--config", str(bad), "--out", str(tmp_path / "m")]) == 2
    assert "'learning_rate'" in capsys.readouterr().err
    assert main(["train", "pvtol", "--output", "altitude", "--out", str(tmp_path / "m")]) == 2
    assert "unknown output 'altitude'" in capsys.readouterr().err
    assert main(["verify", str(tmp_path / "none.safetensors")]) == 2
    assert "model file not found" in capsys.readouterr().err


def test_refine_updates_tubes_at_another_rate(tmp_path, capsys):
    from tubeplan.certify.models.model_file import load_model

    out = tmp_path / "model.safetensors"
    config = tmp_path / "train.yaml"
    config.write_text("batch_size: 256\nmining_samples: 0\nhidden: [16, 16]\n")
    assert (
        main(
            [
                "train",
                "pvtol",
                "--samples",
                "512",
                "--epochs",
                "1",
                "--verify-samples",
                "1000",
                "--falsifier-starts",
                "0",
                "--config",
                str(config),
                "--out",
                str(out),
            ]
        )
        == 0
    )
    refined = tmp_path / "refined.safetensors"
    assert (
        main(
            [
                "refine",
                str(out),
                "--outputs",
                "position,phi",
                "--samples",
                "1000",
                "--lam",
                "0.2",
                "--lambdas",
                "0.1",
                "--falsifier-starts",
                "0",
                "--out",
                str(refined),
            ]
        )
        == 0
    )
    printed = capsys.readouterr().out
    assert "lambda sweep" in printed and "lambda 0.1:" in printed
    model = load_model(refined)
    assert model.lam == 0.2 and model.tubes["position"].lam == 0.2 and model.tubes["phi"].lam == 0.2
    assert model.tubes["input"].lam != 0.2  # outputs not refined keep their certificate
    assert len(model.record.refinements) == 1
    assert main(["refine", str(out), "--outputs", "altitude"]) == 2
    assert "unknown output 'altitude'" in capsys.readouterr().err


def test_benchmark_commands_print_figures(capsys):
    assert main(["benchmark", "controller", "--repeats", "50"]) == 0
    text = capsys.readouterr().out
    lines = [line for line in text.splitlines() if "median" in line]
    assert len(lines) == 3 and "(torch)" in lines[1] and "(onnx)" in lines[2] and "x1.0 of the first" in lines[0]
    assert main(["benchmark", "plan", "scenarios/wall.yaml", "--repeats", "1"]) == 0
    assert "infeasible" in capsys.readouterr().out


def test_from_scratch_script_runs_the_quick_recipe_whose_stages_chain():
    """scripts/train_pvtol_from_scratch.sh runs recipes/pvtol_nnrccm_position_input_short.yaml: an NN-CCM start,
    then stages that each start from the previous one, every one a valid TrainConfig (training
    itself is a benchmark, not a test)."""
    import re
    from pathlib import Path

    import yaml

    from tubeplan.recipes import parse_recipe, stage_configs

    root = Path(__file__).resolve().parents[1]
    script = (root / "scripts" / "train_pvtol_from_scratch.sh").read_text()
    assert "train --recipe recipes/pvtol_nnrccm_position_input_short.yaml" in script
    recipe_file = root / "recipes" / "pvtol_nnrccm_position_input_short.yaml"
    recipe = parse_recipe(yaml.safe_load(recipe_file.read_text()), str(recipe_file))
    paths = [Path(f"stage{k}.safetensors") for k in range(len(recipe.stages))]
    configs = stage_configs(recipe, str(recipe_file), paths)
    assert len(configs) == 4 and configs[0].method == "nnccm" and configs[0].init_from is None
    assert [c.init_from for c in configs[1:]] == [str(p) for p in paths[:-1]]
    assert re.search(r'out="\$\{1:-models/pvtol_nnrccm_position_input_short.safetensors\}"', script)


def test_attack_command_reports_tightness_and_fails_loudly_above_the_tube(tmp_path, capsys):
    import shutil

    from safetensors.torch import load as load_tensors
    from safetensors.torch import save as save_tensors

    from tubeplan.files import MODELS_DIR

    short = ["--restarts", "2", "--iters", "2", "--horizon", "1"]
    shipped = MODELS_DIR / "pvtol_nnrccm_position_input.safetensors"
    assert main(["attack", str(shipped), *short, "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    worst = result["worst"]["position"]
    assert 0 < worst["deviation"] < worst["tube_radius"]
    assert worst["tightness"] == pytest.approx(worst["tube_radius"] / worst["deviation"])
    # a claim edited below what the loop does: the attack exits 1 and says so
    edited = tmp_path / "edited.safetensors"
    shutil.copy(shipped, edited)
    data = edited.read_bytes()
    header = json.loads(data[8 : 8 + int.from_bytes(data[:8], "little")])
    record = json.loads(header["__metadata__"]["tubeplan"])
    record["tubes"]["position"]["alpha"] = 0.01
    edited.write_bytes(save_tensors(load_tensors(data), metadata={"tubeplan": json.dumps(record)}))
    assert main(["attack", str(edited), *short]) == 1
    captured = capsys.readouterr()
    assert "tube/worst" in captured.out and "TUBE EXCEEDED: position deviation" in captured.err
    assert main(["attack", str(shipped), "--nominal", str(tmp_path / "none.json")]) == 2
    assert "plan file not found" in capsys.readouterr().err


def _every_parser(parser: argparse.ArgumentParser, path: tuple[str, ...] = ()):
    yield path, parser
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, child in action.choices.items():
                yield from _every_parser(child, (*path, name))


def test_every_command_formats_its_help():
    """argparse expands % in help strings only when --help is asked for, so a stray "1%" breaks one
    command's help and nothing else: format every (sub)command's help here."""
    parsers = list(_every_parser(build_parser()))
    assert len(parsers) > 15
    for path, parser in parsers:
        text = parser.format_help()
        assert text.startswith("usage: tubeplan"), path


def test_a_closed_pipe_ends_quietly():
    """`tubeplan models | head -1`: no traceback when the reader stops early."""
    import subprocess

    done = subprocess.run(
        f"{sys.executable} -m tubeplan models | head -1", shell=True, capture_output=True, text=True, timeout=120
    )
    assert done.stdout.startswith("| model")
    assert "Traceback" not in done.stderr and "BrokenPipe" not in done.stderr
    # a reader that closes before anything is read: exit 141 (as a signal-killed pipe writer), no traceback
    command = [sys.executable, "-m", "tubeplan", "models"]
    process = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    assert process.stdout is not None and process.stderr is not None
    process.stdout.close()
    error = process.stderr.read().decode()
    assert process.wait() == 141 and "Traceback" not in error

"""`tubeplan export --onnx`: the learned controller as an ONNX graph, its parity with the numpy
controller, its metadata, the refusal of RCCM-P models, and the ONNX row of the benchmark."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

onnx = pytest.importorskip("onnx")
ort = pytest.importorskip("onnxruntime")

from tubeplan.certify.models.model_file import load_model  # noqa: E402
from tubeplan.certify.models.onnx_export import IR_VERSION, OPSET, controller_onnx, inference_session, onnx_parity  # noqa: E402
from tubeplan.cli import main  # noqa: E402

LEARNED = str(Path(__file__).resolve().parents[1] / "models" / "pvtol_nnrccm_position_input.safetensors")
RCCM = str(Path(__file__).resolve().parents[1] / "models" / "pvtol_rccm_position_input.safetensors")
# float32 has a relative rounding of 6e-8 per operation; through three 128-wide layers, the
# inputs rounded to float32 (|px| up to 35 m) and |u| up to 6.5 N here the difference from the
# float64 numpy controller is 2.4e-6 N at these 10^4 states.  1e-4 N leaves 40x of margin and
# is 1e-4 of the model's ~1 N input tube, 5e-5 of the 2 N input range: nothing a tube notices.
TOLERANCE_N = 1e-4


@pytest.fixture(scope="module")
def learned():
    model = load_model(LEARNED)
    return model, controller_onnx(model)


def test_parity_with_the_numpy_controller_at_ten_thousand_states(learned):
    model, data = learned
    parity = onnx_parity(model, data, count=10_000, seed=0)
    assert parity["count"] == 10_000 and parity["seed"] == 0
    assert parity["max_abs_difference"] < TOLERANCE_N
    assert parity["max_abs_difference"] > 0  # float32 rounding shows: the graph is not float64
    assert 1.0 < parity["max_abs_u"] < 20.0  # the scale the difference is judged against (U is 1.38..3.38 N)


def test_graph_names_dynamic_batch_opset_and_float32(learned):
    model, data = learned
    graph_model = onnx.load_from_string(data)
    onnx.checker.check_model(graph_model, full_check=True)
    assert graph_model.ir_version == IR_VERSION == 8
    assert [(o.domain, o.version) for o in graph_model.opset_import] == [("", OPSET)] == [("", 17)]

    def shape(value):
        tensor = value.type.tensor_type
        assert tensor.elem_type == onnx.TensorProto.FLOAT
        return [d.dim_param or d.dim_value for d in tensor.shape.dim]

    assert {v.name: shape(v) for v in graph_model.graph.input} == {"x": ["N", 6], "x_ref": ["N", 6], "u_ref": ["N", 2]}
    assert {v.name: shape(v) for v in graph_model.graph.output} == {"u": ["N", 2]}
    assert controller_onnx(model) == data  # deterministic bytes
    session = inference_session(data)
    law = model.numpy_controller()
    rng = np.random.default_rng(1)
    for batch in (1, 7):  # one graph for every batch size
        x_ref = model.system.X.sample(rng, batch)
        x = x_ref + rng.uniform(-0.5, 0.5, x_ref.shape)
        u_ref = model.system.U.sample(rng, batch)
        (u,) = session.run(
            ["u"], {"x": x.astype(np.float32), "x_ref": x_ref.astype(np.float32), "u_ref": u_ref.astype(np.float32)}
        )
        assert u.shape == (batch, 2) and u.dtype == np.float32
        np.testing.assert_allclose(u, law(x, x_ref, u_ref), atol=TOLERANCE_N, rtol=0)
    # on the reference itself the feedback is phi2 tanh(0) = 0: u = u* exactly
    (u,) = session.run(
        ["u"], {"x": x.astype(np.float32), "x_ref": x.astype(np.float32), "u_ref": u_ref.astype(np.float32)}
    )
    np.testing.assert_array_equal(u, u_ref.astype(np.float32))


def test_metadata_names_the_system_rate_sigma_and_tensor_digest(learned):
    model, data = learned
    props = {p.key: p.value for p in onnx.load_from_string(data).metadata_props}
    assert props["tubeplan.system"] == "pvtol"
    assert float(props["tubeplan.lam"]) == model.lam == 0.55
    assert float(props["tubeplan.sigma"]) == model.sigma == 1.0
    assert props["tubeplan.dtype"] == "float32" and props["tubeplan.method"] == "nnrccm"
    assert props["tubeplan.tensors_sha256"] == model.record.integrity["tensors_sha256"] == model.tensors_sha256
    # loaded with --trust-unverified: the recorded digest is not claimed for these weights
    model.tensors_sha256, loaded = "0" * 64, model.tensors_sha256
    try:
        props = {p.key: p.value for p in onnx.load_from_string(controller_onnx(model)).metadata_props}
    finally:
        model.tensors_sha256 = loaded
    assert "tubeplan.tensors_sha256" not in props
    assert props["tubeplan.tensors_sha256_recorded"] == loaded
    assert props["tubeplan.tensors_sha256_as_loaded"] == "0" * 64


def test_rccm_model_is_refused_with_the_reason():
    with pytest.raises(ValueError, match=r"only learned \(network\) controllers can be exported.*geodesic"):
        controller_onnx(load_model(RCCM))


def test_cli_export_end_to_end(tmp_path, capsys):
    out = tmp_path / "deploy" / "pvtol.onnx"
    assert main(["export", LEARNED, "--onnx", str(out)]) == 0
    printed = capsys.readouterr().out
    assert out.is_file() and f"wrote {out} ({out.stat().st_size:,} bytes)" in printed
    assert not list(out.parent.glob(".*.tmp"))  # the atomic write left no temporary file
    difference = float(re.search(r"at 10,000 random states .*max abs difference ([0-9.e+-]+)", printed).group(1))
    assert 0 < difference < TOLERANCE_N
    assert onnx.load(str(out)).graph.output[0].name == "u"

    assert main(["export", RCCM, "--onnx", str(tmp_path / "rccm.onnx")]) == 2
    error = capsys.readouterr().err
    assert error.startswith(f"tubeplan: error: {RCCM}: ") and "only learned (network) controllers" in error
    assert not (tmp_path / "rccm.onnx").exists()

    blocker = tmp_path / "a_file"
    blocker.write_text("")
    assert main(["export", LEARNED, "--onnx", str(blocker / "out.onnx")]) == 2
    error = capsys.readouterr().err
    assert f"{blocker / 'out.onnx'}: cannot write the ONNX file ({blocker} is a file, not a folder)" in error


def test_cli_missing_model_is_one_line_without_traceback(tmp_path):
    missing = tmp_path / "no_such_model.safetensors"
    run = subprocess.run(
        [sys.executable, "-m", "tubeplan", "export", str(missing), "--onnx", str(tmp_path / "o.onnx")],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert run.returncode == 2
    assert run.stderr.strip() == f"tubeplan: error: {missing}: model file not found"
    assert "Traceback" not in run.stderr and not (tmp_path / "o.onnx").exists()


def test_benchmark_has_an_onnx_row_and_says_so_without_onnxruntime(learned, monkeypatch):
    from tubeplan.evaluate.benchmarks import controller_cost

    model, _ = learned
    result = controller_cost({"m": model}, repeats=20, blocks=2)
    assert set(result) == {"m", "m (torch)", "m (onnx)", "calls"}
    assert result["m (onnx)"]["median_s"] > 0
    assert result["m (onnx)"]["numpy_ratio"] == pytest.approx(result["m (onnx)"]["median_s"] / result["m"]["median_s"])
    monkeypatch.setitem(sys.modules, "onnxruntime", None)  # import onnxruntime now fails
    result = controller_cost({"m": model}, repeats=20, blocks=2)
    assert result["m (onnx)"] == {"unavailable": "onnxruntime not installed"}
    assert "median_s" in result["m (torch)"]

"""The learned tracking controller as an ONNX graph, for deployment outside Python.

The graph is built node by node from the controller's weights with ``onnx.helper`` rather than
traced by ``torch.onnx.export``: the tracer's default (torch >= 2.9) is the torch.export-based
exporter, which needs ``onnxscript`` and prints its progress, and the TorchScript exporter
(``dynamo=False``) is deprecated and slated for removal, while the project supports torch from
2.2 on.  The graph mirrors :class:`tubeplan.certify.learning.networks.TrackingController` op for op:

    e = x - x_ref
    f = [x[:, state_index], e]
    phi1 = reshape(MLP1(f), (N, c, n)),  phi2 = reshape(MLP2(f), (N, m, c))   (Gemm, Tanh)
    u = u_ref + phi2 tanh(phi1 e)

and :func:`onnx_parity` checks it against the numpy controller the project flies with.

Inputs x, x_ref (N, n) and u_ref (N, m), output u (N, m), N dynamic; opset 17 (IR version 8),
which ONNX Runtime has run since 1.11 and most deployment runtimes accept.

float32, not float64: float32 is the type every ONNX runtime and accelerator implements for
Gemm and Tanh (many have no float64 kernels at all), and its rounding (relative 6e-8 per
operation) is far below the controller's tolerance: the difference from the float64 numpy
controller over the domain is printed by ``tubeplan export`` and bounded in the tests.
"""

from __future__ import annotations

from typing import Any

import numpy as np

OPSET = 17
IR_VERSION = 8  # the IR version of opset 17 (onnx 1.12); newer IR versions shut out older runtimes
INPUTS = ("x", "x_ref", "u_ref")
OUTPUT = "u"


class OnnxUnavailable(RuntimeError):
    """The onnx or onnxruntime package is not installed."""


def _require(module: str):
    import importlib

    try:
        return importlib.import_module(module)
    except ImportError:
        raise OnnxUnavailable(f"{module} not installed (pip install 'tubeplan[onnx]')") from None


def _check_exportable(model) -> None:
    from tubeplan.certify.learning.networks import TrackingController
    from tubeplan.certify.models.values import RCCMModel

    if not isinstance(model, RCCMModel) and not isinstance(getattr(model, "controller", None), TrackingController):
        raise ValueError(
            f"only learned (network) controllers can be exported to ONNX, and this model's controller "
            f"is a {type(getattr(model, 'controller', None)).__name__}, not a TrackingController"
        )
    if isinstance(model, RCCMModel):
        raise ValueError(
            "an RCCM-P model (polynomial SDP metric): only learned (network) controllers can be "
            "exported to ONNX; its geodesic controller solves an optimisation problem (CasADi/Ipopt) "
            "at every call, which is not a fixed graph"
        )


def _metadata(model) -> dict[str, str]:
    record = model.record
    props = {
        "tubeplan.system": model.system.name,
        "tubeplan.lam": repr(float(model.lam)),
        "tubeplan.sigma": repr(float(model.sigma)),
        "tubeplan.dtype": "float32",
    }
    method = record.config.get("method")
    if method:
        props["tubeplan.method"] = str(method)
    recorded = (record.integrity or {}).get("tensors_sha256")
    if recorded is not None:
        loaded = getattr(model, "tensors_sha256", None)
        if loaded is None or loaded == recorded:
            props["tubeplan.tensors_sha256"] = recorded
        else:  # loaded with trust_unverified: the recorded digest (and certificate) are not these weights'
            props["tubeplan.tensors_sha256_recorded"] = recorded
            props["tubeplan.tensors_sha256_as_loaded"] = loaded
            props["tubeplan.integrity"] = "tensors do not match the digest recorded at verification"
    return props


def controller_onnx(model) -> bytes:
    """The serialized ONNX model (float32, opset :data:`OPSET`) of ``model``'s learned tracking
    controller: inputs x (N, n), x_ref (N, n), u_ref (N, m), output u (N, m), N dynamic; the
    model's system, lam, sigma and recorded tensor digest in ``metadata_props``.

    An RCCM-P model raises ValueError (its controller is an online optimisation, not a network).
    """
    _check_exportable(model)
    onnx = _require("onnx")
    import torch
    from onnx import TensorProto, helper, numpy_helper

    from tubeplan.version import __version__

    module = model.controller
    n, m, width = int(module.n), int(module.m), int(module.width)
    initializers: list = []
    nodes: list = []

    def constant(name: str, value: np.ndarray) -> str:
        initializers.append(numpy_helper.from_array(value, name))
        return name

    def node(op: str, inputs: list[str], output: str, **attributes) -> str:
        nodes.append(helper.make_node(op, inputs, [output], name=output, **attributes))
        return output

    def mlp(prefix: str, sequential, features: str) -> str:
        linears = [layer for layer in sequential if isinstance(layer, torch.nn.Linear)]
        h = features
        for i, layer in enumerate(linears):
            weight = constant(f"{prefix}.{i}.weight", layer.weight.detach().cpu().numpy().astype(np.float32))
            bias = constant(f"{prefix}.{i}.bias", layer.bias.detach().cpu().numpy().astype(np.float32))
            h = node("Gemm", [h, weight, bias], f"{prefix}.{i}.linear", transB=1)
            if i < len(linears) - 1:
                h = node("Tanh", [h], f"{prefix}.{i}.tanh")
        return h

    error = node("Sub", ["x", "x_ref"], "error")
    index = constant("state_index", module.state_index.cpu().numpy().astype(np.int64))
    selected = node("Gather", ["x", index], "dynamics_states", axis=1)
    features = node("Concat", [selected, error], "features", axis=1)
    # a 0 in a Reshape shape copies that dimension of the input: the batch stays dynamic (N = 0 too)
    phi1 = node(
        "Reshape",
        [mlp("phi1", module.phi1, features), constant("phi1_shape", np.array([0, width, n], dtype=np.int64))],
        "phi1",
    )
    phi2 = node(
        "Reshape",
        [mlp("phi2", module.phi2, features), constant("phi2_shape", np.array([0, m, width], dtype=np.int64))],
        "phi2",
    )
    column = node("Unsqueeze", [error, constant("last_axis", np.array([2], dtype=np.int64))], "error_column")
    hidden = node("Tanh", [node("MatMul", [phi1, column], "phi1_error")], "hidden")
    feedback = node("Squeeze", [node("MatMul", [phi2, hidden], "phi2_hidden"), "last_axis"], "feedback")
    node("Add", ["u_ref", feedback], OUTPUT)

    batch = "N"
    graph = helper.make_graph(
        nodes,
        "tubeplan_tracking_controller",
        [
            helper.make_tensor_value_info("x", TensorProto.FLOAT, [batch, n]),
            helper.make_tensor_value_info("x_ref", TensorProto.FLOAT, [batch, n]),
            helper.make_tensor_value_info("u_ref", TensorProto.FLOAT, [batch, m]),
        ],
        [helper.make_tensor_value_info(OUTPUT, TensorProto.FLOAT, [batch, m])],
        initializer=initializers,
        doc_string=f"{model.system.name} tracking controller u = u_ref + phi2 tanh(phi1 (x - x_ref)), "
        f"phi1 ({width}, {n}) and phi2 ({m}, {width}) networks of (x[{list(module.state_index.tolist())}], "
        f"x - x_ref); float32; states in the order {', '.join(model.system.state_names)}; inputs in the "
        f"order {', '.join(model.system.input_names)}",
    )
    onnx_model = helper.make_model(
        graph,
        opset_imports=[helper.make_opsetid("", OPSET)],
        producer_name="tubeplan",
        producer_version=__version__,
    )
    onnx_model.ir_version = IR_VERSION
    helper.set_model_props(onnx_model, _metadata(model))
    onnx.checker.check_model(onnx_model, full_check=True)
    return onnx_model.SerializeToString()


def inference_session(onnx_bytes: bytes, threads: int = 1):
    """An onnxruntime CPU session on ``onnx_bytes`` (one intra-op thread by default: the graph is
    small matrix-vector work, where thread hand-offs cost more than they save)."""
    ort = _require("onnxruntime")
    options = ort.SessionOptions()
    options.intra_op_num_threads = threads
    options.inter_op_num_threads = 1
    return ort.InferenceSession(onnx_bytes, sess_options=options, providers=["CPUExecutionProvider"])


def onnx_parity(model, onnx_bytes: bytes, count: int = 10_000, seed: int = 0) -> dict[str, Any]:
    """The largest absolute difference between the ONNX graph (onnxruntime, float32 inputs) and
    ``model.numpy_controller()`` (float64) over ``count`` random states of the model's domain:
    x* uniform in the model's (certified) X, u* in U, x = x* + e with e in the model's error
    set (x inside X on the dynamics states where the model was trained so), as the verifier
    draws them."""
    from tubeplan.certify.certification.tubes import draw_samples

    if count < 1:
        raise ValueError(f"parity needs at least one state, got count {count}")
    config = model.record.config
    samples = draw_samples(
        model.system,
        count,
        np.random.default_rng(seed),
        config.get("error_box", 1.0),
        model.sigma,
        clip_to_domain=bool(config.get("clip_to_domain", False)),
    )
    x, x_ref, u_ref = (s.numpy() for s in (samples.x, samples.x_ref, samples.u_ref))
    expected = model.numpy_controller()(x, x_ref, u_ref)
    session = inference_session(onnx_bytes)
    (actual,) = session.run(
        [OUTPUT], {"x": x.astype(np.float32), "x_ref": x_ref.astype(np.float32), "u_ref": u_ref.astype(np.float32)}
    )
    difference = np.abs(actual.astype(np.float64) - expected)
    return {
        "max_abs_difference": float(difference.max()),
        "max_abs_u": float(np.abs(expected).max()),
        "count": int(count),
        "seed": int(seed),
    }

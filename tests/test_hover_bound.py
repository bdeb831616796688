"""The smallest tube any metric can certify, from the conditions at hover alone."""

from __future__ import annotations

import numpy as np
import pytest

from tubeplan.certify.certification.hover import certificate_bound, hover_certificate_bounds
from tubeplan.certify.models.model_file import load_model
from tubeplan.files import MODELS_DIR
from tubeplan.sim.attack import AttackTarget, hover_gain
from tubeplan.systems.linear import peak_gain


def test_a_first_order_loop_is_bounded_exactly():
    # e' = -a e + w, z = e: the best invariant ellipsoid gives 1 / a at lambda = a, the L1 norm
    bound = certificate_bound(np.array([[-2.0]]), np.array([[1.0]]), np.array([[1.0]]))
    assert bound is not None
    assert bound.alpha == pytest.approx(0.5, rel=1e-5) and bound.lam == pytest.approx(2.0, rel=1e-2)


def test_the_bound_lies_above_the_exact_peak_and_an_unstable_loop_has_none():
    oscillator = np.array([[0.0, 1.0], [-4.0, -1.0]])
    channel, rows = np.array([[0.0], [1.0]]), np.array([[1.0, 0.0]])
    bound = certificate_bound(oscillator, channel, rows)
    assert bound is not None and bound.alpha >= peak_gain(oscillator, channel, rows) * (1 - 1e-4)
    assert certificate_bound(np.array([[0.5]]), np.array([[1.0]]), np.array([[1.0]])) is None


@pytest.mark.parametrize("name", ["pvtol_nnrccm_states_xcert", "pvtol_rccm_states"])
def test_no_shipped_certificate_beats_its_own_hover_bound(name):
    # a certificate over X_cert holds at hover too, so its tubes cannot be below the hover bound
    model = load_model(MODELS_DIR / f"{name}.safetensors")
    gain = hover_gain(AttackTarget.from_model(model))
    outputs = {o: (model.system.output(o).C, model.system.output(o).D) for o in ("position", "input")}
    bounds = hover_certificate_bounds(model.system, gain, outputs)
    for output, bound in bounds.items():
        assert bound is not None
        assert model.tubes[output].alpha >= bound.alpha
        assert bound.alpha >= peak_gain(*_loop(model, gain, outputs[output])) * (1 - 1e-3)


def _loop(model, gain, output):
    from tubeplan.systems.linear import linearise

    A, B, Bw = linearise(model.system)
    C, D = output
    return A + B @ gain, Bw, np.asarray(C) + np.asarray(D) @ gain

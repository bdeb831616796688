"""The networks' start from the linearisation (tubeplan.certify.learning.linear_start): known answers at
the equilibrium and the training conditions holding on a small box before any training."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from tubeplan.certify.certification.conditions import c1_matrix, ccm_matrices, sample_terms
from tubeplan.certify.certification.tubes import draw_samples, error_half_widths
from tubeplan.certify.learning.linear_start import apply_linear_start, linear_start
from tubeplan.certify.learning.trainer import TrainConfig, build_state, train, training_rate
from tubeplan.systems.linear import linearise

SMALL_BOX = {"phi": [-0.05, 0.05], "vx": [-0.1, 0.1], "vz": [-0.1, 0.1], "phidot": [-0.1, 0.1]}


def _config(**extra) -> TrainConfig:
    base = dict(
        certified_domain=SMALL_BOX,
        error_box=0.1,
        sigma=0.01,
        lam=0.5,
        samples=256,
        batch_size=128,
        epochs=0,
        mining_samples=0,
        hidden=[16, 16],
        linear_start=True,
    )
    return TrainConfig(**{**base, **extra})


def test_every_closed_loop_mode_decays_faster_than_twice_the_rate():
    system = _config().build_system()
    rate = 0.6
    start = linear_start(system, rate, w_lb=0.1)
    A, B, _ = linearise(system)
    assert np.linalg.eigvals(A + B @ start.gain).real.max() < -2 * rate
    assert start.slowest_decay > 2 * rate
    assert np.linalg.eigvalsh(start.metric).min() >= 0.2 - 1e-9  # W0 >= 2 w_lb I


def test_networks_reproduce_the_linear_pair():
    config = _config()
    system = config.build_system()
    state = build_state(config, system)
    start = linear_start(system, training_rate(config), config.w_lb)
    apply_linear_start(start, state.metric, state.controller, error_half_widths(system, config.error_box))
    metric, controller = state.metric.double(), state.controller.double()
    x = torch.as_tensor(system.X.sample(np.random.default_rng(0), 5))
    expected = np.broadcast_to(start.metric, (5, 6, 6))
    np.testing.assert_allclose(metric(x).detach().numpy(), expected, rtol=1e-6, atol=1e-6)  # float32 parameters
    x_ref = torch.as_tensor(system.equilibrium_state)
    u_ref = torch.as_tensor(system.equilibrium_input())
    gain = torch.autograd.functional.jacobian(lambda z: controller(z, x_ref, u_ref), x_ref)
    np.testing.assert_allclose(gain.numpy(), start.gain, rtol=1e-6, atol=1e-6)
    assert torch.equal(controller(x_ref, x_ref, u_ref), u_ref)


def test_the_start_satisfies_the_training_conditions_on_a_small_box():
    """C1 (mu = 1) and C3 at the training rate, with the eigen objective's margin, at every sample."""
    config = _config()
    state = train(config)
    system = config.build_system()
    samples = draw_samples(system, 400, np.random.default_rng(1), config.error_box, config.sigma, clip_to_domain=True)
    rate = training_rate(config)
    metric, controller = state.metric.double(), state.controller.double()
    terms = sample_terms(system, metric, controller, samples.x, samples.x_ref, samples.u_ref, samples.w, rate)
    c1 = torch.linalg.eigvalsh(c1_matrix(terms, 1.0))[:, -1]
    c3 = torch.linalg.eigvalsh(ccm_matrices(system, metric, samples.x, rate)[0])[:, -1]
    assert c1.max() < -config.margin
    assert c3.max() < 0


def test_linear_start_and_init_from_are_exclusive():
    with pytest.raises(ValueError, match="linear_start and init_from"):
        _config(init_from="models/pvtol_nnccm_position.safetensors")

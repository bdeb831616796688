"""Named set variants (tubeplan.systems.sets): the corrected sets where the paper's are inconsistent,
known answers, and the paper's sets staying the default for every shipped model file."""

from __future__ import annotations

import numpy as np
import pytest
from pydantic import ValidationError

from tubeplan.certify.learning.trainer import TrainConfig
from tubeplan.certify.models.model_file import load_model
from tubeplan.files import MODELS_DIR, load_system
from tubeplan.sim.reference import sample_references
from tubeplan.systems import get_system
from tubeplan.systems.sets import set_names, with_sets
from tubeplan.systems.two_link_arm import TwoLinkArm


def test_lander_hover_input_lies_in_corrected_U_not_in_paper_U():
    paper = load_system("neural_lander")
    corrected = load_system("neural_lander", sets="corrected")
    hover = paper.equilibrium_input()
    assert 9.7 < hover[2] < 9.9  # gravity less the ground effect at pz = 1
    assert not paper.U.contains(hover)  # the paper's U caps a_z at 9
    assert np.all((hover > corrected.U.low) & (hover < corrected.U.high))
    np.testing.assert_allclose(corrected.U.low, [-1.0, -1.0, 9.81 - 3.0])
    np.testing.assert_allclose(corrected.U.high, [1.0, 1.0, 9.81 + 9.0])
    np.testing.assert_array_equal(corrected.X.low, paper.X.low)  # only U changes


def test_arm_corrected_sets_centre_the_hanging_rest():
    paper = get_system("two_link_arm")
    corrected = get_system("two_link_arm", sets="corrected")
    assert paper.X0.low[0] == paper.X.high[0]  # the paper's X0 sits on the boundary of its X
    rest = np.array([-np.pi / 2, 0.0, 0.0, 0.0])
    np.testing.assert_allclose(corrected.equilibrium_state, rest)
    np.testing.assert_allclose(corrected.X0.low, rest)
    np.testing.assert_allclose(corrected.X.center, rest)
    np.testing.assert_allclose(corrected.X.half_width, paper.X.half_width)
    np.testing.assert_allclose(corrected.equilibrium_input(), 0.0, atol=1e-12)  # gravity needs no torque
    np.testing.assert_allclose(corrected.U.center, 0.0)
    # Hanging down is the stable rest (open loop), upright the unstable one.
    for system, stable in ((corrected, True), (paper, False)):
        A = np.array(system.casadi_functions["A"](system.equilibrium_state, np.zeros(2), np.zeros(2)))
        assert bool(np.linalg.eigvals(A).real.max() < 1e-9) is stable
    np.testing.assert_array_equal(paper.equilibrium_state, TwoLinkArm.equilibrium_state)  # class untouched


def test_arm_references_stay_inside_corrected_X():
    system = get_system("two_link_arm", sets="corrected")
    nominal = sample_references(system, 4, horizon=2.0, dt=0.01, seed=0)
    assert nominal.x0.shape == (4, 4)
    assert np.all(system.X.contains(nominal.x0))
    u = nominal.input_signal(1.0)
    assert np.all(system.U.contains(u))


def test_paper_sets_are_the_default_and_unknown_sets_fail():
    assert getattr(get_system("two_link_arm"), "sets", "paper") == "paper"
    np.testing.assert_array_equal(get_system("two_link_arm").X.low, TwoLinkArm.X.low)
    assert set_names("pvtol") == ("paper",)
    with pytest.raises(ValueError, match="unknown sets"):
        get_system("pvtol", sets="corrected")
    with pytest.raises(ValidationError, match="unknown sets"):
        TrainConfig(system="quadrotor", sets="nonsense")


def test_with_sets_is_idempotent_and_the_certified_domain_narrows_the_variant():
    corrected = get_system("two_link_arm", sets="corrected")
    assert with_sets(corrected, "corrected") is corrected
    with pytest.raises(ValueError, match="already carries"):
        with_sets(corrected, "other")
    config = TrainConfig(system="two_link_arm", sets="corrected", certified_domain={"theta2": (-1.0, 1.0)})
    system = config.build_system()
    np.testing.assert_allclose(system.X.low[:2], [-np.pi, -1.0])
    np.testing.assert_allclose(system.X.high[:2], [0.0, 1.0])
    np.testing.assert_allclose(system.U.low, [-1.0, -1.0])
    # A system handed in with the paper's sets (as tubeplan.files.load_system gives it) gets the variant.
    assert config.build_system(get_system("two_link_arm")).U.low[0] == -1.0


@pytest.mark.parametrize(
    "name", ["two_link_arm_nnrccm_position", "neural_lander_nnrccm_position", "quadrotor_nnccm_position"]
)
def test_shipped_paper_set_models_load_on_the_paper_sets(name):
    path = MODELS_DIR / f"{name}.safetensors"
    if not path.is_file():
        pytest.skip(f"{path} not shipped")
    model = load_model(path)
    assert model.record.config.get("sets", "paper") == "paper"
    assert getattr(model.system, "sets", "paper") == "paper"
    paper = load_system(model.system.name)
    np.testing.assert_array_equal(model.system.U.low, paper.U.low)
    np.testing.assert_array_equal(model.system.X0.low, paper.X0.low)


def test_a_corrected_set_model_file_loads_on_its_recorded_sets():
    path = MODELS_DIR / "neural_lander_nnrccm_position_corrected.safetensors"
    if not path.is_file():
        pytest.skip(f"{path} not shipped")
    model = load_model(path)
    assert model.record.config["sets"] == "corrected"
    assert model.system.sets == "corrected"
    np.testing.assert_array_equal(model.system.U.low, load_system("neural_lander", sets="corrected").U.low)
    assert model.system.U.contains(model.system.equilibrium_input())

"""How the shipped models are named, and the names they had before.

One scheme: ``<system>_<method>_<outputs>[_<variant>]``.

- method: ``nnccm`` (the NN-CCM baseline), ``nnrccm`` (NN-RCCM-P, the paper's method) or ``rccm``
  (the RCCM-P SDP baseline): the record's ``config.method``.
- outputs: what the tube objective was trained or searched for: ``position``,
  ``position_input``, or ``states`` (position, input and the state rows the planner constrains).
- variant, where one system and method ship several: ``rateR`` (trained at contraction rate R),
  ``short`` (a short training), ``cegis`` (counterexample-guided training against the falsifier,
  for a budget-0 tube), ``xcert`` (a certified domain reshaped to where the nominal flies),
  ``tail`` (further tail-objective stages), ``corrected`` (the corrected sets of
  :mod:`tubeplan.systems.sets`).

What a model is certified for is in its record, never in its name (``tubeplan models``).
:data:`ALIASES` maps every earlier name to its name now, so old paths, scenarios and scripts
still load: :func:`resolve_model_path` is used wherever a model file is opened.
"""

from __future__ import annotations

from pathlib import Path

ALIASES: dict[str, str] = {
    "pvtol_nnccm": "pvtol_nnccm_position",
    "pvtol_nnccm_fast": "pvtol_nnccm_position_rate2",
    "pvtol_nnrccm_p": "pvtol_nnrccm_position_input",
    "pvtol_nnrccm_p_budget0": "pvtol_nnrccm_position_input_cegis",
    "pvtol_nnrccm_p_position": "pvtol_nnrccm_position",
    "pvtol_nnrccm_p_position_b0": "pvtol_nnrccm_position_cegis",
    "pvtol_nnrccm_p_quick": "pvtol_nnrccm_position_input_short",
    "pvtol_nnrccm_p_states": "pvtol_nnrccm_states_cegis",
    "pvtol_nnrccm_p_xcert": "pvtol_nnrccm_states_xcert",
    "pvtol_rccm_p": "pvtol_rccm_position_input",
    "pvtol_rccm_p_position": "pvtol_rccm_position",
    "pvtol_rccm_p_states": "pvtol_rccm_states",
    "neural_lander_nnccm": "neural_lander_nnccm_position",
    "neural_lander_nnccm_fast": "neural_lander_nnccm_position_rate2",
    "neural_lander_nnccm_lambda8": "neural_lander_nnccm_position_rate8",
    "neural_lander_nnrccm_p": "neural_lander_nnrccm_position",
    "neural_lander_nnrccm_p_tight": "neural_lander_nnrccm_position_tail",
    "neural_lander_nnrccm_p_corrected": "neural_lander_nnrccm_position_corrected",
    "quadrotor_nnccm": "quadrotor_nnccm_position",
    "quadrotor_nnrccm_p": "quadrotor_nnrccm_position",
    "quadrotor_nnrccm_p_fast": "quadrotor_nnrccm_position_rate2",
    "quadrotor_rccm_p": "quadrotor_rccm_position_input",
    "rope_nnccm": "rope_nnccm_position_input",
    "rope_nnrccm_p": "rope_nnrccm_position_input",
    "two_link_arm_nnccm": "two_link_arm_nnccm_position",
    "two_link_arm_nnrccm_p": "two_link_arm_nnrccm_position",
}
"""Earlier name (file stem) -> name now."""


def current_name(name: str) -> str:
    """The name now of a model called ``name`` (a stem) at any time; unknown names are returned as they are."""
    return ALIASES.get(name, name)


def resolve_model_path(path: str | Path) -> Path:
    """``path``, or, when no file is there and its stem is an earlier name, the same folder's file
    of the name now (``models/pvtol_nnrccm_p.safetensors`` -> ``models/pvtol_nnrccm_position_input.safetensors``)."""
    path = Path(path)
    if path.exists() or path.stem not in ALIASES:
        return path
    renamed = path.with_name(ALIASES[path.stem] + path.suffix)
    return renamed if renamed.exists() else path

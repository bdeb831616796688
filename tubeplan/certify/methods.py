"""The methods tubeplan fits, in one table: each names its config, its fit, and how its model files
are read and written. A config's ``method`` field, a recipe stage's and a model record's pick the
row; code that needs to know what a method does asks its row (``learned``, ``checkpoints``)
instead of comparing names.

The rows name their parts as ``module:attribute`` and are resolved when used, so the table
imports none of them: an experimental method (:mod:`tubeplan.experimental`) plugs in here
without the layers below it importing its package.
"""

from __future__ import annotations

import importlib
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from tubeplan.records import ModelRecord

_MODEL_FILE = "tubeplan.certify.models.model_file"
_FITTING = "tubeplan.fitting"
_GAIN_FORM = "tubeplan.experimental.gain_form"


@dataclass(frozen=True)
class Method:
    """One method: where its parts live, and what kind of fit it is."""

    name: str
    label: str
    """As the paper and the reports print it."""
    config: str
    """Its config class (pydantic), ``module:Class``."""
    fit: str
    """``fit(config, *, verification, say, provenance, system, init, teacher, state, on_epoch)``
    -> model, verified and recorded."""
    load: str
    """``load(path, system, tensors, record, digest)`` -> model, from a model file's parts."""
    tensors: str
    """``tensors(model)`` -> (named tensors, record fields to add), for a model file."""
    learned: bool
    """Networks trained by gradient: a recipe stage starts from the previous stage's model."""
    checkpoints: bool
    """Trained epoch by epoch with a checkpoint after each (``tubeplan train --resume``)."""
    experimental: bool = False
    """Ships no model; kept runnable and tested (:mod:`tubeplan.experimental`)."""

    def part(self, which: str) -> Any:
        """The object a field names (``config``, ``fit``, ``load``, ``tensors``), imported now."""
        module, _, attribute = getattr(self, which).partition(":")
        return getattr(importlib.import_module(module), attribute)

    def config_class(self) -> type:
        return self.part("config")


METHODS: dict[str, Method] = {
    method.name: method
    for method in (
        Method(
            "nnrccm",
            "NN-RCCM-P",
            "tubeplan.certify.learning.trainer:TrainConfig",
            f"{_FITTING}:fit_learned",
            f"{_MODEL_FILE}:load_learned",
            f"{_MODEL_FILE}:learned_tensors",
            learned=True,
            checkpoints=True,
        ),
        Method(
            "nnccm",
            "NN-CCM",
            "tubeplan.certify.learning.trainer:TrainConfig",
            f"{_FITTING}:fit_learned",
            f"{_MODEL_FILE}:load_learned",
            f"{_MODEL_FILE}:learned_tensors",
            learned=True,
            checkpoints=True,
        ),
        Method(
            "rccm",
            "RCCM-P",
            "tubeplan.certify.rccm.problem:RCCMConfig",
            f"{_FITTING}:fit_rccm",
            f"{_MODEL_FILE}:load_rccm",
            f"{_MODEL_FILE}:rccm_tensors",
            learned=False,
            checkpoints=False,
        ),
        Method(
            "nnrccm_gain",
            "NN-RCCM-P, gain form",
            f"{_GAIN_FORM}:GainFormConfig",
            f"{_GAIN_FORM}:fit_gain_form",
            f"{_GAIN_FORM}:load_gain_form",
            f"{_GAIN_FORM}:gain_form_tensors",
            learned=True,
            checkpoints=False,
            experimental=True,
        ),
    )
}
"""Every method, by the name its configs and records carry."""

DEFAULT_METHOD = "nnrccm"


def get_method(name: str | None) -> Method:
    """The row of ``name`` (None: the default, NN-RCCM-P); an unknown name raises ``ValueError``
    listing the known ones."""
    key = DEFAULT_METHOD if name is None else name
    if key not in METHODS:
        raise ValueError(f"unknown method {key!r}; known: {', '.join(METHODS)}")
    return METHODS[key]


def make_config(values: Mapping[str, Any]) -> Any:
    """The config of the method ``values`` names (its ``method`` field), validated."""
    return get_method(values.get("method")).config_class()(**values)


def method_of_record(record: ModelRecord | Mapping[str, Any]) -> Method:
    """The row of a model record (its ``config.method``; records before the field are NN-RCCM-P)."""
    config = record.config if isinstance(record, ModelRecord) else record.get("config", {})
    return get_method(config.get("method"))

"""Training checkpoints: plain tensors and JSON-able values, loaded with weights_only=True."""

from __future__ import annotations

import io
from pathlib import Path

import torch

from tubeplan.certify.trainer import TrainConfig, TrainingState, build_state
from tubeplan.certify.tubes import Samples
from tubeplan.files import atomic_write_bytes


def save_checkpoint(path: str | Path, config: TrainConfig, state: TrainingState) -> None:
    payload = {
        "config": config.model_dump(),
        "epoch": state.epoch,
        "history": state.history,
        "metric": state.metric.state_dict(),
        "controller": state.controller.state_dict(),
        "log_alpha": state.log_alpha.detach(),
        "log_mu": state.log_mu.detach(),
        "optimiser": state.optimiser.state_dict(),
        "mined": None if state.mined is None else [state.mined.x, state.mined.x_ref, state.mined.u_ref, state.mined.w],
        "replay": None if state.replay is None else [state.replay.x, state.replay.x_ref, state.replay.u_ref,
                                                     state.replay.w],
    }
    buffer = io.BytesIO()
    torch.save(payload, buffer)
    atomic_write_bytes(path, buffer.getvalue())


def load_checkpoint(path: str | Path, config: TrainConfig, system=None) -> TrainingState:
    try:
        payload = torch.load(path, weights_only=True)
    except Exception as error:  # torch raises several types for corrupt files
        raise ValueError(f"{path}: not a readable checkpoint ({error})") from None
    if payload["config"] != config.model_dump() | {"epochs": payload["config"]["epochs"]}:
        raise ValueError(f"{path}: checkpoint was written with another training config")
    state = build_state(config, config.build_system(system))
    state.metric.load_state_dict(payload["metric"])
    state.controller.load_state_dict(payload["controller"])
    with torch.no_grad():
        state.log_alpha.copy_(payload["log_alpha"])
        state.log_mu.copy_(payload["log_mu"])
    state.optimiser.load_state_dict(payload["optimiser"])
    state.epoch = payload["epoch"]
    state.history = payload["history"]
    state.mined = None if payload["mined"] is None else Samples(*payload["mined"])
    replay = payload.get("replay")
    state.replay = None if replay is None else Samples(*replay)
    return state

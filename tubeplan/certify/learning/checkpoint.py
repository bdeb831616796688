"""Training checkpoints as bytes: plain tensors and JSON-able values, read with
weights_only=True.  The files they go to are written and read by ``tubeplan.files``
(``save_checkpoint`` / ``load_checkpoint``)."""

from __future__ import annotations

import io

import torch

from tubeplan.certify.certification.tubes import Samples
from tubeplan.certify.learning.trainer import TrainConfig, TrainingState, build_state


def checkpoint_bytes(config: TrainConfig, state: TrainingState) -> bytes:
    """The training state (networks, optimiser, multipliers, replay buffer, history) as bytes."""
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
        "replay": None
        if state.replay is None
        else [state.replay.x, state.replay.x_ref, state.replay.u_ref, state.replay.w],
    }
    buffer = io.BytesIO()
    torch.save(payload, buffer)
    return buffer.getvalue()


def state_from_checkpoint(data: bytes, config: TrainConfig, system=None, source: str = "checkpoint") -> TrainingState:
    """The training state of :func:`checkpoint_bytes`; bytes that are not a checkpoint, or one
    written with another config (epochs aside), raise ``ValueError`` naming ``source``."""
    try:
        payload = torch.load(io.BytesIO(data), weights_only=True)
    except Exception as error:  # torch raises several types for corrupt files
        raise ValueError(f"{source}: not a readable checkpoint ({error})") from None
    if payload["config"] != config.model_dump() | {"epochs": payload["config"]["epochs"]}:
        raise ValueError(f"{source}: checkpoint was written with another training config")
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

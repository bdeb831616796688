"""Where the shipped files are, and the lowest file operations every layer may use: atomic writes,
safetensors arrays, and a system with its learned parameters read from the models folder. No
YAML and nothing above the systems: the model-file format (:mod:`tubeplan.certify.models.model_file`)
writes through here, and :mod:`tubeplan.files` re-exports all of it for the edge."""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path
from typing import Any

PROJECT_ROOT = Path(__file__).resolve().parent.parent
MODELS_DIR = Path(os.environ.get("TUBEPLAN_MODELS", PROJECT_ROOT / "models"))
SCENARIOS_DIR = PROJECT_ROOT / "scenarios"


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> None:
    """Write ``data`` to ``path`` through a temporary file and a rename, so a reader never sees
    a half-written file and an existing file survives a failed write."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    handle, temporary = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(handle, "wb") as stream:
            stream.write(data)
            stream.flush()
            os.fsync(stream.fileno())
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(temporary, 0o666 & ~umask)  # mkstemp creates 0600; give the file normal permissions
        os.replace(temporary, path)
    except BaseException:
        Path(temporary).unlink(missing_ok=True)
        raise


def atomic_write_text(path: str | os.PathLike, text: str) -> None:
    atomic_write_bytes(path, text.encode("utf-8"))


def atomic_write_json(path: str | os.PathLike, data: Any) -> None:
    atomic_write_text(path, json.dumps(data, indent=2, sort_keys=False, allow_nan=False) + "\n")


def read_tensors(path: str | os.PathLike, what: str) -> tuple[dict[str, Any], dict[str, str]]:
    """The named arrays and the metadata of a safetensors file (no code runs on load); a missing
    or unreadable file raises ``FileNotFoundError`` / ``ValueError`` naming it and ``what`` it should be."""
    from safetensors import safe_open

    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: {what} file not found")
    try:
        with safe_open(str(path), framework="numpy") as handle:
            return {key: handle.get_tensor(key) for key in handle.keys()}, dict(handle.metadata() or {})
    except Exception as error:  # safetensors raises its own error types for corrupt headers
        raise ValueError(f"{path}: not a readable {what} ({error})") from None


def write_tensors(path: str | os.PathLike, tensors: dict[str, Any], metadata: dict[str, str]) -> None:
    """Write named numpy arrays and string metadata as safetensors, atomically."""
    import numpy as np
    from safetensors.numpy import save

    atomic_write_bytes(path, save({k: np.ascontiguousarray(v) for k, v in tensors.items()}, metadata=metadata))


def load_ground_effect(path: str | os.PathLike):
    """The Neural Lander's ground-effect network (layers, metadata) from its safetensors file."""
    from tubeplan.systems.ground_effect import layers_from_tensors

    tensors, metadata = read_tensors(path, "ground-effect network")
    return layers_from_tensors(tensors, str(path)), metadata


def save_ground_effect(path: str | os.PathLike, layers, metadata: dict[str, str]) -> None:
    from tubeplan.systems.ground_effect import layers_to_tensors

    write_tensors(path, layers_to_tensors(layers), metadata)


def load_system(
    name: str,
    certified_domain: dict[str, list[float]] | None = None,
    models_dir: Path | None = None,
    sets: str | None = None,
):
    """``tubeplan.systems.get_system``, with the learned parameters of a system in
    ``PARAMETER_FILES`` read from ``models_dir`` (default the shipped ``models/``); ``sets``: a
    named variant of the sets (``tubeplan.systems.sets``; default the paper's)."""
    from tubeplan.systems import PARAMETER_FILES, get_system

    if name not in PARAMETER_FILES:
        return get_system(name, certified_domain, sets=sets)
    path = Path(models_dir or MODELS_DIR) / PARAMETER_FILES[name]
    if not path.is_file():
        raise FileNotFoundError(
            f"{path}: the learned parameters of {name} are missing; see `tubeplan systems`"
            " for the command that regenerates them"
        )
    tensors, _ = read_tensors(path, f"{name} parameter")
    try:
        return get_system(name, certified_domain, parameters=tensors, sets=sets)
    except ValueError as error:
        raise ValueError(f"{path}: {error}") from None

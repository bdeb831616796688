"""File helpers shared by the CLI and the evaluation layer: atomic writes, shipped paths."""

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


def read_data_file(path: str | os.PathLike, what: str, error: type[Exception] = ValueError) -> Any:
    """Parse a YAML or JSON file (by its suffix; YAML otherwise). A missing file or a parse error
    raises ``error`` with one line naming the file and the reason."""
    import yaml

    path = Path(path)
    if not path.is_file():
        raise error(f"{path}: {what} file not found")
    text = path.read_text()
    if path.suffix in (".json", ".geojson"):
        try:
            return json.loads(text)
        except json.JSONDecodeError as problem:
            raise error(f"{path}: not valid JSON ({problem.msg} at line {problem.lineno})") from None
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as problem:
        raise error(f"{path}: not valid YAML ({str(problem).splitlines()[0]})") from None


def load_scenario(path: str | os.PathLike):
    """Read a scenario YAML file into a validated :class:`tubeplan.planning.scenario.Scenario`;
    a missing file, bad YAML or a bad field raises ``ScenarioError`` naming the file."""
    from tubeplan.planning.scenario import ScenarioError, parse_scenario

    data = read_data_file(path, "scenario", ScenarioError)
    if isinstance(data, dict) and data.get("map") is not None:
        data = with_map_obstacles(data, Path(path))
    return parse_scenario(data, str(path))


def read_map(path: str | os.PathLike, unknown: str = "occupied", coordinates: str = "metres"):
    """A map file (ROS map_server YAML or GeoJSON) read and converted into obstacles
    (:class:`tubeplan.maps.ConvertedMap`); every problem names the file, the field and the reason."""
    from tubeplan.maps import load_map, map_kind
    from tubeplan.planning.scenario import ScenarioError

    path = Path(path)
    map_kind(path)  # a file of another kind is refused before it is parsed
    return load_map(path, read_data_file(path, "map", ScenarioError), unknown, coordinates)


GEOJSON_MARGIN = 2.0
"""Room (m) around a GeoJSON map's polygons and the ends when the scenario gives no workspace."""


def with_map_obstacles(data: dict[str, Any], path: Path) -> dict[str, Any]:
    """The scenario data with its map's obstacles after the inline ones (and the map's extent as
    the workspace when it gives none); the map file is found relative to the scenario file."""
    from pydantic import ValidationError

    from tubeplan.planning.scenario import MapSource, ScenarioError

    try:
        source = MapSource.model_validate(data["map"])
    except ValidationError as error:
        first = error.errors()[0]
        field = ".".join(str(p) for p in ("map", *first["loc"]))
        message = "unknown key" if first["type"] == "extra_forbidden" else first["msg"]
        raise ScenarioError(f"{path}: field '{field}': {message}") from None
    map_path = Path(source.file) if Path(source.file).is_absolute() else path.parent / source.file
    if not map_path.is_file():
        raise ScenarioError(f"{path}: field 'map.file': {map_path} does not exist")
    converted = read_map(map_path, source.unknown, source.coordinates)
    xmin, zmin, xmax, zmax = converted.extent
    for field in ("start", "goal") if converted.kind == "ros" else ():  # a grid map is all that is known
        position = (data.get(field) or {}).get("position") if isinstance(data.get(field), dict) else None
        if isinstance(position, list) and len(position) == 2 and all(isinstance(v, int | float) for v in position):
            if not (xmin - 1e-9 <= position[0] <= xmax + 1e-9 and zmin - 1e-9 <= position[1] <= zmax + 1e-9):
                raise ScenarioError(
                    f"{path}: field '{field}.position': {position} lies outside the map {map_path} "
                    f"(x in [{xmin:.6g}, {xmax:.6g}], z in [{zmin:.6g}, {zmax:.6g}]: check its origin and resolution)"
                )
    inline = data.get("obstacles") or []
    if not isinstance(inline, list):
        return data  # the schema reports it
    out = dict(data)
    out["obstacles"] = list(inline) + converted.obstacles
    if converted.kind == "geojson":
        # polygons do not bound the plane: the workspace holds them, the ends and a margin
        ends = [
            data[field]["position"]
            for field in ("start", "goal")
            if isinstance(data.get(field), dict) and isinstance(data[field].get("position"), list)
        ]
        for end in ends:
            if len(end) == 2 and all(isinstance(v, int | float) for v in end):
                xmin, xmax = min(xmin, end[0]), max(xmax, end[0])
                zmin, zmax = min(zmin, end[1]), max(zmax, end[1])
        xmin, zmin, xmax, zmax = (
            xmin - GEOJSON_MARGIN,
            zmin - GEOJSON_MARGIN,
            xmax + GEOJSON_MARGIN,
            zmax + GEOJSON_MARGIN,
        )
    out.setdefault("workspace", {"x": [xmin, xmax], "z": [zmin, zmax]})
    out["map"] = {**source.model_dump(exclude={"converted"}), "converted": converted.summary()}
    return out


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


def load_fit_inputs(config, need_init: bool = True) -> dict[str, Any]:
    """What ``tubeplan.fitting.fit`` takes as values and a config names as files: ``system`` (with
    its learned parameters), ``init`` (the ``init_from`` model, unless ``need_init`` is false: a
    resumed training) and ``teacher``."""
    from tubeplan.certify.model_file import load_model

    inputs: dict[str, Any] = {"system": load_system(config.system)}
    if need_init and getattr(config, "init_from", None):
        inputs["init"] = load_model(config.init_from)
    if getattr(config, "objective", None) == "distill" and getattr(config, "teacher", None):
        inputs["teacher"] = load_model(config.teacher)
    return inputs


def save_checkpoint(path: str | os.PathLike, config, state) -> None:
    """Write a training checkpoint (``tubeplan.certify.checkpoint.checkpoint_bytes``) atomically."""
    from tubeplan.certify.checkpoint import checkpoint_bytes

    atomic_write_bytes(path, checkpoint_bytes(config, state))


def load_checkpoint(path: str | os.PathLike, config, system=None):
    """The training state in a checkpoint file; a missing, corrupt or foreign one raises ``ValueError``."""
    from tubeplan.certify.checkpoint import state_from_checkpoint

    path = Path(path)
    if not path.is_file():
        raise ValueError(f"{path}: checkpoint file not found")
    return state_from_checkpoint(path.read_bytes(), config, system, source=str(path))

"""File helpers shared by the CLI and the evaluation layer: atomic writes, shipped paths."""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

from tubeplan.storage import (  # noqa: F401  (the edge's file helpers live in one place)
    MODELS_DIR,
    PROJECT_ROOT,
    SCENARIOS_DIR,
    atomic_write_bytes,
    atomic_write_json,
    atomic_write_text,
    load_ground_effect,
    load_system,
    read_tensors,
    save_ground_effect,
    write_tensors,
)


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
    """Read a scenario YAML file into a validated :class:`tubeplan.scenario.Scenario`;
    a missing file, bad YAML or a bad field raises ``ScenarioError`` naming the file."""
    from tubeplan.scenario import ScenarioError, parse_scenario

    data = read_data_file(path, "scenario", ScenarioError)
    if isinstance(data, dict) and data.get("map") is not None:
        data = with_map_obstacles(data, Path(path))
    return parse_scenario(data, str(path))


def read_map(path: str | os.PathLike, unknown: str = "occupied", coordinates: str = "metres"):
    """A map file (ROS map_server YAML or GeoJSON) read and converted into obstacles
    (:class:`tubeplan.maps.ConvertedMap`); every problem names the file, the field and the reason."""
    from tubeplan.maps import load_map, map_kind
    from tubeplan.scenario import ScenarioError

    path = Path(path)
    map_kind(path)  # a file of another kind is refused before it is parsed
    return load_map(path, read_data_file(path, "map", ScenarioError), unknown, coordinates)


GEOJSON_MARGIN = 2.0
"""Room (m) around a GeoJSON map's polygons and the ends when the scenario gives no workspace."""


def with_map_obstacles(data: dict[str, Any], path: Path) -> dict[str, Any]:
    """The scenario data with its map's obstacles after the inline ones (and the map's extent as
    the workspace when it gives none); the map file is found relative to the scenario file."""
    from pydantic import ValidationError

    from tubeplan.scenario import MapSource, ScenarioError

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


def save_checkpoint(path: str | os.PathLike, config, state) -> None:
    """Write a training checkpoint (``tubeplan.certify.learning.checkpoint.checkpoint_bytes``) atomically."""
    from tubeplan.certify.learning.checkpoint import checkpoint_bytes

    atomic_write_bytes(path, checkpoint_bytes(config, state))


def load_checkpoint(path: str | os.PathLike, config, system=None):
    """The training state in a checkpoint file; a missing, corrupt or foreign one raises ``ValueError``."""
    from tubeplan.certify.learning.checkpoint import state_from_checkpoint

    path = Path(path)
    if not path.is_file():
        raise ValueError(f"{path}: checkpoint file not found")
    return state_from_checkpoint(path.read_bytes(), config, system, source=str(path))

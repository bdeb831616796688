"""Reading maps (the edge): ROS ``map_server`` maps and GeoJSON, turned into scenario obstacles.

- A ROS map is a YAML file (``image``, ``resolution``, ``origin`` [x, y, yaw], ``negate``,
  ``occupied_thresh``, ``free_thresh``, ``mode``) beside a PGM or PNG image, read with Pillow.
  A pixel's occupancy is p = (255 - v) / 255 (v / 255 with ``negate: 1``); p > occupied_thresh
  is occupied, p < free_thresh free, anything between unknown (``mode: raw``: v itself in
  percent, above 100 unknown).  The occupied cells (and the unknown ones, unless the scenario
  says ``unknown: free``) become an exact cover of boxes (:func:`tubeplan.planning.occupancy.grid_obstacles`).
- A GeoJSON file (Polygon, MultiPolygon, Feature, FeatureCollection; read with the standard
  ``json`` module, then shapely's ``shape``) gives obstacle polygons, holes and non-convex outlines
  included, decomposed into convex pieces.  Coordinates are metres in the plane unless the
  scenario says ``coordinates: lonlat`` (the GeoJSON standard's WGS84 degrees), which are
  projected onto the local tangent plane at the map's centre (equirectangular: within 0.1% over
  a few kilometres).

The files are parsed by :func:`tubeplan.files.read_map` (YAML or JSON); only a ROS map's image
is opened here.  Every problem is a :class:`~tubeplan.scenario.ScenarioError` naming
the file, the field and the reason.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from tubeplan.planning.occupancy import GridFrame, grid_obstacles, polygon_obstacles
from tubeplan.scenario import ScenarioError

EARTH_RADIUS = 6_371_008.8
"""Mean Earth radius (m), for the local projection of longitude and latitude."""
MAX_MAP_CELLS = 25_000_000
"""Largest image (pixels) a ROS map may have (a 5,000 x 5,000 map at 4 cm covers 200 m)."""


@dataclass(frozen=True)
class ConvertedMap:
    """A map's obstacles and extent, and what the conversion took."""

    obstacles: list[dict[str, Any]]
    extent: tuple[float, float, float, float]
    """(xmin, zmin, xmax, zmax) of the map (m)."""
    source: str
    kind: str
    """``ros`` or ``geojson``."""
    cells: int | None
    """Occupied cells of a grid map (None for GeoJSON)."""
    seconds: float

    def summary(self) -> dict[str, Any]:
        return {
            "file": self.source,
            "kind": self.kind,
            "pieces": len(self.obstacles),
            "occupied_cells": self.cells,
            "conversion_s": round(self.seconds, 4),
            "extent": [round(v, 6) for v in self.extent],
        }


def _field_error(path: Path, field: str, reason: str) -> ScenarioError:
    return ScenarioError(f"{path}: field '{field}': {reason}")


def map_kind(path: Path) -> str:
    """``ros`` for a .yaml/.yml map, ``geojson`` for .geojson/.json; else an error."""
    suffix = path.suffix.lower()
    if suffix in (".yaml", ".yml"):
        return "ros"
    if suffix in (".geojson", ".json"):
        return "geojson"
    raise ScenarioError(f"{path}: not a map file (expected a ROS map .yaml or a .geojson file)")


def load_map(path: Path, data: Any, unknown: str = "occupied", coordinates: str = "metres") -> ConvertedMap:
    """A ROS map or GeoJSON file's parsed content ``data`` (by the file's suffix) into obstacles;
    ``path`` names the file in errors and locates a ROS map's image."""
    if map_kind(path) == "ros":
        return load_ros_map(path, data, unknown_occupied=unknown == "occupied")
    return load_geojson(path, data, lonlat=coordinates == "lonlat")


def _number(data: dict, key: str, path: Path, default: float | None = None) -> float:
    value = data.get(key, default)
    if value is None:
        raise _field_error(path, key, "missing (a ROS map needs image, resolution and origin)")
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise _field_error(path, key, f"expected a finite number, got {value!r}")
    return float(value)


def load_ros_map(path: Path, data: Any, unknown_occupied: bool = True) -> ConvertedMap:
    """A ROS ``map_server`` map (its YAML's content ``data``, and its image) as boxes (module doc)."""
    from PIL import Image, UnidentifiedImageError

    started = time.perf_counter()
    if not isinstance(data, dict):
        raise ScenarioError(f"{path}: a ROS map file is a mapping (image, resolution, origin, ...)")
    image_name = data.get("image")
    if not isinstance(image_name, str) or not image_name:
        raise _field_error(path, "image", "missing or not a file name")
    resolution = _number(data, "resolution", path)
    if not 1e-4 <= resolution <= 100.0:
        raise _field_error(path, "resolution", f"{resolution:g} m per cell is not in [1e-4, 100]")
    origin = data.get("origin")
    if (
        not isinstance(origin, list)
        or len(origin) != 3
        or not all(isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v) for v in origin)
    ):
        raise _field_error(path, "origin", f"expected [x, y, yaw] (three finite numbers), got {origin!r}")
    occupied_thresh = _number(data, "occupied_thresh", path, 0.65)
    free_thresh = _number(data, "free_thresh", path, 0.196)
    if not 0.0 <= free_thresh <= occupied_thresh <= 1.0:
        raise _field_error(path, "occupied_thresh", f"needs 0 <= free_thresh ({free_thresh:g}) <= occupied_thresh <= 1")
    negate = data.get("negate", 0)
    if negate not in (0, 1, True, False):
        raise _field_error(path, "negate", f"expected 0 or 1, got {negate!r}")
    mode = data.get("mode", "trinary")
    if mode not in ("trinary", "scale", "raw"):
        raise _field_error(path, "mode", f"expected trinary, scale or raw, got {mode!r}")
    image_path = (path.parent / image_name).resolve() if not Path(image_name).is_absolute() else Path(image_name)
    if not image_path.is_file():
        raise _field_error(path, "image", f"the image {image_path} does not exist")
    try:
        with Image.open(image_path) as image:
            if image.width * image.height > MAX_MAP_CELLS:
                raise _field_error(
                    path, "image", f"{image.width} x {image.height} pixels exceeds the limit of {MAX_MAP_CELLS:,}"
                )
            pixels = np.asarray(image.convert("L"), dtype=float)
    except (UnidentifiedImageError, OSError) as problem:
        raise _field_error(path, "image", f"{image_path} is not a readable image ({problem})") from None
    if mode == "raw":
        occupancy = np.where(pixels <= 100, pixels / 100.0, np.nan)
    else:
        occupancy = pixels / 255.0 if negate else (255.0 - pixels) / 255.0
    occupied = occupancy > occupied_thresh
    unknown = ~(occupied | (occupancy < free_thresh))
    blocked = occupied | unknown if unknown_occupied else occupied
    # image row 0 is the top; the grid's row 0 is the bottom (the origin's cell)
    grid = blocked[::-1]
    frame = GridFrame(resolution, (float(origin[0]), float(origin[1]), float(origin[2])))
    obstacles = grid_obstacles(grid, frame)
    height, width = grid.shape
    corners = np.array([[0, 0], [width, 0], [width, height], [0, height]], dtype=float) * resolution
    c, s = math.cos(frame.origin[2]), math.sin(frame.origin[2])
    turned = corners @ np.array([[c, s], [-s, c]]) + np.array(frame.origin[:2])
    extent = (
        float(turned[:, 0].min()),
        float(turned[:, 1].min()),
        float(turned[:, 0].max()),
        float(turned[:, 1].max()),
    )
    return ConvertedMap(obstacles, extent, str(path), "ros", int(blocked.sum()), time.perf_counter() - started)


def _geometries(data: Any, path: Path, where: str) -> list[Any]:
    """The polygon geometries of a GeoJSON object (shapely), with the field of a bad one."""
    from shapely.geometry import shape

    if not isinstance(data, dict) or "type" not in data:
        raise _field_error(path, where, "not a GeoJSON object (no 'type')")
    kind = data["type"]
    if kind == "FeatureCollection":
        features = data.get("features")
        if not isinstance(features, list):
            raise _field_error(path, f"{where}.features", "expected a list of features")
        return [g for i, feature in enumerate(features) for g in _geometries(feature, path, f"{where}.features[{i}]")]
    if kind == "Feature":
        return _geometries(data.get("geometry"), path, f"{where}.geometry") if data.get("geometry") else []
    if kind == "GeometryCollection":
        parts = data.get("geometries") or []
        return [g for i, part in enumerate(parts) for g in _geometries(part, path, f"{where}.geometries[{i}]")]
    if kind not in ("Polygon", "MultiPolygon"):
        raise _field_error(path, f"{where}.type", f"{kind!r} is not an obstacle (expected Polygon or MultiPolygon)")
    try:
        geometry = shape(data)
    except (ValueError, TypeError, AttributeError, IndexError) as problem:
        raise _field_error(path, f"{where}.coordinates", f"not a valid {kind} ({problem})") from None
    if not geometry.is_valid:
        from shapely.validation import explain_validity

        raise _field_error(path, f"{where}.coordinates", f"the {kind} is not valid ({explain_validity(geometry)})")
    if geometry.is_empty or geometry.area <= 0:
        raise _field_error(path, f"{where}.coordinates", f"the {kind} has no area")
    return [geometry]


def load_geojson(path: Path, data: Any, lonlat: bool = False) -> ConvertedMap:
    """A GeoJSON file's content ``data`` as convex obstacles (module doc)."""
    import shapely
    from shapely.affinity import affine_transform

    started = time.perf_counter()
    geometries = _geometries(data, path, "(top level)")
    if not geometries:
        raise ScenarioError(f"{path}: the GeoJSON holds no Polygon or MultiPolygon")
    if lonlat:
        centre = shapely.union_all(geometries).centroid
        lon0, lat0 = centre.x, centre.y
        if not (-180.0 <= lon0 <= 180.0 and -90.0 <= lat0 <= 90.0):
            raise ScenarioError(f"{path}: coordinates are not longitude and latitude (centre {lon0:g}, {lat0:g})")
        kx = math.radians(1.0) * EARTH_RADIUS * math.cos(math.radians(lat0))
        ky = math.radians(1.0) * EARTH_RADIUS
        geometries = [affine_transform(g, [kx, 0.0, 0.0, ky, -kx * lon0, -ky * lat0]) for g in geometries]
    obstacles = polygon_obstacles(geometries)
    xmin, ymin, xmax, ymax = shapely.union_all(geometries).bounds
    return ConvertedMap(obstacles, (xmin, ymin, xmax, ymax), str(path), "geojson", None, time.perf_counter() - started)


__all__ = ["ConvertedMap", "load_geojson", "load_map", "load_ros_map", "map_kind"]

"""Write the example maps under scenarios/maps/ (a ROS map_server office and a GeoJSON campus).

    .venv/bin/python scripts/make_example_maps.py

The office is drawn the way a SLAM map looks: free cells white (254), walls black (0), the
unexplored outside grey (205, unknown), at 0.1 m per cell with the origin at (-2, -1.5).  The
campus is buildings in metres: an L, a U, a courtyard block (a polygon with a hole) and a
MultiPolygon of two sheds.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from PIL import Image

OUT = Path(__file__).resolve().parent.parent / "scenarios" / "maps"
RESOLUTION = 0.1


def office() -> None:
    width, height = 440, 330  # 44 m x 33 m
    grid = np.full((height, width), 205, dtype=np.uint8)  # unknown
    inside = (slice(10, height - 10), slice(10, width - 10))
    grid[inside] = 254

    def wall(x0: float, z0: float, x1: float, z1: float) -> None:
        """A wall in metres of the map frame (origin at the lower-left cell's corner)."""
        c0, c1 = int(round(x0 / RESOLUTION)), int(round(x1 / RESOLUTION))
        r0, r1 = int(round(z0 / RESOLUTION)), int(round(z1 / RESOLUTION))
        grid[height - r1 : height - r0, c0:c1] = 0

    wall(1.0, 1.0, 43.0, 1.3)  # outer walls
    wall(1.0, 31.7, 43.0, 32.0)
    wall(1.0, 1.0, 1.3, 32.0)
    wall(42.7, 1.0, 43.0, 32.0)
    # two rows of rooms along a central hall (z 14 .. 19), doors 1.6 m wide
    for x in (11.0, 21.0, 31.0):
        wall(x, 1.0, x + 0.2, 14.0)
        wall(x, 19.0, x + 0.2, 32.0)
    for x0, x1, door in ((1.0, 11.0, 5.0), (11.0, 21.0, 16.0), (21.0, 31.0, 26.0), (31.0, 43.0, 37.0)):
        wall(x0, 14.0, door, 14.2)
        wall(door + 1.6, 14.0, x1, 14.2)
        wall(x0, 18.8, door + 2.0, 19.0)
        wall(door + 3.6, 18.8, x1, 19.0)
    # furniture: desks and a column
    for x, z in ((4.0, 5.0), (7.0, 9.0), (14.0, 24.0), (25.0, 6.0), (35.0, 25.0), (38.0, 8.0)):
        wall(x, z, x + 1.6, z + 0.8)
    wall(27.0, 15.8, 27.6, 16.4)
    Image.fromarray(grid).save(OUT / "office.pgm")
    (OUT / "office.yaml").write_text(
        "# A ROS map_server map (as SLAM writes it): 0.1 m cells, walls black, free white, unknown grey.\n"
        "image: office.pgm\nresolution: 0.1\norigin: [-2.0, -1.5, 0.0]\nnegate: 0\n"
        "occupied_thresh: 0.65\nfree_thresh: 0.196\nmode: trinary\n"
    )


def campus() -> None:
    def polygon(*rings):
        return {"type": "Polygon", "coordinates": [[list(p) for p in ring + [ring[0]]] for ring in rings]}

    features = [
        ("library (L)", polygon([(8, 6), (20, 6), (20, 10), (12, 10), (12, 20), (8, 20)])),
        ("labs (U)", polygon([(26, 4), (40, 4), (40, 18), (36, 18), (36, 8), (30, 8), (30, 18), (26, 18)])),
        (
            "hall with a courtyard",
            polygon([(10, 26), (28, 26), (28, 36), (10, 36)], [(15, 29), (23, 29), (23, 33), (15, 33)]),
        ),
        (
            "sheds",
            {
                "type": "MultiPolygon",
                "coordinates": [
                    [[[44, 24], [48, 24], [48, 28], [44, 28], [44, 24]]],
                    [[[44, 32], [50, 30], [52, 35], [45, 36], [44, 32]]],
                ],
            },
        ),
    ]
    data = {
        "type": "FeatureCollection",
        "features": [
            {"type": "Feature", "properties": {"name": name}, "geometry": geometry} for name, geometry in features
        ],
    }
    (OUT / "campus.geojson").write_text(json.dumps(data, indent=1) + "\n")


if __name__ == "__main__":
    OUT.mkdir(parents=True, exist_ok=True)
    office()
    campus()
    print(f"wrote {OUT / 'office.yaml'}, {OUT / 'office.pgm'}, {OUT / 'campus.geojson'}")

"""Planning scenarios for PVTOL: a typed schema (pydantic) and the geometric checks on it.

Files are read at the edge (:func:`tubeplan.files.load_scenario`) and turned into a
:class:`Scenario` here by :func:`parse_scenario`; every error names the file, the field and
the reason.
"""

from __future__ import annotations

import math
from typing import Annotated, Any, Literal

import numpy as np
import shapely
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator
from shapely.geometry import Point, Polygon, box

MAX_WORKSPACE_SIDE = 200.0
"""Largest workspace side (m): OMPL checks the seed's motions every 0.05 m and the knot grid has at
most MAX_KNOTS knots, so a larger field is neither explored nor resolved in bounded time."""
MAX_COORDINATE = 1.0e4
"""Largest |coordinate| of an obstacle (m): far beyond any workspace the planner accepts."""
MAX_KNOTS = 4000
"""Most multiple-shooting intervals of one NLP (a 600 s route at a knot per 0.5 s has 1,200; the
banded KKT matrix keeps Ipopt's time per iteration linear in them)."""
MIN_DT, MAX_DT = 1e-3, 0.05
"""Closed-loop step bounds (s): above 0.05 s the RK4 closed loop of the vehicle and its
controller is not integrated faithfully (the attitude loop's time constant is a few tenths of a
second: at 0.1 s the paper-protocol deviation of a gap plan was 20% off its 0.01 s value, at 0.05 s
within 1%) and a run may diverge; below 1 ms a long plan's runs take hours."""

MAX_OBSTACLES = 20_000
"""Most obstacles of one scenario (a map's occupied cells merge into a few hundred boxes; the
seed search, the corridors and the dense check index them with an R-tree)."""

FiniteFloat = Annotated[float, Field(allow_inf_nan=False)]
Point2 = tuple[FiniteFloat, FiniteFloat]
Coordinate = Annotated[float, Field(allow_inf_nan=False, ge=-MAX_COORDINATE, le=MAX_COORDINATE)]
"""An obstacle coordinate (m): within MAX_COORDINATE of the origin."""
ObstaclePoint = tuple[Coordinate, Coordinate]


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class Circle(_Strict):
    type: Literal["circle"] = "circle"
    center: ObstaclePoint
    radius: FiniteFloat = Field(gt=0, le=MAX_COORDINATE)

    def geometry(self) -> Polygon:
        return Point(self.center).buffer(self.radius, quad_segs=64)


class Box(_Strict):
    """Axis-aligned box."""

    type: Literal["box"] = "box"
    min: ObstaclePoint
    max: ObstaclePoint

    @model_validator(mode="after")
    def _ordered(self) -> Box:
        if not (self.min[0] < self.max[0] and self.min[1] < self.max[1]):
            raise ValueError(f"box min {list(self.min)} must be below max {list(self.max)} in both coordinates")
        return self

    def geometry(self) -> Polygon:
        return box(self.min[0], self.min[1], self.max[0], self.max[1])


class ConvexPolygon(_Strict):
    type: Literal["polygon"] = "polygon"
    vertices: list[ObstaclePoint] = Field(min_length=3, max_length=1000)

    @model_validator(mode="after")
    def _convex(self) -> ConvexPolygon:
        polygon = Polygon(self.vertices)
        if not polygon.is_valid or polygon.area <= 1e-12:
            raise ValueError("polygon is degenerate or self-intersecting")
        if abs(polygon.convex_hull.area - polygon.area) > 1e-9 * max(1.0, polygon.area):
            raise ValueError("polygon is not convex")
        return self

    def geometry(self) -> Polygon:
        return shapely.geometry.polygon.orient(Polygon(self.vertices), sign=1.0)

    def halfplanes(self) -> tuple[np.ndarray, np.ndarray]:
        """A (k, 2), b (k,) with the polygon = {p : A p <= b}, rows of unit norm."""
        coords = np.asarray(self.geometry().exterior.coords)[:-1]
        edges = np.roll(coords, -1, axis=0) - coords
        normals = np.stack([edges[:, 1], -edges[:, 0]], axis=1)  # outward for counter-clockwise
        normals /= np.linalg.norm(normals, axis=1, keepdims=True)
        return normals, np.einsum("ij,ij->i", normals, coords)


Obstacle = Annotated[Circle | Box | ConvexPolygon, Field(discriminator="type")]


class Workspace(_Strict):
    x: Point2
    """Bounds of the horizontal position px."""
    z: Point2
    """Bounds of the vertical position pz."""

    @model_validator(mode="after")
    def _ordered(self) -> Workspace:
        for name, (low, high) in (("x", self.x), ("z", self.z)):
            if not low < high:
                raise ValueError(f"workspace {name} bounds [{low}, {high}] are empty")
            if high - low > MAX_WORKSPACE_SIDE:
                raise ValueError(
                    f"workspace {name} side {high - low:g} m exceeds the limit {MAX_WORKSPACE_SIDE:g} m: "
                    "the seed search and the knot grid cannot cover a larger field in bounded time"
                )
        return self

    def geometry(self) -> Polygon:
        return box(self.x[0], self.z[0], self.x[1], self.z[1])


class Endpoint(_Strict):
    position: Point2
    state: list[FiniteFloat] | None = None
    """Full PVTOL state [px, pz, phi, vx, vz, phidot]; default: hover at ``position``."""

    @field_validator("state")
    @classmethod
    def _six(cls, value):
        if value is not None and len(value) != 6:
            raise ValueError(f"state must have 6 entries [px, pz, phi, vx, vz, phidot], got {len(value)}")
        return value

    def full_state(self) -> np.ndarray:
        if self.state is not None:
            return np.asarray(self.state, dtype=float)
        return np.array([self.position[0], self.position[1], 0.0, 0.0, 0.0, 0.0])


class Goal(Endpoint):
    tolerance: FiniteFloat = Field(0.1, gt=0)
    """Largest distance between the final nominal position and the goal position."""


def _at_most(value: float, limit: float, unit: str, why: str) -> float:
    if value > limit:
        raise ValueError(f"{value:g}{unit} exceeds the limit {limit:g}{unit}: {why}")
    return value


class PlannerOptions(_Strict):
    knots: int | None = Field(None, ge=4, le=MAX_KNOTS)
    """Multiple-shooting intervals of the trajectory optimisation; default: chosen by the
    estimated duration, a knot per ``knot_interval`` seconds (within 20..100)."""
    knot_interval: FiniteFloat = Field(0.5, ge=0.05, le=10.0)
    """Target seconds per interval when the knots are chosen by duration."""
    substeps: int = Field(1, ge=1, le=20)
    """RK4 steps per interval (the obstacles are also imposed at the inner ones); the planner adds
    one where a knot lands more than 1 cm from the finely integrated flight."""
    time_weight: FiniteFloat = Field(10.0, ge=0)
    """Cost weight on the final time (the cost is the integral of ||u - u_hover||^2 plus this times T)."""
    rate_weight: FiniteFloat = Field(1.0, ge=0)
    """Cost weight on the integral of the squared input rate ||du/dt||^2 (smooth nominals)."""
    attitude_rate_weight: FiniteFloat = Field(100.0, ge=0)
    """Cost weight on the integral of the squared attitude rate (no rolling left and right to
    climb on the body-frame x velocity where the vz tube leaves little climb rate)."""
    max_time: FiniteFloat | None = Field(None, gt=0, le=3600.0)
    """Upper bound (cap) on the final time in seconds; default: three times the duration
    estimated from the seed path and the tightened speed bounds (at least 20 s more)."""
    seed_search: Literal["auto", "ompl", "grid"] = "auto"
    """How the seed route is found: ``ompl`` (sampling, several homotopy classes), ``grid``
    (Dijkstra on a raster of the free space: exhaustive and deterministic, for maps), ``auto``:
    grid on a large map (see ``tubeplan.planning.trajectory.LARGE_MAP``), else OMPL with the
    grid as the fallback when OMPL finds nothing."""
    grid_resolution: FiniteFloat = Field(0.25, ge=0.02, le=5.0)
    """Cell size (m) of the grid seed search."""
    obstacle_constraints: Literal["auto", "near", "corridors"] = "auto"
    """How obstacles enter the NLP: ``near`` (each obstacle near the route as a distance
    constraint at the points near it), ``corridors`` (one obstacle-free convex polygon per seed
    segment: a few linear rows per point), ``auto``: near for a small scene (at most
    ``FEW_OBSTACLES`` obstacles, a route of at most ``LONG_ROUTE`` (120) seconds, no map: see
    ``tubeplan.planning.trajectory``) on part of the budget, then corridors along the same route
    if it fails; corridors otherwise."""
    ompl_planner: Literal["RRTConnect", "RRTstar", "PRM", "BITstar", "KPIECE1"] = "RRTConnect"
    ompl_time: FiniteFloat = Field(0.5, gt=0, le=60.0)
    """Time budget of one OMPL search in seconds."""
    cruise_speed: FiniteFloat = Field(1.0, gt=0, le=100.0)
    """Largest speed assumed when timing the seed path (the tightened speed bounds cap it too)."""
    clearance_margin: FiniteFloat = Field(0.05, ge=0, le=10.0)
    """Extra clearance (m) at the knots and substeps, for the corner cutting between them."""
    domain_fallback: FiniteFloat = Field(0.1, ge=0, lt=1)
    """For a state whose tube is too large to tighten X by, keep the nominal this fraction of
    X's half-width inside X instead (room for the controller; not a certificate)."""
    ipopt_max_iter: int = Field(1000, ge=1, le=100_000)
    ipopt_time: FiniteFloat | None = Field(None, gt=0, le=600.0)
    """CPU-time limit of one Ipopt solve in seconds; default: what is left of the plan's budget."""
    time_limit: FiniteFloat | None = Field(None, gt=0, le=600.0)
    """CPU-time budget of the whole planning (OMPL, Ipopt, checks) in seconds: a plan that needs
    longer fails with the reason and the constraints that bound its solve (a wall-clock backstop
    of four times this ends a run that gets no processor).  Default: 2.5 s, plus 0.03 s per
    second by which the route's estimated duration exceeds 60 s (a 300 s maze route: 9.7 s), so
    that the budget grows with the route as the planner's cost does."""
    retries: int = Field(2, ge=0, le=10)
    """Extra seed routes (OMPL paths of another homotopy, shortest first) after a failed one."""
    seed: int = 0


class ClosedLoopOptions(_Strict):
    runs: int = Field(10, ge=0, le=1000)
    """Runs per disturbance kind (paper protocol, constant push each way, sinusoidal wind)."""
    dt: FiniteFloat = Field(0.01, gt=0)
    """Simulation step (s), at most 0.05 (it shrinks to fit a whole number of steps per knot interval)."""
    seed: int = 0

    @field_validator("dt")
    @classmethod
    def _step(cls, value: float) -> float:
        if value < MIN_DT:
            raise ValueError(
                f"{value:g} s is below the limit {MIN_DT:g} s: a long plan's closed-loop runs would take hours"
            )
        return _at_most(
            value,
            MAX_DT,
            " s",
            "a larger step does not integrate the vehicle and its controller faithfully (the closed loop may diverge)",
        )


class GeneratorInfo(_Strict):
    """How a generated scenario was made (``tubeplan scenarios generate``)."""

    kind: str
    difficulty: FiniteFloat
    """Gap, corridor or window width or slalom opening in m, or the number of trees."""
    seed: int
    parameters: dict[str, float] | None = None
    """The generator's other settings (a maze's size, wall thickness, share of extra openings)."""


class MapSource(_Strict):
    """Obstacles from a map file: a ROS ``map_server`` YAML (with its image) or GeoJSON."""

    file: str = Field(min_length=1)
    """The map file, relative to the scenario file."""
    unknown: Literal["occupied", "free"] = "occupied"
    """What a ROS map's unknown cells are (occupied unless the author knows better)."""
    coordinates: Literal["metres", "lonlat"] = "metres"
    """GeoJSON coordinates: metres in the plane, or WGS84 longitude and latitude (projected)."""
    converted: dict[str, Any] | None = None
    """Written by the loader: how many pieces the map became, its extent, the conversion time."""


class Scenario(_Strict):
    name: str
    workspace: Workspace
    start: Endpoint
    goal: Goal
    obstacles: list[Obstacle] = Field(default_factory=list, max_length=MAX_OBSTACLES)
    """Obstacles given inline, followed by those of ``map`` once it is read."""
    map: MapSource | None = None
    vehicle_radius: FiniteFloat = Field(0.0, ge=0, le=100.0)
    sigma: FiniteFloat = Field(1.0, ge=0)
    model: str | None = None
    """Model file (relative to the scenario file, then to the repository); default: the shipped
    PVTOL NN-RCCM-P model."""
    # model_validate({}) is PlannerOptions(); without pydantic's mypy plugin mypy reads the
    # positional Field defaults as required arguments of the constructor
    planner: PlannerOptions = Field(default_factory=lambda: PlannerOptions.model_validate({}))
    closed_loop: ClosedLoopOptions = Field(default_factory=lambda: ClosedLoopOptions.model_validate({}))
    expect: Literal["solvable", "infeasible", "unknown"] = "unknown"
    """What the scenario's author expects; benchmarks compare it with the outcome."""
    generator: GeneratorInfo | None = None

    def obstacle_union(self):
        return shapely.union_all([o.geometry() for o in self.obstacles]) if self.obstacles else Polygon()


class ScenarioError(ValueError):
    """A scenario that cannot be used; the message names the file, the field and the reason."""


def _location(loc) -> str:
    parts = []
    for item in loc:
        if isinstance(item, int):
            parts.append(f"[{item}]")
        elif item in ("circle", "box", "polygon") and parts and parts[-1].startswith("["):
            continue  # pydantic's discriminator tag
        else:
            parts.append(("." if parts else "") + str(item))
    return "".join(parts)


def parse_scenario(data: object, source: str) -> Scenario:
    """Validate plain data (from YAML) into a Scenario; errors name ``source`` and the field."""
    if not isinstance(data, dict):
        raise ScenarioError(f"{source}: expected a mapping at the top level, got {type(data).__name__}")
    try:
        return Scenario.model_validate(data)
    except ValidationError as error:
        first = error.errors()[0]
        field = _location(first["loc"]) or "(top level)"
        message = first["msg"].removeprefix("Value error, ")
        if first["type"] == "extra_forbidden":
            message = "unknown key"
        raise ScenarioError(f"{source}: field '{field}': {message}") from None


def check_geometry(scenario: Scenario, inflation: float, source: str) -> None:
    """Start and goal inside the workspace and clear of the obstacles inflated by ``inflation``
    (tube radius + vehicle radius); raises :class:`ScenarioError`."""
    workspace = scenario.workspace.geometry()
    inflated = scenario.obstacle_union().buffer(inflation, quad_segs=32) if scenario.obstacles else Polygon()
    for field, endpoint in (("start", scenario.start), ("goal", scenario.goal)):
        point = Point(endpoint.position)
        if not workspace.buffer(1e-9).contains(point):
            raise ScenarioError(
                f"{source}: field '{field}.position': {list(endpoint.position)} lies outside the workspace"
            )
        if not inflated.is_empty and inflated.contains(point):
            raise ScenarioError(
                f"{source}: field '{field}.position': {list(endpoint.position)} lies inside an obstacle inflated by "
                f"{inflation:.3g} (tube radius + vehicle radius)"
            )
        if (
            endpoint.state is not None
            and not math.isclose(endpoint.state[0], endpoint.position[0])
            or (endpoint.state is not None and not math.isclose(endpoint.state[1], endpoint.position[1]))
        ):
            raise ScenarioError(f"{source}: field '{field}.state': its position differs from '{field}.position'")

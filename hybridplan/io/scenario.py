"""Scenario: a frozen description of one planning task (the map, the task, the representation, the
objectives and the search's settings), and the checks a task must pass (start and goal free and connected,
a vehicle that fits). scenario_file.py reads one from a built-in name, a TOML file or a map and a task.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from hybridplan.errors import InputError
from hybridplan.io.frames import MapFrame
from hybridplan.model.clearance import point_clearance
from hybridplan.model.curves import Representation
from hybridplan.model.grid import Grid
from hybridplan.model.leaving import cannot_leave
from hybridplan.model.objectives import RADIUS_MARGIN, ObjectiveModel

ALGORITHMS = ("nsga2", "nsga3")
POTENTIAL_MODELS = ("paper", "inflation")
CROSSOVERS = ("sbx", "uniform")
MUTATIONS = ("pm", "uniform")
AUTO = "auto"  # control_points chosen by the planner
AUTO_LADDER_TOP = 96  # the most free control points "auto" may choose (the top of seeding/sizing.py AUTO_LADDER)


@dataclass(frozen=True)
class Operators:
    """The evolutionary search's settings ([nsga2] table); `algorithm` nsga3 is NSGA-III for 3+ objectives."""

    crossover: str = "sbx"
    mutation: str = "pm"
    mutation_rate: float | None = None  # per gene; None = 1 / number of genes
    # pymoo's duplicate elimination: on, the search runs on pymoo's own objects and takes about three times
    # as long, for fronts no better (benchmarks/README.md)
    eliminate_duplicates: bool = False
    algorithm: str = "nsga2"


@dataclass(frozen=True, eq=False)
class Scenario:
    name: str
    description: str
    source: str  # the file it came from, for messages
    grid: Grid
    start: tuple[float, float]
    goal: tuple[float, float]
    measures: tuple[str, ...]  # the safety measures, one objective each after length
    kind: str
    control_points: int | str  # free control points, or "auto" until the pipeline sizes it (seeding/sizing.py)
    monotone: bool
    pop_size: int
    generations: int
    operators: Operators = field(default_factory=Operators)
    penalty_mode: str = "penalty"
    penalty_weight: float = 100.0
    reference_point: tuple[float, ...] | None = None  # natural units, one per objective; None = derived (see below)
    reference_source: str = "the scenario file"  # where reference_point came from (front.json records it)
    unknown_is_free: bool = False
    max_curvature: float | None = None  # the turning bound in force, 1/cell (1 / turning_radius); None: no bound
    # [vehicle] min_turning_radius in cells (0: no bound); None: not set, and a run takes its pipeline's
    # default (pipeline.with_turning_bound: max(R, 0.5 cell), none in the paper's method)
    turning_radius: float | None = None
    turning_source: str = "the scenario"  # where the bound in force came from (front.json's scenario.vehicle)
    radius: float = 0.0  # [vehicle] radius, in cells: every feasible path keeps it from obstacles and the boundary
    resolution: float = 1.0  # world units per cell ([map] resolution); everything here is in cells
    shapes: Any = None  # shapely geometry of the [[obstacles]] (their union), rasterised into the grid
    representation_choice: dict | None = None  # how "auto" control points were chosen (seeding/sizing.py)
    map_frame: MapFrame | None = None  # metres of a map with a resolution (ROS maps; [map] resolution)
    octile_optimum: float | None = None  # a .scen task's optimal 8-connected length (its line's last field)
    # [task] start_yaw, goal_yaw in the cells' frame (radians from +x): the path leaves and arrives along them
    start_yaw: float | None = None
    goal_yaw: float | None = None

    @property
    def safety(self) -> str:
        """The first safety measure (the only one in the paper's bi-objective setting)."""
        return self.measures[0]

    @property
    def width(self) -> int:
        return self.grid.width

    @property
    def height(self) -> int:
        return self.grid.height

    def representation(self, monotone: bool | None = None) -> Representation:
        if self.control_points == AUTO:
            raise ValueError("control_points is 'auto': size the representation first (seeding/sizing.py)")
        return Representation(self.kind, self.control_points, self.start, self.goal,
                              float(self.width), float(self.height),
                              self.monotone if monotone is None else monotone,
                              end_headings=(self.start_yaw, self.goal_yaw))

    def objective_model(self, search: bool = False) -> ObjectiveModel:
        """The scenario's objectives; `search`: the model the search and refinement steer by, which keeps
        a little more than the vehicle's radius (objectives.RADIUS_MARGIN) and a curvature a little inside the
        bound at samples (objectives.CURVATURE_MARGIN), so that their feasible paths are feasible as written too."""
        margin = 0.0
        if search and self.radius > 0.0:  # no more than the start and the goal keep: every path passes there
            ends = min(point_clearance(self.grid.occupancy, self.grid.centre_distance, x, y, self.radius + 1.0)
                       for x, y in (self.start, self.goal))
            margin = max(0.0, min(RADIUS_MARGIN, ends - self.radius))
        return ObjectiveModel(self.grid, self.measures, self.penalty_mode, self.penalty_weight, self.max_curvature,
                              self.radius, margin, exact_curvature=not search)

    def hv_reference(self) -> tuple[float, ...]:
        """The fixed hypervolume reference point in natural units (length, then each safety measure).

        Built-in scenarios state theirs; a run derives one from the lattice front before its search starts
        (pipeline.with_reference), and this is that point. Only a scenario that no run has resolved falls
        back to a rule of the map alone: length 2 x the straight-line distance plus the map's half
        perimeter; potential 0.3 x that length; hindrance that length; visibility and clearance 0 (maximised).
        """
        if self.reference_point is not None:
            return self.reference_point
        straight = math.dist(self.start, self.goal)
        length_ref = 2.0 * straight + 0.5 * (self.width + self.height)
        safety_ref = {"potential": 0.3 * length_ref, "hindrance": length_ref, "visibility": 0.0, "clearance": 0.0}
        return (length_ref, *(safety_ref[m] for m in self.measures))


def check_task(grid: Grid, start: tuple[float, float], goal: tuple[float, float], where: str,
               units: str = "") -> None:
    """Start and goal inside the map, in free cells, distinct, and connected through free cells.
    Points are in cells; `units` says how the file's values were scaled to them, for the messages."""
    for key, point in (("task.start", start), ("task.goal", goal)):
        if not grid.inside(point):
            raise InputError(f"{where}: key '{key}' = {list(point)} cells is outside the map "
                             f"[0, {grid.width}] x [0, {grid.height}]{units}")
        if not grid.is_free_point(point):
            raise InputError(f"{where}: key '{key}' = {list(point)} cells lies in an obstacle cell "
                             f"{grid.cell_of_clamped(point)}{units}")
    if np.allclose(start, goal):
        raise InputError(f"{where}: key 'task.goal' = {list(goal)} equals the start; there is nothing to plan")
    if not grid.connected(start, goal):
        raise InputError(f"{where}: key 'task.goal' = {list(goal)} cannot be reached from the start "
                         "through free cells")


def check_radius(grid: Grid, start: tuple[float, float], goal: tuple[float, float], radius: float, where: str,
                 what: str, metres_per_cell: float | None = None) -> None:
    """A vehicle of `radius` cells must fit somewhere on the map, and at the start and the goal: each
    keeps at least the radius from every obstacle cell and the boundary (clearance.point_clearance, exact).
    `what` names the setting in the messages; with `metres_per_cell` they give metres too."""
    if radius <= 0.0:
        return

    def amount(cells: float) -> str:
        return f"{cells:.4g} cells" + (f" ({cells * metres_per_cell:.4g} m)" if metres_per_cell else "")

    # the widest clearance of any cell centre bounds what fits: the largest centre distance, less half a
    # cell's diagonal, is a point's clearance at the least; the boundary bounds it too
    widest = min(float(grid.centre_distance.max()) + 0.5 * math.sqrt(2.0), 0.5 * min(grid.width, grid.height))
    if widest < radius:
        raise InputError(f"{where}: {what} = {amount(radius)} leaves no free point on the map: no point is that far "
                         f"from every obstacle and from the boundary (the most any point keeps is under "
                         f"{amount(widest)})")
    for key, point in (("task.start", start), ("task.goal", goal)):
        clearance = float(point_clearance(grid.occupancy, grid.centre_distance, float(point[0]), float(point[1]),
                                          radius + 1.0))
        if clearance < radius:
            raise InputError(f"{where}: key '{key}' = {list(point)} cells keeps only {amount(clearance)} from the "
                             f"nearest obstacle or the map's edge, less than {what} = {amount(radius)}")


def check_headings(scenario: Scenario, where: str | None = None) -> None:
    """With a turning bound in force, a path must be able to leave the start along start_yaw and reach the
    goal along goal_yaw: a heading that is proven to allow none (model/leaving.py: every path turning no
    tighter than the bound meets an obstacle, the map's edge or the vehicle's radius of them first) is an
    InputError naming the key and the bound."""
    if not scenario.max_curvature:
        return
    turning = 1.0 / scenario.max_curvature
    metres = scenario.map_frame.resolution if scenario.map_frame is not None else None
    bound = f"{turning:.4g} cells" + (f" ({turning * metres:.4g} m)" if metres else "")
    ends = (("task.start_yaw", scenario.start, scenario.start_yaw, scenario.goal, "leaving the start", 0.0),
            ("task.goal_yaw", scenario.goal, scenario.goal_yaw, scenario.start, "arriving at the goal", math.pi))
    for key, point, yaw, other, doing, turned in ends:
        if yaw is not None and cannot_leave(scenario.grid.occupancy, point, yaw + turned, turning, scenario.radius,
                                            other):
            at = f"[{point[0]:.4g}, {point[1]:.4g}] (cells)"
            raise InputError(f"{where or scenario.source}: key '{key}': no path {doing} {at} along it can turn "
                             f"within the turning radius of {bound} ({scenario.turning_source}) before it meets an "
                             "obstacle or the map's edge; turn the heading or lower the bound "
                             "([vehicle] min_turning_radius, --turning-radius)")


def with_radius(scenario: Scenario, radius: float, what: str = "--radius") -> Scenario:
    """The scenario for a vehicle of `radius`: cells, or metres (world units) for a map with a resolution,
    as `[vehicle] radius` reads it; checked as the scenario file's is."""
    metres_per_cell = scenario.map_frame.resolution if scenario.map_frame is not None else None
    cells = float(radius) / metres_per_cell if metres_per_cell else float(radius)
    check_radius(scenario.grid, scenario.start, scenario.goal, cells, scenario.source, what, metres_per_cell)
    constants = scenario.grid.constants
    grid = scenario.grid  # the inflation model's inscribed radius is the vehicle's: its field changes with it
    if constants.potential_model == "inflation" and constants.inscribed_radius != cells:
        grid = Grid(grid.occupancy, replace(constants, inscribed_radius=cells))
    return replace(scenario, radius=cells, grid=grid)


def with_turning_radius(scenario: Scenario, radius: float, what: str = "--turning-radius") -> Scenario:
    """The scenario with a turning bound of `radius`: cells, or metres (world units) for a map with a
    resolution, as `[vehicle] min_turning_radius` reads it; 0 = no bound."""
    metres_per_cell = scenario.map_frame.resolution if scenario.map_frame is not None else 1.0
    cells = float(radius) / metres_per_cell
    return replace(scenario, turning_radius=cells, max_curvature=1.0 / cells if cells > 0.0 else None,
                   turning_source=what)

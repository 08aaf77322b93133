"""Reading a scenario: a built-in name, a TOML scenario file, or a map file with a task, into a Scenario.

Validation lives here: every unknown key, wrong type, out-of-range value, bad start or goal and
unreachable goal is an InputError naming the file, the key and what is allowed (CONTRACT section 3).
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Callable
from dataclasses import replace
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from hybridplan.errors import InputError
from hybridplan.io.budget import check_fits
from hybridplan.io.builtins import builtin_folder, builtin_names
from hybridplan.io.frames import MapFrame
from hybridplan.io.maps import load_map, load_scen, read_input_bytes, rows_to_occupancy
from hybridplan.io.scenario import (
    ALGORITHMS,
    AUTO,
    AUTO_LADDER_TOP,
    CROSSOVERS,
    MUTATIONS,
    POTENTIAL_MODELS,
    Operators,
    Scenario,
    check_radius,
    check_task,
)
from hybridplan.model.curves import KINDS
from hybridplan.model.grid import FieldConstants, Grid
from hybridplan.model.objectives import PENALTY_MODES, SAFETY_MEASURES

_REQUIRED = object()


class _Table:
    """Reads one TOML table, checking each key; `finish()` rejects keys nobody asked for."""

    def __init__(self, data: Any, where: str, table: str):
        self.where = where
        self.table = table
        if data is None:
            data = {}
        if not isinstance(data, dict):
            raise InputError(f"{where}: '{table}' must be a table ([{table}])")
        self.data = data
        self.seen: set[str] = set()

    def _name(self, key: str) -> str:
        return f"{self.table}.{key}" if self.table else key

    def fail(self, key: str, value: Any, allowed: str) -> InputError:
        return InputError(f"{self.where}: key '{self._name(key)}' = {value!r} is not allowed; allowed: {allowed}")

    def get(self, key: str, default: Any, allowed: str, check: Callable[[Any], bool]) -> Any:
        self.seen.add(key)
        if key not in self.data:
            if default is _REQUIRED:
                raise InputError(f"{self.where}: key '{self._name(key)}' is missing; expected {allowed}")
            return default
        value = self.data[key]
        if not check(value):
            raise self.fail(key, value, allowed)
        return value

    def finish(self) -> None:
        extra = sorted(set(self.data) - self.seen)
        if extra:
            known = ", ".join(sorted(self.seen))
            raise InputError(f"{self.where}: unknown key '{self._name(extra[0])}'; known keys here: {known}")


def _is_int(v: Any) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _is_num(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _is_point(v: Any) -> bool:
    return isinstance(v, list) and len(v) == 2 and all(_is_num(c) for c in v)


def _is_measures(v: Any) -> bool:
    """One safety measure, or a list of distinct ones."""
    if isinstance(v, str):
        return v in SAFETY_MEASURES
    return (isinstance(v, list) and 1 <= len(v) <= len(SAFETY_MEASURES)
            and all(isinstance(m, str) and m in SAFETY_MEASURES for m in v) and len(set(v)) == len(v))


def _int_at_least(lo: int) -> Callable[[Any], bool]:
    return lambda v: _is_int(v) and v >= lo


def _num_at_least(lo: float) -> Callable[[Any], bool]:
    return lambda v: _is_num(v) and v >= lo


def _one_of(options: tuple[str, ...]) -> Callable[[Any], bool]:
    return lambda v: isinstance(v, str) and v in options


def _is_str(v: Any) -> bool:
    return isinstance(v, str)


def _is_bool(v: Any) -> bool:
    return isinstance(v, bool)


def load_scenario(name_or_path: str | Path) -> Scenario:
    """A built-in scenario by name (`case_a` ... `case_e`) or a scenario TOML file by path."""
    text = str(name_or_path)
    if text in builtin_names():
        folder = builtin_folder("scenarios")
        with resources.as_file(folder / f"{text}.toml") as path:
            return _load_file(Path(path))
    path = Path(text)
    if path.suffix.lower() != ".toml" and not path.exists():
        raise InputError(f"{text}: no built-in scenario of that name (built-in: {', '.join(builtin_names())}) "
                         "and no such file")
    return _load_file(path)


MAP_SUFFIXES = (".map", ".yaml", ".yml", ".pgm", ".png", ".txt")


def map_task(map_path: str | Path, start=None, goal=None, frame: str = "cells", scen: str | Path | None = None,
             query: int | None = None) -> Scenario:
    """A scenario from a map file alone: the task from `start` and `goal` (in `frame`), or from line
    `query` of a Moving AI `scen` file; every other setting at the scenario file's default."""
    map_path = Path(map_path)
    task: dict[str, Any]
    if scen is not None:
        task = {"scen": str(Path(scen).resolve()), **({"query": query} if query is not None else {})}
    else:
        if start is None or goal is None:
            raise InputError(f"{map_path}: a map file as the task needs --start X,Y and --goal X,Y, or --scen FILE "
                             "[--query K]")
        task = {"start": list(start), "goal": list(goal), "frame": frame}
    return scenario_from_dict({"name": map_path.stem, "map": {"file": map_path.name}, "task": task}, str(map_path),
                              map_path.parent)


def _load_file(path: Path) -> Scenario:
    where = str(path)
    raw = read_input_bytes(path, "scenario file")
    try:
        data = tomllib.loads(raw.decode("utf-8"))
    except UnicodeDecodeError:
        raise InputError(f"{where}: not a text file (not UTF-8)") from None
    except tomllib.TOMLDecodeError as e:
        raise InputError(f"{where}: not valid TOML ({e})") from None
    if not data:
        raise InputError(f"{where}: the scenario is empty; it needs at least [map] and [task]")
    return scenario_from_dict(data, where, path.parent)


def scenario_from_dict(data: dict, where: str, base: Path) -> Scenario:
    """Validate a parsed scenario; `base` is the folder map files are relative to."""
    top = _Table(data, where, "")
    name = top.get("name", Path(where).stem, "a string", _is_str)
    description = top.get("description", "", "a string", _is_str)
    tables = {key: _Table(top.get(key, {}, f"a table [{key}]", lambda v: isinstance(v, dict)), where, key)
              for key in ("map", "task", "objectives", "representation", "nsga2", "vehicle")}
    obstacles = top.get("obstacles", None, "an array of tables [[obstacles]]", lambda v: isinstance(v, list))
    top.finish()

    m = tables["map"]
    unknown = m.get("unknown", "obstacle", "'obstacle' or 'free'", _one_of(("obstacle", "free")))
    file = m.get("file", None, "a path to a .map, .yaml, .pgm, .png or .txt file", _is_str)
    rows = m.get("rows", None, "a list of strings, top row first ('@' or '#' obstacle, '.' free)",
                 lambda v: isinstance(v, list) and all(isinstance(r, str) for r in v))
    resolution = m.get("resolution", None, "a number > 0 (world units per cell, for a map of [[obstacles]] alone)",
                       lambda v: _is_num(v) and v > 0)
    size = ("a number > 0 (world units)" if resolution is not None else "a whole number >= 1 (cells)") + \
        "; for a map of [[obstacles]] alone"
    size_ok = (lambda v: _is_num(v) and v > 0) if resolution is not None else _int_at_least(1)
    width = m.get("width", None, size, size_ok)
    height = m.get("height", None, size, size_ok)
    m.finish()
    given = [name for name, v in (("file", file), ("rows", rows), ("width/height", width or height)) if v]
    if len(given) != 1 or (width is None) != (height is None):
        raise InputError(f"{where}: [map] needs exactly one of 'file', 'rows', or 'width' with 'height'")
    if resolution is not None and width is None:
        raise InputError(f"{where}: key 'map.resolution' is for a map of [[obstacles]] alone ('width' and "
                         "'height' in world units); a map file or rows already fixes its cells")
    # With a resolution, the scenario's geometry is in world units: scale it to cells (CONTRACT section 1).
    to_cells = 1.0 / resolution if resolution is not None else 1.0
    if width is not None:
        width, height = math.ceil(width * to_cells - 1e-9), math.ceil(height * to_cells - 1e-9)
    map_frame = MapFrame(resolution, (0.0, 0.0, 0.0)) if resolution is not None else None
    if file is not None:
        map_data = load_map(base / file, unknown_is_free=(unknown == "free"))
        occupancy = map_data.occupancy
        if map_data.resolution is not None:
            map_frame = MapFrame(map_data.resolution, map_data.origin)
    elif rows is not None:
        occupancy = rows_to_occupancy(rows, f"{where}: key 'map.rows'")
    else:
        occupancy = np.zeros((height, width), dtype=bool)
    from hybridplan.io.shapes import parse_obstacles, rasterise

    shapes = parse_obstacles(obstacles, where)
    if shapes is not None and to_cells != 1.0:
        import shapely.affinity

        shapes = shapely.affinity.scale(shapes, to_cells, to_cells, origin=(0.0, 0.0))
    if shapes is not None:
        occupancy = occupancy | rasterise(shapes, occupancy.shape[1], occupancy.shape[0])

    o = tables["objectives"]
    safety = o.get("safety", "potential", f"{' | '.join(SAFETY_MEASURES)}, or a list of distinct ones "
                   "(e.g. [\"potential\", \"visibility\"])", _is_measures)
    measures = (safety,) if isinstance(safety, str) else tuple(safety)
    # nav2's inflation layer, in metres on a map with a resolution (nav2's defaults), else in cells
    metric = map_frame is not None
    potential_model = o.get("potential_model", "paper", " | ".join(POTENTIAL_MODELS), _one_of(POTENTIAL_MODELS))
    inflation_radius = float(o.get("inflation_radius", 0.55 if metric else 3.0,
                                   "a number > 0 (metres for a map with a resolution, else cells)",
                                   lambda v: _is_num(v) and v > 0))
    cost_scaling = float(o.get("cost_scaling_factor", 10.0 if metric else 1.0,
                               "a number >= 0 (per metre for a map with a resolution, else per cell)",
                               _num_at_least(0.0)))
    metres_per_cell = map_frame.resolution if metric else 1.0
    constants = FieldConstants(
        obstacle_potential=float(o.get("obstacle_potential", 1.0, "a number >= 0", _num_at_least(0.0))),
        neighbour_potential=float(o.get("neighbour_potential", 0.15, "a number >= 0", _num_at_least(0.0))),
        rays=o.get("rays", 16, "a whole number >= 1", _int_at_least(1)),
        visibility_box=o.get("visibility_box", 5, "a whole number >= 1", _int_at_least(1)),
        neighbourhood=o.get("neighbourhood", 1, "a whole number >= 0", _int_at_least(0)),
        potential_model=potential_model, inflation_radius=inflation_radius / metres_per_cell,
        cost_scaling_factor=cost_scaling * metres_per_cell,
    )
    penalty_mode = o.get("penalty_mode", "penalty", " | ".join(PENALTY_MODES), _one_of(PENALTY_MODES))
    penalty_weight = float(o.get("penalty_weight", 100.0, "a number >= 0", _num_at_least(0.0)))
    n_obj = 1 + len(measures)
    reference = o.get("reference_point", None, f"[length, {', '.join(measures)}], {n_obj} numbers",
                      lambda v: isinstance(v, list) and len(v) == n_obj and all(_is_num(c) for c in v))
    o.finish()

    r = tables["representation"]
    kind = r.get("kind", "bspline", " | ".join(KINDS), _one_of(KINDS))
    control_points = r.get("control_points", AUTO, "a whole number >= 1, or \"auto\" (sized to the map)",
                           lambda v: v == AUTO or _int_at_least(1)(v))
    monotone = r.get("monotone", False, "true or false", _is_bool)
    r.finish()

    n = tables["nsga2"]
    pop_size = n.get("pop_size", 100, "a whole number >= 4", _int_at_least(4))
    generations = n.get("generations", 500, "a whole number >= 1", _int_at_least(1))
    operators = Operators(
        crossover=n.get("crossover", "sbx", " | ".join(CROSSOVERS), _one_of(CROSSOVERS)),
        mutation=n.get("mutation", "pm", " | ".join(MUTATIONS), _one_of(MUTATIONS)),
        mutation_rate=n.get("mutation_rate", None, "a number in (0, 1]",
                            lambda v: _is_num(v) and 0.0 < v <= 1.0),
        eliminate_duplicates=n.get("eliminate_duplicates", False, "true or false", _is_bool),
        algorithm=n.get("algorithm", "nsga2", " | ".join(ALGORITHMS), _one_of(ALGORITHMS)),
    )
    n.finish()

    v = tables["vehicle"]
    turning = v.get("min_turning_radius", None, "a number >= 0 (the tightest turn a path may make: cells, or "
                    "metres on a map with a resolution; 0 = no bound; default max(radius, 0.5 cell))",
                    _num_at_least(0.0))
    max_curvature = v.get("max_curvature", None, "a number > 0 (1 / min_turning_radius, in the same units: 1/cell, "
                          "or 1/metre on a map with a resolution)",
                          lambda x: _is_num(x) and x > 0)
    if turning is not None and max_curvature is not None:
        raise InputError(f"{where}: keys 'vehicle.min_turning_radius' and 'vehicle.max_curvature' are one setting "
                         "(max_curvature = 1 / min_turning_radius); keep one")
    radius = v.get("radius", 0.0, "a number >= 0 (the vehicle's radius: cells, or metres for a map with a "
                   "resolution)", _num_at_least(0.0))
    v.finish()

    t = tables["task"]
    scen = t.get("scen", None, "a path to a Moving AI .scen file (relative to this file)", _is_str)
    query = t.get("query", None, "a whole number >= 0: the query's line after the version line (0 = the first)",
                  _int_at_least(0))
    octile_optimum = None
    if scen is not None:
        start, goal, octile_optimum = _scen_task(base / scen, 0 if query is None else query, file, t, where)
    else:
        if query is not None:
            raise InputError(f"{where}: key 'task.query' needs 'task.scen' (the .scen file it indexes)")
        start = t.get("start", _REQUIRED, "[x, y], a world point in cell units", _is_point)
        goal = t.get("goal", _REQUIRED, "[x, y], a world point in cell units", _is_point)
    frame = t.get("frame", "cells", "'cells' or 'map' (metres in the map frame, for maps with a resolution)",
                  _one_of(("cells", "map")))
    yaws = {key: t.get(key, None, "a number (radians from +x; in the map frame on a map with a resolution)", _is_num)
            for key in ("start_yaw", "goal_yaw")}
    t.finish()
    given_yaws = [key for key, value in yaws.items() if value is not None]
    if given_yaws and (kind != "bspline" or monotone):
        raise InputError(f"{where}: key 'task.{given_yaws[0]}' needs representation.kind = \"bspline\" and monotone = "
                         "false (the clamped B-spline's end tangents point at its neighbour control points)")
    if len(given_yaws) == 2 and control_points != AUTO and control_points < 2:
        raise InputError(f"{where}: keys 'task.start_yaw' and 'task.goal_yaw' need representation.control_points "
                         ">= 2 (one free point beside each end)")
    if frame == "map" and scen is not None:
        raise InputError(f"{where}: key 'task.frame' = \"map\" does not apply to a .scen task (its lines are cells)")
    if frame == "map" and map_frame is None:
        raise InputError(f"{where}: key 'task.frame' = \"map\" needs a map with a resolution (a ROS map_server "
                         ".yaml, or [map] resolution); this map has none, so give start and goal in cells")

    # Before any field of the map is computed (the population is checked when a run starts: --pop-size).
    check_fits(where, occupancy.size, 2 + (AUTO_LADDER_TOP if control_points == AUTO else control_points))
    # a ROS map's or a shape map's radius is in metres (world units), like its task in the map frame
    radius_cells = float(radius) / map_frame.resolution if map_frame is not None else float(radius)
    # the turning bound too (CONTRACT section 6): metres on a map with a resolution, cells otherwise
    world_per_cell = map_frame.resolution if map_frame is not None else 1.0
    if max_curvature is not None:
        turning = 1.0 / float(max_curvature)
    turning_cells = None if turning is None else float(turning) / world_per_cell
    grid = Grid(occupancy, replace(constants, inscribed_radius=radius_cells))
    if frame == "map":
        start_pt, goal_pt = (tuple(float(v) for v in map_frame.to_cells(p)) for p in (start, goal))
        for key, metres, cells in (("task.start", start, start_pt), ("task.goal", goal, goal_pt)):
            if not grid.inside(cells):
                raise InputError(f"{where}: key '{key}' = {list(metres)} m in the map frame is cell point "
                                 f"[{cells[0]:.4g}, {cells[1]:.4g}], outside the map [0, {grid.width}] x "
                                 f"[0, {grid.height}] (resolution {map_frame.resolution:g} m, origin "
                                 f"{list(map_frame.origin)})")
        units = f" (from metres in the map frame: resolution {map_frame.resolution:g} m)"
    else:
        start_pt = (float(start[0]) * to_cells, float(start[1]) * to_cells)
        goal_pt = (float(goal[0]) * to_cells, float(goal[1]) * to_cells)
        units = f" ({to_cells:g} cells per world unit)" if to_cells != 1.0 else ""
    check_task(grid, start_pt, goal_pt, where, units)
    check_radius(grid, start_pt, goal_pt, radius_cells, where, "key 'vehicle.radius'",
                 map_frame.resolution if map_frame is not None else None)
    return Scenario(
        name=name, description=description, source=where, grid=grid, start=start_pt, goal=goal_pt,
        measures=measures, kind=kind, control_points=control_points, monotone=monotone,
        pop_size=pop_size, generations=generations, operators=operators,
        penalty_mode=penalty_mode, penalty_weight=penalty_weight,
        reference_point=None if reference is None else tuple(float(v) for v in reference),
        unknown_is_free=(unknown == "free"),
        max_curvature=1.0 / turning_cells if turning_cells else None, turning_radius=turning_cells,
        resolution=1.0 / to_cells, map_frame=map_frame, octile_optimum=octile_optimum,
        shapes=shapes, radius=radius_cells,
        # the map frame's yaw is its origin's rotation from the cells' frame (frames.MapFrame)
        **{key: None if value is None else math.remainder(float(value) - (map_frame.origin[2] if map_frame else 0.0),
                                                          2.0 * math.pi)
           for key, value in yaws.items()},
    )


def _scen_task(path: Path, query: int, map_file: str | None, task: _Table, where: str):
    """(start, goal, optimal length) from line `query` of a Moving AI .scen file, in cells (CONTRACT
    section 1); the map the line names must be the scenario's [map] file."""
    for key in ("start", "goal"):
        if task.get(key, None, "", lambda v: True) is not None:
            raise InputError(f"{where}: key 'task.{key}' and 'task.scen' both give the task; keep one")
    queries = load_scen(path)
    if query >= len(queries):
        raise InputError(f"{where}: key 'task.query' = {query} is out of range: {path} has {len(queries)} "
                         f"queries (0 to {len(queries) - 1})")
    q = queries[query]
    if map_file is None or Path(q.map_name).name != Path(map_file).name:
        raise InputError(f"{where}: {path} query {query} is for map '{q.map_name}', but [map] file is "
                         f"{map_file!r}")
    return list(q.start), list(q.goal), q.optimal_length

"""Front: the final non-dominated solutions of a run, and its files: front.json and front.csv here, and
through the reports (which take the front as read back from front.json) front.png, front.html and
report.pdf (`write_front_files`, `Front.write`). This module sits above the reports for that reason.

front.json follows CONTRACT section 5 and adds `reference_point` and `history` (per generation), so
that a report can be rebuilt from the folder alone.
"""

from __future__ import annotations

import csv
import io
import json
import sys
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from hybridplan._version import __version__
from hybridplan.errors import InputError
from hybridplan.io.atomic import write_text_atomic
from hybridplan.io.frames import MapFrame
from hybridplan.io.maps import occupancy_to_rows
from hybridplan.search.records import GenerationRecord

if TYPE_CHECKING:  # reading a front back (`hybridplan pick`) loads neither the curves nor numba's kernels
    from hybridplan.io.scenario import Scenario


@dataclass(frozen=True)
class Solution:
    objectives: tuple[float, ...]  # natural values: (length, then each safety measure)
    feasible: bool
    crossings: int
    overshoot: float
    source: str  # nsga2 | random | seed:<planner> | refined
    control_points: np.ndarray  # (n + 2, 2), start and goal included, in decoded order
    path: np.ndarray  # (M, 2), within 0.001 cell of the curve (Representation.polyline)
    homotopy: str | None = None
    refined_from: tuple[float, ...] | None = None  # objectives of the member this was refined from
    max_curvature: float | None = None  # 1/cell, of the spline itself
    certified: bool | None = None  # with [[obstacles]]: the path as a LineString meets no shape
    shape_clearance: float | None = None  # with [[obstacles]]: exact distance to the nearest shape
    clearance: float | None = None  # exact distance of the written path to the nearest obstacle cell or the edge


@dataclass(frozen=True)
class Front:
    scenario: dict[str, Any]  # name, width, height, rows, start, goal, safety (a name, or a list of names)
    objectives: dict[str, str]  # name -> "min" | "max"
    solutions: tuple[Solution, ...]
    run: dict[str, Any]
    reference_point: tuple[float, ...]
    history: tuple[GenerationRecord, ...] = field(default=())

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(self.objectives)

    @property
    def senses(self) -> tuple[str, ...]:
        return tuple(self.objectives.values())

    @property
    def paths(self) -> tuple[np.ndarray, ...]:
        """Every solution's path (M, 2), in cells, in front order."""
        return tuple(s.path for s in self.solutions)

    def write(self, folder: str | Path, report: bool = True) -> Path:
        """Write this front's files into `folder` (front.json, front.csv, front.png, front.html, report.pdf)."""
        return write_front_files(self, folder, report)

    @property
    def values(self) -> np.ndarray:
        """(K, M) natural objective values of the solutions, M = len(names)."""
        return np.array([s.objectives for s in self.solutions], dtype=np.float64).reshape(-1, len(self.objectives))


def scenario_summary(scenario: Scenario) -> dict[str, Any]:
    return {
        "name": scenario.name,
        "width": scenario.width,
        "height": scenario.height,
        "rows": occupancy_to_rows(scenario.grid.occupancy),
        "start": list(scenario.start),
        "goal": list(scenario.goal),
        # the contract's single name; a list when several safety measures are objectives
        "safety": scenario.safety if len(scenario.measures) == 1 else list(scenario.measures),
        "representation": {"kind": scenario.kind, "control_points": scenario.control_points,
                           "monotone": scenario.monotone,
                           **({"auto": scenario.representation_choice} if scenario.representation_choice else {})},
        "constants": asdict(scenario.grid.constants),
        "max_curvature": scenario.max_curvature,  # the turning bound in force, 1/cell (null: none)
        # the vehicle's radius and turning bound in cells (and metres, for a map with a resolution): every
        # feasible path keeps the radius and turns no tighter than the bound (0 / null: no bound)
        "vehicle": {"radius": scenario.radius, "min_turning_radius": scenario.turning_radius,
                    "max_curvature": scenario.max_curvature, "turning_source": scenario.turning_source,
                    **({"radius_m": scenario.radius * scenario.map_frame.resolution,
                        "min_turning_radius_m": None if scenario.turning_radius is None
                        else scenario.turning_radius * scenario.map_frame.resolution,
                        "max_curvature_m": None if scenario.max_curvature is None
                        else scenario.max_curvature / scenario.map_frame.resolution}
                       if scenario.map_frame is not None else {})},
        "resolution": scenario.resolution,  # world units per cell: every point here is in cells
        **({"map_frame": scenario.map_frame.as_dict()} if scenario.map_frame is not None else {}),
        **({"octile_optimum": scenario.octile_optimum} if scenario.octile_optimum is not None else {}),
        # the task's headings in the cells' frame (radians from +x), where given: the curve leaves and arrives
        # along them
        **{key: value for key, value in (("start_yaw", scenario.start_yaw), ("goal_yaw", scenario.goal_yaw))
           if value is not None},
        # the hypervolume reference (also the top-level reference_point) and where it came from
        "hv_reference": {"point": list(scenario.hv_reference()), "source": scenario.reference_source},
        "description": scenario.description,
    }


# A path is within 0.0009 cell of its curve (curves.PATH_TOLERANCE); 4 decimals keep it within 0.001.
PATH_DIGITS = 4


def _finite(value: float | None) -> float | None:
    """`value` as a float, or None where it is missing or infinite (JSON has no infinity)."""
    return None if value is None or not np.isfinite(value) else float(value)


def front_to_dict(front: Front) -> dict[str, Any]:
    """front.json as a dict, without each solution's "path" (front_json writes it).

    Control points are written in full (the shortest decimal that reads back as the same float), so
    the curves they rebuild are the very curves that were scored."""
    names = front.names
    return {
        "hybridplan_version": __version__,
        "scenario": front.scenario,
        "objectives": front.objectives,
        "reference_point": dict(zip(names, front.reference_point)),
        "solutions": [
            {
                "objectives": dict(zip(names, (float(v) for v in s.objectives))),
                "feasible": bool(s.feasible),
                "crossings": int(s.crossings),
                "overshoot": float(s.overshoot),
                "source": s.source,
                "homotopy": s.homotopy,
                "refined_from": None if s.refined_from is None else dict(zip(names, s.refined_from)),
                "max_curvature": _finite(s.max_curvature),  # 1/cell, exact (null: a cusp)
                **({"max_curvature_m": None if _finite(s.max_curvature) is None
                    else s.max_curvature / front.scenario["map_frame"]["resolution"]}
                   if "map_frame" in front.scenario else {}),
                "certified": s.certified,
                "shape_clearance": s.shape_clearance,
                "clearance": s.clearance,
                **({"clearance_m": None if s.clearance is None
                    else s.clearance * front.scenario["map_frame"]["resolution"]}
                   if "map_frame" in front.scenario else {}),
                "control_points": np.asarray(s.control_points, dtype=np.float64).tolist(),
            }
            for s in front.solutions
        ],
        "run": front.run,
        "history": [
            {"generation": r.generation, "evaluations": r.evaluations, "feasible": r.feasible,
             "hypervolume": r.hypervolume}
            for r in front.history
        ],
    }


def front_to_csv(front: Front) -> str:
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    names = front.names
    frame = front.scenario.get("map_frame")
    frame = MapFrame.from_dict(frame) if frame else None
    # For maps with a resolution, each path's start and goal in map-frame metres too.
    metres = ["start_x_m", "start_y_m", "goal_x_m", "goal_y_m"] if frame is not None else []
    writer.writerow(["index", *names, "feasible", "crossings", "overshoot", "source", "homotopy", *metres])
    for k, s in enumerate(front.solutions):
        ends = [f"{v:.6f}" for v in frame.to_map(s.path[[0, -1]]).ravel()] if frame is not None else []
        writer.writerow([k, *(f"{v:.6f}" for v in s.objectives), int(s.feasible), s.crossings,
                         f"{s.overshoot:.6f}", s.source, s.homotopy or "", *ends])
    return out.getvalue()


def _paths_json(path: np.ndarray, frame: MapFrame | None) -> str:
    """The "path" member, and "path_map" (the same points in map-frame metres, to 1e-6 m) for maps with
    a resolution."""
    from hybridplan.io.jsonpoints import points_json  # (numba: when a front is written, not read)

    text = f'"path": {points_json(path, PATH_DIGITS)}'
    if frame is not None:
        text += f', "path_map": {points_json(frame.to_map(path), 6)}'
    return text


def front_json(front: Front, paths: bool = True) -> str:
    """front.json text: the C JSON encoder (indent= would use the slow Python one on ~10^5 points) and
    `points_json` for the paths, with a line per top-level key and per solution so the file is still
    readable. With `paths=False` (an ablation's stored runs) no solution has a "path": its control
    points rebuild it (`read_front`)."""
    data = front_to_dict(front)
    parts = []
    for key, value in data.items():
        if key == "solutions":
            frame = front.scenario.get("map_frame")
            frame = MapFrame.from_dict(frame) if frame else None
            inner = ",\n  ".join((f'{json.dumps(sol)[:-1]}, {_paths_json(s.path, frame)}}}' if paths
                                   else json.dumps(sol)) for sol, s in zip(value, front.solutions))
            parts.append(f' "solutions": [\n  {inner}\n ]')
        else:
            parts.append(f" {json.dumps(key)}: {json.dumps(value)}")
    return "{\n" + ",\n".join(parts) + "\n}\n"


def write_front(front: Front, folder: str | Path) -> None:
    """Write front.json and front.csv into `folder`, each atomically."""
    folder = Path(folder)
    write_text_atomic(folder / "front.json", front_json(front))
    write_text_atomic(folder / "front.csv", front_to_csv(front))


def write_front_files(front: Front, folder: str | Path, report: bool = True, quiet: bool = True) -> Path:
    """front.json, front.csv, front.png, front.html and (with `report`) report.pdf in `folder`: what `hybridplan
    pipeline` writes. front.html and the report are built from front.json as written (`as_written`).
    Unless `quiet`, says on stderr when the report starts."""
    # The figures' modules load matplotlib: imported here, when files are written, not with the front.
    from hybridplan.report.explorer import write_front_html
    from hybridplan.report.figures import write_front_png

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    write_front(front, folder)
    written = as_written(front)
    if report and not quiet:
        print("writing the PDF report", file=sys.stderr)
    report_done = _start_report(written, folder) if report else lambda: None
    try:
        write_front_png(front, folder / "front.png")
        write_front_html(written, folder)
    finally:
        report_done()
    return folder


def _start_report(written: Front, folder: Path) -> Callable[[], None]:
    """Start writing folder/report.pdf from `written` and return what waits until it is written: by a process
    forked beside this one while this one draws front.png and front.html (the two take about the same time,
    0.6-1.2 s each, matplotlib's drawing, which holds the GIL, and neither reads the other's files), or, where no
    process may be forked beside it (model/threads.can_fork_beside: not on Linux, HYBRIDPLAN_THREADS=1 as a
    batch job running a process a core would set), here and now."""
    from hybridplan.model.threads import can_fork_beside, start_beside

    if not can_fork_beside():
        _write_report(written, folder)
        return lambda: None
    child = start_beside(_write_report, (written, folder), "hybridplan-report")

    def wait() -> None:
        child.join()
        if child.exitcode != 0:  # its traceback is on stderr; the file is not there, never half-written
            raise RuntimeError(f"{folder / 'report.pdf'}: the process writing it ended with exit code {child.exitcode}")

    return wait


def _write_report(written: Front, folder: Path) -> None:
    # pyplot and the PDF backend are imported here: in the child, not before it starts
    from hybridplan.report.pipeline_report import write_pipeline_report

    write_pipeline_report(written, folder)


def rebuilt_path(scenario: dict[str, Any], control_points: np.ndarray) -> np.ndarray:
    """The path of a curve from its control points (N, 2): what a front written without paths draws."""
    from hybridplan.model.curves import representation_of

    rep = representation_of(scenario, control_points)
    return rep.polyline(rep.genes_of(control_points[1:-1]))


def read_front(path: str | Path) -> Front:
    """Read a front.json back (for reports); a missing or malformed file is an InputError."""
    path = Path(path)
    try:
        return _front_from_json(json.loads(path.read_text()))
    except FileNotFoundError:
        raise InputError(f"{path}: no front.json here") from None
    except (OSError, ValueError, KeyError, TypeError) as e:
        raise InputError(f"{path}: not a readable front.json ({type(e).__name__}: {e})") from None


def as_written(front: Front) -> Front:
    """What `read_front` gives for `front`'s front.json, without writing or parsing it: its JSON without the
    paths, and each path rounded as written (points_json writes the decimal of round(p, PATH_DIGITS), which
    reads back as exactly that double). A 256 x 256 map's front.json is 6 MB: parsing it took 0.3-0.5 s."""
    return _front_from_json(json.loads(front_json(front, paths=False)),
                            [np.round(s.path, PATH_DIGITS) for s in front.solutions])


def _front_from_json(data: dict, paths: list[np.ndarray] | None = None) -> Front:
    """A Front from front.json's data; `paths`, if given, instead of its solutions' own."""
    names = tuple(data["objectives"])

    def path_of(k: int, s: dict) -> np.ndarray:
        if paths is not None:
            return paths[k]
        if "path" in s:
            return np.array(s["path"], dtype=np.float64)
        return rebuilt_path(data["scenario"], np.array(s["control_points"], dtype=np.float64))

    solutions = tuple(
        Solution(
            objectives=tuple(float(s["objectives"][n]) for n in names),
            feasible=bool(s["feasible"]), crossings=int(s["crossings"]), overshoot=float(s["overshoot"]),
            source=str(s["source"]), control_points=np.array(s["control_points"], dtype=np.float64),
            path=path_of(k, s), homotopy=s.get("homotopy"),
            refined_from=None if s.get("refined_from") is None
            else tuple(float(s["refined_from"][n]) for n in names),
            max_curvature=s.get("max_curvature"), certified=s.get("certified"),
            shape_clearance=s.get("shape_clearance"), clearance=s.get("clearance"),
        )
        for k, s in enumerate(data["solutions"])
    )
    history = tuple(GenerationRecord(int(r["generation"]), int(r["evaluations"]), int(r["feasible"]),
                                     float(r["hypervolume"])) for r in data.get("history", []))
    ref = data.get("reference_point", {})
    return Front(data["scenario"], dict(data["objectives"]), solutions, dict(data["run"]),
                 tuple(float(ref[n]) if ref else float("nan") for n in names),
                 history)

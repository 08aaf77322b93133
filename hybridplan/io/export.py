"""`hybridplan export`: a run's paths in map-frame metres, as ROS nav_msgs/Path YAML files or one CSV (a map
without a resolution: in its cells, origin at its lower-left corner).

Poses are placed along each curve every `spacing` metres of arc length (start and goal included), at
points of the curve itself, rebuilt from the control points in front.json; each pose's yaw is the
curve's tangent there, from the spline's derivative, turned into the map frame. No ROS install is
needed: the YAML is written here, in the layout of a nav_msgs/Path message.
"""

from __future__ import annotations

import csv
import io
import shutil
import tempfile
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from hybridplan.errors import InputError
from hybridplan.io.atomic import write_text_atomic
from hybridplan.io.frames import MapFrame
from hybridplan.model.curves import representation_of

if TYPE_CHECKING:  # a front is read (front.py, above this layer) and handed in; annotations only
    from hybridplan.front import Front

FORMATS = ("nav_path", "csv")


CELL_FRAME = MapFrame(1.0, (0.0, 0.0, 0.0))


def export_frame(scenario: dict) -> MapFrame:
    """The frame poses are written in: the map's, or for a map without a resolution (the paper's cases)
    its own cells, origin 0, so that one cell is one unit of the file."""
    return MapFrame.from_dict(scenario["map_frame"]) if "map_frame" in scenario else CELL_FRAME


def cells_note(front: Front) -> str | None:
    """The line that says a map without a resolution was exported in cells (None where it has one)."""
    if "map_frame" in front.scenario:
        return None
    return (f"{front.scenario.get('name', 'the map')} has no resolution: poses written in cells "
            "(1 cell = 1 unit, origin at the map's lower-left corner)")


def poses(front: Front, spacing_m: float | None) -> list[tuple[np.ndarray, np.ndarray]]:
    """Per solution, (points (M, 2) in map-frame metres, yaw (M,) in the map frame)."""
    scen = front.scenario
    frame = export_frame(scen)
    step = (spacing_m or frame.resolution) / frame.resolution  # in cells
    out = []
    for sol in front.solutions:
        ctrl = np.asarray(sol.control_points, dtype=np.float64)
        rep = representation_of(scen, ctrl)
        # Arc length against the parameter, on a sample much finer than the spacing; then the parameters
        # of points `step` apart along it.
        length = float(np.linalg.norm(np.diff(sol.path, axis=0), axis=1).sum())
        u_fine = np.linspace(0.0, 1.0, max(2001, int(length / min(step, 1.0) * 20)))
        fine = rep.evaluate(ctrl, u_fine)
        arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(fine, axis=0), axis=1))])
        targets = np.append(np.arange(0.0, arc[-1], step), arc[-1])
        u = np.interp(targets, arc, u_fine)
        points = rep.evaluate(ctrl, u)
        points[0], points[-1] = ctrl[0], ctrl[-1]
        yaw = rep.headings(ctrl, u)
        for end, given in ((0, scen.get("start_yaw")), (-1, scen.get("goal_yaw"))):
            if given is not None:  # the task's own heading there (the curve's tangent, but for rounding)
                yaw[end] = given
        out.append((frame.to_map(points), frame.yaw_to_map(yaw)))
    return out


def pose_fields(points: np.ndarray, yaw: np.ndarray) -> list[tuple[str, str, str, str, str]]:
    """Each pose's numbers as written: x, y and yaw to 1e-6, the quaternion's z and w to 1e-9. The YAML,
    the CSV and front.html's downloads (which build the same files in the browser) are made of these."""
    # The sines and cosines for all poses at once, and Python floats to format: numpy's scalar calls made
    # this a third of front.html's time.
    yaw = np.asarray(yaw, dtype=np.float64)
    rows = zip(points[:, 0].tolist(), points[:, 1].tolist(), yaw.tolist(), np.sin(yaw / 2).tolist(),
               np.cos(yaw / 2).tolist())
    return [(f"{x:.6f}", f"{y:.6f}", f"{a:.6f}", f"{qz:.9f}", f"{qw:.9f}") for x, y, a, qz, qw in rows]


def nav_path_yaml(fields: list[tuple[str, str, str, str, str]]) -> str:
    """A nav_msgs/Path message as YAML: header, then poses (geometry_msgs/PoseStamped), each heading
    along the path as a unit quaternion about z."""
    stamp = "{sec: 0, nanosec: 0}"
    lines = ["header:", f"  stamp: {stamp}", "  frame_id: map", "poses:"]
    for x, y, _, qz, qw in fields:
        lines += [f"  - header: {{stamp: {stamp}, frame_id: map}}",
                  "    pose:",
                  f"      position: {{x: {x}, y: {y}, z: 0.0}}",
                  f"      orientation: {{x: 0.0, y: 0.0, z: {qz}, w: {qw}}}"]
    return "\n".join(lines) + "\n"


def poses_csv(sampled: list[tuple[int, list[tuple[str, str, str, str, str]]]]) -> str:
    """The CSV of (solution index, pose fields) per solution: solution, x, y, yaw rows."""
    text = io.StringIO()
    writer = csv.writer(text, lineterminator="\n")
    writer.writerow(["solution", "x", "y", "yaw"])
    for k, fields in sampled:
        writer.writerows([k, x, y, a] for x, y, a, _, _ in fields)
    return text.getvalue()


def check_export(folder: Path, fmt: str, spacing_m: float | None = None) -> None:
    """A run folder checked for an export in `fmt`: a bad format, spacing or folder is an InputError."""
    if fmt not in FORMATS:
        raise InputError(f"--format {fmt}: unknown (allowed: {', '.join(FORMATS)})")
    if spacing_m is not None and not spacing_m > 0:
        raise InputError(f"--spacing {spacing_m}: must be a number of metres > 0")
    if not (folder / "front.json").is_file():
        raise InputError(f"{folder}: not a run folder (no front.json: a pipeline's output folder or an "
                         "ablation's runs/<arm>/<k>)")


def export_solution(folder: Path, front: Front, k: int, fmt: str, spacing_m: float | None = None) -> Path:
    """Solution `k` of a run folder's `front` alone, as `export_run` writes it: `DIR/pick.yaml` (nav_path,
    the same text as `DIR/nav_path/<k>.yaml`) or `DIR/pick.csv` (its rows of paths_map.csv)."""
    check_export(folder, fmt, spacing_m)
    ((points, yaw),) = poses(replace(front, solutions=(front.solutions[k],)), spacing_m)
    target = folder / ("pick.csv" if fmt == "csv" else "pick.yaml")
    fields = pose_fields(points, yaw)
    write_text_atomic(target, poses_csv([(k, fields)]) if fmt == "csv" else nav_path_yaml(fields))
    return target


def export_run(folder: Path, front: Front, fmt: str, spacing_m: float | None = None) -> Path:
    """Write the paths of a run folder's `front` in metres (`fmt` nav_path or csv); returns what was
    written."""
    check_export(folder, fmt, spacing_m)
    sampled = poses(front, spacing_m)
    if fmt == "csv":
        rows = poses_csv([(k, pose_fields(points, yaw)) for k, (points, yaw) in enumerate(sampled)])
        write_text_atomic(folder / "paths_map.csv", rows)
        return folder / "paths_map.csv"
    # All files of one export, or none: written into a new folder, which then replaces the old one.
    staging = Path(tempfile.mkdtemp(prefix=".nav_path-", dir=folder))
    for k, (points, yaw) in enumerate(sampled):
        (staging / f"{k}.yaml").write_text(nav_path_yaml(pose_fields(points, yaw)))
    target = folder / "nav_path"
    if target.exists():
        old = folder / f".nav_path-old-{staging.name}"
        target.rename(old)
        staging.rename(target)
        shutil.rmtree(old)
    else:
        staging.rename(target)
    return target

"""Independent checks the tests share: plain fine sampling, no project code; and the TurtleBot3 task file."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np


def cells_touched_by_sampling(path: np.ndarray, step: float = 0.002) -> set[tuple[int, int]]:
    """Cells holding points sampled every `step` along the polyline: an independent, plain check."""
    cells: set[tuple[int, int]] = set()
    for a, b in zip(path[:-1], path[1:]):
        n = max(int(np.ceil(np.linalg.norm(b - a) / step)), 1)
        t = (np.arange(n) + 0.5) / n
        pts = a + t[:, None] * (b - a)
        cells.update(map(tuple, np.floor(pts).astype(int).tolist()))
    return cells


def independent_crossings(path: np.ndarray, occ: np.ndarray) -> int:
    """Obstacle cells that points sampled finely along `path` fall in (off-map cells ignored)."""
    h, w = occ.shape
    return sum(1 for i, j in cells_touched_by_sampling(path) if 0 <= i < w and 0 <= j < h and occ[j, i])


def scipy_curve(kind: str, monotone: bool, ctrl: np.ndarray, samples: int = 20001) -> np.ndarray:
    """(samples, 2) points of the curve that control points `ctrl (N, 2)` (start, free, goal, as
    front.json writes them) define, built with scipy from CONTRACT section 3 alone: a clamped uniform
    cubic B-spline; a natural cubic spline through the waypoints in their order; or, for a monotone
    PP-spline, y as a natural cubic spline in x."""
    from scipy.interpolate import BSpline, CubicSpline

    ctrl = np.asarray(ctrl, dtype=np.float64)
    n = len(ctrl)
    u = np.linspace(0.0, 1.0, samples)
    if kind == "bspline":
        degree = min(3, n - 1)
        knots = np.concatenate([np.zeros(degree), np.linspace(0.0, 1.0, n - degree + 1), np.ones(degree)])
        return BSpline(knots, ctrl, degree)(u)
    if monotone:
        direction = 1.0 if ctrl[-1, 0] >= ctrl[0, 0] else -1.0
        x = ctrl[0, 0] + u * (ctrl[-1, 0] - ctrl[0, 0])
        return np.column_stack([x, CubicSpline(direction * ctrl[:, 0], ctrl[:, 1], bc_type="natural")(direction * x)])
    return CubicSpline(np.arange(n, dtype=np.float64), ctrl, bc_type="natural")(u * (n - 1))


def scipy_signed_curvature(ctrl: np.ndarray, samples: int = 200_001) -> np.ndarray:
    """The signed curvature of the clamped uniform cubic B-spline with control points `ctrl (N, 2)` at `samples`
    parameters spaced evenly over [0, 1], from scipy's BSpline derivatives (CONTRACT section 3 alone, not the
    planner's span polynomials)."""
    from scipy.interpolate import BSpline

    n = len(ctrl)
    knots = np.concatenate([np.zeros(3), np.linspace(0.0, 1.0, n - 2), np.ones(3)])
    spline = BSpline(knots, np.asarray(ctrl, dtype=np.float64), 3)
    u = np.linspace(0.0, 1.0, samples)
    d1, d2 = spline.derivative(1)(u), spline.derivative(2)(u)
    speed2 = (d1 ** 2).sum(axis=1)
    return (d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0]) / np.maximum(speed2, 1e-300) ** 1.5


def distance_to_polyline(points: np.ndarray, polyline: np.ndarray) -> np.ndarray:
    """(M,) the distance from each of `points (M, 2)` to the polyline (K, 2): to its nearest segment, by
    shapely's tree of the segments."""
    import shapely

    segments = shapely.linestrings(np.stack([polyline[:-1], polyline[1:]], axis=1))
    (which, _), distance = shapely.STRtree(segments).query_nearest(shapely.points(points), return_distance=True,
                                                                     all_matches=False)
    out = np.empty(len(points))
    out[which] = distance
    return out


def turtlebot3_scenario(folder: Path, test_data: Path) -> Path:
    """folder/tb.toml: the TurtleBot3 ROS map of tests/data, a task in its map frame, its robot's radius and
    nav2's inflation model."""
    scenario = folder / "tb.toml"
    scenario.write_text(f"""name = "turtlebot3"
[map]
file = {json.dumps(str(test_data / "ros" / "turtlebot3" / "map.yaml"))}
[task]
frame = "map"
start = [-2.0, 0.55]
goal = [2.0, -0.55]
[objectives]
potential_model = "inflation"
inflation_radius = 0.55
[vehicle]
radius = 0.105
[nsga2]
pop_size = 40
generations = 40
""")
    return scenario


def movingai_scenario(test_data: Path, name: str, control_points: int, safety: str = "potential"):
    """A scenario of the Moving AI map `name` from tests/data on benchmarks/limit.py's task (the longest of
    its .scen file's first ten connected queries), `safety` (the paper's potential by default), a
    non-monotone B-spline of `control_points`, and the pipeline's default turning bound."""
    from hybridplan.io.maps import load_map, load_scen
    from hybridplan.io.scenario_file import scenario_from_dict
    from hybridplan.model.grid import Grid
    from hybridplan.pipeline import with_turning_bound

    folder = test_data / "movingai"
    grid = Grid(load_map(folder / f"{name}.map").occupancy)
    queries = [q for q in load_scen(next(folder.glob(f"{name}-*.scen")))[:10] if grid.connected(q.start, q.goal)]
    q = max(queries, key=lambda q: q.optimal_length)
    data = {"map": {"file": f"{name}.map"}, "task": {"start": list(q.start), "goal": list(q.goal)},
            "objectives": {"safety": safety},
            "representation": {"kind": "bspline", "control_points": control_points, "monotone": False}}
    return with_turning_bound(scenario_from_dict(data, "test", folder), True)

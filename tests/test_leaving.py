"""A start or goal heading that the turning bound cannot meet (model/leaving.py): refused only when proven,
at the exact threshold where it is known, never when a drivable way out exists."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hybridplan.cli import main
from hybridplan.model.clearance import point_clearance
from hybridplan.model.grid import Grid
from hybridplan.model.leaving import cannot_leave

FAR = (-100.0, -100.0)  # an "other end" that no horn holds


def wall_map() -> np.ndarray:
    occ = np.zeros((10, 10), dtype=bool)
    occ[:, 3] = True  # a wall across the whole map at x in [3, 4]
    return occ


@pytest.mark.parametrize("radius", [0.0, 0.2])
def test_facing_a_wall_the_threshold_is_the_room_to_turn(radius):
    """Facing a wall d ahead, a path turns a quarter circle of radius r within r of ahead and needs a
    quarter turn before it meets the wall: it leaves iff r <= d - R (at equality it touches the wall's
    grown face, which keeps R). The witness for r <= d - R: the quarter circle itself keeps R from the wall."""
    occ, start = wall_map(), (2.5, 5.0)
    room = 0.5 - radius
    for turning in (0.5 * room, room - 0.01, room):
        assert not cannot_leave(occ, start, 0.0, turning, radius, FAR)
        phi = np.linspace(0.0, 0.5 * math.pi, 200)
        arc_x = start[0] + turning * np.sin(phi)
        assert (3.0 - arc_x).min() >= radius - 1e-12
    for turning in (room + 0.01, 2.0 * room, 5.0):
        assert cannot_leave(occ, start, 0.0, turning, radius, FAR)
    # facing away from the wall, or along it, nothing blocks; the map's edge 2.5 behind blocks a radius of 5
    assert not cannot_leave(occ, start, math.pi, 2.0, radius, FAR)
    assert cannot_leave(occ, start, math.pi, 5.0, radius, FAR)
    assert not cannot_leave(occ, start, 0.5 * math.pi, 2.0, radius, FAR)
    # a path may end inside the horn: the goal 0.2 ahead, before the wall
    assert not cannot_leave(occ, start, 0.0, 5.0, radius, (2.7, 5.0))


def test_cells_meeting_at_a_corner_let_a_point_pass_and_neighbours_do_not():
    occ = np.zeros((10, 10), dtype=bool)
    occ[4, 3] = occ[5, 4] = True  # two cells touching at the point (4, 5)
    assert not cannot_leave(occ, (3.5, 5.5), -0.25 * math.pi, 3.0, 0.0, FAR)
    corridor = np.zeros((10, 10), dtype=bool)
    corridor[4, :] = corridor[6, :] = True  # a one-cell corridor at y in [5, 6] between two walls of cells
    assert cannot_leave(corridor, (5.0, 5.5), 0.5 * math.pi, 1.0, 0.0, FAR)  # across it: 0.5 to turn in
    assert not cannot_leave(corridor, (5.0, 5.5), 0.0, 1.0, 0.0, FAR)  # along it


def clear_arc(grid: Grid, start, yaw: float, curvature: float, turning: float, radius: float) -> bool:
    """An arc of constant `curvature` (at most 1 / turning) from the pose, a quarter turn of the bound long
    (pi turning / 2: it ends at or past the horn's far side, x = turning ahead), that keeps radius + 1e-3
    from every obstacle and the edge, checked every 0.005 cell or closer: a drivable way out."""
    s = np.linspace(0.0, 0.5 * math.pi * turning, int(math.ceil(0.5 * math.pi * turning / 0.005)) + 1)
    if abs(curvature) < 1e-12:
        x, y = s, np.zeros_like(s)
    else:
        x, y = np.sin(curvature * s) / curvature, (1.0 - np.cos(curvature * s)) / curvature
    c, n = math.cos(yaw), math.sin(yaw)
    px, py = start[0] + c * x - n * y, start[1] + n * x + c * y
    return all(point_clearance(grid.occupancy, grid.centre_distance, float(a), float(b), radius + 1.0)
               >= radius + 1e-3 for a, b in zip(px, py))


def test_no_pose_with_a_drivable_way_out_is_refused():
    """On random maps, every pose refused has no arc of curvature within the bound that gets out of its
    horn: the proof is never contradicted. And some poses are refused, so this is not vacuous."""
    rng = np.random.default_rng(3)
    refused = 0
    for _ in range(30):
        occ = rng.random((12, 12)) < 0.3
        grid = Grid(occ)
        for _pose in range(8):
            radius = float(rng.choice([0.0, 0.2]))
            start = tuple(rng.uniform(1.0, 11.0, 2))
            if point_clearance(occ, grid.centre_distance, start[0], start[1], radius + 1.0) < radius + 1e-3:
                continue
            yaw, turning = float(rng.uniform(-math.pi, math.pi)), float(rng.choice([0.5, 1.0, 2.0]))
            if cannot_leave(occ, start, yaw, turning, radius, FAR):
                refused += 1
                for curvature in np.linspace(-1.0 / turning, 1.0 / turning, 21):
                    assert not clear_arc(grid, start, yaw, curvature, turning, radius)
    assert refused >= 10


def test_a_heading_the_bound_cannot_meet_is_exit_2(tmp_path, capsys):
    rows = ["." * 10] * 10
    rows = [row[:3] + "@" + row[4:] for row in rows]  # the wall at x in [3, 4]
    text = (f'name = "wall"\n[map]\nrows = {rows}\n[task]\nstart = [2.5, 5.0]\ngoal = [0.5, 9.5]\n'
            'start_yaw = 0.0\n[vehicle]\nmin_turning_radius = 2.0\n[nsga2]\npop_size = 8\ngenerations = 2\n')
    scenario = tmp_path / "wall.toml"
    scenario.write_text(text)
    assert main(["pipeline", str(scenario), "--out", str(tmp_path / "out"), "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "wall.toml" in err[0] and "task.start_yaw" in err[0] and "Traceback" not in err[0]
    assert not (tmp_path / "out" / "front.json").exists()
    # the goal's heading is the same check on the path driven back: arriving heading -x, it came from the wall
    scenario.write_text(text.replace("start = [2.5, 5.0]\ngoal = [0.5, 9.5]\nstart_yaw = 0.0",
                                     f"start = [0.5, 9.5]\ngoal = [2.5, 5.0]\ngoal_yaw = {math.pi}"))
    assert main(["pipeline", str(scenario), "--out", str(tmp_path / "out"), "--quiet"]) == 2
    assert "task.goal_yaw" in capsys.readouterr().err
    # --turning-radius 0.4 leaves room: the check passes and the run is not refused for it
    assert main(["pipeline", str(scenario), "--out", str(tmp_path / "out"), "--quiet", "--turning-radius",
                 "0.4"]) != 2


def test_a_planner_update_that_moves_the_start_in_front_of_a_wall_is_refused():
    from hybridplan import Planner
    from hybridplan.errors import InputError
    from hybridplan.io.scenario_file import scenario_from_dict

    rows = ["..." + "@" + "......"] * 10
    data = {"name": "wall", "map": {"rows": rows}, "task": {"start": [0.5, 0.5], "goal": [2.5, 9.5], "start_yaw": 0.0}}
    planner = Planner(scenario_from_dict(data, "wall.toml", None), seed=1, quiet=True)
    # the default bound, half a cell, does not fit between a start 0.3 before the wall and the wall
    with pytest.raises(InputError, match="update: key 'task.start_yaw'.*the default"):
        planner.update(start=(2.7, 5.0))
    assert planner.scenario.start == (0.5, 0.5)
    planner.update(start=(2.4, 5.0))  # 0.6 before it: room for a half-cell turn
    assert planner.scenario.start == (2.4, 5.0)

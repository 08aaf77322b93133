"""Map-frame metres in and out (CONTRACT sections 1, 3-5): a ROS map task in metres, path_map, and the
nav_msgs/Path and CSV exports, with the frame worked by hand and bad input refused."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from hybridplan.cli import main
from hybridplan.front import front_json, read_front
from hybridplan.io.frames import MapFrame

TURTLEBOT = Path(__file__).resolve().parent / "data" / "ros" / "turtlebot3" / "map.yaml"
START_M, GOAL_M = [-1.0, -0.5], [1.5, 1.2]  # metres in the map frame (origin [-10, -10, 0], 0.05 m a cell)


@pytest.fixture(scope="module")
def turtlebot_run(tmp_path_factory):
    folder = tmp_path_factory.mktemp("tb")
    scenario = folder / "tb.toml"
    scenario.write_text(f'[map]\nfile = "{TURTLEBOT}"\n[task]\nframe = "map"\nstart = {START_M}\ngoal = {GOAL_M}\n'
                        '[representation]\ncontrol_points = 6\n[nsga2]\npop_size = 40\ngenerations = 30\n')
    out = folder / "out"
    assert main(["pipeline", str(scenario), "--seed-with", "rrt", "--out", str(out), "--quiet", "--no-report"]) == 0
    return out, json.loads((out / "front.json").read_text())


def test_a_task_in_metres_plans_and_every_path_map_is_the_path_in_metres(turtlebot_run):
    _, data = turtlebot_run
    scen = data["scenario"]
    assert scen["map_frame"] == {"resolution": 0.05, "origin": [-10.0, -10.0, 0.0]}
    # (-1, -0.5) m is (-1 + 10) / 0.05 = 180, (-0.5 + 10) / 0.05 = 190 cells; (1.5, 1.2) m is (230, 224)
    assert scen["start"] == pytest.approx([180.0, 190.0]) and scen["goal"] == pytest.approx([230.0, 224.0])
    assert data["solutions"] and all(s["feasible"] for s in data["solutions"])
    for s in data["solutions"]:
        path, path_map = np.array(s["path"]), np.array(s["path_map"])
        np.testing.assert_allclose(path_map, np.array([-10.0, -10.0]) + 0.05 * path, atol=1e-6, rtol=0)
        np.testing.assert_allclose(path_map[[0, -1]], [START_M, GOAL_M], atol=1e-6, rtol=0)
    rows = list(csv.DictReader((turtlebot_run[0] / "front.csv").open()))
    assert len(rows) == len(data["solutions"])
    for row in rows:  # the shortest (row 0), the safest (the last) and all between: endpoints in metres
        ends = [float(row[k]) for k in ("start_x_m", "start_y_m", "goal_x_m", "goal_y_m")]
        np.testing.assert_allclose(ends, [*START_M, *GOAL_M], atol=1e-6)


def test_nav_path_export_has_a_message_per_solution_heading_along_the_path(turtlebot_run):
    out, data = turtlebot_run
    assert main(["export", str(out), "--format", "nav_path"]) == 0
    files = sorted((out / "nav_path").glob("*.yaml"), key=lambda p: int(p.stem))
    assert [p.stem for p in files] == [str(k) for k in range(len(data["solutions"]))]
    for path_file, sol in zip(files, data["solutions"]):
        msg = yaml.safe_load(path_file.read_text())
        assert msg["header"]["frame_id"] == "map"
        xy = np.array([[p["pose"]["position"]["x"], p["pose"]["position"]["y"]] for p in msg["poses"]])
        q = np.array([[p["pose"]["orientation"][k] for k in "xyzw"] for p in msg["poses"]])
        assert all(p["header"]["frame_id"] == "map" and p["pose"]["position"]["z"] == 0.0 for p in msg["poses"])
        np.testing.assert_allclose(xy[[0, -1]], [START_M, GOAL_M], atol=1e-6)
        np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-8)
        assert np.all(q[:, :2] == 0.0)  # a rotation about z alone
        # poses about one resolution apart, each heading towards the next (the tangent of a smooth curve
        # and the chord to a point 0.05 m on agree closely)
        steps = np.diff(xy, axis=0)
        assert np.linalg.norm(steps, axis=1).max() <= 0.05 * 1.001  # arc length, found on a fine sample
        yaw = 2.0 * np.arctan2(q[:, 2], q[:, 3])
        heading = np.column_stack([np.cos(yaw[:-1]), np.sin(yaw[:-1])])
        long = np.linalg.norm(steps, axis=1) > 0.01
        cosine = (heading * steps).sum(axis=1)[long] / np.linalg.norm(steps, axis=1)[long]
        assert cosine.min() > 0.9
        # and the poses lie on the written path (within its 0.001-cell tolerance, 0.05 mm here)
        from helpers import distance_to_polyline

        assert distance_to_polyline(xy, np.array(sol["path_map"])).max() <= 0.001 * 0.05 + 1e-6


def test_csv_export_lists_every_pose_and_takes_a_spacing(turtlebot_run):
    out, data = turtlebot_run
    assert main(["export", str(out), "--format", "csv", "--spacing", "0.2"]) == 0
    rows = list(csv.DictReader((out / "paths_map.csv").open()))
    assert {int(r["solution"]) for r in rows} == set(range(len(data["solutions"])))
    first = [r for r in rows if r["solution"] == "0"]
    xy = np.array([[float(r["x"]), float(r["y"])] for r in first])
    np.testing.assert_allclose(xy[[0, -1]], [START_M, GOAL_M], atol=1e-6)
    assert np.linalg.norm(np.diff(xy, axis=0), axis=1).max() <= 0.2 * 1.001


def test_a_stored_run_without_paths_exports_from_its_control_points(turtlebot_run, tmp_path):
    out, _ = turtlebot_run
    front = read_front(out / "front.json")
    (tmp_path / "front.json").write_text(front_json(front, paths=False))  # as an ablation stores a run
    assert main(["export", str(tmp_path), "--format", "nav_path"]) == 0
    assert len(list((tmp_path / "nav_path").glob("*.yaml"))) == len(front.solutions)


def test_the_frame_by_hand_with_a_rotated_origin():
    frame = MapFrame(0.5, (1.0, 2.0, math.pi / 2))
    # cell point (2, 0): 1 m along the map's x axis, which points along the world's y: (1, 2 + 1)
    np.testing.assert_allclose(frame.to_map([2.0, 0.0]), [1.0, 3.0], atol=1e-12)
    np.testing.assert_allclose(frame.to_map([0.0, 4.0]), [-1.0, 2.0], atol=1e-12)
    pts = np.random.default_rng(0).random((10, 2)) * 50
    np.testing.assert_allclose(frame.to_cells(frame.to_map(pts)), pts, atol=1e-9)


def _error(argv, capsys) -> str:
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "Traceback" not in err[0]
    return err[0]


def test_bad_map_frame_input_is_refused_with_one_line(tmp_path, capsys):
    rows = tmp_path / "rows.toml"
    rows.write_text('[map]\nrows = ["....", "...."]\n[task]\nframe = "map"\nstart = [0.5, 0.5]\ngoal = [3.5, 1.5]\n')
    line = _error(["pipeline", str(rows), "--out", str(tmp_path / "o"), "--quiet"], capsys)
    assert "task.frame" in line and "resolution" in line
    outside = tmp_path / "outside.toml"
    outside.write_text(f'[map]\nfile = "{TURTLEBOT}"\n[task]\nframe = "map"\nstart = [-1.0, -0.5]\n'
                       'goal = [20.0, 1.2]\n')
    line = _error(["pipeline", str(outside), "--out", str(tmp_path / "o"), "--quiet"], capsys)
    assert "task.goal" in line and "[20.0, 1.2] m" in line and "cell point [600, 224]" in line
    line = _error(["export", str(tmp_path), "--format", "csv"], capsys)
    assert "not a run folder" in line
    assert main(["pipeline", "case_a", "--generations", "2", "--pop-size", "8", "--out", str(tmp_path / "a"),
                 "--quiet", "--no-report"]) == 0
    # A map without a resolution is exported in its own cells (origin 0), and the command says so.
    assert main(["export", str(tmp_path / "a"), "--format", "csv"]) == 0
    assert "no resolution: poses written in cells" in capsys.readouterr().err
    rows = (tmp_path / "a" / "paths_map.csv").read_text().splitlines()
    start = json.loads((tmp_path / "a" / "front.json").read_text())["scenario"]["start"]
    assert [float(v) for v in rows[1].split(",")[1:3]] == pytest.approx(start, abs=1e-6)
    assert _error(["export", str(tmp_path / "a"), "--format", "kml"], capsys)


MOVINGAI = TURTLEBOT.parents[2] / "movingai"


def test_a_scen_task_is_the_converted_line_and_records_its_optimum(tmp_path, capsys):
    from pypdf import PdfReader

    scenario = tmp_path / "room.toml"
    # Line 1 of the .scen (query 1): "2 room-32-32-4.map 32 32 1 29 5 25 8.00000000": (sx, sy) = (1, 29) is
    # cell (1, 32 - 1 - 29) = (1, 2), centre (1.5, 2.5); (5, 25) is cell (5, 6), centre (5.5, 6.5).
    scenario.write_text(f'[map]\nfile = "{MOVINGAI / "room-32-32-4.map"}"\n[task]\n'
                        f'scen = "{MOVINGAI / "room-32-32-4-even-10.scen"}"\nquery = 1\n'
                        '[representation]\ncontrol_points = 4\n[nsga2]\npop_size = 20\ngenerations = 10\n')
    out = tmp_path / "out"
    assert main(["pipeline", str(scenario), "--seed-with", "rrt", "--out", str(out), "--quiet"]) == 0
    data = json.loads((out / "front.json").read_text())
    assert data["scenario"]["start"] == [1.5, 2.5] and data["scenario"]["goal"] == [5.5, 6.5]
    assert data["scenario"]["octile_optimum"] == 8.0
    shortest = min(s["objectives"]["length"] for s in data["solutions"] if s["feasible"])
    first_page = PdfReader(out / "report.pdf").pages[0].extract_text()
    assert "optimum" in first_page and "8.000" in first_page and f"{shortest:.3f}" in first_page
    # a line out of range, and a .scen of another map
    scenario.write_text(scenario.read_text().replace("query = 1", "query = 5000"))
    line = _error(["pipeline", str(scenario), "--out", str(out), "--quiet"], capsys)
    assert "task.query" in line and "5000" in line and "out of range" in line
    other = tmp_path / "other.toml"
    other.write_text(f'[map]\nfile = "{MOVINGAI / "maze-32-32-2.map"}"\n[task]\n'
                     f'scen = "{MOVINGAI / "room-32-32-4-even-10.scen"}"\n')
    line = _error(["pipeline", str(other), "--out", str(out), "--quiet"], capsys)
    assert "room-32-32-4.map" in line and "maze-32-32-2.map" in line
    other.write_text(scenario.read_text().replace("query = 5000", 'query = 1\nframe = "map"'))
    assert "task.frame" in _error(["pipeline", str(other), "--out", str(out), "--quiet"], capsys)


def test_a_map_file_is_a_task_with_its_start_and_goal_on_the_command_line(tmp_path, capsys):
    out = tmp_path / "tb"
    assert main(["pipeline", str(TURTLEBOT), "--start=-1,-0.5", "--goal", "1.5,1.2", "--frame", "map",
                 "--pop-size", "20", "--generations", "10", "--seed-with", "rrt", "--out", str(out), "--quiet",
                 "--no-report"]) == 0
    data = json.loads((out / "front.json").read_text())
    assert data["scenario"]["start"] == pytest.approx([180.0, 190.0]) and data["scenario"]["name"] == "map"
    assert data["scenario"]["representation"]["control_points"] != "auto"  # the defaults: "auto", sized
    out = tmp_path / "room"
    assert main(["pipeline", str(MOVINGAI / "room-32-32-4.map"), "--scen", str(MOVINGAI / "room-32-32-4-even-10.scen"),
                 "--query", "1", "--pop-size", "20", "--generations", "10", "--out", str(out), "--quiet",
                 "--no-report"]) == 0
    data = json.loads((out / "front.json").read_text())
    assert (data["scenario"]["start"], data["scenario"]["goal"]) == ([1.5, 2.5], [5.5, 6.5])
    assert "needs --start" in _error(["pipeline", str(TURTLEBOT), "--out", str(out), "--quiet"], capsys)
    assert "--start" in _error(["pipeline", "case_a", "--start", "1,1", "--out", str(out), "--quiet"], capsys)
    assert "X,Y" in _error(["pipeline", str(TURTLEBOT), "--start", "1;1", "--goal", "2,2"], capsys)


def test_the_report_shows_a_ros_map_cropped_to_its_free_area_in_metres(turtlebot_run):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from hybridplan.report.figures import CROP_MARGIN, draw_map, map_data

    out, _ = turtlebot_run
    data = map_data(read_front(out / "front.json"))
    x0, x1, y0, y1 = data.view
    jj, ii = np.nonzero(~data.occupancy)
    # every free cell shown, with the margin, and no more: the 384-cell image is mostly unknown space
    assert (x0, x1, y0, y1) == (ii.min() - CROP_MARGIN, ii.max() + 1 + CROP_MARGIN,
                                jj.min() - CROP_MARGIN, jj.max() + 1 + CROP_MARGIN)
    assert x1 - x0 < 0.6 * data.occupancy.shape[1] and y1 - y0 < 0.6 * data.occupancy.shape[0]
    fig, ax = plt.subplots()
    draw_map(ax, data)
    assert ax.get_xlim() == (x0, x1) and "m, map frame" in ax.get_xlabel()
    # tick labels in metres: cell 180 is -10 + 0.05 x 180 = -1 m
    assert ax.xaxis.get_major_formatter()(180.0, 0) == "-1"
    plt.close(fig)
    assert main(["report", str(out)]) == 0


def test_a_rotated_origin_turns_the_task_about_the_origin(tmp_path):
    from PIL import Image

    from hybridplan.io.scenario_file import scenario_from_dict

    Image.fromarray(np.full((10, 20), 254, dtype=np.uint8)).save(tmp_path / "m.pgm")  # 20 x 10 cells, free
    (tmp_path / "m.yaml").write_text("image: m.pgm\nresolution: 0.1\norigin: [5.0, 1.0, 1.5707963267948966]\n")
    data = {"map": {"file": "m.yaml"}, "task": {"frame": "map", "start": [5.0, 1.05], "goal": [4.05, 2.5]}}
    scen = scenario_from_dict(data, "rotated", tmp_path)
    # The map's x axis points along the world's y: (5, 1.05) m is 0.05 m along it from the origin, cell
    # point (0.5, 0); (4.05, 2.5) is 1.5 m along x and 0.95 m along y (the world's -x): (15, 9.5).
    np.testing.assert_allclose(scen.start, (0.5, 0.0), atol=1e-9)
    np.testing.assert_allclose(scen.goal, (15.0, 9.5), atol=1e-9)

"""Map readers, on files made by others (tests/data) and on small files made here."""

from __future__ import annotations

import numpy as np
import pytest

from hybridplan.errors import InputError
from hybridplan.io.maps import (
    load_map,
    load_scen,
    occupancy_to_rows,
    ros_occupancy_values,
    rows_to_occupancy,
)


def test_rows_put_the_top_row_last_in_the_array():
    occ = rows_to_occupancy(["@..", "..#"], "t")
    assert occ.shape == (2, 3)
    assert occ[1, 0] and occ[0, 2]  # text row 0 is j = H - 1
    assert occ.sum() == 2
    assert occupancy_to_rows(occ) == ["@..", "..@"]


@pytest.mark.parametrize("image", ["testmap.png", "testmap.pgm"])
def test_nav2_testmap_loads_to_map_server_occupancy(test_data, tmp_path, image):
    folder = test_data / "ros" / "nav2_testmap"
    expected = np.loadtxt(folder / "expected_occupancy_lower_left_first.csv", delimiter=",", dtype=int)
    yaml = (folder / "testmap.yaml").read_text().replace("testmap.png", str(folder / image))
    (tmp_path / "m.yaml").write_text(yaml)
    data = load_map(tmp_path / "m.yaml")
    # The CSV is row-major from the LOWER-left pixel: row r of the CSV is j = r.
    assert data.occupancy.shape == expected.shape == (10, 10)
    assert np.array_equal(data.occupancy, expected == 100)
    assert data.resolution == pytest.approx(0.1)
    assert data.origin == (2.0, 3.0, 1.0)


def test_nav2_values_include_unknown_in_trinary_mode(test_data):
    from PIL import Image

    pixels = np.asarray(Image.open(test_data / "ros" / "nav2_testmap" / "testmap.pgm"))
    values = ros_occupancy_values(pixels, "trinary", False, 0.65, 0.196)
    expected = np.loadtxt(test_data / "ros" / "nav2_testmap" / "expected_occupancy_lower_left_first.csv",
                          delimiter=",", dtype=int)
    assert np.array_equal(np.flipud(values), expected)
    # A mid-grey pixel is unknown, and unknown cells are obstacles unless the scenario says otherwise.
    grey = np.full((1, 2), 205, dtype=np.uint8)
    assert ros_occupancy_values(grey, "trinary", False, 0.65, 0.196).tolist() == [[-1, -1]]


def test_unknown_cells_follow_the_unknown_option(tmp_path):
    from PIL import Image

    Image.fromarray(np.array([[0, 205, 254]], dtype=np.uint8)).save(tmp_path / "m.pgm")
    (tmp_path / "m.yaml").write_text("image: m.pgm\nresolution: 0.05\norigin: [0, 0, 0]\nnegate: 0\n"
                                     "occupied_thresh: 0.65\nfree_thresh: 0.196\n")
    assert load_map(tmp_path / "m.yaml").occupancy.tolist() == [[True, True, False]]
    assert load_map(tmp_path / "m.yaml", unknown_is_free=True).occupancy.tolist() == [[True, False, False]]


def test_turtlebot3_slam_map_loads_at_full_size(test_data):
    data = load_map(test_data / "ros" / "turtlebot3" / "map.yaml")
    assert data.occupancy.shape == (384, 384)
    assert 0 < data.occupancy.mean() < 1
    assert data.origin == (-10.0, -10.0, 0.0)


MOVINGAI = ["den312d", "maze-32-32-2", "random-32-32-20", "random-64-64-20", "room-32-32-4", "room-64-64-8"]


@pytest.mark.parametrize("name", MOVINGAI)
def test_movingai_maps_load_at_header_size_and_queries_are_free(test_data, name):
    folder = test_data / "movingai"
    header = dict(line.split() for line in (folder / f"{name}.map").read_text().splitlines()[1:3])
    data = load_map(folder / f"{name}.map")
    assert data.occupancy.shape == (int(header["height"]), int(header["width"]))
    scen = next(folder.glob(f"{name}-*.scen"))
    queries = load_scen(scen)
    assert queries
    for q in queries:
        for i, j in (q.start_cell, q.goal_cell):
            assert not data.occupancy[j, i]
        # No path between cell centres is shorter than the straight line.
        assert q.optimal_length >= np.hypot(q.goal[0] - q.start[0], q.goal[1] - q.start[1]) - 1e-6


def test_scen_coordinates_flip_to_rows_from_the_bottom(test_data):
    q = load_scen(test_data / "movingai" / "maze-32-32-2-even-10.scen")[0]
    # First query: "16 17 8 19": (sx, sy) = (16, 17) is cell (16, 32 - 1 - 17).
    assert q.start_cell == (16, 14)
    assert q.start == (16.5, 14.5)
    assert q.goal_cell == (8, 12)


@pytest.mark.parametrize("text, fragment", [
    ("type octile\nheight 3\nwidth 2\nmap\n..\n..\n", "height 3 but the file has 2 rows"),
    ("type octile\nheight 2\nwidth 3\nmap\n..\n..\n", "width 3 but row 1 has 2"),
    ("type octile\nheight 1\nwidth 2\nmap\n.x\n", "unknown character 'x'"),
    ("height 1\nmap\n..\n", "no 'width' line"),
    ("nothing here", "no 'map' line"),
])
def test_bad_movingai_files_name_the_problem(tmp_path, text, fragment):
    path = tmp_path / "bad.map"
    path.write_text(text)
    with pytest.raises(InputError, match="bad.map") as err:
        load_map(path)
    assert fragment in str(err.value)


@pytest.mark.parametrize("rows, fragment", [
    ([], "no rows"), (["..", "..."], "row 2 has 3 cells"), (["..", ".?"], "unknown character '?'"), ([""], "empty"),
])
def test_bad_ascii_rows(rows, fragment):
    with pytest.raises(InputError) as err:
        rows_to_occupancy(rows, "where")
    assert fragment in str(err.value)


def test_bad_images_and_yaml(tmp_path):
    (tmp_path / "junk.png").write_bytes(b"\x89PNG\r\n\x1a\n" + bytes(range(50)))
    with pytest.raises(InputError, match="junk.png"):
        load_map(tmp_path / "junk.png")
    (tmp_path / "m.yaml").write_text("image: missing.pgm\nresolution: 0.05\n")
    with pytest.raises(InputError, match="missing.pgm"):
        load_map(tmp_path / "m.yaml")
    from PIL import Image

    Image.fromarray(np.zeros((2, 2), dtype=np.uint8)).save(tmp_path / "ok.pgm")
    (tmp_path / "t.yaml").write_text("image: ok.pgm\nresolution: 0.05\noccupied_thresh: 1.5\n")
    with pytest.raises(InputError, match="occupied_thresh"):
        load_map(tmp_path / "t.yaml")
    with pytest.raises(InputError, match="not found"):
        load_map(tmp_path / "nothing.map")
    with pytest.raises(InputError, match="unknown map type"):
        load_map(tmp_path / "x.bmp")


def test_bare_image_dark_is_obstacle(tmp_path):
    from PIL import Image

    Image.fromarray(np.array([[0, 255], [255, 255]], dtype=np.uint8)).save(tmp_path / "m.png")
    occ = load_map(tmp_path / "m.png").occupancy
    assert occ.tolist() == [[False, False], [True, False]]  # the dark pixel is top-left: j = 1


def _nav2_fixture(tmp_path, pixels: np.ndarray, name: str) -> np.ndarray:
    """`pixels` written as an image file (PGM for grey, PNG with alpha for grey + alpha) and read back
    the way load_ros_map reads its image."""
    from PIL import Image

    from hybridplan.io.maps import _read_image

    path = tmp_path / name
    Image.fromarray(pixels, mode="L" if pixels.ndim == 2 else "LA").save(path)
    return _read_image(path)


def test_ros_modes_match_nav2_map_io_on_fixtures(tmp_path):
    """Expected values worked by hand from nav2_map_server's map_io.cpp (loadMapFromFile):
    shade = mean channel / 255 (trinary averages alpha in), occ = negate ? shade : 1 - shade."""
    grey = _nav2_fixture(tmp_path, np.array([[0, 100, 200, 255]], dtype=np.uint8), "grey.pgm")
    # negate 0: occ = 1.0, 155/255 = 0.608, 55/255 = 0.216, 0.0
    assert ros_occupancy_values(grey, "trinary", False, 0.65, 0.196).tolist() == [[100, -1, -1, 0]]
    # negate 1: occ = 0.0, 0.392, 0.784, 1.0
    assert ros_occupancy_values(grey, "trinary", True, 0.65, 0.196).tolist() == [[0, -1, 100, 100]]
    # scale: rint((occ - 0.196) / 0.454 x 100): 0.608 -> 90.71 -> 91; 0.216 -> 4.34 -> 4 (not 99 x ratio,
    # which gave 90, nor ROS 1's 1 + 98 x ratio)
    assert ros_occupancy_values(grey, "scale", False, 0.65, 0.196).tolist() == [[100, 91, 4, 0]]
    # raw: the value itself when 0..100, else unknown; negate plays no part
    raw = _nav2_fixture(tmp_path, np.array([[0, 50, 100, 101, 255]], dtype=np.uint8), "raw.pgm")
    assert ros_occupancy_values(raw, "raw", False, 0.65, 0.196).tolist() == [[0, 50, 100, -1, -1]]
    assert ros_occupancy_values(raw, "raw", True, 0.65, 0.196).tolist() == [[0, 50, 100, -1, -1]]
    # Grey + alpha (L, A): trinary averages alpha in with the three colour channels, (3 L + A) / 4:
    # (0, 255) -> 63.75, occ 0.75 -> 100; (0, 0) -> 0, occ 1 -> 100; (254, 0) -> 190.5, occ 0.253 -> -1;
    # (254, 255) -> 254.25, occ 0.003 -> 0; (100, 255) -> 138.75, occ 0.456 -> -1; (100, 128) -> 107,
    # occ 0.58 -> -1. Scale uses the colour alone and makes every pixel that is not opaque unknown:
    # (0, 255) -> 100, (0, 0) -> -1, (254, 0) -> -1, (254, 255) -> 0, (100, 255) -> 91, (100, 128) -> -1.
    pairs = np.array([[[0, 255], [0, 0], [254, 0], [254, 255], [100, 255], [100, 128]]], dtype=np.uint8)
    alpha = _nav2_fixture(tmp_path, pairs, "alpha.png")
    assert ros_occupancy_values(alpha, "trinary", False, 0.65, 0.196).tolist() == [[100, 100, -1, 0, -1, -1]]
    assert ros_occupancy_values(alpha, "scale", False, 0.65, 0.196).tolist() == [[100, -1, -1, 0, 91, -1]]



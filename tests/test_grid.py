"""Grid fields against values worked out by hand (CONTRACT section 2)."""

from __future__ import annotations

import numpy as np
import pytest

from hybridplan.io.maps import rows_to_occupancy
from hybridplan.model.grid import FieldConstants, Grid, ray_cells


def grid_of(*rows: str, **constants) -> Grid:
    return Grid(rows_to_occupancy(list(rows), "test"), FieldConstants(**constants))


def test_potential_is_one_on_obstacles_and_point_15_per_obstacle_neighbour():
    g = grid_of("....", ".@..", "....")  # obstacle at cell (1, 1)
    p = g.potential
    assert p[1, 1] == 1.0
    for i, j in [(0, 0), (1, 0), (2, 0), (0, 1), (2, 1), (0, 2), (1, 2), (2, 2)]:
        assert p[j, i] == pytest.approx(0.15)
    assert p[0, 3] == p[1, 3] == p[2, 3] == 0.0
    two = grid_of("@@", "..")
    assert two.potential[0, 0] == pytest.approx(0.30)  # two obstacle neighbours
    custom = grid_of("@@", "..", neighbour_potential=0.2, obstacle_potential=3.0).potential
    assert np.allclose(custom, [[0.4, 0.4], [3.0, 3.0]])


def _empty_map_visibility(i: int, j: int, w: int, h: int, rays: int = 16, box: int = 5) -> float:
    """On an empty map a ray ends at the cap or at the map's edge: plain geometry, no grid walking."""
    cx, cy = i + 0.5, j + 0.5
    total = 0.0
    for k in range(rays):
        a = 2 * np.pi * k / rays
        c, s = np.cos(a), np.sin(a)
        cap = (box / 2) / max(abs(c), abs(s))
        to_edge = min((w - cx) / c if c > 1e-12 else (-cx / c if c < -1e-12 else np.inf),
                      (h - cy) / s if s > 1e-12 else (-cy / s if s < -1e-12 else np.inf))
        total += min(cap, to_edge)
    return total / rays


def test_visibility_on_an_empty_map_matches_geometry():
    g = grid_of(*["......."] * 7)
    # The centre cell sees the whole 5 x 5 box: the mean cap, 2.8619...
    assert g.visibility[3, 3] == pytest.approx(
        np.mean([2.5 / max(abs(np.cos(a)), abs(np.sin(a))) for a in 2 * np.pi * np.arange(16) / 16]))
    assert g.visibility[3, 3] == pytest.approx(2.861874, abs=1e-6)  # (2.5 + 2.70598 + 3.53553 + 2.70598) / 4
    for i, j in [(0, 0), (1, 0), (6, 6), (0, 3), (2, 5)]:
        assert g.visibility[j, i] == pytest.approx(_empty_map_visibility(i, j, 7, 7))
    assert g.visibility[0, 0] == pytest.approx(1.36543, abs=1e-5)


def test_a_ray_stops_where_it_enters_an_obstacle_even_through_a_corner():
    g = grid_of("...", ".@.", "...", rays=8, visibility_box=5)
    r = np.sqrt(0.5)
    # All eight rays by hand (east first, counter-clockwise), each ending where it enters the obstacle
    # (1, 1) or leaves the 3 x 3 map, capped at the 5 x 5 box (2.5 straight, 2.5 sqrt(2) diagonal).
    # From (0.5, 0.5): east and north run 2.5 to the map's edge; the 45-degree ray enters (1, 1) through
    # its corner after sqrt(0.5); the others leave the map after 0.5 (straight) or sqrt(0.5) (through a
    # corner of the map).
    assert g.visibility[0, 0] == pytest.approx(np.mean([2.5, r, 2.5, r, 0.5, r, 0.5, r]))
    # From (0.5, 1.5): east enters (1, 1) after 0.5; the 45- and 315-degree rays pass corners of (1, 1)
    # that they only touch and leave the map at (2, 3) and (2, 0) after 1.5 sqrt(2); north and south run 1.5.
    assert g.visibility[1, 0] == pytest.approx(np.mean([0.5, 3 * r, 1.5, r, 0.5, r, 1.5, 3 * r]))


def test_ray_cells_skip_corner_touches():
    # A 45-degree ray from a centre goes cell (1, 1), (2, 2), ... never (1, 0) or (0, 1).
    cells = ray_cells(np.pi / 4, 2.5 * np.sqrt(2))
    assert [(di, dj) for di, dj, _ in cells] == [(1, 1), (2, 2)]
    assert cells[0][2] == pytest.approx(np.sqrt(0.5))


def test_connectivity_is_through_edges_not_corners():
    g = grid_of(".@", "@.")
    assert not g.connected((0.5, 1.5), (1.5, 0.5))
    assert grid_of("..", "@.").connected((0.5, 1.5), (1.5, 0.5))


def test_clearance_interpolation_is_scipys_bilinear_with_edges_continued():
    from scipy import ndimage

    from hybridplan.model.grid import _bilinear

    rng = np.random.default_rng(0)
    values = rng.normal(size=(7, 11))
    x, y = rng.uniform(-3, 14, 3000), rng.uniform(-3, 10, 3000)
    x[:4], y[:4] = [0, 10, 3, 10], [0, 6, 2, 0]  # nodes and corners
    expected = ndimage.map_coordinates(values, [y, x], order=1, mode="nearest")
    assert np.allclose(_bilinear(values, x, y), expected, rtol=0, atol=1e-12)


@pytest.mark.parametrize("radius", [0.3, 1.7, 2.6, 5.0])
def test_the_near_obstacle_lists_give_the_exact_depth_inside_and_outside_obstacles(radius):
    # The lists take two shortcuts (an obstacle cell lists itself alone; a cell with no obstacle in its
    # window is not scanned): the depth they give must still be the brute-force one, radius minus the
    # distance to the nearest obstacle square or the map's edge, at points in free space and in obstacles.
    from hybridplan.model.clearance import _depth

    rng = np.random.default_rng(7)
    occ = np.zeros((30, 40), dtype=bool)
    for _ in range(12):
        i, j = rng.integers(0, 38), rng.integers(0, 28)
        occ[j:j + rng.integers(1, 4), i:i + rng.integers(1, 5)] = True
    starts, cells, fine = Grid(occ).near_obstacles(radius)
    squares = np.argwhere(occ)[:, ::-1].astype(float)
    points = rng.random((1500, 2)) * [40, 30]
    points[:200] = squares[rng.integers(0, len(squares), 200)] + rng.random((200, 2))  # inside obstacles
    for x, y in points:
        dx = np.maximum(np.maximum(squares[:, 0] - x, x - squares[:, 0] - 1.0), 0.0)
        dy = np.maximum(np.maximum(squares[:, 1] - y, y - squares[:, 1] - 1.0), 0.0)
        nearest = min(float(np.hypot(dx, dy).min()), x, 40 - x, y, 30 - y)
        assert _depth(occ, starts, cells, fine, x, y, radius) == pytest.approx(max(0.0, radius - nearest), abs=1e-12)

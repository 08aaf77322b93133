"""Corner pinches and grid-line edges (CONTRACT section 1), at every level that decides feasibility:
the objective module's walk (polylines and curves), the exact motion check OMPL uses, OMPL's plans,
the visibility rays and the lattice's moves. Expected values are worked by hand."""

from __future__ import annotations

import numpy as np
import pytest

from hybridplan.io.maps import rows_to_occupancy
from hybridplan.model.cell_walk import segment_is_free
from hybridplan.model.curves import Representation
from hybridplan.model.grid import FieldConstants, Grid
from hybridplan.model.objectives import ObjectiveModel
from hybridplan.seeding.lattice import build_lattice, exact_front
from hybridplan.seeding.planners import plan_once

# Obstacle cells (1, 0) and (0, 1): they meet only at the corner point (1, 1), a pinch.
PINCH = Grid(rows_to_occupancy(["....", "....", "@...", ".@.."], "pinch"))
# One obstacle, cell (1, 1), with free cells on all four sides.
BLOCK = Grid(rows_to_occupancy(["....", "....", ".@..", "...."], "block"))


def score(grid: Grid, points, safety: str = "potential"):
    return ObjectiveModel(grid, safety).measure_paths(np.array(points, dtype=float)[None])


def test_a_straight_move_through_a_pinch_crosses_both_obstacles():
    m = score(PINCH, [(0.5, 0.5), (1.5, 1.5)])
    assert m.crossings[0] == 2 and not m.feasible[0]
    # the same through a polyline vertex on the corner point, and in the opposite direction
    assert score(PINCH, [(0.5, 0.5), (1.0, 1.0), (1.5, 1.5)]).crossings[0] == 2
    assert score(PINCH, [(1.5, 1.5), (0.5, 0.5)]).crossings[0] == 2
    # along the grid line x = 1 through the corner point: beside free cells, but through the pinch
    assert score(PINCH, [(1.0, 0.5), (1.0, 1.5)]).crossings[0] == 2


def test_the_other_diagonal_and_a_single_corner_touch_stay_free():
    # The move (2.5, 0.5) -> (3.5, 1.5) passes the corner point (3, 1) of free cells only.
    assert score(PINCH, [(2.5, 0.5), (3.5, 1.5)]).feasible[0]
    # (1.5, 0.5) is in obstacle (1, 0); start instead from (2.5, 0.5) to (1.5, 1.5): it passes (2, 1),
    # a corner of obstacle (1, 0) alone, whose diagonal partner (2, 1) is free.
    m = score(PINCH, [(2.5, 0.5), (1.5, 1.5)])
    assert m.crossings[0] == 0 and m.length[0] == pytest.approx(np.sqrt(2.0))


def test_a_curve_through_a_pinch_is_blocked():
    # Collinear control points make the B-spline the straight segment through the corner point (1, 1).
    rep = Representation("bspline", 2, (0.5, 0.5), (1.5, 1.5), 4, 4, monotone=False)
    m = ObjectiveModel(PINCH, "potential").measure_genes(rep, np.array([[0.8, 0.8, 1.2, 1.2]]))
    assert m.crossings[0] == 2
    near = ObjectiveModel(PINCH, "potential").measure_genes(rep, np.array([[0.8, 0.81, 1.2, 1.21]]))
    assert near.crossings[0] >= 1  # beside the corner point a curve enters an obstacle


@pytest.mark.parametrize("side, points", [
    ("below", [(0.5, 1.0), (3.5, 1.0)]),
    ("above", [(0.5, 2.0), (3.5, 2.0)]),
    ("left", [(1.0, 0.5), (1.0, 3.5)]),
    ("right", [(2.0, 0.5), (2.0, 3.5)]),
])
def test_running_along_an_obstacle_edge_is_the_same_on_all_four_sides(side, points):
    m = score(BLOCK, points)
    assert m.crossings[0] == 0 and m.overshoot[0] == 0.0
    assert m.length[0] == pytest.approx(3.0)
    # Every piece goes to the free cell beside the line: half a cell, then the free cell beside the
    # obstacle's edge, then one more cell, all three neighbours of the obstacle (P = 0.15), then half a
    # cell at P = 0: 0.15 x 2.5 = 0.375, on each side alike.
    assert m.safety[0] == pytest.approx(0.375)
    assert score(BLOCK, points, "hindrance").safety[0] == 1
    assert segment_is_free(BLOCK.occupancy, *points[0], *points[1])


def test_running_between_two_obstacle_cells_crosses_one():
    grid = Grid(rows_to_occupancy(["....", ".@..", ".@..", "...."], "wall"))  # cells (1, 1) and (1, 2)
    # x = 2 along their right edge is free; y = 2, the line between them, crosses one of them
    assert score(grid, [(2.0, 0.5), (2.0, 3.5)]).crossings[0] == 0
    between = score(grid, [(1.2, 2.0), (1.8, 2.0)])
    assert between.crossings[0] == 1
    assert not segment_is_free(grid.occupancy, 1.2, 2.0, 1.8, 2.0)


def test_the_map_boundary_is_inside_on_all_four_sides():
    grid = Grid(np.zeros((3, 3), dtype=bool))
    for points in ([(0.5, 0.0), (2.5, 0.0)], [(0.5, 3.0), (2.5, 3.0)], [(0.0, 0.5), (0.0, 2.5)],
                   [(3.0, 0.5), (3.0, 2.5)]):
        m = score(grid, points)
        assert m.overshoot[0] == 0.0 and m.feasible[0]
        assert segment_is_free(grid.occupancy, *points[0], *points[1])


def test_the_motion_check_refuses_a_pinch():
    occ = PINCH.occupancy
    assert not segment_is_free(occ, 0.5, 0.5, 1.5, 1.5)
    assert not segment_is_free(occ, 1.0, 1.0, 1.5, 1.5)  # starting on the corner point
    assert segment_is_free(occ, 2.5, 0.5, 3.5, 1.5)


def _distance_to_segment(p, a, b) -> float:
    ab, ap = b - a, p - a
    t = np.clip(ap @ ab / (ab @ ab), 0.0, 1.0)
    return float(np.linalg.norm(ap - t * ab))


@pytest.mark.parametrize("planner", ["rrtconnect", "prm"])
def test_ompl_plans_go_around_a_pinch(planner):
    # A diagonal wall of obstacle cells (k, k), k = 0..5, on a 8 x 8 map: consecutive cells meet at
    # pinches (k + 1, k + 1). Start and goal face each other across the pinch (3, 3), one diagonal move
    # apart; the way round is past the wall's end at (6, 6).
    occ = np.zeros((8, 8), dtype=bool)
    for k in range(6):
        occ[k, k] = True
    grid = Grid(occ)
    start, goal = (2.5, 3.5), (3.5, 2.5)
    path = plan_once(grid, start, goal, planner, seed=3)
    assert path is not None
    corners = [np.array([k + 1.0, k + 1.0]) for k in range(5)]
    for a, b in zip(path[:-1], path[1:]):
        assert all(_distance_to_segment(c, a, b) > 1e-6 for c in corners)
    m = ObjectiveModel(grid, "potential").measure_paths(path[None])
    assert m.feasible[0]
    # The path must cross the line y = x beyond the wall, at (t, t) with t >= 6: at least
    # |(2.5, 3.5) - (6, 6)| + |(6, 6) - (3.5, 2.5)| = 2 sqrt(3.5^2 + 2.5^2) = 8.60 (the straight move is 1.41).
    assert m.length[0] >= 2 * np.hypot(3.5, 2.5) - 1e-9


def test_a_45_degree_ray_stops_at_a_pinch():
    constants = FieldConstants(rays=8, visibility_box=5)
    grid = Grid(PINCH.occupancy, constants)
    free = Grid(np.zeros((4, 4), dtype=bool), constants)
    r = np.sqrt(0.5)
    # From cell (0, 0): east enters (1, 0) after 0.5 and north enters (0, 1) after 0.5; the 45-degree
    # ray meets the pinch (1, 1) after sqrt(0.5); west and south leave the map after 0.5; the other
    # three diagonals leave it through a corner after sqrt(0.5).
    assert grid.visibility[0, 0] == pytest.approx(np.mean([0.5, r, 0.5, r, 0.5, r, 0.5, r]))
    # Cell (2, 2) sees the pinch 1.5 sqrt(2) away along its 225-degree ray; on a free map that ray
    # leaves the map at (0, 0), 2.5 sqrt(2) away.
    assert free.visibility[2, 2] - grid.visibility[2, 2] == pytest.approx((2.5 - 1.5) * np.sqrt(2.0) / 8)


def test_lattice_moves_obey_the_pinch_rule_from_the_objective_module():
    lattice = build_lattice(PINCH, PINCH.potential)
    src, dst, _, _ = lattice.moves()
    moves = set(zip(src.tolist(), dst.tolist()))
    assert (0, 5) not in moves and (5, 0) not in moves  # (0, 0) <-> (1, 1) through the pinch
    assert (2, 7) in moves  # (2, 0) -> (3, 1): a corner of free cells
    front = exact_front(lattice, (0.5, 0.5), (1.5, 1.5))
    assert len(front.values) == 0  # the pinch is the only way out of cell (0, 0)

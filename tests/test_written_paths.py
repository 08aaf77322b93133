"""What front.json calls feasible is feasible as written (CONTRACT sections 1 and 5): the written polyline, at
the digits written, enters no obstacle cell, even where the curve grazes an obstacle's corner.

The independent check is shapely's exact predicate: the interior of the written line meets the interior of
an obstacle square (touching a corner or running along an edge does not count, as in the contract)."""

from __future__ import annotations

import numpy as np
import pytest
from shapely.geometry import LineString, box

from hybridplan.front import PATH_DIGITS
from hybridplan.io.scenario_file import scenario_from_dict
from hybridplan.pipeline import final_front
from hybridplan.seeding.homotopy import ClassRegistry

H, W = 8, 10
OBSTACLE = (4, 3)  # the one obstacle cell (i, j)


def _scenario():
    rows = [["."] * W for _ in range(H)]
    rows[H - 1 - OBSTACLE[1]][OBSTACLE[0]] = "@"
    return scenario_from_dict({"map": {"rows": ["".join(r) for r in rows]},
                               "task": {"start": [0.5, 0.5], "goal": [9.5, 0.5]},
                               "representation": {"control_points": 3}}, "graze.toml", None)


def _genes(height: float) -> np.ndarray:
    """An arch from start to goal over the obstacle: the obstacle's top corners lie inside its bend."""
    return np.array([3.0, height, 5.0, height, 7.0, height])


def _enters_the_obstacle(path: np.ndarray) -> bool:
    square = box(OBSTACLE[0], OBSTACLE[1], OBSTACLE[0] + 1, OBSTACLE[1] + 1)
    return LineString(path).relate_pattern(square, "T********")


@pytest.fixture(scope="module")
def grazing_height() -> float:
    """The lowest arch the search calls feasible, to 1e-15: its curve passes the obstacle's corner closer
    than the written polyline's chords stray from it."""
    scen = _scenario()
    rep, model = scen.representation(), scen.objective_model()
    low, high = 4.0, 8.0
    assert model.measure_genes(rep, _genes(low)[None]).crossings[0] > 0
    assert model.measure_genes(rep, _genes(high)[None]).crossings[0] == 0
    for _ in range(60):
        mid = 0.5 * (low + high)
        if model.measure_genes(rep, _genes(mid)[None]).crossings[0] > 0:
            low = mid
        else:
            high = mid
    return high


@pytest.mark.parametrize("above", [0.0, 1e-6, 1e-5, 1e-4, 3e-4, 1e-3])
def test_a_front_member_is_feasible_exactly_when_its_written_path_is(grazing_height, above):
    scen = _scenario()
    rep = scen.representation()
    genes = _genes(grazing_height + above)
    assert scen.objective_model().measure_genes(rep, genes[None]).feasible[0]  # the search calls it feasible
    (solution,) = final_front(scen, genes[None], ["nsga2"], ClassRegistry())
    assert np.array_equal(solution.path, np.round(solution.path, PATH_DIGITS))  # as front.json writes it
    assert solution.feasible == (not _enters_the_obstacle(solution.path))
    assert solution.feasible == (solution.crossings == 0)  # what the written path crosses
    assert (solution.clearance > 0) == solution.feasible  # its exact distance to the obstacle


def test_the_grazing_case_is_real_and_is_written_free_where_the_scored_polyline_allows(grazing_height):
    """The 0.001-cell polyline of a curve just clear of the corner cuts it; the front writes a path that
    does not, and keeps the member feasible."""
    scen = _scenario()
    rep = scen.representation()
    genes = _genes(grazing_height + 1e-4)
    coarse = np.round(rep.polyline(genes), PATH_DIGITS)
    assert _enters_the_obstacle(coarse)  # what the front wrote before: called feasible, cuts the corner
    (solution,) = final_front(scen, genes[None], ["nsga2"], ClassRegistry())
    assert solution.feasible and not _enters_the_obstacle(solution.path)
    assert np.allclose(solution.path[0], scen.start) and np.allclose(solution.path[-1], scen.goal)

"""Vehicle turning limits: [vehicle] max_curvature as a constraint of the search and of refinement."""

from __future__ import annotations

import json

import numpy as np
import pytest

from hybridplan.errors import InputError
from hybridplan.io.scenario_file import load_scenario, scenario_from_dict
from hybridplan.model.curves import Representation
from hybridplan.pipeline import PipelineOptions, run_pipeline
from hybridplan.refine.options import RefineOptions


def menger_curvature(path: np.ndarray) -> np.ndarray:
    """Curvature of the circle through each three consecutive points: independent of any spline formula."""
    a, b, c = path[:-2], path[1:-1], path[2:]
    area2 = np.abs((b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0]))
    sides = np.linalg.norm(b - a, axis=1) * np.linalg.norm(c - b, axis=1) * np.linalg.norm(c - a, axis=1)
    return 2.0 * area2 / np.maximum(sides, 1e-300)


@pytest.mark.parametrize("kind", ["bspline", "ppspline"])
def test_max_curvature_matches_the_dense_path(kind):
    rep = Representation(kind, 4, (0.5, 0.5), (30.5, 0.5), 32, 32, monotone=False)
    genes = np.array([[5.0, 10.0, 12.0, 18.0, 20.0, 18.0, 26.0, 10.0], [8.0, 1.0, 14.0, 2.0, 20.0, 1.0, 26.0, 0.5]])
    for g, kappa in zip(genes, rep.max_curvature(genes)):
        assert kappa == pytest.approx(menger_curvature(rep.dense_path(g, 0.01)).max(), rel=1e-3)
    circle_like = Representation("bspline", 1, (0.0, 0.0), (2.0, 0.0), 4, 4, monotone=False)
    # One free point makes a quadratic arc through (0, 0), (1, 1) on the way to (2, 0): y = x - x^2 / 2,
    # whose curvature |y''| / (1 + y'^2)^1.5 is largest at the apex x = 1: exactly 1.
    assert circle_like.max_curvature(np.array([[1.0, 1.0]]))[0] == pytest.approx(1.0, rel=1e-9)


def with_bound(name: str, bound: float | None):
    scen = load_scenario(name)
    data = {"map": {"rows": json.loads(json.dumps(_rows(scen)))},
            "task": {"start": list(scen.start), "goal": list(scen.goal)},
            "objectives": {"safety": scen.safety},
            "representation": {"kind": scen.kind, "control_points": scen.control_points, "monotone": scen.monotone},
            "nsga2": {"pop_size": 40, "generations": 30}}
    if bound is not None:
        data["vehicle"] = {"max_curvature": bound}
    return scenario_from_dict(data, f"{name}-vehicle.toml", None)


def _rows(scen):
    from hybridplan.io.maps import occupancy_to_rows

    return occupancy_to_rows(scen.grid.occupancy)


def test_a_tight_bound_is_respected_by_every_feasible_front_path():
    bound = 0.25  # a turning radius of 4 cells
    scen = with_bound("case_b", bound)
    free = run_pipeline(with_bound("case_b", None), PipelineOptions(seed_with="rrt", seed=2))
    assert max(s.max_curvature for s in free.solutions) > bound  # the bound binds
    # the descent gets three times the short search's evaluations, so that it moves members here
    front = run_pipeline(scen, PipelineOptions(seed_with="rrt", seed=2, refinement=RefineOptions(work_share=3.0)))
    assert front.run["refinement"]["moves"] > 0
    feasible = [s for s in front.solutions if s.feasible]
    assert feasible and any(s.source == "refined" for s in feasible)
    for sol in feasible:
        assert sol.max_curvature <= bound + 1e-9
        assert menger_curvature(sol.path).max() <= bound * 1.01


def test_no_bound_changes_nothing():
    a = run_pipeline(with_bound("case_a", None), PipelineOptions(seed=4))
    b = run_pipeline(with_bound("case_a", 1e9), PipelineOptions(seed=4))
    assert np.array_equal(a.values, b.values)
    assert all(s.max_curvature is not None and s.max_curvature > 0 for s in a.solutions)


def test_bad_bounds_are_input_errors():
    with pytest.raises(InputError, match="vehicle.max_curvature"):
        scenario_from_dict({"map": {"rows": ["..."]}, "task": {"start": [0.5, 0.5], "goal": [2.5, 0.5]},
                            "vehicle": {"max_curvature": 0}}, "v.toml", None)
    with pytest.raises(InputError, match="vehicle.max_radius"):
        scenario_from_dict({"map": {"rows": ["..."]}, "task": {"start": [0.5, 0.5], "goal": [2.5, 0.5]},
                            "vehicle": {"max_radius": 3}}, "v.toml", None)

"""The public Python API, used through `import hybridplan` alone (its `__all__`)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from helpers import independent_crossings

import hybridplan


def test_a_notebook_user_plans_an_array_and_writes_the_files(tmp_path):
    occupancy = np.zeros((24, 40), dtype=bool)  # [j, i], j from the bottom
    occupancy[0:18, 18:22] = True  # a wall from the bottom edge: the route must climb over it
    scenario = hybridplan.scenario_from_array(occupancy, start=(1.5, 1.5), goal=(38.5, 1.5),
                                              representation={"monotone": False, "control_points": 6},
                                              nsga2={"pop_size": 30, "generations": 20})
    assert isinstance(scenario, hybridplan.Scenario)
    front = hybridplan.plan(scenario, seed_with="rrt", seed=2)
    assert isinstance(front, hybridplan.Front)
    values = front.values
    assert values.shape == (len(front.solutions), 2) and len(front.paths) == len(values)
    for path, (length, _) in zip(front.paths, values):
        assert independent_crossings(path, occupancy) == 0
        assert path[:, 1].max() > 18.0  # over the wall, not through it
        # the path (within 0.001 cell of the curve) is as long as the curve, to that precision
        assert np.linalg.norm(np.diff(path, axis=0), axis=1).sum() == pytest.approx(length, rel=1e-4)
    out = front.write(tmp_path / "out", report=False)
    data = json.loads((out / "front.json").read_text())
    np.testing.assert_allclose([[s["objectives"]["length"], s["objectives"]["potential"]] for s in data["solutions"]],
                               values)
    assert (out / "front.png").exists() and (out / "front.csv").exists()
    # the same seed, the same front
    again = hybridplan.plan(scenario, seed_with="rrt", seed=2)
    np.testing.assert_array_equal(again.values, values)


def test_the_api_takes_names_and_map_files_and_its_names_are_all_public():
    assert set(hybridplan.__all__) == {"Front", "PipelineOptions", "Planner", "Scenario", "load_scenario", "map_task",
                                       "plan", "replan", "scenario_from_array", "write_front_files"}
    front = hybridplan.plan("case_a", pop_size=12, generations=4)
    assert front.values.shape[1] == 2 and front.scenario["name"] == "case_a"

"""Several safety measures at once: length, potential and visibility as three objectives, with NSGA-II
or NSGA-III, through the front, the refinement, the report and an ablation."""

from __future__ import annotations

import json
from itertools import combinations
from math import comb

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pypdf import PdfReader

from hybridplan.cli import main
from hybridplan.errors import InputError
from hybridplan.front import read_front
from hybridplan.io.builtins import builtin_folder
from hybridplan.io.scenario_file import load_scenario, scenario_from_dict
from hybridplan.model.metrics import natural_hypervolume
from hybridplan.model.objectives import ObjectiveModel
from hybridplan.report.pipeline_report import ROWS_PER_TABLE_PAGE
from hybridplan.search.optimize import reference_directions

MEASURES = ["potential", "visibility"]


def scenario_file(folder, algorithm: str, measures=MEASURES) -> str:
    """case_b with several safety measures (and no reference point: derived for three objectives)."""
    path = folder / f"case_b_{algorithm}.toml"
    map_file = str(builtin_folder("scenarios") / "case_b.map")
    path.write_text(f"""
[map]
file = {json.dumps(map_file)}
[task]
start = [0.5, 0.5]
goal = [63.5, 63.5]
[objectives]
safety = {json.dumps(measures)}
[representation]
control_points = 8
[nsga2]
pop_size = 40
generations = 25
algorithm = "{algorithm}"
""")
    return str(path)


def dominates(a: np.ndarray, b: np.ndarray) -> bool:
    return bool(np.all(a <= b) and np.any(a < b))


def test_scenario_takes_a_list_of_distinct_measures():
    base = {"map": {"rows": ["....", "...."]}, "task": {"start": [0.5, 0.5], "goal": [3.5, 1.5]}}
    scen = scenario_from_dict({**base, "objectives": {"safety": MEASURES}}, "x.toml", None)
    assert scen.measures == ("potential", "visibility") and scen.safety == "potential"
    model = scen.objective_model()
    assert model.names == ("length", "potential", "visibility") and model.senses == ("min", "min", "max")
    assert len(scen.hv_reference()) == 3
    one = scenario_from_dict({**base, "objectives": {"safety": ["hindrance"]}}, "x.toml", None)
    assert one.measures == ("hindrance",)
    for bad in (["potential", "potential"], [], ["potential", "fear"], [1, 2]):
        with pytest.raises(InputError, match="objectives.safety"):
            scenario_from_dict({**base, "objectives": {"safety": bad}}, "x.toml", None)
    with pytest.raises(InputError, match="objectives.reference_point.*3 numbers"):
        scenario_from_dict({**base, "objectives": {"safety": MEASURES, "reference_point": [10, 1]}}, "x.toml", None)
    with pytest.raises(InputError, match="nsga2.algorithm"):
        scenario_from_dict({**base, "nsga2": {"algorithm": "moead"}}, "x.toml", None)


@settings(max_examples=25, deadline=None)
@given(points=st.lists(st.tuples(st.floats(-2, 34), st.floats(-2, 34)), min_size=2, max_size=8))
def test_one_walk_for_all_measures_equals_one_walk_each(points):
    grid = load_scenario("case_c").grid
    path = np.array(points)[None]
    every = ObjectiveModel(grid, ["visibility", "hindrance", "potential"]).measure_paths(path)
    for k, measure in enumerate(["visibility", "hindrance", "potential"]):
        alone = ObjectiveModel(grid, measure).measure_paths(path)
        assert every.safeties[0, k] == alone.safety[0]
        assert every.length[0] == alone.length[0] and every.crossings[0] == alone.crossings[0]


@pytest.mark.parametrize("n_obj,pop_size", [(2, 40), (3, 40), (3, 200), (4, 100)])
def test_reference_directions_are_the_finest_lattice_that_fits(n_obj, pop_size):
    dirs = reference_directions(n_obj, pop_size)
    assert len(dirs) <= pop_size and np.allclose(dirs.sum(axis=1), 1.0) and (dirs >= 0).all()
    partitions = round(1 / np.min(dirs[dirs > 0]))
    assert comb(partitions + 1 + n_obj - 1, n_obj - 1) > pop_size  # one partition more would not fit


@pytest.fixture(scope="module", params=["nsga2", "nsga3"])
def three_objective_run(request, tmp_path_factory):
    folder = tmp_path_factory.mktemp(f"three-{request.param}")
    scenario = scenario_file(folder, request.param)
    out = folder / "out"
    assert main(["pipeline", scenario, "--seed-with", "rrt", "--refine", "--seed-classes", "4",
                 "--out", str(out), "--quiet"]) == 0
    return scenario, out


def test_the_front_is_non_dominated_and_rescores_exactly_in_three_objectives(three_objective_run):
    scenario, out = three_objective_run
    data = json.loads((out / "front.json").read_text())
    assert data["objectives"] == {"length": "min", "potential": "min", "visibility": "max"}
    assert data["scenario"]["safety"] == MEASURES and set(data["reference_point"]) == set(data["objectives"])
    scen = load_scenario(scenario)
    sign = np.array([1.0, 1.0, -1.0])
    values = np.array([[s["objectives"][n] for n in data["objectives"]] for s in data["solutions"]])
    assert all(s["feasible"] for s in data["solutions"]) and len(values) >= 5
    for a, b in combinations(values * sign, 2):
        assert not dominates(a, b) and not dominates(b, a)
    for sol, v in zip(data["solutions"], values):
        path = np.array(sol["path"])
        assert v[0] == pytest.approx(np.linalg.norm(np.diff(path, axis=0), axis=1).sum(), rel=1e-4)  # chords
        # Each measure alone, from the written path: sampled otherwise than the curve, so cell-constant
        # measures may differ by up to 0.05 cell of their value at each cell edge crossed (the largest
        # difference seen was 0.11%; within 0.2%).
        for k, measure in enumerate(MEASURES):
            alone = ObjectiveModel(scen.grid, measure).measure_paths(path[None]).safety[0]
            assert v[1 + k] == pytest.approx(alone, rel=2e-3)
    assert data["run"]["refinement"]["method"] == "descent"
    for sol, v in zip(data["solutions"], values):
        if sol["source"] == "refined":  # the member it came from does not dominate it
            before = np.array([sol["refined_from"][n] for n in data["objectives"]]) * sign
            assert not dominates(before, v * sign) and np.any(v * sign < before)


def test_the_report_draws_every_pairwise_projection(three_objective_run):
    _, out = three_objective_run
    front = read_front(out / "front.json")
    reader = PdfReader(out / "report.pdf")
    table_pages = -(-len(front.solutions) // ROWS_PER_TABLE_PAGE)
    assert len(reader.pages) == 3 + 3 + 1 + table_pages  # summary, map, 3 projections, paths, convergence
    titles = " ".join(reader.pages[k].extract_text() for k in (2, 3, 4))
    for a, b in (("length", "potential"), ("length", "visibility"), ("potential", "visibility")):
        assert f"projected on {a} and {b}" in titles
    first = reader.pages[0].extract_text()
    assert "visibility (max)" in first and front.run["algorithm"].upper() in first
    assert "visibility" in reader.pages[-1].extract_text()  # the table has a column per objective


def test_an_ablation_in_three_objectives(tmp_path):
    scenario = scenario_file(tmp_path, "nsga2")
    out = tmp_path / "abl"
    assert main(["ablation", scenario, "--arms", "random,rrt", "--runs", "2", "--pop-size", "20",
                 "--generations", "5", "--jobs", "1", "--out", str(out), "--quiet"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert len(summary["reference_point"]) == 3 and "exact_reference" not in summary
    # Each arm's final hypervolumes, recomputed from the fronts the runs stored, in all three objectives.
    for arm, data in summary["arms"].items():
        stored = []
        for k in range(2):
            front = json.loads((out / "runs" / arm / str(k) / "front.json").read_text())
            values = [[s["objectives"][n] for n in front["objectives"]] for s in front["solutions"] if s["feasible"]]
            stored.append(natural_hypervolume(values, list(front["objectives"].values()), summary["reference_point"]))
        assert sorted(stored) == pytest.approx(sorted(data["final_hypervolumes"]))
    assert max(summary["arms"]["rrt"]["final_hypervolumes"]) > 0  # seeded runs find feasible fronts
    text = " ".join(page.extract_text() for page in PdfReader(out / "report.pdf").pages)
    assert "random" in text and "rrt" in text

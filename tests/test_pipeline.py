"""The pipeline end to end on small budgets: the front is checked independently of the code that made it."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest
from helpers import distance_to_polyline, independent_crossings, scipy_curve

from hybridplan.cli import main
from hybridplan.io.scenario_file import load_scenario
from hybridplan.model.metrics import hypervolume_2d, to_minimised
from hybridplan.pipeline import PipelineOptions, run_pipeline


@pytest.fixture(scope="module")
def case_a_front(tmp_path_factory):
    out = tmp_path_factory.mktemp("case_a")
    code = main(["pipeline", "case_a", "--generations", "60", "--seed", "3", "--out", str(out), "--quiet"])
    assert code == 0
    return out, json.loads((out / "front.json").read_text())


def test_front_json_has_the_contract_fields(case_a_front):
    out, data = case_a_front
    assert set(data) >= {"hybridplan_version", "scenario", "objectives", "solutions", "run"}
    assert data["objectives"] == {"length": "min", "potential": "min"}
    scen = data["scenario"]
    assert (scen["name"], scen["width"], scen["height"], scen["safety"]) == ("case_a", 16, 16, "potential")
    assert len(scen["rows"]) == 16 and sum(r.count("@") for r in scen["rows"]) == 88
    run = data["run"]
    # the defaults: the hybrid
    assert run["seed"] == 3 and (run["pipeline"], run["seed_with"], run["refine"]) == ("hybrid", "rrt", True)
    assert run["pop_size"] == 60 and run["generations"] == 60 and run["evaluations"] >= 60 * 60 * 0.9
    assert set(run["seconds"]) >= {"seeding", "nsga2"}
    assert (out / "front.csv").read_text().count("\n") == len(data["solutions"]) + 1
    assert (out / "front.png").stat().st_size > 10_000


def test_front_solutions_are_feasible_near_their_curves_and_non_dominated(case_a_front):
    _, data = case_a_front
    rep = data["scenario"]["representation"]
    occ = np.flipud(np.array([[c == "@" for c in row] for row in data["scenario"]["rows"]]))
    sols = data["solutions"]
    assert sols and all(s["feasible"] for s in sols)
    values = np.array([[s["objectives"]["length"], s["objectives"]["potential"]] for s in sols])
    for s in sols:
        path = np.array(s["path"])
        assert np.allclose(path[0], [0.5, 0.5]) and np.allclose(path[-1], [15.5, 15.5])
        # CONTRACT section 5: within 0.001 cell of the curve, rebuilt here by scipy from the control points
        curve = scipy_curve(rep["kind"], rep["monotone"], np.array(s["control_points"]))
        assert distance_to_polyline(curve, path).max() <= 1e-3
        assert distance_to_polyline(path, curve).max() <= 1e-3
        assert independent_crossings(path, occ) == 0
        assert path.min() >= 0.0 and path.max() <= 16.0
        length = np.sqrt((np.diff(path, axis=0) ** 2).sum(axis=1)).sum()
        assert s["objectives"]["length"] == pytest.approx(length, rel=1e-4)
        # the default run (the hybrid) seeds and refines
        assert s["source"] in ("nsga2", "refined") or s["source"].startswith(("seed:", "perturbed:"))
        assert np.allclose(s["control_points"][0], [0.5, 0.5])
    for k, v in enumerate(values):
        others = np.delete(values, k, axis=0)
        assert not np.any(np.all(others <= v, axis=1) & np.any(others < v, axis=1))
    # the control points are written in full: scored again, they give the very objectives claimed
    scenario = replace(load_scenario("case_a"), control_points=rep["control_points"])  # the front's own count
    genes = np.array([np.array(s["control_points"])[1:-1].ravel() for s in sols])
    model = scenario.objective_model()
    np.testing.assert_allclose(model.natural(model.measure_genes(scenario.representation(), genes)), values,
                               rtol=1e-12)


def test_history_records_feasible_count_and_a_non_decreasing_hypervolume(case_a_front):
    _, data = case_a_front
    hist = data["history"]
    assert [h["generation"] for h in hist] == list(range(1, 61))
    hv = np.array([h["hypervolume"] for h in hist])
    assert hv[-1] > 0 and all(0 <= h["feasible"] <= 60 for h in hist)
    # NSGA-II is elitist: the population's feasible front never loses hypervolume.
    assert np.all(np.diff(hv) >= -1e-9 * hv.max())
    ref = data["reference_point"]
    values = np.array([[s["objectives"]["length"], s["objectives"]["potential"]] for s in data["solutions"]])
    final = hypervolume_2d(to_minimised(values, ("min", "min")), (ref["length"], ref["potential"]))
    # the history is NSGA-II's; the written front is rescored at 0.05 (vs the search's sampling) and refined,
    # which only adds
    assert final >= 0.98 * hv[-1]


def test_same_seed_gives_the_same_front():
    scen = load_scenario("case_c")
    opts = PipelineOptions(seed=5, pop_size=20, generations=8)
    a, b = run_pipeline(scen, opts), run_pipeline(scen, opts)
    assert np.array_equal(a.values, b.values)
    c = run_pipeline(scen, PipelineOptions(seed=6, pop_size=20, generations=8))
    assert not np.array_equal(a.values, c.values)


def test_visibility_front_reports_positive_visibility_and_maximises_it():
    front = run_pipeline(load_scenario("case_d"), PipelineOptions(seed=1, pop_size=24, generations=15))
    assert front.objectives == {"length": "min", "visibility": "max"}
    vis = front.values[:, 1]
    assert (vis > 0).all() and (vis <= 2.5 / np.cos(np.pi / 4) + 1e-9).all()
    order = np.argsort(front.values[:, 0])
    assert np.all(np.diff(vis[order]) >= -1e-9)  # longer paths on the front must see more


def test_cli_list_and_bad_input(capsys, tmp_path):
    assert main(["list"]) == 0
    assert capsys.readouterr().out.split() == ["case_a", "case_b", "case_b_three", "case_c", "case_d", "case_e",
                                               "case_e_clutter", "warehouse"]
    for argv, fragment in [
        (["pipeline", "nope"], "nope"),
        (["pipeline", "case_a", "--generations", "zero"], "--generations"),
        (["pipeline", "case_a", "--pop-size", "2"], "--pop-size"),
        (["pipeline", "case_a", "--bogus"], "--bogus"),
        (["pipeline", "case_a", "--seed-with", "astar"], "astar"),
        (["frobnicate"], "frobnicate"),
        (["pipeline", str(tmp_path / "missing.toml")], "missing.toml"),
        (["pipeline", "case_a", "--seed", "-1"], "--seed"),
        (["pipeline", "case_a", "--out", "/proc/hybridplan-cannot-write"], "cannot write"),
        (["ablation", "case_a", "--arms", "random", "--runs", "1", "--seed", "-3"], "--seed"),
        (["ablation", "case_a", "--arms", "random", "--runs", "1", "--out", "/proc/x"], "cannot write"),
    ]:
        assert main(argv) == 2, argv
        err = capsys.readouterr().err.strip()
        assert fragment in err and len(err.splitlines()) == 1, (argv, err)


def test_constraint_mode_finds_a_feasible_front(tmp_path):
    case_a_map = load_scenario("case_a").source.replace(".toml", ".map")
    toml = tmp_path / "c.toml"
    toml.write_text(f'[map]\nfile = "{case_a_map}"\n[task]\nstart = [0.5, 0.5]\ngoal = [15.5, 15.5]\n'
                    '[objectives]\npenalty_mode = "constraint"\n[representation]\nkind = "ppspline"\n'
                    'control_points = 4\n[nsga2]\npop_size = 40\ngenerations = 40\n')
    scen = load_scenario(toml)
    assert scen.penalty_mode == "constraint"
    front = run_pipeline(scen, PipelineOptions(seed=2))
    assert front.solutions and all(s.feasible for s in front.solutions)
    assert front.run["penalty_mode"] == "constraint"


def test_with_nothing_feasible_the_front_holds_the_least_infeasible():
    # case_e_clutter from a random start at a tiny budget finds no feasible path: the front is then the
    # non-dominated set of the penalised objectives (each plus 100 x violation), all of it infeasible.
    scen = load_scenario("case_e_clutter")
    front = run_pipeline(scen, PipelineOptions(seed_with="random", pop_size=20, generations=3))
    assert front.solutions and not any(s.feasible for s in front.solutions)
    model = scen.objective_model()
    penalised = []
    for s in front.solutions:
        m = model.measure_paths(s.path[None])  # rescored from the written path
        assert m.crossings[0] == s.crossings and (m.crossings[0] > 0 or m.overshoot[0] > 0)
        violation = s.crossings + s.overshoot
        penalised.append([s.objectives[0] + 100.0 * violation, s.objectives[1] + 100.0 * violation])
    penalised = np.array(penalised)
    for k, p in enumerate(penalised):
        others = np.delete(penalised, k, axis=0)
        assert not np.any(np.all(others <= p, axis=1) & np.any(others < p, axis=1))


def test_every_front_path_of_the_monotone_ppspline_case_is_x_monotone(tmp_path):
    """case_a (a monotone PP-spline: y as a spline in x) through the whole hybrid, seeding fits and refined
    members included: every written path advances in x, checked on the written points."""
    scen = load_scenario("case_a")
    opts = PipelineOptions(seed_with="rrt", seed=3, pop_size=40, generations=40, refine=True)
    front = run_pipeline(scen, opts)
    assert front.solutions and all(s.feasible for s in front.solutions)
    for s in front.solutions:
        assert (np.diff(s.path[:, 0]) >= -1e-12).all(), s.source
    assert front.run["refinement"] is not None


def test_the_papers_pipeline_runs_the_papers_operators(tmp_path):
    out = tmp_path / "paper"
    code = main(["pipeline", "case_a", "--pipeline", "paper", "--generations", "5", "--no-report", "--quiet",
                 "--out", str(out)])
    data = json.loads((out / "front.json").read_text())
    assert code == (0 if any(s["feasible"] for s in data["solutions"]) else 3)  # 3: no feasible path found
    run = data["run"]
    assert run["pipeline"] == "paper" and run["seed_with"] == "random" and run["refine"] is False
    assert (run["operators"]["crossover"], run["operators"]["mutation"]) == ("uniform", "uniform")
    assert 0.03 <= run["operators"]["mutation_rate"] <= 0.08  # the paper's range
    assert run["algorithm"] == "nsga2"
    assert all(s["source"] == "nsga2" or s["source"] == "random"
               for s in json.loads((out / "front.json").read_text())["solutions"])

"""The refinement's default method: exact-gradient descent of the whole front (hybridplan/refine/descent.py)."""

from __future__ import annotations

from itertools import combinations

import numpy as np
import pytest
from scipy.interpolate import BSpline

from hybridplan.cli import main
from hybridplan.io.scenario import with_turning_radius
from hybridplan.io.scenario_file import load_scenario, scenario_from_dict
from hybridplan.model.curves import Representation
from hybridplan.model.metrics import hypervolume, thin_front
from hybridplan.pipeline import PipelineOptions, run_pipeline
from hybridplan.refine.descent import COARSE_SPACING, FD_STEP, FrontDescent, descend, path_cost
from hybridplan.refine.options import RefineOptions


def _random_genes(rep: Representation, count: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return rep.lower + rng.random((count, rep.n_var)) * (rep.upper - rep.lower)


@pytest.mark.parametrize("kind,monotone", [("bspline", False), ("bspline", True), ("ppspline", False),
                                           ("ppspline", True)])
def test_span_local_gradients_equal_whole_path_differences(kind, monotone):
    """A control point shapes only the spans it touches: the gradient from perturbed spans alone equals
    forward differences of whole paths, scored here at the same spacing (monotone PP-splines, whose spans
    move with every waypoint, take whole paths in the descent too)."""
    from dataclasses import replace

    scen = replace(load_scenario("case_b"), kind=kind, monotone=monotone, control_points=6)
    rep, model = scen.representation(), scen.objective_model()
    genes = _random_genes(rep, 3, seed=7)
    grad = FrontDescent(rep, model, route=60.0).gradients(genes)
    base = model.minimised(model.measure_genes(rep, genes, COARSE_SPACING))
    for b in range(len(genes)):
        shifted = genes[b] + FD_STEP * np.eye(rep.n_var)
        whole = (model.minimised(model.measure_genes(rep, shifted, COARSE_SPACING)) - base[b]) / FD_STEP
        np.testing.assert_allclose(grad[b], whole.T, atol=1e-6 * max(1.0, np.abs(whole).max()))
    assert np.abs(grad[:, 1]).max() > 0  # potential varies on case_b: the check compares something


def test_a_members_gradient_does_not_depend_on_its_batch():
    """Each gene's span differences are summed in a fixed order: a member's gradient is the same to the bit
    alone, in a batch, and at any place in it (the descent's steps then do not depend on what else it moves)."""
    from dataclasses import replace

    scen = replace(load_scenario("case_e"), control_points=40, monotone=False)
    rep, model = scen.representation(), scen.objective_model()
    genes = _random_genes(rep, 9, seed=3)
    engine = FrontDescent(rep, model, route=90.0)
    batch = engine.gradients(genes)
    backwards = engine.gradients(genes[::-1])[::-1]
    for b in range(len(genes)):
        alone = engine.gradients(genes[b:b + 1])[0]
        assert np.array_equal(alone, batch[b]) and np.array_equal(alone, backwards[b])
    assert np.abs(batch).max() > 0


@pytest.mark.parametrize("monotone", [False, True])
def test_subdivision_keeps_the_curve(monotone):
    """The subdivided B-spline, built here with scipy from its own knots, is the same curve."""
    rep = Representation("bspline", 7, (0.5, 0.5), (40.5, 30.5), 48, 48, monotone)
    finer, matrix = rep.subdivided()
    assert finer.n_free == 13
    genes = _random_genes(rep, 4, seed=3)
    ctrl = rep.control_points(genes)
    fine_ctrl = matrix[None] @ ctrl
    u = np.linspace(0.0, 1.0, 2001)

    def scipy_curve(points):
        n = len(points)
        knots = np.concatenate([[0.0] * 3, np.linspace(0.0, 1.0, n - 2), [1.0] * 3])
        return BSpline(knots, points, 3)(u)

    for coarse, fine in zip(ctrl, fine_ctrl):
        np.testing.assert_allclose(scipy_curve(fine), scipy_curve(coarse), atol=1e-9)
    # decoding the fine points as genes keeps them as they are (x order kept under monotone decoding)
    np.testing.assert_allclose(finer.control_points(fine_ctrl[:, 1:-1].reshape(4, -1)), fine_ctrl, atol=1e-12)
    with pytest.raises(ValueError, match="B-spline"):
        Representation("ppspline", 7, (0.5, 0.5), (40.5, 30.5), 48, 48, monotone).subdivided()


def test_thin_front_drops_the_smallest_share_first():
    # hand-worked shares at reference (5, 5): 1, 0.2, 0.095, 3.9 -> the third point goes
    f = np.array([[0.0, 4.0], [1.0, 2.0], [1.1, 1.95], [3.0, 0.0]])
    assert thin_front(f, 3, (5.0, 5.0)).tolist() == [0, 1, 3]
    assert thin_front(f, 4, (5.0, 5.0)).tolist() == [0, 1, 2, 3]


def test_thin_front_by_one_is_the_best_single_removal():
    """Removing one point loses exactly its own share, so dropping the smallest is optimal: brute force
    over every single removal of random fronts agrees."""
    rng = np.random.default_rng(11)
    for _ in range(20):
        x = np.sort(rng.random(9))
        f = np.column_stack([x, 1.0 - np.sqrt(x) + 0.05 * rng.random(9)])
        f = f[np.argsort(f[:, 0])]
        f = f[np.r_[True, np.diff(f[:, 1]) < 0]]  # non-dominated
        ref = (1.2, 1.2)
        best = max(hypervolume(np.delete(f, k, axis=0), ref) for k in range(len(f)))
        assert hypervolume(f[thin_front(f, len(f) - 1, ref)], ref) == pytest.approx(best, rel=1e-12)


def test_thin_front_in_three_objectives_keeps_every_extreme():
    rng = np.random.default_rng(2)
    w = rng.dirichlet(np.ones(3), 40)
    f = 1.0 - np.sqrt(w)  # a non-dominated front
    keep = thin_front(f, 12, (2.0, 2.0, 2.0))
    assert len(keep) == 12
    for m in range(3):
        assert f[:, m].argmin() in keep and f[:, m].argmax() in keep


def test_descent_straightens_a_wiggly_curve_on_an_empty_map():
    data = {"map": {"rows": ["." * 32] * 32}, "task": {"start": [0.5, 0.5], "goal": [31.5, 20.5]},
            "representation": {"kind": "bspline", "control_points": 5, "monotone": False}}
    scen = scenario_from_dict(data, "empty", None)
    rep, model = scen.representation(), scen.objective_model()
    wiggly = np.column_stack([np.linspace(5, 27, 5), [14, 3, 20, 5, 25]]).reshape(1, -1)
    straight = np.hypot(31.0, 20.0)
    before = model.measure_genes(rep, wiggly).length[0]
    result = descend(rep, model, wiggly, max_iterations=60, max_work=1e9, reference=np.array([200.0, 60.0]))
    assert len(result.genes) == 1 and result.changed[0] and result.moves >= 10
    after = model.measure_genes(rep, result.genes)
    assert after.feasible[0] and before > 1.2 * straight
    assert after.length[0] <= 1.01 * straight


def test_descent_keeps_to_its_evaluation_budget_and_front_size():
    # without a turning bound: at this tiny budget, a bounded front of case_a's 16 x 16 has a member or two
    scen = with_turning_radius(load_scenario("case_a"), 0.0)
    rep, model = scen.representation(), scen.objective_model()
    front = run_pipeline(scen, PipelineOptions(seed_with="rrt", seed=2, pop_size=20, generations=10, refine=False))
    genes = np.array([s.control_points[1:-1].reshape(-1) for s in front.solutions])
    assert len(genes) >= 4
    reference = np.array(scen.hv_reference())
    before = model.minimised(model.measure_genes(rep, genes))
    budget = 40 * len(genes) * path_cost(float(front.values[:, 0].mean()), len(rep.breaks) - 1, 0.0)
    result = descend(rep, model, genes, max_iterations=50, max_work=budget, reference=reference)
    assert 0 < result.iterations < 50 and result.work <= budget
    assert len(result.genes) <= 2 * len(genes)
    after = model.measure_genes(rep, result.genes)
    assert after.feasible.all()
    np.testing.assert_allclose(model.minimised(after), result.values)
    for a, b in combinations(result.values, 2):  # non-dominated
        assert not (np.all(a <= b) and np.any(a < b)) and not (np.all(b <= a) and np.any(b < a))
    # every member it started from is weakly dominated, so no reference point sees a loss
    for member in before:
        assert np.all(result.values <= member, axis=1).any()
    worst = np.vstack([before, result.values]).max(axis=0)
    for point in worst + np.random.default_rng(1).random((20, 2)) * np.ptp(before, axis=0):
        assert hypervolume(result.values, point) >= hypervolume(before, point)


def test_a_front_given_room_grows_to_that_size_and_covers_where_it_started():
    """A replan's few new members (`size` above their count): the descent's front may grow to `size` rows
    (its trade-off candidates fill the gaps), stays feasible and non-dominated, and keeps every member it
    started from weakly dominated; without room it keeps its count."""
    scen = with_turning_radius(load_scenario("case_a"), 0.0)
    rep, model = scen.representation(), scen.objective_model()
    front = run_pipeline(scen, PipelineOptions(seed_with="rrt", seed=2, pop_size=20, generations=10, refine=False))
    genes = np.array([s.control_points[1:-1].reshape(-1) for s in front.solutions])[:3]
    reference = np.array(scen.hv_reference())
    before = model.minimised(model.measure_genes(rep, genes))
    grown = descend(rep, model, genes, max_iterations=5, max_work=1e12, reference=reference, size=30)
    kept = descend(rep, model, genes, max_iterations=5, max_work=1e12, reference=reference)
    assert len(kept.genes) <= 2 * len(genes) and len(genes) < len(grown.genes) <= 30
    assert model.measure_genes(rep, grown.genes).feasible.all()
    for a, b in combinations(grown.values, 2):
        assert not (np.all(a <= b) and np.any(a < b)) and not (np.all(b <= a) and np.any(b < a))
    for member in before:
        assert np.all(grown.values <= member, axis=1).any()
    assert hypervolume(grown.values, reference) >= hypervolume(kept.values, reference) - 1e-9


def test_a_bad_refine_method_is_a_usage_error(capsys):
    assert main(["pipeline", "case_a", "--refine-method", "newton", "--quiet"]) == 2
    assert "--refine-method" in capsys.readouterr().err


def test_a_budget_under_one_iteration_leaves_the_front_as_it_was():
    scen = load_scenario("case_b")
    plain = run_pipeline(scen, PipelineOptions(seed_with="rrt", seed=1, pop_size=20, generations=5, refine=False))
    refined = run_pipeline(scen, PipelineOptions(seed_with="rrt", seed=1, pop_size=20, generations=5))
    summary = refined.run["refinement"]
    assert summary["iterations"] == 0 and summary["work"] < summary["search_work"]
    assert refined.scenario["representation"]["control_points"] == scen.control_points  # not subdivided
    assert np.array_equal(refined.values, plain.values)


def test_a_refined_front_records_the_search_as_it_ran():
    """The front's representation is the subdivided one; the operators' record stays the search's."""
    from hybridplan.search.optimize import distribution_indices

    scen = load_scenario("case_b")
    front = run_pipeline(scen, PipelineOptions(seed_with="rrt", seed=1, pop_size=30, generations=20,
                                               refinement=RefineOptions(work_share=3.0)))
    assert front.scenario["representation"]["control_points"] > scen.control_points
    indices = front.run["operators"]["distribution_indices"]
    assert (indices["sbx"], indices["pm"]) == distribution_indices(2 * scen.control_points)

"""CasADi refinement: real IPOPT solves, judged by the exact objectives."""

from __future__ import annotations

import numpy as np
import pytest
from helpers import independent_crossings
from scipy.stats import spearmanr

from hybridplan.io.scenario_file import load_scenario, scenario_from_dict
from hybridplan.model.metrics import hypervolume_2d, to_minimised
from hybridplan.pipeline import PipelineOptions, run_pipeline
from hybridplan.refine.nlp import choose_members, refine_members, surrogate_field
from hybridplan.refine.options import RefineOptions


def empty_scenario():
    data = {"map": {"rows": ["." * 32] * 32}, "task": {"start": [0.5, 0.5], "goal": [31.5, 20.5]},
            "representation": {"kind": "bspline", "control_points": 5, "monotone": True}}
    return scenario_from_dict(data, "empty", None)


def test_a_wiggly_curve_on_an_empty_map_refines_to_the_straight_line():
    s = empty_scenario()
    rep, model = s.representation(), s.objective_model()
    xs = np.linspace(5, 27, 5)
    wiggly = np.column_stack([xs, [14, 3, 20, 5, 25]]).reshape(-1)
    before = model.measure_genes(rep, wiggly[None]).length[0]
    straight = np.hypot(31.0, 20.0)
    assert before > 1.2 * straight
    accepted, records = refine_members(s, wiggly[None], [0], RefineOptions())
    assert records[0].accepted and 0 in accepted
    after = model.measure_genes(rep, accepted[0][None])
    assert after.feasible[0]
    assert after.length[0] <= 1.01 * straight


def test_choose_members():
    values = np.array([[1.0, 9.0], [2.0, 3.0], [3.0, 2.0], [4.0, 1.9], [5.0, 1.0]])
    assert choose_members(values, ("min", "min"), "knee,extremes") == [0, 1, 4]
    assert choose_members(values, ("min", "min"), "all") == [0, 1, 2, 3, 4]
    assert choose_members(values, ("min", "min"), "3") == [0, 2, 4]


@pytest.fixture(scope="module", params=["descent", "nlp"])
def case_b_pair(request):
    s = load_scenario("case_b")
    plain = run_pipeline(s, PipelineOptions(seed_with="rrt", seed=3, pop_size=40, generations=25, refine=False))
    # a search this short leaves the descent a budget under one iteration: give it three times the search's
    options = RefineOptions(method=request.param, work_share=3.0)
    refined = run_pipeline(s, PipelineOptions(seed_with="rrt", seed=3, pop_size=40, generations=25, refinement=options))
    return s, plain, refined


def test_refinement_keeps_feasibility_never_loses_hypervolume_and_accepts_only_improvements(case_b_pair):
    s, plain, refined = case_b_pair
    summary = refined.run["refinement"]
    assert summary.get("members", summary.get("front_members")) and summary["accepted"] >= 1
    if summary["method"] == "descent":  # within its budget, and on the front's own (subdivided) representation
        assert summary["work"] <= 3.0 * summary["search_work"]
        n = refined.scenario["representation"]["control_points"]
        assert n == summary["control_points"]["front"] > summary["control_points"]["search"] == s.control_points
        assert all(len(sol.control_points) == n + 2 for sol in refined.solutions)
    ref = plain.reference_point
    hv = lambda f: hypervolume_2d(to_minimised(f.values, ("min", "min")), ref)  # noqa: E731
    assert hv(refined) >= hv(plain) - 1e-12
    assert all(sol.feasible for sol in refined.solutions)
    # Every refined member on the front, rescored here from its written path: feasible, its stated values,
    # not dominated by the member it came from and strictly better than it in one objective.
    model = s.objective_model()
    refined_members = [sol for sol in refined.solutions if sol.source == "refined"]
    assert refined_members
    for sol in refined_members:
        m = model.measure_paths(sol.path[None])
        assert m.feasible[0] and independent_crossings(sol.path, s.grid.occupancy) == 0
        # The written path is sampled otherwise than the curve's 0.05 spans, and the potential is constant
        # on each cell: at each of the hundred or more cell edges a path crosses, the two samplings may
        # put up to 0.05 cell of it on either side. The largest difference seen was 0.11%; within 0.2%, or
        # 1e-4 where a path's potential is small (0.0195: 0.35% of it, under a default turning bound).
        np.testing.assert_allclose(model.natural(m)[0], sol.objectives, rtol=2e-3, atol=1e-4)
        after, before = np.array(sol.objectives), np.array(sol.refined_from)
        assert not (np.all(before <= after) and np.any(before < after))
        assert np.any(after < before)


@pytest.mark.parametrize("case", ["case_b", "case_c", "case_d"])
def test_surrogate_and_exact_objective_agree_in_trend(case):
    """Along a line of genes from a safe to an unsafe curve, surrogate and exact values rank alike."""
    s = load_scenario(case)
    rep, model = s.representation(), s.objective_model()
    field = surrogate_field(s.grid, s.safety)
    a = np.tile([s.width * 0.5, s.height * 0.5], s.control_points)
    a += np.random.default_rng(1).normal(0, 3, a.shape)
    b = a + np.random.default_rng(2).normal(0, 6, a.shape)
    exact, smooth = [], []
    for t in np.linspace(0, 1, 25):
        genes = np.clip((1 - t) * a + t * b, rep.lower, rep.upper)
        exact.append(model.measure_genes(rep, genes[None]).safety[0])
        path = rep.dense_path(genes)
        mid = 0.5 * (path[1:] + path[:-1])
        seg = np.sqrt((np.diff(path, axis=0) ** 2).sum(axis=1))
        i = np.clip(mid[:, 0].astype(int), 0, s.width - 1)
        j = np.clip(mid[:, 1].astype(int), 0, s.height - 1)
        v = field[j, i]
        smooth.append((v * seg).sum() / seg.sum() if s.safety == "visibility" else (v * seg).sum())
    rho = spearmanr(exact, smooth).statistic
    assert rho > 0.7, rho


def test_cell_interpolant_is_casadis_own_bspline_interpolant():
    """The refinement's fields: scipy's fitted spline evaluated by casadi is casadi's own cubic B-spline
    interpolant of the cell-centre values (through them, and equal everywhere on and just off the map)."""
    import casadi

    from hybridplan.refine.nlp import casadi_cell_interpolant

    values = load_scenario("case_b").grid.signed_distance
    h, w = values.shape
    ours = casadi_cell_interpolant("ours", values)
    theirs = casadi.interpolant("theirs", "bspline", [(np.arange(w) + 0.5).tolist(), (np.arange(h) + 0.5).tolist()],
                                values.T.ravel(order="F"))
    points = np.random.default_rng(5).uniform(-0.5, max(w, h) + 0.5, (2, 400))
    assert np.allclose(np.asarray(ours.map(400)(points)), np.asarray(theirs.map(400)(points)), rtol=0, atol=1e-9)
    centres = np.array([[3.5, 7.5, 20.5], [2.5, 11.5, 5.5]])
    assert np.allclose(np.asarray(ours.map(3)(centres)).ravel(), values[[2, 11, 5], [3, 7, 20]], atol=1e-12)


def test_maps_under_four_cells_across_get_interpolants_and_refine():
    """A cubic needs four samples per axis: narrower maps repeat their edge cells outside the map, and
    the interpolant still passes through every cell centre; refinement on a three-row map runs."""
    from hybridplan.refine.nlp import casadi_cell_interpolant

    values = np.arange(6.0).reshape(3, 2)  # 3 rows, 2 columns
    f = casadi_cell_interpolant("tiny", values)
    jj, ii = np.mgrid[0:3, 0:2]
    at_centres = np.asarray(f.map(6)(np.vstack([ii.ravel() + 0.5, jj.ravel() + 0.5]))).ravel()
    assert np.allclose(at_centres, values.ravel(), atol=1e-12)

    data = {"map": {"rows": ["........", "...@@...", "........"]}, "task": {"start": [0.5, 0.5], "goal": [7.5, 2.5]},
            "representation": {"kind": "bspline", "control_points": 3, "monotone": True}}
    s = scenario_from_dict(data, "three rows", None)
    rep, model = s.representation(), s.objective_model()
    genes = np.array([[2.5, 0.5, 5.5, 0.5, 6.5, 2.5]])  # under the obstacle, then up to the goal
    assert model.measure_genes(rep, genes).feasible[0]
    accepted, records = refine_members(s, genes, [0], RefineOptions())
    assert len(records) == 1 and len(accepted) == 1  # refinement does something here, not only runs
    before = model.natural(model.measure_genes(rep, genes))[0]
    for refined in accepted.values():
        m = model.measure_genes(rep, refined[None])
        assert m.feasible[0]
        after = model.natural(m)[0]
        assert np.any(after < before) and not np.any(after > before + 1e-9)  # better, here in both

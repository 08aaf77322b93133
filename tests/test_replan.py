"""`hybridplan replan`: a front repaired after the map changed, checked against the new map independently
(fine sampling of the written paths, tests/helpers.py) and against the previous front's own members."""

from __future__ import annotations

import json

import numpy as np
import pytest
from helpers import independent_crossings, movingai_scenario

from hybridplan.cli import main
from hybridplan.front import read_front
from hybridplan.io.maps import rows_to_occupancy
from hybridplan.replanning import scenario_of

SCENARIO = """name = "hall"
[map]
width = 40
height = 24
[task]
start = [1.5, 12.0]
goal = [38.5, 12.0]
[[obstacles]]
type = "rectangle"
min = [16.0, 8.0]
max = [24.0, 16.0]
[objectives]
potential_model = "inflation"
inflation_radius = 7.0
cost_scaling_factor = 0.4
[representation]
control_points = 8
[nsga2]
pop_size = 40
generations = 60
"""


@pytest.fixture(scope="module")
def previous(tmp_path_factory):
    """A front past a block (the default hybrid pipeline): its safer paths keep farther from the block."""
    folder = tmp_path_factory.mktemp("replan")
    (folder / "hall.toml").write_text(SCENARIO)
    out = folder / "before"
    assert main(["pipeline", str(folder / "hall.toml"), "--out", str(out), "--quiet", "--no-report"]) == 0
    data = json.loads((out / "front.json").read_text())
    assert len(data["solutions"]) >= 5
    return folder, out, data


def _cells_near(path: np.ndarray, cells: set[tuple[int, int]], margin: float) -> bool:
    """Whether the polyline comes within `margin` of any of the unit squares `cells` (by fine sampling)."""
    dense = np.vstack([a + np.linspace(0, 1, 50)[:, None] * (b - a) for a, b in zip(path[:-1], path[1:])])
    for i, j in cells:
        dx = np.maximum(np.maximum(i - dense[:, 0], 0), dense[:, 0] - (i + 1))
        dy = np.maximum(np.maximum(j - dense[:, 1], 0), dense[:, 1] - (j + 1))
        if (np.hypot(dx, dy) < margin).any():
            return True
    return False


def test_an_obstacle_on_the_shortest_path_is_avoided_and_an_untouched_member_is_kept(previous, capsys):
    folder, out, data = previous
    shortest = min(data["solutions"], key=lambda s: s["objectives"]["length"])
    path = np.array(shortest["path"])
    x, y = path[np.argmin(np.abs(path[:, 0] - 20.0))]  # where the shortest path passes the block's middle
    block = {(i, j) for i in range(int(x) - 1, int(x) + 2) for j in range(int(y) - 1, int(y) + 2)}
    change = folder / "block.toml"
    change.write_text("cells = " + json.dumps([[i + 0.5, j + 0.5] for i, j in sorted(block)]) + "\n")
    after = folder / "after"
    assert main(["replan", str(out), "--add-obstacles", str(change), "--out", str(after), "--quiet",
                 "--no-report"]) == 0
    new = json.loads((after / "front.json").read_text())
    occ = rows_to_occupancy(new["scenario"]["rows"], "front.json")
    assert all(occ[j, i] for i, j in block)  # the new map holds the block
    feasible = [s for s in new["solutions"] if s["feasible"]]
    assert len(feasible) >= 5
    for s in feasible:  # no written path enters an obstacle cell of the new map, the block's above all
        assert independent_crossings(np.array(s["path"]), occ) == 0
    # Members the block does not touch (a cell and more away) are kept exactly, with their class's label,
    # unless the new front dominates them; at least one is kept.
    untouched = [s for s in data["solutions"] if not _cells_near(np.array(s["path"]), block, 1.0)]
    assert untouched
    new_ctrl = {np.array(s["control_points"]).tobytes(): s for s in feasible}
    values = np.array([[s["objectives"]["length"], s["objectives"]["potential"]] for s in feasible])
    scenario = scenario_of(read_front(after / "front.json"), "front.json")
    kept = 0
    for s in untouched:
        same = new_ctrl.get(np.array(s["control_points"]).tobytes())
        if same is not None:
            kept += 1
            assert same["source"] == "seed:previous" and same["homotopy"] == s["homotopy"]
            assert same["objectives"]["length"] == pytest.approx(s["objectives"]["length"], rel=1e-9)
        else:  # scored on the new map (whose field the block changed around it), the front dominates it
            ctrl = np.array(s["control_points"])
            metrics = scenario.objective_model().measure_genes(scenario.representation(),
                                                               ctrl[None, 1:-1].reshape(1, -1))
            v = scenario.objective_model().natural(metrics)[0]
            assert ((values <= v).all(axis=1) & (values < v).any(axis=1)).any(), "an untouched member was lost"
    assert kept >= 1
    record = new["run"]["replan"]
    assert record["change"]["cells_added"] == len(block - {(i, j) for i, j in zip(*np.nonzero(
        rows_to_occupancy(data["scenario"]["rows"], "x").T))})
    assert record["members"]["kept"] + record["members"]["broken"] == len(data["solutions"])
    assert set(record["classes"]) == {s["homotopy"] for s in data["solutions"]}
    # the search ran where the previous run searched, and every member is at the front's own count
    assert record["budget"]["search_control_points"] == data["run"]["refinement"]["control_points"]["search"]
    counts = {len(s["control_points"]) for s in new["solutions"]}
    assert counts == {data["scenario"]["representation"]["control_points"] + 2}


def test_a_wall_that_leaves_no_route_is_refused_in_one_line(previous, capsys):
    folder, out, _ = previous
    wall = folder / "wall.toml"
    wall.write_text('[[obstacles]]\ntype = "rectangle"\nmin = [30.0, 0.0]\nmax = [31.0, 24.0]\n')
    capsys.readouterr()
    assert main(["replan", str(out), "--add-obstacles", str(wall), "--out", str(folder / "walled"), "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "cannot be reached" in err[0]


def test_closing_every_route_the_front_used_finds_another(previous):
    """A wall across the hall closes every route the front used; a gap is left at the bottom edge."""
    folder, out, data = previous
    change = folder / "close.toml"
    change.write_text('[[obstacles]]\ntype = "rectangle"\nmin = [20.0, 2.0]\nmax = [21.0, 24.0]\n')
    after = folder / "closed"
    assert main(["replan", str(out), "--add-obstacles", str(change), "--out", str(after), "--quiet",
                 "--no-report"]) == 0
    new = json.loads((after / "front.json").read_text())
    occ = rows_to_occupancy(new["scenario"]["rows"], "front.json")
    feasible = [s for s in new["solutions"] if s["feasible"]]
    assert feasible and all(independent_crossings(np.array(s["path"]), occ) == 0 for s in feasible)
    # every path goes through the gap, 0 <= y <= 2 at x = 20.5
    for s in feasible:
        p = np.array(s["path"])
        at = p[np.argmin(np.abs(p[:, 0] - 20.5))]
        assert 0.0 <= at[1] <= 2.0
    assert new["run"]["replan"]["members"]["kept"] == 0 and new["run"]["replan"]["seeded_because"]


def test_bad_replan_input_gets_one_line(previous, capsys, tmp_path):
    _, out, _ = previous
    small = tmp_path / "small.map"
    small.write_text("type octile\nheight 2\nwidth 2\nmap\n..\n..\n")
    ok = tmp_path / "ok.toml"
    ok.write_text("cells = [[1.5, 12.5]]\n")  # the new start's cell: a start in an obstacle
    for argv, words in ((["replan", str(out), "--map", str(small)], "same map size"),
                        (["replan", str(tmp_path), "--map", str(small)], "not a run folder"),
                        (["replan", str(out), "--add-obstacles", str(tmp_path / "none.toml")], "not a readable"),
                        (["replan", str(out), "--add-obstacles", str(ok), "--start", "a,b"], "--start"),
                        (["replan", str(out), "--add-obstacles", str(ok), "--start", "1.5,12.5"], "task.start")):
        capsys.readouterr()
        assert main(argv + ["--quiet", "--out", str(tmp_path / "o")]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and words in err[0], (argv, err)


def test_the_api_replans_from_a_front_and_a_new_array(previous):
    import hybridplan

    _, out, data = previous
    front = read_front(out / "front.json")
    occ = rows_to_occupancy(data["scenario"]["rows"], "front.json").copy()
    occ[0:3, 10] = True  # a few cells near the bottom edge, away from every path
    new = hybridplan.replan(front, occ, generations=10, refine=False)
    assert new.run["replan"]["change"]["cells_added"] == int(occ.sum() - rows_to_occupancy(
        data["scenario"]["rows"], "x").sum())
    assert new.run["generations"] == 10 and all(s.feasible for s in new.solutions)


def test_projection_onto_the_search_count_recovers_a_subdivided_curve_and_is_least_squares():
    from hybridplan.model.curves import Representation
    from hybridplan.replanning import project

    coarse = Representation("bspline", 6, (1.0, 2.0), (30.0, 20.0), 32, 24, False)
    rng = np.random.default_rng(3)
    genes = coarse.lower + rng.random((5, coarse.n_var)) * (coarse.upper - coarse.lower)
    fine, matrix = coarse.subdivided()
    fine_genes = (matrix[None] @ coarse.control_points(genes))[:, 1:-1].reshape(5, -1)
    # a fine curve that is a subdivided coarse one projects back onto that coarse one exactly
    assert np.allclose(project(fine, coarse, fine_genes), genes, atol=1e-9)
    # any other fine curve: no coarse curve is closer over the parameter (a perturbation is farther)
    other = np.clip(fine_genes + rng.normal(0, 0.5, fine_genes.shape), fine.lower, fine.upper)
    best = project(fine, coarse, other)
    u = np.linspace(0, 1, 400)

    target = fine.points(fine.control_points(other), u)

    def distance(coarse_genes):
        return ((coarse.points(coarse.control_points(coarse_genes), u) - target) ** 2).sum(axis=(1, 2))

    for _ in range(5):
        nudged = np.clip(best + rng.normal(0, 0.05, best.shape), coarse.lower, coarse.upper)
        assert (distance(best) <= distance(nudged) + 1e-9).all()


def test_seeds_go_only_to_the_lattice_paths_the_kept_members_do_not_dominate():
    from hybridplan.replanning import gaps
    from hybridplan.seeding.lattice_seeds import LatticePlans

    rng = np.random.default_rng(5)
    values = np.column_stack([np.linspace(10, 20, 30), rng.random(30)])
    plans = LatticePlans(values, tuple(np.full((2, 2), k, dtype=float) for k in range(30)), "exact", "potential",
                         0.0)
    kept = np.array([[12.0, 0.4], [15.0, 0.2]])
    left = gaps(plans, kept, ("min", "min"))
    undominated = [k for k in range(30) if not any((kept[:, 0] <= values[k, 0]) & (kept[:, 1] <= values[k, 1]))]
    assert [int(p[0, 0]) for p in left.polylines] == undominated and np.array_equal(left.values, values[undominated])
    assert 0 < len(undominated) < 30


def test_the_shortfall_is_the_share_of_the_new_front_the_kept_members_miss():
    from hybridplan.replanning import shortfall_share
    from hybridplan.seeding.lattice_seeds import LatticePlans

    plans = LatticePlans(np.array([[8.0, 6.0]]), (np.zeros((2, 2)),), "exact", "potential", 0.0)
    kept = np.array([[10.0, 5.0]])
    # at (20, 10): the kept member holds 10 x 5 = 50; with the lattice path, 12 x 4 + 10 x 1 = 58
    assert shortfall_share(kept, plans, (20.0, 10.0), ("min", "min")) == pytest.approx(1.0 - 50.0 / 58.0)
    assert shortfall_share(None, plans, (20.0, 10.0), ("min", "min")) == 1.0  # nothing kept
    empty = LatticePlans(np.zeros((0, 2)), (), "exact", "potential", 0.0)
    assert shortfall_share(kept, empty, (20.0, 10.0), ("min", "min")) == 0.0
    # a maximised safety (clearance): the same rectangles, mirrored
    assert shortfall_share(np.array([[10.0, 5.0]]), replace_values(plans, [[8.0, 4.0]]), (20.0, 0.0),
                           ("min", "max")) == pytest.approx(1.0 - 50.0 / 58.0)


def replace_values(plans, values):  # the same plans with other objective values
    from dataclasses import replace

    return replace(plans, values=np.array(values))


def test_the_search_starts_from_the_seeds_and_broken_members_not_the_kept_ones():
    from hybridplan.model.curves import Representation
    from hybridplan.replanning import _population

    rep = Representation("bspline", 3, (0.5, 0.5), (19.5, 9.5), 20, 10, False)
    genes = rep.lower + np.random.default_rng(4).random((10, rep.n_var)) * (rep.upper - rep.lower)
    seeds = np.full((2, rep.n_var), 4.5)
    rows, sources = _population(rep, genes, [0, 1, 2, 3], [4, 5, 6, 7, 8, 9], seeds, ["seed:lattice"] * 2, 12,
                                np.random.default_rng(1), 0.1)
    assert len(rows) == 12 and sources[:2] == ["seed:lattice"] * 2
    assert np.array_equal(rows[:2], seeds) and np.array_equal(rows[2:8], genes[4:10])
    kept_rows = {genes[k].tobytes() for k in range(4)}
    assert not any(r.tobytes() in kept_rows for r in rows)
    assert all(src.startswith("perturbed:") for src in sources[8:])
    # nothing broken and nothing to seed: the kept members
    rows, _ = _population(rep, genes, list(range(10)), [], np.zeros((0, rep.n_var)), [], 12,
                          np.random.default_rng(1), 0.1)
    assert np.array_equal(rows[:10], genes)


def test_the_seeds_of_a_class_the_search_lost_are_found_by_their_class():
    """One obstacle in the middle: a seed passing above it and one below; a front with only the upper class
    has lost the lower one's seed."""
    from hybridplan.model.curves import Representation
    from hybridplan.model.grid import Grid
    from hybridplan.replanning import _lost_class_seeds
    from hybridplan.seeding.homotopy import representative_points

    occ = np.zeros((20, 30), dtype=bool)
    occ[8:12, 13:17] = True
    centres = representative_points(Grid(occ))
    rep = Representation("bspline", 3, (0.5, 10.0), (29.5, 10.0), 30, 20, False)
    above = np.array([8.0, 17.0, 15.0, 18.0, 22.0, 17.0])
    below = np.array([8.0, 3.0, 15.0, 2.0, 22.0, 3.0])
    seeds = np.array([above, below, above + 0.3])

    class Member:  # what _lost_class_seeds reads of a front's solution
        def __init__(self, genes):
            self.path = rep.polyline(genes)

    assert _lost_class_seeds(rep, centres, seeds, (Member(above + 0.1),)) == [1]
    assert _lost_class_seeds(rep, centres, seeds, (Member(above), Member(below - 0.2))) == []
    assert _lost_class_seeds(rep, centres, seeds[:0], ()) == []


def test_fine_seeds_fit_where_the_search_count_cannot_and_each_is_feasible_in_its_class(test_data):
    """Where the search's points lie far apart along the lattice paths, a replan fits them at the front's
    count too (replanning.fine_fit_plans, fine_seeds). room-64-64-8 at 14 control points for a 96-cell route
    (7 cells a point): no fit clears the doors; at 27 (one subdivision) the fits hold, each feasible as
    written (checked independently), within the bound, and in the class of one of the fitted lattice paths."""
    from dataclasses import replace

    from hybridplan.replanning import (
        NOTHING_KEPT_FINE_MEMBERS,
        REPLAN_FIT_ROUNDS,
        REPLAN_REFITS,
        fine_fit_plans,
        fine_seeds,
    )
    from hybridplan.seeding.homotopy import representative_points, signature
    from hybridplan.seeding.lattice_seeds import lattice_plans
    from hybridplan.seeding.stage import fit_lattice

    coarse = movingai_scenario(test_data, "room-64-64-8", 14)
    fine = replace(coarse, control_points=27)
    plans = lattice_plans(coarse)
    _, fits = fit_lattice(coarse, plans, 8, REPLAN_FIT_ROUNDS, tighten=True, refit_steps=REPLAN_REFITS)
    assert not any(f.feasible or f.tightened is not None for f in fits)  # the premise: the count cannot follow
    assert fine_fit_plans(plans, set(), coarse.representation().n_free, representative_points(coarse.grid)) \
        is not None  # nothing kept: the rule fits them all at the front's count

    genes = fine_seeds(fine, plans, NOTHING_KEPT_FINE_MEMBERS)
    rep, model = fine.representation(), fine.objective_model()
    assert genes.shape[1] == rep.n_var and 2 <= len(genes) <= NOTHING_KEPT_FINE_MEMBERS
    centres = representative_points(fine.grid)
    classes = {signature(plans.polylines[k], centres) for k in plans.spread(NOTHING_KEPT_FINE_MEMBERS)}
    for g in genes:
        path = rep.polyline(g)
        assert independent_crossings(path, fine.grid.occupancy) == 0 and model.certify(path)
        assert rep.max_curvature(g[None])[0] <= model.max_curvature
        assert signature(path, centres) in classes


def test_a_new_class_is_fitted_at_the_front_count_only_where_the_search_count_is_coarse_along_it():
    """replanning.fine_fit_plans: where members are kept, the lattice paths of the classes no kept member has
    (here: below the block, where every kept member passes above), and only when the search's points lie
    more than COARSE_SEARCH_SPACING cells apart along them; where nothing is kept, the whole lattice front
    under the same spacing rule."""
    from hybridplan.model.grid import Grid
    from hybridplan.replanning import COARSE_SEARCH_SPACING, fine_fit_plans
    from hybridplan.seeding.homotopy import representative_points, signature
    from hybridplan.seeding.lattice_seeds import LatticePlans
    from hybridplan.seeding.stage import polyline_length

    occ = np.zeros((24, 40), dtype=bool)
    occ[8:16, 16:24] = True  # the hall's block
    grid = Grid(occ)
    start, goal = (1.5, 12.0), (38.5, 12.0)

    def around(y: float) -> np.ndarray:  # start, past the block at height y, goal
        return np.array([start, (15.0, y), (25.0, y), goal])

    centres = representative_points(grid)
    kept = {signature(around(y), centres) for y in (18.0, 20.0)}  # the kept members' classes: above the block
    heights = [17.0, 6.0, 21.0, 3.0]  # above, below, above, below
    plans = LatticePlans(np.array([[40.0 + k, 5.0 - k] for k in range(4)]), tuple(map(around, heights)),
                         "exact", "potential", 0.0)
    shortest_below = min(polyline_length(around(y)) for y in heights if y < 8.0)
    coarse = int(shortest_below / COARSE_SEARCH_SPACING) - 2  # points more than the spacing apart
    fine = int(shortest_below / COARSE_SEARCH_SPACING) + 1

    new = fine_fit_plans(plans, kept, coarse, centres)
    assert new is not None
    below = [k for k, y in enumerate(heights) if y < 8.0]
    assert [p[1, 1] for p in new.polylines] == [heights[k] for k in below]
    assert np.array_equal(new.values, plans.values[below])
    assert fine_fit_plans(plans, kept, fine, centres) is None
    # every kept member's class among the plans: nothing new to fit however coarse the search
    assert fine_fit_plans(plans.subset([0, 2]), kept, coarse, centres) is None
    # nothing kept: all the plans, where the search's points lie far apart along the shortest of them
    shortest = min(polyline_length(p) for p in plans.polylines)
    everything = fine_fit_plans(plans, set(), int(shortest / COARSE_SEARCH_SPACING) - 2, centres)
    assert everything is not None and np.array_equal(everything.values, plans.values)
    assert fine_fit_plans(plans, set(), int(shortest / COARSE_SEARCH_SPACING) + 1, centres) is None


def test_the_short_end_is_fitted_at_the_front_count_only_when_the_change_took_it():
    """replanning.short_end_plan: of the lattice paths no kept member dominates, the shortest, when it is
    shorter than every kept member (a block on the shortest path took the front's short end), else none."""
    from hybridplan.replanning import short_end_plan
    from hybridplan.seeding.lattice_seeds import LatticePlans

    line = np.array([[0.5, 0.5], [10.5, 0.5]])
    plans = LatticePlans(np.array([[40.0, 6.0], [41.0, 5.0], [45.0, 3.0]]), (line, line + 1.0, line + 2.0),
                         "exact", "potential", 0.0)
    kept = np.array([[42.0, 4.0], [50.0, 1.0]])
    short = short_end_plan(plans, kept)
    assert short is not None and np.array_equal(short.values, plans.values[:1])
    assert np.array_equal(short.polylines[0], plans.polylines[0])
    # a kept member as short as the shortest plan: the short end is the kept front's
    assert short_end_plan(plans, np.array([[40.0, 7.0], [50.0, 1.0]])) is None
    assert short_end_plan(plans.subset([]), kept) is None


def test_a_chain_of_replans_keeps_the_size_of_the_front_it_started_from(previous):
    """A change can shrink a front to one member (a corridor opened onto a path that dominates every other);
    the next change, breaking that member, may grow the front back to the size of the run the chain started
    from (run.replan.budget.full_size), not only to the previous front's one."""
    from dataclasses import replace

    import hybridplan

    _, out, data = previous
    front = read_front(out / "front.json")
    one = replace(front, solutions=front.solutions[:1])
    occ = rows_to_occupancy(data["scenario"]["rows"], "front.json").copy()
    i, j = np.floor(one.solutions[0].path[len(one.solutions[0].path) // 2]).astype(int)
    occ[j - 1:j + 2, i - 1:i + 2] = True  # a block on the one member's path: nothing is kept
    chained = replace(one, run={**one.run, "replan": {"budget": {"full_size": len(front.solutions)}}})
    grown = hybridplan.replan(chained, occ)
    assert grown.run["replan"]["members"]["kept"] == 0 and all(s.feasible for s in grown.solutions)
    assert 1 < len(grown.solutions) <= len(front.solutions)
    assert grown.run["replan"]["budget"]["full_size"] == len(front.solutions)
    # a first replan of a one-member front: its own size
    first = hybridplan.replan(one, occ)
    assert len(first.solutions) == 1 and first.run["replan"]["budget"]["full_size"] == 1


def test_a_replan_moves_a_derived_reference_beyond_the_new_maps_lattice_paths(previous):
    """replanning.reference_over: a derived reference point moves to 10% beyond the new map's lattice paths
    in each objective where one lies beyond it, and stays elsewhere; a point the scenario file gave, and a
    measure's known worst (the clearance's: the vehicle's radius), stay as they are."""
    from dataclasses import replace

    from hybridplan.replanning import REFERENCE_EXTENDED, reference_over
    from hybridplan.seeding.lattice_seeds import LatticePlans

    _, out, _ = previous
    scen = scenario_of(read_front(out / "front.json"), "front")
    assert scen.reference_source != "the scenario file"
    length, potential = scen.hv_reference()
    paths = (np.zeros((2, 2)), np.zeros((2, 2)))
    # one path longer than the reference, every potential inside it
    plans = LatticePlans(np.array([[0.5 * length, 0.5 * potential], [1.5 * length, 0.2 * potential]]), paths,
                         "exact", "potential", 0.0)
    moved = reference_over(scen, plans)
    assert moved.hv_reference() == pytest.approx((1.1 * 1.5 * length, potential))
    assert moved.reference_source.endswith(REFERENCE_EXTENDED)
    again = reference_over(moved, replace(plans, values=plans.values * np.array([[1.0, 3.0]])))
    assert again.hv_reference() == pytest.approx((1.1 * 1.5 * length, 1.1 * 3.0 * 0.5 * potential))
    assert again.reference_source.count(REFERENCE_EXTENDED) == 1  # said once, however long the chain
    inside = replace(plans, values=plans.values * np.array([[0.5, 1.0]]))
    assert reference_over(scen, inside) is scen
    given = replace(scen, reference_source="the scenario file")
    assert reference_over(given, plans) is given
    # a maximised clearance: its reference is the vehicle's radius whatever the paths keep
    clear = replace(scen, measures=("clearance",), reference_point=(length, 0.0))
    widths = LatticePlans(np.array([[1.5 * length, 0.4], [0.5 * length, 0.9]]), paths, "exact", "clearance", 0.0)
    assert reference_over(clear, widths).hv_reference() == pytest.approx((1.1 * 1.5 * length, 0.0))

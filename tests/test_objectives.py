"""The objective module against hand-worked values, an independent fine-sampling reference, and properties."""

from __future__ import annotations

import numpy as np
import pytest
from helpers import cells_touched_by_sampling, independent_crossings
from hypothesis import given, settings
from hypothesis import strategies as st

from hybridplan.io.maps import rows_to_occupancy
from hybridplan.io.scenario_file import load_scenario
from hybridplan.model.curves import Representation
from hybridplan.model.grid import Grid
from hybridplan.model.objectives import ObjectiveModel

TINY = Grid(rows_to_occupancy(["....", ".@..", "...."], "tiny"))  # one obstacle at cell (1, 1)


def line(*points, step=0.05):
    pts = [np.asarray(points[0], dtype=float)]
    for a, b in zip(points[:-1], points[1:]):
        a, b = np.asarray(a, float), np.asarray(b, float)
        n = max(int(np.ceil(np.linalg.norm(b - a) / step)), 1)
        pts.extend(a + (b - a) * t for t in np.arange(1, n + 1) / n)
    return np.array(pts)[None]


def measure(path, safety, grid=TINY):
    return ObjectiveModel(grid, safety).measure_paths(path)


def test_straight_path_below_the_obstacle_by_hand():
    path = line((0.5, 0.5), (3.5, 0.5))
    m = measure(path, "potential")
    assert m.length[0] == pytest.approx(3.0)
    # cells (0,0) 0.5 long, (1,0) 1, (2,0) 1 each at P = 0.15; (3,0) 0.5 at P = 0.
    assert m.safety[0] == pytest.approx(0.15 * 2.5)
    assert m.crossings[0] == 0 and m.overshoot[0] == 0.0
    assert measure(path, "hindrance").safety[0] == 1  # the one obstacle, counted once
    vis = measure(path, "visibility").safety[0]
    assert vis == pytest.approx(TINY.visibility[0, :].mean())


def test_path_through_the_obstacle_counts_one_crossing_and_its_potential():
    m = measure(line((0.5, 1.5), (3.5, 1.5)), "potential")
    assert m.crossings[0] == 1
    assert m.safety[0] == pytest.approx(0.15 * 1.5 + 1.0 * 1.0)  # (0,1) 0.5 + (2,1) 1 at 0.15; (1,1) 1 at 1.0
    assert not m.feasible[0]


def test_overshoot_is_length_off_the_map():
    m = measure(line((0.5, 0.5), (-1.0, 0.5), (0.5, 0.5)), "potential")
    assert m.length[0] == pytest.approx(3.0)
    assert m.overshoot[0] == pytest.approx(2.0)
    assert m.crossings[0] == 0


def test_touching_an_obstacle_corner_is_not_a_crossing():
    # y = x + 1 passes exactly through (1, 2), the top-left corner of obstacle cell (1, 1).
    m = measure(np.array([[[0.5, 1.5], [1.5, 2.5]]]), "potential")
    assert m.crossings[0] == 0
    assert m.length[0] == pytest.approx(np.sqrt(2))


def test_hindrance_counts_each_obstacle_once_for_the_whole_path():
    grid = Grid(rows_to_occupancy(["@...@", ".....", "@...@"], "h"))
    m = measure(line((0.5, 1.5), (4.5, 1.5)), "hindrance", grid)
    assert m.safety[0] == 4
    back_and_forth = measure(line((0.5, 1.5), (4.5, 1.5), (0.5, 1.5)), "hindrance", grid)
    assert back_and_forth.safety[0] == 4


def fine_reference(path, grid, step=0.001):
    """Plain reference: points every `step`, each step's length given to the cell of its midpoint."""
    h, w = grid.occupancy.shape
    length = potential = 0.0
    for a, b in zip(path[:-1], path[1:]):
        seg = np.linalg.norm(b - a)
        n = max(int(np.ceil(seg / step)), 1)
        mids = a + ((np.arange(n) + 0.5) / n)[:, None] * (b - a)
        ij = np.floor(mids).astype(int)
        inside = (ij[:, 0] >= 0) & (ij[:, 0] < w) & (ij[:, 1] >= 0) & (ij[:, 1] < h)
        length += seg
        potential += (seg / n) * grid.potential[ij[inside, 1], ij[inside, 0]].sum()
    return length, potential


@pytest.mark.parametrize("name", ["case_a", "case_b", "case_e"])
def test_exact_scoring_matches_a_fine_independent_reference(name):
    scen = load_scenario(name)
    rep = scen.representation()
    model = scen.objective_model()
    rng = np.random.default_rng(7)
    genes = rep.lower + rng.random((6, rep.n_var)) * (rep.upper - rep.lower)
    metrics = model.measure_genes(rep, genes)
    for k in range(len(genes)):
        path = rep.dense_path(genes[k])
        length, potential = fine_reference(path, scen.grid)
        assert metrics.length[k] == pytest.approx(length, rel=1e-3)
        assert metrics.safety[k] == pytest.approx(potential, rel=2e-3, abs=1e-3)
        assert metrics.crossings[k] == independent_crossings(path, scen.grid.occupancy)


paths_strategy = st.lists(st.tuples(st.floats(-2, 18), st.floats(-2, 18)), min_size=2, max_size=6)


@settings(max_examples=40, deadline=None)
@given(points=paths_strategy, safety=st.sampled_from(["potential", "hindrance", "visibility"]))
def test_batch_and_single_path_scoring_agree(points, safety):
    scen = load_scenario("case_a")
    model = ObjectiveModel(scen.grid, safety)
    single = line(*points)
    other = line((0.5, 0.5), (15.5, 15.5))
    n = max(single.shape[1], other.shape[1])
    pad = lambda p: np.concatenate([p, np.repeat(p[:, -1:], n - p.shape[1], axis=1)], axis=1)  # noqa: E731
    batch = np.concatenate([pad(other), pad(single)])
    a, b = model.measure_paths(single), model.measure_paths(batch)
    assert b.length[1] == pytest.approx(a.length[0])
    assert b.safety[1] == pytest.approx(a.safety[0])
    assert b.crossings[1] == a.crossings[0]
    assert b.overshoot[1] == pytest.approx(a.overshoot[0])
    assert b.length[1] == pytest.approx(np.linalg.norm(np.diff(single[0], axis=0), axis=1).sum())


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 10_000), name=st.sampled_from(["case_a", "case_c", "case_d"]))
def test_finer_sampling_changes_values_by_less_than_a_stated_tolerance(seed, name):
    """Sampling at 0.05 (the contract) and at 0.01 give length within 0.1% and potential within 0.5%."""
    scen = load_scenario(name)
    rep = scen.representation()
    model = ObjectiveModel(scen.grid, "potential")
    genes = rep.lower + np.random.default_rng(seed).random((1, rep.n_var)) * (rep.upper - rep.lower)
    coarse = model.measure_genes(rep, genes, spacing=0.05)
    fine = model.measure_genes(rep, genes, spacing=0.01)
    assert coarse.length[0] == pytest.approx(fine.length[0], rel=1e-3)
    assert coarse.safety[0] == pytest.approx(fine.safety[0], rel=5e-3, abs=1e-3)


def test_visited_cells_match_fine_sampling():
    scen = load_scenario("case_d")
    rep = scen.representation()
    genes = rep.lower + np.random.default_rng(3).random((1, rep.n_var)) * (rep.upper - rep.lower)
    path = rep.dense_path(genes[0])
    # 0.0002 apart: this path clips one cell's corner by less than the helper's default 0.002
    visited = {c for c in cells_touched_by_sampling(path, 0.0002) if 0 <= c[0] < 32 and 0 <= c[1] < 32}
    vis = ObjectiveModel(scen.grid, "visibility").measure_paths(path[None]).safety[0]
    assert vis == pytest.approx(np.mean([scen.grid.visibility[j, i] for i, j in visited]), rel=1e-9)


def test_penalty_and_constraint_modes():
    rep = Representation("bspline", 2, (0.5, 0.5), (3.5, 0.5), 4, 3, monotone=True)
    genes = np.array([[1.5, 1.5, 2.5, 1.5], [1.5, 0.5, 2.5, 0.5]])  # through the obstacle; along the bottom row
    pen = ObjectiveModel(TINY, "potential", "penalty", 100.0)
    m = pen.measure_genes(rep, genes)
    assert m.crossings[0] == 1 and not m.feasible[0]
    assert m.feasible[1]
    f = pen.penalised(m)
    assert f[0, 0] == pytest.approx(m.length[0] + 100.0 * (m.crossings[0] + m.overshoot[0]))
    con = ObjectiveModel(TINY, "potential", "constraint", 100.0)
    assert np.allclose(con.penalised(m), con.minimised(m))
    vis = ObjectiveModel(TINY, "visibility")
    mv = vis.measure_genes(rep, genes)
    assert np.allclose(vis.minimised(mv)[:, 1], -mv.safety)


def test_hindrance_with_a_two_cell_neighbourhood_by_hand():
    # Obstacles at (1, 1) and (4, 1). A straight path along row 3 (y = 3.5) from x = 0.5 to 2.5 visits
    # cells (0, 3), (1, 3), (2, 3). With neighbourhood 2 (5 x 5 boxes), (1, 1) is within 2 of all three,
    # (4, 1) of (2, 3) alone: 2 distinct obstacles. With neighbourhood 1 none is near: 0.
    from hybridplan.model.grid import FieldConstants

    occ = rows_to_occupancy(["......", "......", "......", ".@..@.", "......"], "h2")
    assert occ[1, 1] and occ[1, 4] and occ.sum() == 2
    path = line((0.5, 3.5), (2.5, 3.5))
    wide = Grid(occ, FieldConstants(neighbourhood=2))
    assert measure(path, "hindrance", wide).safety[0] == 2
    assert measure(path, "hindrance", Grid(occ)).safety[0] == 0

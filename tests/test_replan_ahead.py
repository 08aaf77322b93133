"""replan_ahead.WorkAhead: a replan's work made in the process beside its seeding and search (the seeding's lattice
fits, the fits at the front's count, the refined lattice's corridor paths and their fits) is the work made here,
to the bit, whichever side makes each piece."""

from __future__ import annotations

import time
from dataclasses import replace
from functools import partial

import numpy as np
import pytest
from helpers import movingai_scenario
from threadpoolctl import threadpool_limits

from hybridplan.replan_ahead import CORRIDORS, FINE_SEEDS, WorkAhead
from hybridplan.replanning import (
    FINE_REFITS,
    NOTHING_KEPT_FINE_MEMBERS,
    REPLAN_FINE_LATTICE_PLANS,
    REPLAN_FIT_ROUNDS,
    REPLAN_LATTICE_MEMBERS,
    REPLAN_REFITS,
    fine_seeds,
)
from hybridplan.seeding.fine_lattice import MemberFitter, fine_lattice_plans
from hybridplan.seeding.lattice_seeds import lattice_plans
from hybridplan.seeding.stage import LatticeFitter, fit_lattice


@pytest.fixture(scope="module")
def task(test_data):
    """room-64-64-8's lattice paths searched at 14 control points (7 cells apart along its 96-cell route: a
    replan's fine seeds run), the fine work at 53 (two subdivisions: most corridor paths' fits hold), and that
    work made here, piece by piece."""
    coarse = movingai_scenario(test_data, "room-64-64-8", 14)
    fine = replace(coarse, control_points=53)
    plans = lattice_plans(coarse)
    with threadpool_limits(limits=1, user_api="blas"):
        _, seed_fits = fit_lattice(coarse, plans, REPLAN_LATTICE_MEMBERS, REPLAN_FIT_ROUNDS, True, REPLAN_REFITS)
        seeds = fine_seeds(fine, plans, NOTHING_KEPT_FINE_MEMBERS)
        paths = fine_lattice_plans(fine, plans, None, supported=False)
        fitter = MemberFitter(fine, FINE_REFITS)
        fits = [fitter.fit(polyline) for polyline in paths.polylines]
    return coarse, fine, plans, (seeds, paths, fits), seed_fits


def _seed_fits(coarse, plans) -> LatticeFitter:
    return LatticeFitter(coarse, plans, REPLAN_LATTICE_MEMBERS, REPLAN_FIT_ROUNDS, True, REPLAN_REFITS)


def _ahead(coarse, fine, plans, corridor_fits: int = REPLAN_FINE_LATTICE_PLANS) -> WorkAhead:
    fine_work = partial(fine_seeds, fine, plans, NOTHING_KEPT_FINE_MEMBERS)
    return WorkAhead(fine, plans, _seed_fits(coarse, plans), fine_work, corridor_fits, None, fine.hv_reference(),
                     FINE_REFITS)


def _chain_starts(fits: list) -> list[int]:
    """The margin fit_lattice starts each fit at: the one the fit before needed, where it held."""
    starts, first = [], 1
    for fit in fits:
        starts.append(first)
        if fit.feasible and fit.same_class:
            first = max(1, fit.retries)
    return starts


def _same_fits(a: list, b: list) -> bool:
    return len(a) == len(b) and all(np.array_equal(x.genes, y.genes) and x.retries == y.retries
                                    and x.feasible == y.feasible for x, y in zip(a, b))


def _taken(ahead: WorkAhead, count: int) -> tuple:
    """Every piece, as the replan takes them."""
    seeds, paths = ahead.fine_seeds(), ahead.corridor_paths()
    return seeds, paths, ahead.members(list(range(count)))


def _same(made: tuple, expected: tuple) -> bool:
    seeds, paths, members = made
    want_seeds, want_paths, fits = expected
    return (np.array_equal(seeds, want_seeds) and np.array_equal(paths.values, want_paths.values)
            and len(paths.polylines) == len(want_paths.polylines)
            and all(np.array_equal(a, b) for a, b in zip(paths.polylines, want_paths.polylines))
            and np.array_equal(members, np.array([g for g in fits if g is not None]).reshape(len(members), -1)))


def test_the_work_made_beside_is_the_work_made_here(task):
    """Left to claim what it will (the seeding's fits from the last back, the fine seeds, the corridor paths, fits
    of at most `corridor_fits` of them, here 3), the process makes each piece as it is made here; the replan makes
    the rest itself."""
    coarse, fine, plans, expected, seed_fits = task
    count = len(expected[1].polylines)
    assert count > 3 and sum(g is not None for g in expected[2]) > 3  # the premise: fits it leaves to the replan
    starts = _chain_starts(seed_fits)
    assert 1 in starts  # the premise: fits the seeding starts at the first margin, where it takes the process's
    ahead = _ahead(coarse, fine, plans, 3)
    try:
        deadline = time.perf_counter() + 120
        while not any(ahead.claims.taken(("member", k)) for k in range(count)) and time.perf_counter() < deadline:
            time.sleep(0.01)  # until it is fitting the corridor paths: all else it will make is claimed
        with threadpool_limits(limits=1, user_api="blas"):
            _, fits = fit_lattice(coarse, plans, REPLAN_LATTICE_MEMBERS, REPLAN_FIT_ROUNDS, True, REPLAN_REFITS,
                                  ahead.seed_fit)
        made = _taken(ahead, count)
    finally:
        ahead.close()
    assert {FINE_SEEDS, CORRIDORS} <= ahead.beside
    # it claimed all but the first (the seeding's own) before the seeding began, and the seeding took those its
    # chain starts at the first margin
    assert ahead.beside_count("seed fit") == starts[1:].count(1)
    assert 1 <= ahead.beside_count("member") <= 3
    assert _same_fits(fits, seed_fits) and _same(made, expected)


def test_a_seeding_fit_made_beside_from_the_first_margin_is_not_taken_for_a_later_one(task):
    """The process makes the seeding's fits from the first margin; where the seeding's chain would start one at a
    later margin, the seeding makes it itself."""
    coarse, fine, plans, _, seed_fits = task
    ahead = _ahead(coarse, fine, plans)
    try:
        deadline = time.perf_counter() + 120
        last = ("seed fit", len(seed_fits) - 1)
        while not ahead.claims.taken(last) and time.perf_counter() < deadline:
            time.sleep(0.01)
        assert ahead.seed_fit(len(seed_fits) - 1, 2) is None  # claimed beside, but from the first margin
        fit = ahead.seed_fit(len(seed_fits) - 1, 1)
    finally:
        ahead.close()
    with threadpool_limits(limits=1, user_api="blas"):
        expected = _seed_fits(coarse, plans).fit(len(seed_fits) - 1)  # the last plan's fit from the first margin
    assert fit is not None and _same_fits([fit], [expected])


def test_work_the_process_claimed_but_never_sent_is_made_here(task, monkeypatch):
    """Pieces the process claimed and never sent (it ended: failed, killed) are made by the replan itself: the same
    work, none said to be made beside."""
    def claims_and_ends(ahead, sent):
        for piece in (FINE_SEEDS, CORRIDORS, ("member", 0), ("seed fit", 0)):
            ahead.claims.claim(piece)

    monkeypatch.setattr(WorkAhead, "_work_to_pipe", claims_and_ends)
    coarse, fine, plans, expected, seed_fits = task
    ahead = _ahead(coarse, fine, plans)
    try:
        ahead.process.join()
        assert ahead.claims.taken(FINE_SEEDS) and ahead.claims.taken(("member", 0))
        assert ahead.seed_fit(0, 1) is None  # the seeding makes it
        made = _taken(ahead, len(expected[1].polylines))
    finally:
        ahead.close()
    assert ahead.beside == set() and _same(made, expected)


def test_no_process_is_forked_without_fine_work(task):
    """The process beside costs a replan its copied pages: it is forked only for fine seeds or corridor paths, and
    the corridors need two lattice paths or more (one is searched at the trade-off of its neighbours)."""
    coarse, fine, plans, _, _ = task
    one_path = plans.subset([0])
    for ahead in (WorkAhead(fine, plans, _seed_fits(coarse, plans), None, 0, None, fine.hv_reference(), FINE_REFITS),
                  WorkAhead(fine, one_path, _seed_fits(coarse, one_path), None, REPLAN_FINE_LATTICE_PLANS, None,
                            fine.hv_reference(), FINE_REFITS)):
        assert ahead.process is None and ahead.seed_fit(0, 1) is None  # the seeding makes its fits
        ahead.close()
    with_corridors = WorkAhead(fine, plans, None, None, REPLAN_FINE_LATTICE_PLANS, None, fine.hv_reference(),
                               FINE_REFITS)
    try:
        assert with_corridors.process is not None
    finally:
        with_corridors.close()

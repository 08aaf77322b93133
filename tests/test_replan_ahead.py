"""replan_ahead.FineWorkAhead: a replan's fine work (the fits at the front's count, the refined lattice's corridor
paths and their fits) made in the process beside the search is the work made here, to the bit, whichever side
makes each piece."""

from __future__ import annotations

import time
from dataclasses import replace
from functools import partial

import numpy as np
import pytest
from helpers import movingai_scenario
from threadpoolctl import threadpool_limits

from hybridplan.replan_ahead import CORRIDORS, FINE_SEEDS, FineWorkAhead
from hybridplan.replanning import FINE_REFITS, NOTHING_KEPT_FINE_MEMBERS, REPLAN_FINE_LATTICE_PLANS, fine_seeds
from hybridplan.seeding.fine_lattice import MemberFitter, fine_lattice_plans
from hybridplan.seeding.lattice_seeds import lattice_plans


@pytest.fixture(scope="module")
def task(test_data):
    """room-64-64-8's lattice paths searched at 14 control points (7 cells apart along its 96-cell route: a
    replan's fine seeds run), the fine work at 53 (two subdivisions: most corridor paths' fits hold), and that
    work made here, piece by piece."""
    coarse = movingai_scenario(test_data, "room-64-64-8", 14)
    fine = replace(coarse, control_points=53)
    plans = lattice_plans(coarse)
    with threadpool_limits(limits=1, user_api="blas"):
        seeds = fine_seeds(fine, plans, NOTHING_KEPT_FINE_MEMBERS)
        paths = fine_lattice_plans(fine, plans, None, supported=False)
        fitter = MemberFitter(fine, FINE_REFITS)
        fits = [fitter.fit(polyline) for polyline in paths.polylines]
    return fine, plans, (seeds, paths, fits)


def _ahead(fine, plans, corridor_fits: int = REPLAN_FINE_LATTICE_PLANS) -> FineWorkAhead:
    return FineWorkAhead(fine, plans, partial(fine_seeds, fine, plans, NOTHING_KEPT_FINE_MEMBERS),
                         corridor_fits, None, fine.hv_reference(), FINE_REFITS)


def _taken(ahead: FineWorkAhead, count: int) -> tuple:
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


def test_the_fine_work_made_beside_is_the_work_made_here(task):
    """Left to claim what it will (the fine seeds, the corridor paths, fits of at most `corridor_fits` of them,
    here 3), the process makes each piece as it is made here; the replan makes the rest itself."""
    fine, plans, expected = task
    count = len(expected[1].polylines)
    assert count > 3 and sum(g is not None for g in expected[2]) > 3  # the premise: fits it leaves to the replan
    ahead = _ahead(fine, plans, 3)
    try:
        deadline = time.perf_counter() + 120
        while not any(ahead.claims.taken(2 + k) for k in range(count)) and time.perf_counter() < deadline:
            time.sleep(0.01)
        made = _taken(ahead, count)
    finally:
        ahead.close()
    assert {FINE_SEEDS, CORRIDORS} <= ahead.beside
    assert 1 <= ahead.members_beside() <= 3
    assert _same(made, expected)


def test_fine_work_the_process_claimed_but_never_sent_is_made_here(task, monkeypatch):
    """Pieces the process claimed and never sent (it ended: failed, killed) are made by the replan itself: the same
    work, none said to be made beside."""
    def claims_and_ends(ahead, sent):
        for piece in (FINE_SEEDS, CORRIDORS, 2):
            ahead.claims.claim(piece)

    monkeypatch.setattr(FineWorkAhead, "_work_to_pipe", claims_and_ends)
    fine, plans, expected = task
    ahead = _ahead(fine, plans)
    try:
        ahead.process.join()
        assert ahead.claims.taken(FINE_SEEDS) and ahead.claims.taken(2)
        made = _taken(ahead, len(expected[1].polylines))
    finally:
        ahead.close()
    assert ahead.beside == set() and _same(made, expected)

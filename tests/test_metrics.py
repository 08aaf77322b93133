"""Non-dominated filtering and hypervolume against values by hand."""

from __future__ import annotations

import numpy as np
import pytest

from hybridplan.model.metrics import hypervolume_2d, non_dominated, to_minimised


def test_non_dominated_by_hand():
    f = np.array([[1, 5], [2, 3], [3, 4], [4, 1], [2, 3], [5, 0.5]])
    assert sorted(non_dominated(f).tolist()) in ([0, 1, 3, 5], [0, 3, 4, 5])


def test_hypervolume_by_hand():
    # Staircase of (1,3), (2,2), (3,1) under reference (4,4): 3*1 + 2*1 + 1*1 + ... = 6.
    assert hypervolume_2d(np.array([[1, 3], [2, 2], [3, 1]]), (4, 4)) == pytest.approx(6.0)
    assert hypervolume_2d(np.array([[1, 3], [2, 2], [3, 1], [3, 3]]), (4, 4)) == pytest.approx(6.0)
    assert hypervolume_2d(np.array([[5, 5]]), (4, 4)) == 0.0
    assert hypervolume_2d(np.zeros((0, 2)), (4, 4)) == 0.0


def test_maximised_objectives_are_negated():
    assert to_minimised(np.array([[1.0, 2.0]]), ("min", "max")).tolist() == [[1.0, -2.0]]


def test_natural_hypervolume_converts_values_and_reference_alike():
    from hybridplan.model.metrics import natural_hypervolume

    # visibility is maximised: (length 1, vis 3) with reference (4, 0) covers 3 x 3.
    assert natural_hypervolume([[1.0, 3.0]], ("min", "max"), (4.0, 0.0)) == pytest.approx(9.0)
    assert natural_hypervolume([[1, 3], [2, 2], [3, 1]], ("min", "min"), (4, 4)) == pytest.approx(6.0)
    assert natural_hypervolume([], ("min", "min"), (4, 4)) == 0.0


def test_three_objective_hypervolume_by_hand():
    from hybridplan.model.metrics import hypervolume

    # One point: a box. Two points: the union of two boxes, by inclusion-exclusion.
    assert hypervolume(np.array([[1.0, 2.0, 3.0]]), (4, 4, 4)) == pytest.approx(3 * 2 * 1)
    a, b = np.array([1.0, 3.0, 2.0]), np.array([3.0, 1.0, 1.0])
    both = np.prod(4 - a) + np.prod(4 - b) - np.prod(4 - np.maximum(a, b))
    assert hypervolume(np.array([a, b]), (4, 4, 4)) == pytest.approx(both)
    # A dominated point and a point beyond the reference add nothing.
    assert hypervolume(np.array([a, b, [3.5, 3.5, 3.5], [0.0, 0.0, 5.0]]), (4, 4, 4)) == pytest.approx(both)


def test_three_objective_hypervolume_agrees_with_pymoo():
    from pymoo.indicators.hv import HV

    from hybridplan.model.metrics import hypervolume

    rng = np.random.default_rng(3)
    for trial in range(20):
        n = int(rng.integers(1, 40))
        f = rng.random((n, 3))
        if trial % 2:  # a front-like set on a sphere, where few points are dominated
            f = np.abs(rng.normal(size=(n, 3)))
            f = 1.0 - f / np.linalg.norm(f, axis=1, keepdims=True)
        ref = np.array([1.1, 1.2, 1.05])
        assert hypervolume(f, ref) == pytest.approx(HV(ref_point=ref)(f), rel=1e-9, abs=1e-12)


def test_non_dominated_in_three_objectives_matches_brute_force():
    rng = np.random.default_rng(5)
    for _ in range(20):
        f = rng.integers(0, 6, size=(int(rng.integers(1, 50)), 3)).astype(float)  # many ties and duplicates
        kept = non_dominated(f)
        dominated = [any(np.all(g <= row) and np.any(g < row) for g in f) for row in f]
        # every kept row is non-dominated, and every non-dominated row is kept or has an identical kept row
        assert not any(dominated[k] for k in kept)
        kept_rows = {tuple(f[k]) for k in kept}
        assert len(kept_rows) == len(kept)  # duplicates once
        assert kept_rows == {tuple(row) for row, d in zip(f, dominated) if not d}


def test_weakly_dominated_counts_equal_points_and_needs_every_objective():
    from hybridplan.model.metrics import weakly_dominated

    by = np.array([[1.0, 5.0], [3.0, 2.0]])
    f = np.array([[1.0, 5.0], [2.0, 6.0], [3.0, 1.9], [0.5, 9.0], [4.0, 2.0]])
    assert weakly_dominated(f, by).tolist() == [True, True, False, False, True]
    assert not weakly_dominated(f, np.zeros((0, 2))).any()

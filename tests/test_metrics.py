"""Non-dominated filtering and hypervolume against values by hand."""

from __future__ import annotations

import numpy as np
import pytest

from hybridplan.metrics import hypervolume_2d, non_dominated, to_minimised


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
    from hybridplan.metrics import natural_hypervolume

    # visibility is maximised: (length 1, vis 3) with reference (4, 0) covers 3 x 3.
    assert natural_hypervolume([[1.0, 3.0]], ("min", "max"), (4.0, 0.0)) == pytest.approx(9.0)
    assert natural_hypervolume([[1, 3], [2, 2], [3, 1]], ("min", "min"), (4, 4)) == pytest.approx(6.0)
    assert natural_hypervolume([], ("min", "min"), (4, 4)) == 0.0

"""hybridplan.search.variation against pymoo's SimulatedBinaryCrossover._do and PolynomialMutation._do: the
same children, bit for bit, from the same random stream, including the genes they must leave alone."""

from __future__ import annotations

import numpy as np
import pytest
from pymoo.core.problem import Problem
from pymoo.operators.crossover.sbx import SBX
from pymoo.operators.mutation.pm import PM

from hybridplan.search.variation import pm_children, sbx_children


def _parents(rng, n_matings, n_var, xl, xu):
    X = xl + (xu - xl) * rng.random((2, n_matings, n_var))
    X[1, 0] = X[0, 0]  # a mating of identical parents: nothing to cross
    X[1, 1, : n_var // 2] = X[0, 1, : n_var // 2] + 1e-15  # closer than cross_sbx's eps
    X[0, 2, 0], X[1, 2, 0] = xl[0], xu[0]  # parents on the bounds
    X[:, :, xl == xu] = xl[xl == xu]  # a fixed gene stays on its bound
    return X


@pytest.mark.parametrize("n_var, eta, prob_exch", [(16, 15.0, 1.0), (192, 180.0, 1.0), (40, 3.0, 0.5)])
def test_same_crossed_children_as_pymoo(n_var, eta, prob_exch):
    xl = np.linspace(0.0, 5.0, n_var)
    xu = xl + np.linspace(1.0, 64.0, n_var)
    xu[3] = xl[3]  # a fixed gene: never crossed
    problem = Problem(n_var=n_var, n_obj=2, xl=xl, xu=xu)
    crossover = SBX(prob=0.9, eta=eta, prob_exch=prob_exch)
    rng = np.random.default_rng(n_var)
    changed = 0
    for seed in range(40):
        X = _parents(rng, 25, n_var, xl, xu)
        ours_rng, theirs_rng = np.random.default_rng(seed), np.random.default_rng(seed)
        ours = sbx_children(crossover, problem, X, ours_rng)
        theirs = crossover._do(problem, X, random_state=theirs_rng)
        assert np.array_equal(ours, theirs)
        assert ours_rng.random() == theirs_rng.random()  # the same numbers drawn: the stream goes on alike
        assert np.all((ours >= xl) & (ours <= xu))
        assert np.array_equal(ours[:, 0], X[:, 0]) and np.array_equal(ours[:, :, 3], X[:, :, 3])
        changed += int((ours != X).sum())
    assert changed > 40 * 25 * n_var // 4  # most matings crossed about half their genes: not a copy


@pytest.mark.parametrize("n_var, eta, prob_var", [(16, 20.0, None), (192, 240.0, None), (40, 3.0, 0.3)])
def test_same_mutated_children_as_pymoo(n_var, eta, prob_var):
    xl = np.linspace(0.0, 5.0, n_var)
    xu = xl + np.linspace(1.0, 64.0, n_var)
    xu[3] = xl[3]  # a fixed gene: never mutated
    problem = Problem(n_var=n_var, n_obj=2, xl=xl, xu=xu)
    mutation = PM(eta=eta) if prob_var is None else PM(eta=eta, prob_var=prob_var)
    rng = np.random.default_rng(n_var)
    changed = 0
    for seed in range(40):
        X = xl + (xu - xl) * rng.random((50, n_var))
        X[0, 0], X[1, 0] = xl[0], xu[0]  # on the bounds
        ours_rng, theirs_rng = np.random.default_rng(seed), np.random.default_rng(seed)
        ours = pm_children(mutation, problem, X, ours_rng)
        theirs = mutation._do(problem, X, random_state=theirs_rng)
        assert np.array_equal(ours, theirs)
        assert ours_rng.random() == theirs_rng.random()
        assert np.all((ours >= xl) & (ours <= xu)) and np.array_equal(ours[:, 3], X[:, 3])
        changed += int((ours != X).sum())
    expected = 40 * 50 * (n_var - 1) * (prob_var or 1 / n_var)  # genes drawn for mutation
    assert 0.7 * expected < changed < 1.3 * expected

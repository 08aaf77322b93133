"""NSGA-II on arrays (`hybridplan.search.nsga2_arrays`) against pymoo's NSGA2 object: for the same seed,
the same population generation by generation, bit for bit, in every configuration the search uses."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from hybridplan.io.scenario_file import load_scenario
from hybridplan.model.objectives import ObjectiveModel
from hybridplan.search.optimize import run_nsga2


def _both(scenario, model, operators, pop_size, generations, seed, initial=None):
    rep = scenario.representation()
    return [run_nsga2(rep, model, operators, pop_size, generations, seed, scenario.hv_reference(),
                      initial=initial, pymoo_objects=objects) for objects in (False, True)]


def _assert_same(arrays_run, pymoo_run):
    assert np.array_equal(arrays_run.genes, pymoo_run.genes)
    assert arrays_run.evaluations == pymoo_run.evaluations
    assert arrays_run.history == pymoo_run.history  # per generation: evaluations, feasible count, hypervolume


# Generations: enough for the first feasible path (case_a's y(x) curves from a random start take 30-80)
@pytest.mark.parametrize("case, crossover, mutation, pop_size, generations", [
    ("case_a", "sbx", "pm", 41, 45),  # odd: pymoo makes 42 children and keeps the first 41
    ("case_a", "ux", "uniform", 40, 90),  # the paper's operators
    ("case_b_three", "sbx", "pm", 36, 25),  # three objectives
])
def test_same_population_as_pymoo_from_random_start(case, crossover, mutation, pop_size, generations):
    scenario = load_scenario(case)
    ops = dataclasses.replace(scenario.operators, crossover=crossover, mutation=mutation)
    ours, theirs = _both(scenario, scenario.objective_model(), ops, pop_size, generations, seed=7)
    _assert_same(ours, theirs)
    assert len({(r.feasible, r.hypervolume) for r in ours.history}) > 1  # the search moved: not a trivial match


def test_same_population_as_pymoo_with_constraints_and_a_given_start():
    # Constraint mode: pymoo ranks the feasible and fills up with the least violating infeasible ones;
    # case_b from these genes starts with none feasible, so both branches are taken.
    scenario = load_scenario("case_b")
    model = ObjectiveModel(scenario.grid, "potential", penalty_mode="constraint")
    rep = scenario.representation()
    rng = np.random.default_rng(3)
    initial = rep.lower + rng.random((30, rep.n_var)) * (rep.upper - rep.lower)
    ours, theirs = _both(scenario, model, scenario.operators, 30, 40, seed=11, initial=initial)
    _assert_same(ours, theirs)
    feasible = [r.feasible for r in ours.history]
    assert feasible[0] == 0 and max(feasible) > 0


def test_same_seed_same_population_different_seed_another():
    scenario = load_scenario("case_a")
    rep, model = scenario.representation(), scenario.objective_model()
    a, b, c = (run_nsga2(rep, model, scenario.operators, 20, 10, seed, scenario.hv_reference()) for seed in (1, 1, 2))
    assert np.array_equal(a.genes, b.genes)
    assert not np.array_equal(a.genes, c.genes)

"""NSGA-II with the population held as arrays, step for step pymoo's NSGA2.

pymoo's NSGA2 keeps every individual as a Python object and reads and writes their attributes one
at a time; on the paper's budget that bookkeeping costs more than scoring the paths
(benchmarks/README.md, issue 7). This loop keeps X, F, the constraint violation and the crowding
distance as arrays and calls pymoo's own parts, in pymoo's order and on the same random stream:
the tournament pairing (`random_permutations`), the operators' kernels (`_do` of UX and our uniform
mutation; SBX and PM as variation.py computes them, the same children faster), non-dominated sorting, the
crowding distance and `randomized_argsort` for the front that is split. With the same seed it ends in
the same population as pymoo's `NSGA2(eliminate_duplicates=False)` with our tournament;
tests/test_nsga2_arrays.py checks that bit for bit. Duplicate elimination and NSGA-III run on pymoo's
own classes (optimize.py).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from pymoo.core.variable import get
from pymoo.operators.crossover.sbx import SimulatedBinaryCrossover
from pymoo.operators.mutation.pm import PolynomialMutation
from pymoo.operators.survival.rank_and_crowding.metrics import get_crowding_function
from pymoo.util.misc import random_permutations
from pymoo.util.nds.non_dominated_sorting import NonDominatedSorting
from pymoo.util.randomized_argsort import randomized_argsort

from hybridplan.search.variation import pm_children, sbx_children


@dataclass(frozen=True)
class Generation:
    """One generation's population: rows are individuals."""

    X: np.ndarray  # (N, n_var)
    F: np.ndarray  # (N, n_obj) what is minimised
    CV: np.ndarray  # (N,) constraint violation as pymoo sums it; 0 without constraints
    crowding: np.ndarray  # (N,) NaN where not ranked this generation (infeasible survivors)
    out: dict  # the problem's other outputs per individual (e.g. VIOLATION), rows as X


def tournament_winners(pairs: np.ndarray, f: np.ndarray, cv: np.ndarray, crowding: np.ndarray,
                       random_state: np.random.Generator) -> np.ndarray:
    """pymoo's NSGA-II binary tournament (comp_by_dom_and_crowding), vectorised over the tournaments.

    The smaller constraint violation wins if either is infeasible, else the dominating one, else the
    larger crowding distance; ties are broken at random, by one draw per tournament (pymoo's own
    function draws only where it meets a tie, so where chance decides, the winners differ from its).
    """
    a, b = pairs[:, 0], pairs[:, 1]
    coin = random_state.random(len(pairs)) < 0.5
    a_better, b_better = (f[a] < f[b]).any(axis=1), (f[b] < f[a]).any(axis=1)
    by_crowding = np.where(crowding[a] == crowding[b], coin, crowding[a] > crowding[b])
    a_wins_feasible = np.where(a_better & ~b_better, True, np.where(b_better & ~a_better, False, by_crowding))
    a_wins_cv = np.where(cv[a] == cv[b], coin, cv[a] < cv[b])
    a_wins = np.where((cv[a] > 0.0) | (cv[b] > 0.0), a_wins_cv, a_wins_feasible)
    return np.where(a_wins, a, b)


_SORTING = NonDominatedSorting()
_CROWDING = get_crowding_function("cd")


def rank_and_crowding(F: np.ndarray, n_survive: int, random_state) -> tuple[np.ndarray, np.ndarray]:
    """pymoo's RankAndCrowding._do: the survivors' rows in pymoo's order, and the crowding distance of
    every row in a ranked front (NaN elsewhere)."""
    survivors: list[int] = []
    crowding = np.full(len(F), np.nan)
    for front in _SORTING.do(F, n_stop_if_ranked=n_survive):
        if len(survivors) + len(front) > n_survive:
            n_remove = len(survivors) + len(front) - n_survive
            distance = _CROWDING.do(F[front, :], n_remove=n_remove)
            keep = randomized_argsort(distance, order="descending", method="numpy",
                                      random_state=random_state)[:-n_remove]
        else:
            distance = _CROWDING.do(F[front, :], n_remove=0)
            keep = np.arange(len(front))
        crowding[front] = distance
        survivors.extend(front[keep])
    return np.asarray(survivors, dtype=int), crowding


def survive(F: np.ndarray, CV: np.ndarray, n_survive: int, constrained: bool,
            random_state) -> tuple[np.ndarray, np.ndarray]:
    """pymoo's Survival.do around RankAndCrowding: with constraints, feasible rows are ranked and the
    rest filled with the least violating infeasible ones."""
    n_survive = min(n_survive, len(F))
    if not constrained:
        return rank_and_crowding(F, n_survive, random_state)
    feasible = np.flatnonzero(CV <= 0.0)
    infeasible = np.flatnonzero(~(CV <= 0.0))
    infeasible = infeasible[np.argsort(CV[infeasible])]
    crowding = np.full(len(F), np.nan)
    chosen = np.empty(0, dtype=int)
    if len(feasible):
        local, local_crowding = rank_and_crowding(F[feasible], min(len(feasible), n_survive), random_state)
        chosen = feasible[local]
        crowding[feasible] = local_crowding
    return np.concatenate([chosen, infeasible[:n_survive - len(chosen)]]), crowding


def offspring(problem, pop: Generation, n_offsprings: int, crossover, mutation, random_state) -> np.ndarray:
    """pymoo's Mating (binary tournament, crossover, mutation) on arrays: the offspring's X."""
    n_parents = crossover.n_parents
    if crossover.n_offsprings != n_parents:
        raise ValueError("only crossovers with as many offspring as parents are supported")
    n_matings = math.ceil(n_offsprings / crossover.n_offsprings)
    n_random = n_matings * n_parents * 2  # pressure 2
    pairs = random_permutations(math.ceil(n_random / len(pop.X)), len(pop.X), random_state=random_state)
    pairs = pairs[:n_random].reshape(n_matings * n_parents, 2)
    parents = tournament_winners(pairs, pop.F, pop.CV, pop.crowding, random_state).reshape(n_matings, n_parents)

    X = np.swapaxes(pop.X[parents], 0, 1)  # (n_parents, n_matings, n_var), as Crossover.do builds it
    children = X.copy()  # a mating that is not crossed passes its parents on
    cross = random_state.random(n_matings) < get(crossover.prob, size=n_matings)
    if cross.any():
        if isinstance(crossover, SimulatedBinaryCrossover):
            crossed = sbx_children(crossover, problem, X, random_state)
        else:
            crossed = crossover._do(problem, X, random_state=random_state)
        children[:, cross] = crossed[:, cross]
    children = children.reshape(-1, X.shape[-1])

    if isinstance(mutation, PolynomialMutation) and not mutation.at_least_once:
        mutated = pm_children(mutation, problem, children, random_state)
    else:
        mutated = mutation._do(problem, children, random_state=random_state)
    mutate = random_state.random(len(children)) <= get(mutation.prob, size=len(children))
    children[mutate] = mutated[mutate]
    return children[:n_offsprings]


def evaluate(problem, X: np.ndarray) -> tuple[np.ndarray, np.ndarray, dict]:
    """F, CV (pymoo's sum of positive inequality constraints) and the problem's other outputs."""
    out = problem.evaluate(X, return_values_of=["F", "G", "H"], return_as_dictionary=True)
    F = np.asarray(out.pop("F"), dtype=np.float64)
    G = out.pop("G", None)
    out.pop("H", None)
    CV = np.zeros(len(X)) if G is None or problem.n_ieq_constr == 0 else np.maximum(0.0, G).sum(axis=1)
    return F, CV, {k: np.asarray(v) for k, v in out.items() if v is not None}


def _select(X, F, CV, out, rows, crowding) -> Generation:
    return Generation(X[rows], F[rows], CV[rows], crowding[rows], {k: v[rows] for k, v in out.items()})


def run(problem, pop_size: int, generations: int, crossover, mutation, seed: int,
        initial: np.ndarray | None = None,
        on_generation: Callable[[int, int, Generation], None] | None = None) -> Generation:
    """NSGA-II for `generations` (the first is the initial population, as pymoo counts); calls
    `on_generation(generation, evaluations, population)` after each. Returns the last population."""
    random_state = np.random.default_rng(seed)
    if initial is None:  # pymoo's FloatRandomSampling
        X = problem.xl + (problem.xu - problem.xl) * random_state.random((pop_size, problem.n_var))
    else:
        X = np.atleast_2d(np.asarray(initial, dtype=np.float64))
    constrained = problem.has_constraints()
    F, CV, out = evaluate(problem, X)
    evaluations = len(X)
    rows, crowding = survive(F, CV, len(X), constrained, random_state)
    pop = _select(X, F, CV, out, rows, crowding)
    if on_generation is not None:
        on_generation(1, evaluations, pop)
    for generation in range(2, generations + 1):
        children = offspring(problem, pop, pop_size, crossover, mutation, random_state)
        F, CV, out = evaluate(problem, children)
        evaluations += len(children)
        X = np.concatenate([pop.X, children])
        F = np.concatenate([pop.F, F])
        CV = np.concatenate([pop.CV, CV])
        out = {k: np.concatenate([pop.out[k], v]) for k, v in out.items()}
        rows, crowding = survive(F, CV, pop_size, constrained, random_state)
        pop = _select(X, F, CV, out, rows, crowding)
        if on_generation is not None:
            on_generation(generation, evaluations, pop)
    return pop

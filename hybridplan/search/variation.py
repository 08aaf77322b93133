"""pymoo's simulated binary crossover (SBX) and polynomial mutation (PM): the same children from the same
random stream, in about half (SBX) and a third (PM) of pymoo's time on long genomes.

pymoo's `cross_sbx` and `mut_pm` repeat the bounds and the parameters to the whole (individuals x genes)
grid, evaluate both branches of their formulas for every changed gene and scatter through boolean masks: at
192 genes (96 free points, a 256 x 256 street map) SBX took 2.6-3 ms a generation, a third of NSGA-II's own
time there (1.4-1.9 ms now; PM 0.73 -> 0.21 ms). These draw the same numbers in the same order, work on the
changed genes' flat indices and evaluate each branch only where it is taken, with the same numpy operations
on the same values, so every child is bit for bit pymoo's (tests/test_variation.py; tests/test_nsga2_arrays.py
end to end). The power function stays numpy's: where numpy vectorises it (AVX-512) its results may differ
from a compiled kernel's C library.
"""

from __future__ import annotations

import numpy as np
from pymoo.core.variable import get

_TOO_CLOSE = 1.0e-14  # cross_sbx's eps: parents this close are not crossed


def sbx_children(crossover, problem, X: np.ndarray, random_state: np.random.Generator) -> np.ndarray:
    """SimulatedBinaryCrossover._do(problem, X) for two offspring per mating: X (2, matings, genes) of
    parents, the children in the same shape."""
    if crossover.n_offsprings != 2:
        raise ValueError("sbx_children makes two children per mating")
    n_matings = X.shape[1]
    eta, prob_var, prob_exch, prob_bin = get(crossover.eta, crossover.prob_var, crossover.prob_exch,
                                             crossover.prob_bin, size=(n_matings, 1))
    exchange_draw = random_state.random((len(prob_bin), 1))
    prob_bin[exchange_draw > prob_exch] = 0.0  # no exchange between this mating's children
    return _cross(X.astype(float), problem.xl, problem.xu, eta[:, 0], prob_var, prob_bin[:, 0], random_state)


def _cross(X, xl, xu, eta, prob_var, prob_bin, random_state) -> np.ndarray:
    """cross_sbx: `eta`, `prob_bin` per mating (matings,), `prob_var` (matings, 1)."""
    _, n_matings, n_var = X.shape
    cross = random_state.random((n_matings, n_var)) < prob_var
    cross[np.abs(X[0] - X[1]) <= _TOO_CLOSE] = False
    cross[:, xl == xu] = False
    flat = np.flatnonzero(cross)  # row-major, the order of pymoo's boolean indexing
    mating, gene = flat // n_var, flat % n_var
    p1, p2 = X[0].take(flat), X[1].take(flat)
    smaller = p1 < p2
    y1, y2 = np.where(smaller, p1, p2), np.where(smaller, p2, p1)
    e = eta[mating]
    rand = random_state.random(len(flat))
    delta, total, exponent = y2 - y1, y1 + y2, 1.0 / (e + 1.0)

    def spread(beta: np.ndarray) -> np.ndarray:  # cross_sbx's calc_betaq, each branch where it is taken
        alpha = 2.0 - np.power(beta, -(e + 1.0))
        inverse = 1.0 / alpha
        betaq = np.zeros(len(beta))  # neither branch (alpha NaN): 0, as pymoo leaves it
        low, high = rand <= inverse, rand > inverse
        betaq[low] = np.power(rand[low] * alpha[low], exponent[low])
        betaq[high] = np.power(1.0 / (2.0 - rand[high] * alpha[high]), exponent[high])
        return betaq

    c1 = 0.5 * (total - spread(1.0 + (2.0 * (y1 - xl[gene]) / delta)) * delta)
    c2 = 0.5 * (total + spread(1.0 + (2.0 * (xu[gene] - y2) / delta)) * delta)
    child1, child2 = np.where(smaller, c1, c2), np.where(smaller, c2, c1)
    swap = np.bitwise_xor(random_state.random(len(flat)) < prob_bin[mating], p1 > p2)
    Q = np.copy(X)
    Q[0].put(flat, np.where(swap, child2, child1))
    Q[1].put(flat, np.where(swap, child1, child2))
    # repair_clamp: below the lower bound -> the bound, above the upper -> the bound (NaN stays, as there)
    np.clip(Q, xl, xu, out=Q)
    return Q


def pm_children(mutation, problem, X: np.ndarray, random_state: np.random.Generator) -> np.ndarray:
    """PolynomialMutation._do(problem, X) without `at_least_once` (the search's PM): X (N, genes), each gene
    mutated where its draw says."""
    X = X.astype(float)
    n, n_var = X.shape
    eta = get(mutation.eta, size=n)
    prob_var = mutation.get_prob_var(problem, size=n)
    xl, xu = problem.xl, problem.xu
    mutate = random_state.random((n, n_var)) < (np.ones(n) * prob_var)[:, None]  # mut_binomial's draw
    mutate[:, xl == xu] = False
    flat = np.flatnonzero(mutate)
    gene = flat % n_var
    value, lower, upper = X.take(flat), xl[gene], xu[gene]
    e = eta[flat // n_var]
    delta1, delta2 = (value - lower) / (upper - lower), (upper - value) / (upper - lower)
    power = 1.0 / (e + 1.0)
    rand = random_state.random(len(flat))
    low = rand <= 0.5
    high = ~low
    deltaq = np.zeros(len(flat))
    with np.errstate(invalid="ignore"):
        r, el = rand[low], e[low]
        val = 2.0 * r + (1.0 - 2.0 * r) * np.power(1.0 - delta1[low], el + 1.0)
        deltaq[low] = np.power(val, power[low]) - 1.0
        r, eh = rand[high], e[high]
        val = 2.0 * (1.0 - r) + 2.0 * (r - 0.5) * np.power(1.0 - delta2[high], eh + 1.0)
        deltaq[high] = 1.0 - np.power(val, power[high])
    mutated = value + deltaq * (upper - lower)
    mutated = np.where(mutated < lower, lower, np.where(mutated > upper, upper, mutated))
    out = X.copy()
    out.put(flat, mutated)
    # set_to_bounds_if_outside on the whole population, as mut_pm ends
    return np.clip(out, xl, xu, out=out)

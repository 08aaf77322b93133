"""pymoo's simulated binary crossover (SBX), the same children from the same random stream, at a third of
its cost on long genomes.

pymoo's `cross_sbx` repeats the bounds and the parameters to the whole (matings x genes) grid, evaluates
both branches of the spread factor for every crossed gene and scatters through boolean masks: at 192 genes
(96 free points, a 256 x 256 street map) that is 2.5-3 ms a generation, a third of NSGA-II's own time there.
This draws the same numbers in the same order, works on the crossed genes' flat indices and evaluates
each branch only where it is taken, with the same numpy operations on the same values, so every child is
bit for bit pymoo's (tests/test_sbx.py; tests/test_nsga2_arrays.py end to end). The power function stays
numpy's: where numpy vectorises it (AVX-512) its results may differ from a compiled kernel's C library.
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

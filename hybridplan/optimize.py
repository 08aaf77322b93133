"""NSGA-II (or NSGA-III) over spline genes: a vectorised pymoo Problem, the operators, and a
per-generation record."""

from __future__ import annotations

import time
from dataclasses import dataclass
from math import comb

import numpy as np
from pymoo.algorithms.moo.nsga2 import NSGA2
from pymoo.algorithms.moo.nsga3 import NSGA3
from pymoo.core.callback import Callback
from pymoo.core.mutation import Mutation
from pymoo.core.problem import Problem
from pymoo.operators.crossover.sbx import SBX
from pymoo.operators.crossover.ux import UX
from pymoo.operators.mutation.pm import PM
from pymoo.operators.selection.tournament import TournamentSelection

from hybridplan.curves import Representation
from hybridplan.metrics import hypervolume, to_minimised
from hybridplan.objectives import ObjectiveModel
from hybridplan.progress import Progress
from hybridplan.scenario import Operators

# The search scores curves sampled this far apart (cut exactly at cell boundaries); the final front is
# re-scored at the contract's 0.05. benchmarks/README.md gives the measured difference between the two.
SEARCH_SPACING = 0.25


class PathProblem(Problem):
    """The whole population is scored in one call to the shared objective module."""

    def __init__(self, rep: Representation, model: ObjectiveModel, spacing: float = SEARCH_SPACING):
        self.rep = rep
        self.model = model
        self.spacing = spacing
        n_ieq = 1 if model.penalty_mode == "constraint" else 0
        super().__init__(n_var=rep.n_var, n_obj=model.n_obj, n_ieq_constr=n_ieq, xl=rep.lower, xu=rep.upper)

    def _evaluate(self, x, out, *args, **kwargs):
        m = self.model.measure_genes(self.rep, x, self.spacing)
        out["F"] = self.model.penalised(m)
        if self.n_ieq_constr:
            out["G"] = m.violation[:, None]
        out["VIOLATION"] = m.violation  # for the recorder: where it is 0, F is the unpenalised objectives


class UniformMutation(Mutation):
    """The paper's mutation: each gene, with probability `rate`, is redrawn uniformly within its bounds."""

    def __init__(self, rate: float):
        super().__init__()
        self.rate = rate

    def _do(self, problem, x, random_state=None, **kwargs):
        x = np.array(x, dtype=np.float64, copy=True)
        redraw = random_state.random(x.shape) < self.rate
        fresh = problem.xl + random_state.random(x.shape) * (problem.xu - problem.xl)
        x[redraw] = fresh[redraw]
        return x


def binary_tournament(pop, P, algorithm=None, random_state=None, **kwargs) -> np.ndarray:
    """pymoo's NSGA-II binary tournament (comp_by_dom_and_crowding), vectorised over the tournaments.

    pymoo decides each of a generation's tournaments in a Python loop of per-individual lookups, a
    large part of its own bookkeeping (benchmarks/README.md); the rule is the same: the smaller
    constraint violation wins if either is infeasible, else the dominating one, else the larger
    crowding distance; ties are broken at random.
    """
    a, b = P[:, 0], P[:, 1]
    cv = pop.get("CV")[:, 0]
    f = pop.get("F")
    crowding = pop.get("crowding").astype(np.float64)
    coin = random_state.random(len(P)) < 0.5
    a_better, b_better = (f[a] < f[b]).any(axis=1), (f[b] < f[a]).any(axis=1)
    by_crowding = np.where(crowding[a] == crowding[b], coin, crowding[a] > crowding[b])
    a_wins_feasible = np.where(a_better & ~b_better, True, np.where(b_better & ~a_better, False, by_crowding))
    a_wins_cv = np.where(cv[a] == cv[b], coin, cv[a] < cv[b])
    a_wins = np.where((cv[a] > 0.0) | (cv[b] > 0.0), a_wins_cv, a_wins_feasible)
    return np.where(a_wins, a, b)[:, None]


def make_operators(ops: Operators, n_var: int) -> dict:
    rate = ops.mutation_rate
    crossover = SBX(prob=0.9, eta=15) if ops.crossover == "sbx" else UX(prob=0.9)
    if ops.mutation == "pm":
        mutation = PM(eta=20) if rate is None else PM(eta=20, prob_var=rate)
    else:
        mutation = UniformMutation(rate if rate is not None else 0.05)
    return {"crossover": crossover, "mutation": mutation}


@dataclass(frozen=True)
class GenerationRecord:
    generation: int
    evaluations: int
    feasible: int  # feasible individuals in the population
    hypervolume: float  # of the population's feasible non-dominated set, at the scenario's reference point


class _Recorder(Callback):
    def __init__(self, senses, reference, progress: Progress):
        super().__init__()
        self.senses = senses
        self.reference = reference
        self.progress = progress
        self.records: list[GenerationRecord] = []

    def notify(self, algorithm):
        pop = algorithm.pop
        f, violation = pop.get("F", "VIOLATION")
        feasible = violation.reshape(-1) <= 0.0
        # A feasible individual pays no penalty, so its F is its objectives in the minimised sense.
        hv = hypervolume(f[feasible], to_minimised(np.asarray(self.reference), self.senses)[0])
        rec = GenerationRecord(algorithm.n_gen, algorithm.evaluator.n_eval, int(feasible.sum()), hv)
        self.records.append(rec)
        self.progress.update(rec.generation, f"feasible {rec.feasible} hv {rec.hypervolume:.4g}")


@dataclass(frozen=True)
class OptimizationResult:
    genes: np.ndarray  # (pop_size, 2n) final population
    history: tuple[GenerationRecord, ...]
    evaluations: int
    seconds: float


def reference_directions(n_obj: int, pop_size: int) -> np.ndarray:
    """NSGA-III's Das-Dennis directions: the finest simplex lattice with at most `pop_size` points."""
    from pymoo.util.ref_dirs import get_reference_directions

    partitions = 1
    while comb(partitions + 1 + n_obj - 1, n_obj - 1) <= pop_size:
        partitions += 1
    return get_reference_directions("das-dennis", n_obj, n_partitions=partitions)


def make_algorithm(operators: Operators, n_obj: int, pop_size: int, n_var: int, initial: np.ndarray | None):
    kwargs = make_operators(operators, n_var)
    if initial is not None:
        kwargs["sampling"] = np.asarray(initial, dtype=np.float64)
    if operators.algorithm == "nsga3":
        return NSGA3(reference_directions(n_obj, pop_size), pop_size=pop_size,
                     eliminate_duplicates=operators.eliminate_duplicates, **kwargs)
    return NSGA2(pop_size=pop_size, eliminate_duplicates=operators.eliminate_duplicates,
                 selection=TournamentSelection(func_comp=binary_tournament), **kwargs)


def run_nsga2(rep: Representation, model: ObjectiveModel, operators: Operators, pop_size: int,
              generations: int, seed: int, reference: tuple[float, ...],
              initial: np.ndarray | None = None, quiet: bool = True) -> OptimizationResult:
    """Run the evolutionary search (NSGA-II, or NSGA-III when `operators.algorithm` says so) for
    `generations`; `initial (pop_size, 2n)` replaces random sampling when given."""
    t0 = time.perf_counter()
    problem = PathProblem(rep, model)
    algorithm = make_algorithm(operators, model.n_obj, pop_size, rep.n_var, initial)
    progress = Progress(operators.algorithm, generations, quiet=quiet)
    recorder = _Recorder(model.senses, reference, progress)
    algorithm.setup(problem, termination=("n_gen", generations), seed=seed, callback=recorder, verbose=False)
    while algorithm.has_next():
        algorithm.next()
    genes = algorithm.pop.get("X")
    return OptimizationResult(genes, tuple(recorder.records), int(algorithm.evaluator.n_eval),
                              time.perf_counter() - t0)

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

from hybridplan.io.scenario import Operators
from hybridplan.model.curves import Representation
from hybridplan.model.metrics import hypervolume, to_minimised
from hybridplan.model.objectives import ObjectiveModel
from hybridplan.progress import Progress
from hybridplan.search import nsga2_arrays
from hybridplan.search.records import GenerationRecord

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
    """pymoo's NSGA-II tournament rule as a `func_comp` for pymoo's TournamentSelection.

    pymoo decides each tournament in a Python loop of per-individual lookups; this decides them all
    at once with the same rule (`nsga2_arrays.tournament_winners`).
    """
    cv = pop.get("CV")[:, 0]
    crowding = pop.get("crowding").astype(np.float64)
    return nsga2_arrays.tournament_winners(P, pop.get("F"), cv, crowding, random_state)[:, None]


def distribution_indices(n_var: int) -> tuple[float, float]:
    """SBX's and polynomial mutation's distribution indices for `n_var` genes: pymoo's 15 and 20 up to
    the paper's 8 free control points, then in proportion to the number of free points. A child's
    spread is about the variable's range / (index + 1), and control points crowd closer together along
    the route as their number grows, so the spread shrinks with their spacing. Measured (benchmarks/
    README.md, lattice seeding): at 32-48 free points from seeds, pymoo's indices left the front short
    of the lattice's (0.98 on a cluttered 64 x 64 map), these reached past it (1.01-1.03); at 8 and
    from a random start they are pymoo's own."""
    scale = max(1.0, n_var / 2 / 8)
    return 15.0 * scale, 20.0 * scale


def make_operators(ops: Operators, n_var: int) -> dict:
    rate = ops.mutation_rate
    eta_crossover, eta_mutation = distribution_indices(n_var)
    crossover = SBX(prob=0.9, eta=eta_crossover) if ops.crossover == "sbx" else UX(prob=0.9)
    if ops.mutation == "pm":
        mutation = PM(eta=eta_mutation) if rate is None else PM(eta=eta_mutation, prob_var=rate)
    else:
        mutation = UniformMutation(rate if rate is not None else 0.05)
    return {"crossover": crossover, "mutation": mutation}


class _Recorder:
    """Per generation: the feasible count and the hypervolume of the feasible individuals; progress."""

    def __init__(self, senses, reference, progress: Progress):
        self.reference = to_minimised(np.asarray(reference), senses)[0]
        self.progress = progress
        self.records: list[GenerationRecord] = []

    def record(self, generation: int, evaluations: int, f: np.ndarray, violation: np.ndarray) -> None:
        feasible = violation.reshape(-1) <= 0.0
        # A feasible individual pays no penalty, so its F is its objectives in the minimised sense.
        rec = GenerationRecord(generation, evaluations, int(feasible.sum()), hypervolume(f[feasible], self.reference))
        self.records.append(rec)
        self.progress.update(rec.generation, f"feasible {rec.feasible} hv {rec.hypervolume:.4g}")


class _PymooRecorder(Callback):
    def __init__(self, recorder: _Recorder):
        super().__init__()
        self.recorder = recorder

    def notify(self, algorithm):
        f, violation = algorithm.pop.get("F", "VIOLATION")
        self.recorder.record(algorithm.n_gen, algorithm.evaluator.n_eval, f, violation)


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
    """pymoo's own algorithm object: NSGA-III, or NSGA-II with duplicate elimination."""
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
              initial: np.ndarray | None = None, quiet: bool = True,
              pymoo_objects: bool = False) -> OptimizationResult:
    """Run the evolutionary search (NSGA-II, or NSGA-III when `operators.algorithm` says so) for
    `generations`; `initial (pop_size, 2n)` replaces random sampling when given.

    NSGA-II without duplicate elimination (the default) runs on arrays (`nsga2_arrays`: the same
    population as pymoo's NSGA2 for the same seed, without its per-individual bookkeeping) unless
    `pymoo_objects` asks for pymoo's own algorithm object (to compare the two).
    """
    t0 = time.perf_counter()
    problem = PathProblem(rep, model)
    progress = Progress(operators.algorithm, generations, quiet=quiet)
    recorder = _Recorder(model.senses, reference, progress)
    if operators.algorithm == "nsga2" and not operators.eliminate_duplicates and not pymoo_objects:
        ops = make_operators(operators, rep.n_var)
        last = nsga2_arrays.run(
            problem, pop_size, generations, ops["crossover"], ops["mutation"], seed, initial,
            on_generation=lambda gen, evals, pop: recorder.record(gen, evals, pop.F, pop.out["VIOLATION"]))
        genes, evaluations = last.X, recorder.records[-1].evaluations
    else:
        algorithm = make_algorithm(operators, model.n_obj, pop_size, rep.n_var, initial)
        algorithm.setup(problem, termination=("n_gen", generations), seed=seed,
                        callback=_PymooRecorder(recorder), verbose=False)
        while algorithm.has_next():
            algorithm.next()
        genes, evaluations = algorithm.pop.get("X"), int(algorithm.evaluator.n_eval)
    return OptimizationResult(genes, tuple(recorder.records), evaluations, time.perf_counter() - t0)

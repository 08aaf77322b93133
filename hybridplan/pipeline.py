"""The pipeline: initial population (random or seeded) -> NSGA-II -> (refinement) -> exactly scored Front."""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from hybridplan.errors import InputError
from hybridplan.front import Front, Solution, scenario_summary
from hybridplan.metrics import non_dominated, to_minimised
from hybridplan.optimize import run_nsga2
from hybridplan.scenario import Scenario
from hybridplan.seeding.homotopy import ClassRegistry, representative_points, signature
from hybridplan.seeding.planners import PLANNERS
from hybridplan.seeding.stage import SeedOptions, seeded_population

SEEDERS = ("random", *PLANNERS)


@dataclass(frozen=True)
class PipelineOptions:
    seed_with: str = "random"
    refine: bool = False
    seed: int = 1
    pop_size: int | None = None  # None = the scenario's
    generations: int | None = None
    seeding: SeedOptions = field(default_factory=SeedOptions)
    quiet: bool = True


@dataclass(frozen=True)
class InitialPopulation:
    genes: np.ndarray  # (pop_size, 2n)
    sources: tuple[str, ...]  # where each individual came from: random, seed:<planner>, perturbed:<planner>
    classes: ClassRegistry = field(default_factory=ClassRegistry)  # homotopy classes the seeds found
    report: dict | None = None  # the seeding stage's summary, for front.json


def random_population(scenario: Scenario, pop_size: int, rng: np.random.Generator) -> InitialPopulation:
    rep = scenario.representation()
    genes = rep.lower + rng.random((pop_size, rep.n_var)) * (rep.upper - rep.lower)
    return InitialPopulation(genes, ("random",) * pop_size)


def initial_population(scenario: Scenario, options: PipelineOptions, pop_size: int,
                       rng: np.random.Generator) -> InitialPopulation:
    if options.seed_with == "random":
        return random_population(scenario, pop_size, rng)
    if options.seed_with not in PLANNERS:
        raise InputError(f"--seed-with {options.seed_with}: unknown (allowed: {', '.join(SEEDERS)})")
    genes, sources, report, classes = seeded_population(scenario, options.seed_with, pop_size, rng,
                                                        options.seed, options.seeding, quiet=options.quiet)
    return InitialPopulation(genes, sources, classes, report.as_dict())


def final_front(scenario: Scenario, genes: np.ndarray, initial: InitialPopulation) -> tuple[Solution, ...]:
    """Score `genes (B, 2n)` exactly; keep the non-dominated ones (feasible only, when any is feasible)."""
    rep = scenario.representation()
    model = scenario.objective_model()
    metrics = model.measure_genes(rep, genes)
    candidates = np.flatnonzero(metrics.feasible) if metrics.feasible.any() else np.arange(len(genes))
    minimised = to_minimised(model.natural(metrics)[candidates], model.senses)
    if not metrics.feasible.any():  # rank infeasible fronts by violation first, as the search did
        minimised = model.penalised(metrics)[candidates]
    chosen = candidates[non_dominated(minimised)]
    origin = {row.tobytes(): src for row, src in zip(np.asarray(initial.genes, dtype=np.float64), initial.sources)}
    chosen = chosen[np.argsort(metrics.length[chosen], kind="stable")]
    ctrl = rep.control_points(genes[chosen])
    centres = representative_points(scenario.grid)
    solutions = []
    for k, idx in enumerate(chosen):
        path = rep.dense_path(genes[idx])
        solutions.append(Solution(
            objectives=(float(metrics.length[idx]), float(metrics.safety[idx])),
            feasible=bool(metrics.feasible[idx]), crossings=int(metrics.crossings[idx]),
            overshoot=float(metrics.overshoot[idx]),
            source=origin.get(np.asarray(genes[idx], dtype=np.float64).tobytes(), "nsga2"),
            control_points=ctrl[k], path=path,
            homotopy=initial.classes.label(signature(path, centres)),
        ))
    return tuple(solutions)


def run_pipeline(scenario: Scenario, options: PipelineOptions) -> Front:
    if options.refine:
        raise InputError("--refine: not available yet (use --no-refine)")
    pop_size = options.pop_size or scenario.pop_size
    generations = options.generations or scenario.generations
    rng = np.random.default_rng(options.seed)
    seconds: dict[str, float] = {}

    t0 = time.perf_counter()
    initial = initial_population(scenario, options, pop_size, rng)
    seconds["seeding"] = time.perf_counter() - t0

    reference = scenario.hv_reference()
    result = run_nsga2(scenario.representation(), scenario.objective_model(), scenario.operators, pop_size,
                       generations, options.seed, reference, initial=initial.genes, quiet=options.quiet)
    seconds["nsga2"] = result.seconds

    t0 = time.perf_counter()
    solutions = final_front(scenario, result.genes, initial)
    seconds["scoring"] = time.perf_counter() - t0

    classes_on_front = sorted({s.homotopy for s in solutions}, key=lambda h: int(h[1:]))
    run = {
        "seed": options.seed, "seed_with": options.seed_with, "refine": options.refine,
        "seeding": initial.report, "homotopy_classes_on_front": classes_on_front,
        "pop_size": pop_size, "generations": generations, "evaluations": result.evaluations,
        "operators": {"crossover": scenario.operators.crossover, "mutation": scenario.operators.mutation,
                      "mutation_rate": scenario.operators.mutation_rate,
                      "eliminate_duplicates": scenario.operators.eliminate_duplicates},
        "penalty_mode": scenario.penalty_mode,
        "seconds": {k: round(v, 4) for k, v in seconds.items()},
    }
    summary = scenario_summary(scenario)
    return Front(summary, {"length": "min", scenario.safety: scenario.objective_model().senses[1]},
                 solutions, run, reference, result.history)

"""The pipeline: initial population (random or seeded) -> NSGA-II -> (refinement) -> exactly scored Front."""

from __future__ import annotations

import sys
import time
import tomllib
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np
from threadpoolctl import threadpool_limits

from hybridplan.errors import InputError
from hybridplan.front import PATH_DIGITS, Front, Solution, scenario_summary
from hybridplan.io.budget import check_fits
from hybridplan.io.builtins import builtin_folder
from hybridplan.io.scenario import AUTO, AUTO_LADDER_TOP, Scenario, check_headings
from hybridplan.io.shapes import certify
from hybridplan.model.curves import Representation
from hybridplan.model.metrics import REFERENCE_MARGIN, non_dominated, reference_beyond, to_minimised, weakly_dominated
from hybridplan.model.objectives import CURVATURE_MARGIN, Metrics, ObjectiveModel, natural_worst
from hybridplan.model.threads import can_fork_beside, each, end_beside, in_background, start_beside
from hybridplan.progress import Progress
from hybridplan.refine.descent import (
    FINE_SPACING,
    MAX_FINE_POINTS,
    MAX_SUBDIVISIONS,
    SEARCH_OVERHEAD,
    descend,
    path_cost,
)
from hybridplan.refine.epigraph import ClearanceNLP, PolishStep, polish_plan
from hybridplan.refine.nlp import choose_members, refine_members
from hybridplan.refine.options import RefineOptions
from hybridplan.search.optimize import SEARCH_SPACING, distribution_indices, run_nsga2
from hybridplan.seeding.fine_lattice import (
    FACTOR,
    FINE_LATTICE_SPACING,
    SHORT_OF,
    TOO_LARGE,
    fine_lattice_members,
    fine_lattice_plans,
    uses_fine_lattice,
)
from hybridplan.seeding.homotopy import ClassRegistry, representative_points, signature
from hybridplan.seeding.lattice_seeds import LatticePlans, lattice_plans
from hybridplan.seeding.limit import LimitPlans, limit_plans
from hybridplan.seeding.planners import PLANNERS
from hybridplan.seeding.sizing import size_representation
from hybridplan.seeding.stage import LimitFitter, SeedOptions, seeded_population

# random; lattice alone; an OMPL planner with the lattice (the default hybrid); an OMPL planner alone
SEEDERS = ("random", "lattice", *PLANNERS, *(f"{p}-only" for p in PLANNERS))


def largest_control_points(scenario: Scenario) -> int:
    """Control points (start and goal included) the run may use: "auto" sizes up to the ladder's top."""
    free = AUTO_LADDER_TOP if scenario.control_points == AUTO else scenario.control_points
    return free + 2


def seed_sources(seed_with: str) -> tuple[str | None, bool]:
    """(the OMPL planner or None, whether the lattice source is used) of a --seed-with name."""
    if seed_with not in SEEDERS:
        raise InputError(f"--seed-with {seed_with}: unknown (allowed: {', '.join(SEEDERS)})")
    if seed_with in ("random", "lattice"):
        return None, seed_with == "lattice"
    planner, _, only = seed_with.partition("-")
    return planner, not only


@dataclass(frozen=True)
class PipelineOptions:
    seed_with: str = "random"
    refine: bool = True  # the refinement stage (RefineOptions); off in the paper's method
    seed: int = 1
    pop_size: int | None = None  # None = the scenario's
    generations: int | None = None
    seeding: SeedOptions = field(default_factory=SeedOptions)
    refinement: RefineOptions = field(default_factory=RefineOptions)
    quiet: bool = True
    # A named configuration (pipelines/<name>.toml), and the [nsga2] operator settings it overrides
    # (crossover, mutation, mutation_rate, algorithm): the paper's method runs the paper's operators.
    pipeline: str | None = None
    operators: dict = field(default_factory=dict)
    # A scenario that sets no turning bound gets max(R, 0.5 cell) (with_turning_bound); the paper's method
    # (pipelines/paper.toml) keeps the paper's paths, with no bound.
    default_turning_bound: bool = True


# A limit seed in the refined representation is made safer at its own length and this much more (relative):
# its fit cut its path's corners, and a little length buys back what that cost
LIMIT_SLACK = 3e-3
LIMIT_FIT_ROUNDS = 4  # the fits' tangent-distance rounds (fitting.fit_linear)
SEED_PROGRAMS = 8  # the epigraph NLP programs that take a seed there (each moves its control points at most 0.25 cell)
# ... and the WIDE_SEEDS widest levels' seeds: their fits lose most (a fit of the path keeping 0.49 cell on a
# 64 x 64 random map keeps 0.34), and eight programs gave back only part of it (0.44; twenty: 0.45-0.46)
WIDE_SEEDS, WIDE_SEED_PROGRAMS = 3, 20
# The limit's widest paths pass one-cell gaps and turn at the bound between them, which a B-spline with free
# points a cell or more apart cuts (random-64-64-20's widest path, 0.5 cell, fits to 0.37 with 63 free points,
# 0.48 with 125 and 0.49 with 249). So the refined front's representation is subdivided again, at most
# LIMIT_SUBDIVISIONS times and to MAX_FINE_POINTS, while the fit of the limit's widest path keeps less than
# LIMIT_FIT_KEEPS of its level. Only the WIDE_SEEDS widest seeds are fitted there; the others, whose fits
# were close already, are fitted and made safer in the coarser one and subdivided into the finer exactly.
LIMIT_FIT_KEEPS, LIMIT_SUBDIVISIONS = 0.97, 2

# The run when the user names neither a seeding nor a pipeline: the hybrid (OMPL and the lattice, refinement).
DEFAULT_PIPELINE = "hybrid"
PIPELINE_OPERATORS = ("crossover", "mutation", "mutation_rate", "algorithm")


def pipeline_options(pipeline: str | None = None, **fields) -> PipelineOptions:
    """The options of a run: a named configuration (pipelines/<name>.toml: seed_with, refine and the
    [operators] it sets), with `fields` (PipelineOptions' fields) over it. With no name and no `seed_with`,
    the DEFAULT_PIPELINE; a `seed_with` alone is that seeding with the scenario's own operators."""
    if pipeline is None and "seed_with" not in fields:
        pipeline = DEFAULT_PIPELINE
    named: dict = {}
    if pipeline is not None:
        folder = builtin_folder("pipelines")
        known = sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".toml"))
        if pipeline not in known:
            raise InputError(f"--pipeline {pipeline}: unknown pipeline (known: {', '.join(known)})")
        data = tomllib.loads((folder / f"{pipeline}.toml").read_text())
        named = {k: data[k] for k in ("seed_with", "refine", "default_turning_bound") if k in data}
        named["operators"] = {k: v for k, v in data.get("operators", {}).items() if k in PIPELINE_OPERATORS}
    return PipelineOptions(**{**named, "pipeline": pipeline, **fields})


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
                       rng: np.random.Generator, lattice: LatticePlans | None = None,
                       limit: LimitPlans | None = None, limit_fits: Callable[[], tuple] | None = None,
                       lattice_fits: Callable | None = None) -> InitialPopulation:
    """Random genes, or seeds (seeded_population) from the sources `options.seed_with` names; the limit's
    join the lattice's (`limit`: None where the scenario does not use them; `limit_fits`, `lattice_fits`:
    seeded_population's)."""
    planner, use_lattice = seed_sources(options.seed_with)
    if planner is None and not use_lattice:
        return random_population(scenario, pop_size, rng)
    genes, sources, report, classes = seeded_population(scenario, planner, pop_size, rng, options.seed,
                                                        options.seeding, quiet=options.quiet,
                                                        lattice=lattice if use_lattice else None,
                                                        limit=limit if use_lattice else None,
                                                        limit_fits=limit_fits, lattice_fits=lattice_fits)
    return InitialPopulation(genes, sources, classes, report.as_dict())


def final_front(scenario: Scenario, genes: np.ndarray, sources: list[str], classes: ClassRegistry,
                refined_from: dict[int, tuple[float, ...]] | None = None) -> tuple[Solution, ...]:
    """Score candidate `genes (B, 2n)` exactly; keep the non-dominated ones (feasible only, when any is),
    sorted by length. `sources[k]` says where row k came from; `refined_from[k]`, the objectives of the
    member that row k was refined from."""
    model = scenario.objective_model()
    metrics = model.measure_genes(scenario.representation(), genes)
    chosen = front_rows(model, metrics)
    chosen = chosen[np.argsort(metrics.length[chosen], kind="stable")]
    return _feasible_if_any(_solutions(scenario, genes[chosen], metrics.rows(chosen), [sources[k] for k in chosen],
                                       classes, [(refined_from or {}).get(int(k)) for k in chosen]))


def front_rows(model: ObjectiveModel, metrics: Metrics) -> np.ndarray:
    """The rows of a scored batch that make its front: the non-dominated feasible ones, or, when none is
    feasible, the non-dominated ones by objectives and violation (as the search ranked them)."""
    feasible = metrics.feasible
    candidates = np.flatnonzero(feasible) if feasible.any() else np.arange(len(metrics.length))
    if feasible.any():
        minimised = to_minimised(model.natural(metrics)[candidates], model.senses)
    else:
        minimised = model.penalised(metrics)[candidates]
    return candidates[non_dominated(minimised)]


def _solutions(scenario: Scenario, genes: np.ndarray, metrics: Metrics, sources: list[str],
               classes: ClassRegistry, refined_from: list) -> tuple[Solution, ...]:
    """Solutions of `genes (K, 2n)` with their exact `metrics` (row k for row k): the path (within 0.001 cell),
    homotopy class, curvature and (with shapes) the certificate of each."""
    rep = scenario.representation()
    model = scenario.objective_model()
    natural = model.natural(metrics)
    ctrl = rep.control_points(genes)
    curvature = rep.max_curvature(genes)
    centres = representative_points(scenario.grid)
    solutions = []
    for k in range(len(genes)):
        path, certified = written_path(rep, model, genes[k])
        cert = certify(path, scenario.shapes) if scenario.shapes is not None else None
        crossings, overshoot = int(metrics.crossings[k]), float(metrics.overshoot[k])
        if metrics.feasible[k] and not certified:  # what the written path crosses (its clearance says the rest)
            walked = model.measure_paths(path[None])
            crossings, overshoot = int(walked.crossings[0]), float(walked.overshoot[0])
        solutions.append(Solution(
            objectives=tuple(float(v) for v in natural[k]),
            feasible=bool(metrics.feasible[k]) and certified, crossings=crossings, overshoot=overshoot,
            source=sources[k], control_points=ctrl[k], path=path,
            homotopy=classes.label(signature(path, centres)), refined_from=refined_from[k],
            max_curvature=float(curvature[k]),
            certified=None if cert is None else cert.certified,
            shape_clearance=None if cert is None else cert.clearance, clearance=model.clearance(path),
        ))
    return tuple(solutions)


def written_path(rep: Representation, model: ObjectiveModel, genes: np.ndarray) -> tuple[np.ndarray, bool]:
    """The path front.json writes for `genes (2n,)`, at the PATH_DIGITS decimals written, and whether it is
    feasible exactly as written (ObjectiveModel.certify: the exact walk, and the vehicle's radius by exact
    segment-to-square distances).

    The curve within 0.001 cell has long chords where it is straight, and a chord cuts inside a bend: where
    the curve passes an obstacle corner closer than that, the chord can cut the corner the curve clears.
    Then the denser polyline the objectives scored (0.05 cell apart) is written instead, if it is feasible
    as written; if neither is, the solution is not feasible (the caller marks it so)."""
    for candidate in (rep.polyline, rep.dense_path):  # the dense path only when it is needed (2 s a front)
        path = np.round(candidate(genes), PATH_DIGITS)
        if model.certify(path):
            return path, True
    return path, False


def _feasible_if_any(solutions: tuple[Solution, ...]) -> tuple[Solution, ...]:
    """The front's feasible members when any is feasible (CONTRACT section 5); a member that the search
    found feasible but whose written path is not (written_path) leaves the front here."""
    feasible = tuple(s for s in solutions if s.feasible)
    return feasible if feasible else solutions


def _sources(genes: np.ndarray, initial: InitialPopulation) -> list[str]:
    """Where each final individual came from: its initial source if it survived unchanged, else nsga2."""
    origin = {row.tobytes(): src for row, src in zip(np.asarray(initial.genes, dtype=np.float64), initial.sources)}
    return [origin.get(np.asarray(row, dtype=np.float64).tobytes(), "nsga2") for row in genes]


def refine_front(scenario: Scenario, solutions: tuple[Solution, ...], classes: ClassRegistry,
                 options: RefineOptions, search_evaluations: int, subdivide: bool = True,
                 limit: LimitPlans | None = None, join_limit: bool = False, size: int = 0,
                 coarse_lattice: LatticePlans | None = None, ahead: LimitAhead | None = None
                 ) -> tuple[Scenario, tuple[Solution, ...], dict]:
    """Refine the front: (the scenario whose representation the new front's control points use, the
    new front, the stage's summary for front.json). `search_evaluations`: what NSGA-II spent, which
    bounds the descent's own evaluations. Without `subdivide`, descent keeps the front's control points
    (a replan, whose kept members are at that count). With the clearance (alone), the front's two ends are
    polished by the epigraph NLP after the descent, the safest up to the `limit`'s widest path's length;
    with `join_limit` (the limit is a seed source) its paths join the front in the refined representation
    first, made as safe as the NLP can at their length, and descend beside it. `size`: the descent's front
    may grow to that many members (descent.descend). With the `coarse_lattice`'s plans, where the scenario
    uses the refined lattice (fine_lattice.uses_fine_lattice), its paths join the descent's front the same way.
    `ahead`: the limit's members made in the process beside (LimitAhead), taken from it."""
    polish = "clearance" in scenario.measures and len(scenario.measures) == 1
    if options.method == "nlp":
        if polish:  # the clearance's epigraph NLPs: the other smooth surrogates would gain it nothing
            deadline = time.perf_counter() + options.seconds
            return (scenario, *_polish_clearance(scenario, solutions, classes, limit, deadline))
        return (scenario, *_refine_by_nlp(scenario, solutions, classes, options))
    t0 = time.perf_counter()
    fine, solutions, summary = _refine_by_descent(scenario, solutions, classes, options, search_evaluations,
                                                  subdivide, limit if join_limit and polish else None, size,
                                                  coarse_lattice if uses_fine_lattice(scenario) else None, ahead)
    if polish:
        solutions, summary["nlp"] = _polish_clearance(fine, solutions, classes, limit, t0 + options.seconds)
    return fine, solutions, summary


def _refine_by_descent(scenario: Scenario, solutions: tuple[Solution, ...], classes: ClassRegistry,
                       options: RefineOptions, search_evaluations: int,
                       subdivide: bool = True, limit: LimitPlans | None = None, size: int = 0,
                       coarse_lattice: LatticePlans | None = None, ahead: LimitAhead | None = None
                       ) -> tuple[Scenario, tuple[Solution, ...], dict]:
    """Every member descends on the exact objectives (descent.py), in a representation with free points
    about `FINE_SPACING` apart along the route when the B-spline can be subdivided into the same curves
    (and `subdivide`). The limit's paths, fitted in the one of the limit's median path and made safer
    (_limit_members; by `ahead` when given), descend beside them, at the finer of the two; with the
    `coarse_lattice`'s plans, the refined lattice's paths (_with_fine_lattice)."""
    t0 = time.perf_counter()
    summary = {"method": "descent", "front_members": len(solutions), "accepted": 0, "refined_on_front": 0}
    if not solutions or not all(s.feasible for s in solutions):
        return scenario, solutions, {**summary, "skipped": "the front has no feasible path"}
    route = float(np.median([s.objectives[0] for s in solutions]))
    ctrl = np.array([s.control_points for s in solutions])
    fine, ctrl = _subdivided(scenario, ctrl, route) if subdivide else (scenario, ctrl)
    added = None
    if limit is not None and limit.polylines:
        t1 = time.perf_counter()
        # The members are made at the count along the limit's median path (ahead_scenario), beside (`ahead`)
        # or here alike, so that they are the same where that is not the front's count (random-32-32-20: 29
        # free points against 57). Both counts are the search's B-spline subdivided: the front and the members
        # descend together at the finer, the other's curves subdivided into it, the same curves.
        made = ahead.take() if ahead is not None and subdivide else None
        beside = made is not None
        if not beside:
            at = ahead_scenario(scenario, limit) if subdivide else fine
            finer, matrix, keeps, widest_fit = (_limit_representation(at, limit) if subdivide
                                                else (at, None, None, None))
            added = _limit_members(at, limit, t0 + options.seconds, finer, matrix, widest_fit)
            made = (finer.control_points, keeps, added, time.perf_counter() - t1)
        count, keeps, added, computing = made
        if count > fine.control_points:
            ctrl = _subdivided_to(fine, ctrl, count)
            fine = replace(fine, control_points=count)
        elif count < fine.control_points and len(added):
            coarser = replace(fine, control_points=count)
            members = _subdivided_to(coarser, coarser.representation().control_points(added), fine.control_points)
            added = members[:, 1:-1].reshape(len(added), -1)
        summary["limit_members"] = {"count": len(added), "control_points": fine.control_points,
                                    "widest_fit_keeps": keeps, "seconds": round(time.perf_counter() - t1, 4),
                                    "ahead": beside, "seconds_computing": round(computing, 4)}
    joined = [] if added is None else [(added, "limit")]  # (genes of the rows that join the front, their source)
    if coarse_lattice is not None:
        fine, ctrl, members = _with_fine_lattice(fine, ctrl, summary, coarse_lattice,
                                                 np.array([s.objectives for s in solutions]))
        joined.append((members, "seed:fine_lattice"))
    rep, model = fine.representation(), fine.objective_model(search=True)
    genes = ctrl[:, 1:-1].reshape(len(ctrl), -1)
    # each row's source and objectives, for the rows descended from it
    row_sources = [s.source for s in solutions]
    row_objectives = [s.objectives for s in solutions]
    exact = fine.objective_model()
    for rows, source in joined:
        if len(rows):
            genes = np.vstack([genes, rows])
            row_sources += [source] * len(rows)
            row_objectives += [tuple(float(v) for v in row) for row in exact.natural(exact.measure_genes(rep, rows))]
    reference = to_minimised(np.array([scenario.hv_reference()]), model.senses)[0]
    # the budget: a share of the search's work, each of its evaluations a coarse path of the search's spans
    search_spans = len(scenario.representation().breaks) - 1
    search_work = search_evaluations * (path_cost(route, search_spans, SEARCH_SPACING) + SEARCH_OVERHEAD)
    result = descend(rep, model, genes, options.iterations, options.work_share * search_work, reference,
                     deadline=t0 + options.seconds, size=size)
    summary.update({"iterations": result.iterations, "work": round(result.work), "search_work": round(search_work),
                    "moves": result.moves})
    if not result.changed.any() and len(genes) == len(solutions):  # nothing moved (a budget under one iteration)
        counts = {"search": scenario.control_points, "front": scenario.control_points}
        return scenario, solutions, {**summary, "control_points": counts}
    rows, parent, changed = result.genes, result.parent, result.changed
    metrics = fine.objective_model().measure_genes(rep, rows)
    sources = ["refined" if c else row_sources[p] for p, c in zip(parent, changed)]
    refined_from = [row_objectives[p] if c else None for p, c in zip(parent, changed)]
    order = np.argsort(metrics.length, kind="stable")
    new = _feasible_if_any(_solutions(fine, rows[order], metrics.rows(order), [sources[k] for k in order], classes,
                                      [refined_from[k] for k in order]))
    summary.update({"control_points": {"search": scenario.control_points, "front": fine.control_points},
                    "accepted": int(changed.sum()), "refined_on_front": sum(s.source == "refined" for s in new)})
    return fine, new, summary


def _with_fine_lattice(fine: Scenario, ctrl: np.ndarray, summary: dict, coarse: LatticePlans,
                       front: np.ndarray) -> tuple[Scenario, np.ndarray, np.ndarray]:
    """(the representation the descent runs in, the front's control points `ctrl (K, N, 2)` in it, the refined
    lattice's paths fitted there as genes; fine_lattice.py: from the `coarse` lattice's front too, those that
    the `front (K, 2)` being refined does not dominate). Where the front stops short of the cheapest path
    (SHORT_OF), a B-spline `fine` is subdivided (the same curves) while the longest path's free points would
    be more than FINE_LATTICE_SPACING apart along it, to at most MAX_FINE_POINTS. What it found and took goes
    into the stage's `summary` (run.refinement.fine_lattice)."""
    t0 = time.perf_counter()
    plans = fine_lattice_plans(fine, coarse, front)
    if plans is None:
        summary["fine_lattice"] = {"skipped": TOO_LARGE}
        return fine, ctrl, np.zeros((0, 2 * fine.control_points))
    longest = float(plans.values[:, 0].max(initial=0.0))
    short = len(plans.values) > 0 and bool(plans.values[:, 1].min() < SHORT_OF * front[:, 1].min())
    rep = fine.representation()
    while short and longest / (rep.n_free + 1) > FINE_LATTICE_SPACING and 2 * rep.n_free - 1 <= MAX_FINE_POINTS:
        rep, matrix = rep.subdivided()
        ctrl = matrix[None] @ ctrl
    fine = replace(fine, control_points=rep.n_free)
    fitted = fine_lattice_members(fine, plans)
    # only the fits the front does not dominate: the others would take descent iterations from it (case_e's
    # 16, where the front reaches the plans' potential: 4 of its 5 iterations, hypervolume -0.3%)
    exact = fine.objective_model()
    members = fitted[~weakly_dominated(exact.natural(exact.measure_genes(fine.representation(), fitted)), front)]
    summary["fine_lattice"] = {"factor": FACTOR, "paths": len(plans.polylines), "searches": plans.searches,
                               "fitted": len(fitted), "members": len(members), "control_points": fine.control_points,
                               "seconds_lattice": round(plans.seconds, 4),
                               "seconds": round(time.perf_counter() - t0, 4)}
    return fine, ctrl, members


@dataclass
class LimitAhead:
    """The limit's work done in a process forked beside this one, which has a GIL of its own: for the descent,
    the limit's members (_limit_representation, _limit_members), while the seeding's planners and NSGA-II run
    here, then the fits of its seeds (stage.LimitFitter) that the seeding has not yet come to. The members are
    made in the scenario's representation subdivided along the limit's median path (`ahead_scenario`), as the
    refinement makes them (the descent's front is subdivided along the search front's median path: the same
    count on 10 of benchmarks/limit.py's 11 maps, and both descend at the finer). In a thread beside NSGA-II
    the same work made NSGA-II's many short kernel calls wait for the GIL, and the plan took longer.

    The fits are shared out as they come: each side claims the next plan from a counter both see, so that
    where the planners take long (maze-64-w4: 4 s) the process makes them all, and where they are quick the
    seeding makes them itself while the members are made. Each fit depends on its plan alone: the same
    wherever it is made."""

    makes_members: bool  # or the fits alone
    fitter: LimitFitter
    next_fit: object  # the shared counter: the next plan to fit
    process: object  # the multiprocessing.Process doing the work
    results: object  # the end of the pipe it sends its results through, each (its name, it)
    received: dict = field(default_factory=dict)  # what came through it, by name: "members", ("fit", k)

    @classmethod
    def start(cls, scenario: Scenario, limit: LimitPlans, fit_rounds: int, members_seconds: float | None
              ) -> LimitAhead:
        """Make the limit's members within `members_seconds` (unless None), and fit its paths in `scenario`
        (fit_rounds: stage.fit_limit's)."""
        import multiprocessing

        context = multiprocessing.get_context("fork")
        fine = None if members_seconds is None else ahead_scenario(scenario, limit)
        fitter = LimitFitter(scenario, limit, fit_rounds)
        next_fit = context.Value("i", 0)
        results, sent = context.Pipe(duplex=False)
        process = start_beside(_limit_work_to_pipe, (fitter, next_fit, fine, limit, members_seconds, sent),
                               "hybridplan-limit")
        sent.close()  # the child's end: when the child ends without sending, recv() raises EOFError
        return cls(fine is not None, fitter, next_fit, process, results)

    def take_fits(self) -> tuple[list, list, int]:
        """(the limit's plans, their fits, how many were made beside) as stage.fit_limit makes them: the plans
        the process has not claimed fitted here, and its own taken from it (made here too if it ended
        without them: it failed, and its traceback is on stderr)."""
        count = len(self.fitter.plans)
        here = {}
        while (k := _claim(self.next_fit)) < count:
            here[k] = self.fitter.fit(k)
        beside = [("fit", k) for k in range(count) if k not in here]
        while not all(key in self.received for key in beside) and self._receive():
            pass
        for key in beside:
            if key not in self.received:  # the process ended without it
                here[key[1]] = self.fitter.fit(key[1])
        fits = [here[k] if k in here else self.received.pop(("fit", k)) for k in range(count)]
        return self.fitter.plans, fits, count - len(here)

    def take(self) -> tuple | None:
        """(the count of their representation, the widest fit's share kept, the members' genes, their seconds)
        as _refine_by_descent makes them, or None if they are not made or the process ended without them. The
        process is ended either way."""
        made = None
        if self.makes_members:
            while "members" not in self.received and self._receive():
                pass
            made = self.received.get("members")
        self.close()
        return made

    def _receive(self) -> bool:
        """File the process's next result under its name; False if it ended without more."""
        try:
            name, result = self.results.recv()
        except EOFError:
            return False
        self.received[name] = result
        return True

    def close(self) -> None:
        end_beside(self.process, self.results)


def _claim(counter) -> int:
    """The next plan to fit, from LimitAhead's shared counter, claimed by this process alone."""
    with counter.get_lock():
        k = counter.value
        counter.value = k + 1
    return k


def ahead_scenario(scenario: Scenario, limit: LimitPlans) -> Scenario:
    """The representation LimitAhead makes the limit's members in: the scenario's subdivided along the limit's
    median path, as _subdivided subdivides it along the search front's."""
    nothing = np.zeros((0, scenario.control_points + 2, 2))
    return _subdivided(scenario, nothing, float(np.median(limit.lengths)))[0]


def _limit_work_to_pipe(fitter: LimitFitter, next_fit, fine: Scenario | None, limit: LimitPlans,
                        members_seconds: float | None, sent) -> None:
    """In LimitAhead's process: unless `fine` is None, the limit's members of `fine` as _refine_by_descent
    makes them (within `members_seconds`), then the fits of the plans it claims from `next_fit`, each sent
    through the pipe when made."""
    in_background()  # on what the planners and the search leave of the cores
    with threadpool_limits(limits=1, user_api="blas"):
        if fine is not None:
            t0 = time.perf_counter()
            finer, matrix, keeps, widest_fit = _limit_representation(fine, limit)
            added = _limit_members(fine, limit, t0 + members_seconds, finer, matrix, widest_fit)
            sent.send(("members", (finer.control_points, keeps, added, time.perf_counter() - t0)))
        while (k := _claim(next_fit)) < len(fitter.plans):
            sent.send((("fit", k), fitter.fit(k)))


def _limit_representation(fine: Scenario, limit: LimitPlans
                          ) -> tuple[Scenario, np.ndarray | None, float | None, np.ndarray | None]:
    """(the scenario whose representation the limit's widest seeds are fitted in, the matrix that takes
    `fine`'s control points to its, or None when it is `fine`, the share of its level the widest path's fit
    keeps there, that fit's genes): `fine`'s B-spline subdivided while that fit keeps less than
    LIMIT_FIT_KEEPS, at most LIMIT_SUBDIVISIONS times and to MAX_FINE_POINTS. Other representations: `fine`,
    None, None, None."""
    if fine.kind != "bspline":
        return fine, None, None, None
    rep, matrix = fine.representation(), None
    model = fine.objective_model(search=True)
    widest, level = limit.polylines[-1], float(limit.levels[-1])
    for step in range(LIMIT_SUBDIVISIONS + 1):
        fit = rep.fit(widest, rounds=LIMIT_FIT_ROUNDS)
        keeps = float(model.measure_genes(rep, fit[None]).safety[0]) / level
        if keeps >= LIMIT_FIT_KEEPS or step == LIMIT_SUBDIVISIONS or 2 * rep.n_free - 1 > MAX_FINE_POINTS:
            break
        rep, once = rep.subdivided()
        matrix = once if matrix is None else once @ matrix
    return (fine if matrix is None else replace(fine, control_points=rep.n_free)), matrix, round(keeps, 4), fit


def _limit_members(fine: Scenario, limit: LimitPlans, deadline: float, finer: Scenario | None = None,
                   matrix: np.ndarray | None = None, widest_fit: np.ndarray | None = None) -> np.ndarray:
    """The limit's paths fitted in the refined representation `fine` (least squares alone: a fit that
    crosses an obstacle is left out), each made as safe as the epigraph NLP can at its path's length and a
    little more (LIMIT_SLACK), the lowest as short as it can at the clearance its fit keeps, within the
    turning bound: those feasible to the search's model (which the descent keeps), as genes of `finer`
    (`fine` subdivided: its control points are `matrix` @ fine's) when given. The WIDE_SEEDS widest are
    fitted in `finer` itself (the widest's fit there is `widest_fit` when given, _limit_representation's). A
    fit cuts its path's corners and loses a tenth or more of its clearance where
    it counts; the NLP gives it back. The NLP steps are independent and run on threads (model/threads.each:
    the same result on any count)."""
    if finer is None or matrix is None:
        finer = fine
    coarse = _nlp_stage(fine)
    fine_stage = coarse if finer is fine else _nlp_stage(finer)
    wide = len(limit.polylines) - WIDE_SEEDS  # the seeds from here on are the widest
    jobs = []  # (seed, its stage, its fit's genes, the clearance the fit keeps)
    for k, polyline in enumerate(limit.polylines):
        stage = fine_stage if k >= wide else coarse
        rep, model, _ = stage
        last = k == len(limit.polylines) - 1
        genes = widest_fit if last and widest_fit is not None else rep.fit(polyline, rounds=LIMIT_FIT_ROUNDS)
        # clear of obstacles: a fit that turns too tight (a level's arcs are tighter than the bound below it) is
        # the NLP's to loosen, which holds the bound
        metrics = model.measure_genes(rep, genes[None])
        if replace(metrics, curvature_excess=None).feasible[0]:
            jobs.append((k, stage, genes, float(metrics.safety[0])))

    def polished(job: tuple) -> np.ndarray:
        k, (_, _, nlp), genes, kept = job
        if nlp is None or time.perf_counter() > deadline:
            return genes
        if k == 0:  # the shortest path's: as short as it can be at the clearance its fit keeps
            return nlp.solve(genes, "shorter", kept, deadline, SEED_PROGRAMS).genes
        programs = WIDE_SEED_PROGRAMS if k >= wide else SEED_PROGRAMS
        return nlp.solve(genes, "safer", limit.lengths[k] * (1.0 + LIMIT_SLACK), deadline, programs).genes

    with threadpool_limits(limits=1, user_api="blas"):
        made = each(polished, jobs[::-1])[::-1]  # the widest, which take longest, first
    rows = []
    for (_, stage, *_), genes in zip(jobs, made):
        rep, model, _ = stage
        if not model.measure_genes(rep, genes[None]).feasible[0]:
            continue
        if stage is not fine_stage:  # the same curve in the finer representation
            ctrl = matrix @ rep.control_points(genes[None])[0]
            genes = ctrl[1:-1].reshape(-1)
        rows.append(genes)
    return np.array(rows).reshape(len(rows), 2 * finer.control_points)


def _nlp_stage(scenario: Scenario) -> tuple[Representation, ObjectiveModel, ClearanceNLP | None]:
    """A scenario's representation, its search model and the clearance's NLP on them (None for the y(x)
    PP-spline, which it does not take)."""
    rep, model = scenario.representation(), scenario.objective_model(search=True)
    nlp = ClearanceNLP(scenario.grid, rep, model.search_radius, model.max_curvature) if rep.linear else None
    return rep, model, nlp


def _subdivided(scenario: Scenario, ctrl: np.ndarray, route: float) -> tuple[Scenario, np.ndarray]:
    """(the scenario with the finer count, the same curves' control points): a B-spline front `ctrl (K, N, 2)`
    subdivided until its free points are at most FINE_SPACING apart along `route`, at most MAX_SUBDIVISIONS
    times and to at most MAX_FINE_POINTS; other representations as they are."""
    if scenario.kind != "bspline":
        return scenario, ctrl
    rep = scenario.representation()
    for _ in range(MAX_SUBDIVISIONS):
        if route / (rep.n_free + 1) <= FINE_SPACING or 2 * rep.n_free - 1 > MAX_FINE_POINTS:
            break
        rep, matrix = rep.subdivided()
        ctrl = matrix[None] @ ctrl
    return replace(scenario, control_points=rep.n_free), ctrl


def _subdivided_to(scenario: Scenario, ctrl: np.ndarray, count: int) -> np.ndarray:
    """The control points of the B-spline curves `ctrl (K, N, 2)` of `scenario`'s representation, subdivided
    (the same curves) until they have `count` free points: a count `_subdivided` reaches from it. One matrix,
    built as _limit_representation builds its, takes them there."""
    rep, matrix = scenario.representation(), None
    while rep.n_free < count:
        rep, once = rep.subdivided()
        matrix = once if matrix is None else once @ matrix
    if rep.n_free != count:
        raise ValueError(f"{scenario.control_points} free points do not subdivide into {count}")
    return ctrl if matrix is None else matrix[None] @ ctrl


def _polish_clearance(scenario: Scenario, solutions: tuple[Solution, ...], classes: ClassRegistry,
                      limit: LimitPlans | None, deadline: float) -> tuple[tuple[Solution, ...], dict]:
    """The clearance front's epigraph NLPs (refine/epigraph.py): its safest member made as safe as it can at
    up to the limit's widest path's length (or its own, without the limit), its shortest shorter at its own
    clearance and at the least a feasible path keeps and a little more (epigraph.polish_plan). A result joins
    the front when, scored exactly, it is feasible and no member dominates it; the front keeps its
    non-dominated members."""
    t0 = time.perf_counter()
    rep = scenario.representation()
    summary: dict = {"method": "epigraph", "steps": [], "accepted": 0}
    if not rep.linear or not solutions or not all(s.feasible for s in solutions):
        return solutions, {**summary, "skipped": "no feasible front" if rep.linear else "a y(x) curve"}
    model = scenario.objective_model(search=True)  # the vehicle's radius and the search's margin beyond it
    values = np.array([s.objectives for s in solutions])
    genes = np.array([s.control_points[1:-1].reshape(-1) for s in solutions])
    widest = float(limit.lengths[-1]) if limit is not None and len(limit.lengths) else None
    nlp = ClearanceNLP(scenario.grid, rep, model.search_radius, model.max_curvature)
    kept, origins = [], []
    front = to_minimised(values, model.senses)
    plan = polish_plan(values, widest, model.search_radius)

    def step(planned: tuple[int, str, float, int]):  # the steps are independent: one a thread
        member, mode, bound, programs = planned
        return nlp.solve(genes[member], mode, bound, deadline, programs) if time.perf_counter() <= deadline else None

    # The shorter steps start first: on their finer samples they take the longest (maze-64-w4: 2.0 and 2.7 s
    # against the safer step's 0.6), and on two threads the safer one then goes to whichever comes free first,
    # not before one of them. The results are judged in the plan's order all the same.
    order = sorted(range(len(plan)), key=lambda k: plan[k][1] != "shorter")
    with threadpool_limits(limits=1, user_api="blas"):
        ran = each(step, [plan[k] for k in order])
    results = [ran[order.index(k)] for k in range(len(plan))]
    for (member, mode, bound, _), result in zip(plan, results):
        if result is None:
            summary["stopped_by"] = "time guard"
            break
        metrics = model.measure_genes(rep, result.genes[None])
        after = model.natural(metrics)[0]
        point = to_minimised(after[None], model.senses)[0]
        accepted = bool(metrics.feasible[0]) and not np.any(np.all(front <= point, axis=1))
        if accepted:
            kept.append(result.genes)
            origins.append(member)
            front = np.vstack([front, point])
        summary["steps"].append(PolishStep(member, mode, bound, tuple(values[member]), tuple(map(float, after)),
                                           accepted, result.programs, result.seconds).as_dict())
    new, polished = solutions, ()
    if kept:
        rows = np.array(kept)
        metrics = scenario.objective_model().measure_genes(rep, rows)
        polished = _solutions(scenario, rows, metrics, ["refined"] * len(rows), classes,
                              [solutions[m].objectives for m in origins])
        pool = [s for s in solutions + polished if s.feasible]
        keep = non_dominated(to_minimised(np.array([s.objectives for s in pool]), model.senses))
        new = tuple(sorted((pool[k] for k in keep), key=lambda s: s.objectives[0]))
    summary.update({"accepted": len(kept), "on_front": sum(any(s is p for p in polished) for s in new),
                    "seconds": round(time.perf_counter() - t0, 4)})
    return new, summary


def _refine_by_nlp(scenario: Scenario, solutions: tuple[Solution, ...], classes: ClassRegistry,
                   options: RefineOptions) -> tuple[tuple[Solution, ...], dict]:
    """Polish chosen members with CasADi; the new front is the non-dominated set of old and refined."""
    if not solutions:
        return solutions, {"method": "nlp", "members": [], "accepted": 0}
    genes = np.array([s.control_points[1:-1].reshape(-1) for s in solutions])
    values = np.array([s.objectives for s in solutions])
    senses = scenario.objective_model().senses
    members = choose_members(values, senses, options.select)
    accepted, records = refine_members(scenario, genes, members, options)
    new = solutions
    if accepted:  # only the refined rows are new: score them, then keep the non-dominated of old and new
        order = sorted(accepted)
        rows = np.array([accepted[m] for m in order])
        metrics = scenario.objective_model().measure_genes(scenario.representation(), rows)
        refined = _solutions(scenario, rows, metrics, ["refined"] * len(rows), classes,
                             [solutions[m].objectives for m in order])
        pool = [s for s in solutions + refined if s.feasible]  # every accepted step is feasible
        keep = non_dominated(to_minimised(np.array([s.objectives for s in pool]), senses))
        new = tuple(sorted((pool[k] for k in keep), key=lambda s: s.objectives[0]))
    summary = {"method": "nlp", "select": options.select, "members": [r.as_dict() for r in records],
               "accepted": len(accepted), "refined_on_front": sum(s.source == "refined" for s in new)}
    return new, summary


def _limit_ahead(scenario: Scenario, options: PipelineOptions, limit: LimitPlans | None,
                 use_lattice: bool) -> LimitAhead | None:
    """The limit's work started in a process beside this one, where the seeding takes the limit's paths (as a
    seed source beside the lattice's) and a process may be forked: their fits, and the members the refinement
    will take (the descent, with the clearance alone)."""
    if not (use_lattice and limit is not None and limit.polylines and can_fork_beside()):
        return None
    members = options.refine and options.refinement.method == "descent" and scenario.measures == ("clearance",)
    return LimitAhead.start(scenario, limit, options.seeding.fit_rounds,
                            options.refinement.seconds if members else None)


def check_monotone_route(scenario: Scenario, lattice: LatticePlans) -> None:
    """A monotone task needs an x-monotone route: refuse one whose monotone lattice has no path, before
    any search (the search would only end with no feasible path)."""
    if scenario.monotone and not lattice.polylines:
        raise InputError(f"{scenario.source}: key 'representation.monotone' = true, but no x-monotone path "
                         f"joins the start {list(scenario.start)} and the goal {list(scenario.goal)} (the monotone "
                         "lattice has none); set monotone = false")


# The limit's paths turn no tighter than the search's bound, just inside it (the turning graph's circles)
LIMIT_TURN_MARGIN = (1.0 + CURVATURE_MARGIN) * 1.001


def scenario_limit(scenario: Scenario) -> LimitPlans:
    """The limit seeding source of a scenario: the exact shortest paths at its clearance levels, turning
    no tighter than its bound allows."""
    return limit_plans(scenario.grid, scenario.start, scenario.goal, scenario.radius,
                       turning_radius=(scenario.turning_radius or 0.0) * LIMIT_TURN_MARGIN)


def sizing_plans(limit: LimitPlans | None) -> tuple[np.ndarray, ...]:
    """The limit's paths "auto" sizing must follow as well: its lowest level's and the plain limit's at the
    widest level (the turning graph's path there may take a longer way round, which the search's size
    need not follow: on a 64 x 64 room map it would make 20 free points 96)."""
    if limit is None or not limit.polylines:
        return ()
    widest = limit.plain_widest if limit.plain_widest is not None else limit.polylines[-1]
    return (limit.polylines[0], widest)


def uses_limit(scenario: Scenario) -> bool:
    """Whether the limit source joins the lattice's seeds: for the clearance, and for nav2's inflation
    potential, whose cost also falls with the distance to the obstacles."""
    return "clearance" in scenario.measures or (
        "potential" in scenario.measures and scenario.grid.constants.potential_model == "inflation")


def with_reference(scenario: Scenario, lattice: LatticePlans | None = None, limit: LimitPlans | None = None
                   ) -> Scenario:
    """The scenario with its hypervolume reference point fixed before the search: its own if it states
    one, else just beyond the worst of the lattice front in every objective (metrics.reference_beyond:
    1.1 x the worst length and potential, the paper cases' rule), the lattice computed here unless given.
    A measure whose worst is known has it (objectives.natural_worst: the clearance's is the vehicle's
    radius), and with the clearance the length's reaches past the limit's longest path too (its widest
    level's), the limit computed here unless given. Every run of a scenario gets the same point, whatever
    its seeding: the lattice and the limit are deterministic."""
    if scenario.reference_point is not None:
        return scenario
    if lattice is None:
        lattice = lattice_plans(scenario)
    if not len(lattice.values):  # not seen on a connected task; the map's own rule is better than none
        return replace(scenario, reference_point=scenario.hv_reference(),
                       reference_source="the map's size and the straight line (the lattice found no path)")
    model = scenario.objective_model()
    known = [None, *(natural_worst(m, scenario.radius) for m in model.measures)]
    point = list(reference_beyond(lattice.values, model.senses, known))
    source = f"10% beyond the worst of the lattice front ({lattice.method}, {len(lattice.values)} paths)"
    if "clearance" in model.measures:
        if limit is None:
            limit = scenario_limit(scenario)
        # the plain limit's longest path: where the limit's front ends (a turning path near the widest level
        # may go a longer way round)
        if len(limit.lengths):
            point[0] = max(point[0], (1.0 + REFERENCE_MARGIN) * (limit.plain_length or float(limit.lengths.max())))
            source = (f"10% beyond the longest of the lattice front ({lattice.method}, {len(lattice.values)} "
                      f"paths) and the limit ({len(limit.lengths)} levels); clearance: the vehicle's radius")
    return replace(scenario, reference_point=tuple(point), reference_source=source)


# The default turning bound (cells) of a vehicle of radius R: max(R, DEFAULT_TURNING_RADIUS). A path that
# turns no tighter than half a cell has no cusp, and a disc turns about its own centre no tighter than R.
DEFAULT_TURNING_RADIUS = 0.5


def with_turning_bound(scenario: Scenario, default: bool) -> Scenario:
    """The scenario with its turning bound in force: the scenario's (or --turning-radius's) when set, else
    max(R, DEFAULT_TURNING_RADIUS) when `default` (every pipeline but the paper's method), else none."""
    if scenario.turning_radius is not None:
        return scenario
    if not default:
        return replace(scenario, turning_radius=0.0, max_curvature=None,
                       turning_source="none: the paper's method (set [vehicle] min_turning_radius for one)")
    cells = max(scenario.radius, DEFAULT_TURNING_RADIUS)
    return replace(scenario, turning_radius=cells, max_curvature=1.0 / cells,
                   turning_source=f"the default: max(R, {DEFAULT_TURNING_RADIUS:g} cell)")


def run_pipeline(scenario: Scenario, options: PipelineOptions) -> Front:
    scenario = with_turning_bound(scenario, options.default_turning_bound)
    check_headings(scenario)
    if scenario.radius >= 1.0 and "potential" in scenario.measures and scenario.grid.constants.potential_model \
            == "paper":
        print(f"hybridplan: {scenario.name}: the vehicle's radius ({scenario.radius:g} cells) reaches past the paper's "
              "one-cell potential field, so no feasible path meets it and the front is the shortest path alone; "
              "use [objectives] potential_model = \"inflation\" or safety = \"clearance\"", file=sys.stderr)
    if options.operators:
        scenario = replace(scenario, operators=replace(scenario.operators, **options.operators))
    pop_size = options.pop_size or scenario.pop_size
    generations = options.generations or scenario.generations
    if options.refine and options.refinement.method == "nlp" and "clearance" in scenario.measures \
            and len(scenario.measures) > 1:
        raise InputError("--refine-method nlp: the clearance's epigraph NLP takes it as the only safety measure; "
                         "refine several with --refine-method descent (the default)")
    check_fits(scenario.source, scenario.width * scenario.height, largest_control_points(scenario), pop_size)
    rng = np.random.default_rng(options.seed)
    seconds: dict[str, float] = {}

    t0 = time.perf_counter()
    _, use_lattice = seed_sources(options.seed_with)
    lattice = None
    # Seeding solves hundreds of tiny least-squares fits: more BLAS threads only contend for them (on a busy
    # two-core machine they made the fits several times slower; benchmarks/README.md, lattice seeding).
    limit, ahead = None, None
    try:
        with threadpool_limits(limits=1, user_api="blas"):
            if uses_limit(scenario) and (use_lattice or ("clearance" in scenario.measures
                                                         and scenario.reference_point is None)):
                Progress("limit", 1, quiet=options.quiet).message(
                    "limit: the exact shortest paths that keep each clearance level")
                limit = scenario_limit(scenario)
            if (use_lattice or scenario.control_points == AUTO or scenario.monotone
                    or scenario.reference_point is None):
                Progress("lattice", 1, quiet=options.quiet).message(
                    "lattice: the Pareto front of 16-connected grid paths")
                lattice = lattice_plans(scenario)
                check_monotone_route(scenario, lattice)
                scenario = with_reference(scenario, lattice, limit)
            if scenario.control_points == AUTO:  # the same for every seeding arm: it rests on the lattice (and limit)
                scenario = size_representation(scenario, lattice, sizing_plans(limit))
                choice = scenario.representation_choice
                Progress("sizing", 1, quiet=options.quiet).message(
                    f"representation: {scenario.control_points} free control points ({choice['reason']})")
            # the limit's seeds fitted beside the planners, and its members for the refinement made beside
            # NSGA-II (from this scenario, the one the search and the refinement start from)
            ahead = _limit_ahead(scenario, options, limit, use_lattice)
            initial = initial_population(scenario, options, pop_size, rng, lattice, limit,
                                         ahead.take_fits if ahead is not None else None)
        seconds["seeding"] = time.perf_counter() - t0

        reference = scenario.hv_reference()
        result = run_nsga2(scenario.representation(), scenario.objective_model(search=True), scenario.operators,
                           pop_size, generations, options.seed, reference, initial=initial.genes, quiet=options.quiet)
        seconds["nsga2"] = result.seconds

        t0 = time.perf_counter()
        Progress("scoring", 1, quiet=options.quiet).message("scoring the final front exactly (0.05-cell sampling)")
        solutions = final_front(scenario, result.genes, _sources(result.genes, initial), initial.classes)
        seconds["scoring"] = time.perf_counter() - t0
        refinement = None
        searched = scenario  # refinement may subdivide the representation; the search's operators are this one's
        if options.refine:
            t0 = time.perf_counter()
            clearance = "clearance" in scenario.measures
            how = ("every member by exact-gradient descent" if options.refinement.method == "descent"
                   else "the front's ends with the clearance's epigraph NLP" if clearance
                   else f"front members ({options.refinement.select}) with CasADi/IPOPT")
            Progress("refine", 1, quiet=options.quiet).message(f"refining {how}")
            # The descent's products are of a front's gradients, the fits' and NLP's smaller: more BLAS threads
            # than one only contend for them, and with another process on the other core they made the stage
            # two to four times slower (benchmarks/README.md, "How close to the best possible").
            with threadpool_limits(limits=1, user_api="blas"):
                scenario, solutions, refinement = refine_front(scenario, solutions, initial.classes, options.refinement,
                                                               result.evaluations, limit=limit if clearance else None,
                                                               join_limit=use_lattice,
                                                               coarse_lattice=lattice if use_lattice else None,
                                                               ahead=ahead)
            seconds["refine"] = time.perf_counter() - t0
    finally:
        if ahead is not None:  # ended whether the refinement took its members or not (it failed, say)
            ahead.close()

    classes_on_front = sorted({s.homotopy for s in solutions}, key=lambda h: int(h[1:]))
    run = {
        "seed": options.seed, "pipeline": options.pipeline, "seed_with": options.seed_with, "refine": options.refine,
        "seeding": initial.report, "refinement": refinement, "homotopy_classes_on_front": classes_on_front,
        "pop_size": pop_size, "generations": generations, "evaluations": result.evaluations,
        "operators": {"crossover": scenario.operators.crossover, "mutation": scenario.operators.mutation,
                      "mutation_rate": scenario.operators.mutation_rate,
                      "eliminate_duplicates": scenario.operators.eliminate_duplicates,
                      "distribution_indices": dict(zip(("sbx", "pm"),
                                                       distribution_indices(2 * searched.control_points)))},
        "algorithm": scenario.operators.algorithm,
        "penalty_mode": scenario.penalty_mode,
        "seconds": {k: round(v, 4) for k, v in seconds.items()},
    }
    summary = scenario_summary(scenario)
    model = scenario.objective_model()
    return Front(summary, dict(zip(model.names, model.senses)), solutions, run, reference, result.history)

"""The seeding stage: OMPL paths from distinct homotopy classes and lattice front members -> fitted genes
-> initial population."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np
from scipy.ndimage import gaussian_filter1d
from scipy.optimize import least_squares
from scipy.sparse import csr_matrix, vstack

from hybridplan.io.scenario import Scenario
from hybridplan.model.curves import Representation, resample_polyline
from hybridplan.model.curves.fitting import FIT_ROUNDS
from hybridplan.model.grid import Grid
from hybridplan.model.objectives import CURVATURE_MARGIN, ObjectiveModel
from hybridplan.model.trust_region import least_squares_in_box
from hybridplan.progress import Progress
from hybridplan.seeding.homotopy import ClassRegistry, representative_points, signature
from hybridplan.seeding.lattice_seeds import LatticePlans
from hybridplan.seeding.limit import LimitPlans
from hybridplan.seeding.planners import DUBINS_PLANNERS, PLAN_ITERATIONS, PlanStats, plan_once

# Clearance margins (cells) of the hinge refits, one retry each. With 0.15-0.6, a fit was hardly ever
# feasible before the last two; these give more feasible seeds and better fronts (benchmarks/README.md,
# seeding: `benchmarks/seed_margins.py`).
FIT_MARGINS = (0.45, 0.6, 0.75, 0.9)
DEVIATION_WEIGHT, HINGE_WEIGHT = 0.3, 10.0  # fit_seed's residuals: distance from the plan, clearance hinge
# With a turning bound, the refits also hinge the curvature above CURVATURE_AIM x the bound (so that it holds
# between their points too) at BEND_SAMPLES points a span, weighted per unit of relative excess. From a turning
# radius of SMOOTHED_FROM cells, WIDE_TURN_AIM: at 0.9 most refits of a lattice plan's corners still peaked
# over the bound between the points (random-64-64-20 at one cell: 0 of 24 lattice seeds feasible, 11 at 0.8;
# the front's shortest path 79.2 -> 74.3, maze-64-w4's hypervolume 0.948 -> 0.980 of the unbounded front's;
# benchmarks/README.md, "Paths a vehicle can drive, checked again"). Under the default half-cell bound 0.8
# was no better (room-64-64-8 -0.8%), so 0.9 stays there.
CURVATURE_WEIGHT, CURVATURE_AIM, WIDE_TURN_AIM, BEND_SAMPLES = 3.0, 0.9, 0.8, 4
FIT_SPACING, CHECK_SPACING = 4.0, 0.5  # cells between the refit's points on a long route (fit_sample_counts)
# A refit whose dense Jacobian has rows x genes^2 above this (its SVD, ~4 rows genes^2 flops, about 25 ms here)
# takes its trust-region steps by LSMR on the Jacobian as a sparse matrix (a row has at most 8 non-zeros: four
# control points) instead of an SVD of it each step. On a 1024 x 1024 map of rooms (3,876 x 192) the refits
# took 8.0 -> 3.6 s, on a 2048 x 2048 one 11.6 -> 5.5 s, the fronts' hypervolume 1.008 and 1.017 of before;
# on a 4096 x 4096 one the lattice members' fits 34 -> 21 s, each ending as before. Every map up to 256 x 256
# stays below it and keeps the SVD's steps (benchmarks/README.md, "Fits on long routes").
SPARSE_REFIT_ABOVE = 5e7
# The banded trust region (RefitSteps "banded") forms J'J: from the dense Jacobian by BLAS, or from the sparse
# one, whose products cost little but carry scipy.sparse's overhead a step. On den312d's replan, 12 fits of
# 410 rows: the dense one as fast at 48 and 64 free points, the sparse 10% faster at 80 and 100, 40% at 125
# (0.80 -> 0.48 s; benchmarks/README.md, "Faster refits, the short end, the descent's iterations").
SPARSE_BANDED_ABOVE = 1e7
REFIT_XTOL = 1e-3  # scipy's xtol (relative to the genes' norm), where RefitSteps.step_cells is None
# With a turning radius of SMOOTHED_FROM cells or more, a plan whose plain fit turns tighter than the bound is
# fitted again smoothed (smoothed_polyline) by a Gaussian of these multiples of the turning radius, before
# the hinged refits: a lattice plan's 16-connected corners made its fits turn at 80-3,600 per cell against a
# bound of 0.48 on the TurtleBot3 map (R = 2.1 cells); smoothed by one to two radii, every one of eight fitted
# within it, obstacle-free, without a refit. Under the default half-cell bound smoothing by a cell or two
# cut the room map's doors (fresh fronts -2.3%): there the hinged refits stay (benchmarks/README.md,
# "Replanning on any map").
SMOOTHED_FROM = 1.0
SMOOTHING_SCALES = (1.0, 2.0)
SMOOTHING_SPACING = 0.25  # cells between the smoothed plan's points
# A replan's fits (SeedOptions.tighten) that end clear of obstacles but turning too tight are fitted once
# more to their own curve with the curvature hinge aimed at these shares of the bound, until one holds it, and
# that refit joins the search's start beside the fit: a replan's short search does not smooth such fits as a
# fresh run's 500 generations do. On a 64 x 64 map of scattered cells 7 -> 21 of 24 lattice fits feasible;
# over the held-out replan benchmark's 32 changes the worst 0.792 -> 0.871 of a fresh run's hypervolume
# (0.948 -> 0.963 without the 256 x 256 map). In place of the fit it lost on a room map's changes, and in
# fresh runs as well (-1.6% to +1.0%): they keep their fits (benchmarks/README.md, "Tightened fits in replans").
TIGHTEN_AIMS = (0.7, 0.5)


@dataclass(frozen=True)
class RefitSteps:
    """How fit_seed's obstacle-aware refits take their least-squares steps."""
    # "trf": scipy's least_squares (an SVD of the dense Jacobian a step, or LSMR on a large sparse one);
    # "banded": Gauss-Newton steps in a trust region solved on the band of J'J (model/trust_region.py)
    solver: str = "trf"
    # a refit stops when a step moves the genes by less than this (their norm, in cells); None: by REFIT_XTOL
    # of their norm, which grows with the map and the count (0.3 cell on a 64 x 64 map at 48 points, 2.8 cells
    # on a 256 x 256 one at 191)
    step_cells: float | None = None


@dataclass(frozen=True)
class SeedOptions:
    classes: int = 8  # stop after this many distinct classes
    tries: int = 24  # at most this many plans
    # and at most this many planner iterations in all (each plan at most PLAN_ITERATIONS): about 20 s of RRT
    # on a 1024 x 1024 map of rooms, a few thousand on a 64 x 64 map (where it is never reached)
    iterations: int = 1_000_000
    seconds: float = 60.0  # a guard only: planning stopped by it is not reproducible (the report says so)
    fraction: float = 0.5  # of the population that comes from seeds (fitted seeds + perturbed copies)
    noise: float = 1.0  # cells: standard deviation of the perturbation of copied seeds
    lattice_members: int | None = None  # lattice front members fitted as seeds; None: lattice_members()
    fit_rounds: int = FIT_ROUNDS  # each fit's tangent-distance rounds (fitting.fit_linear)
    tighten: bool = False  # the lattice fits' last refits to their own curve, aimed inside the bound (TIGHTEN_AIMS)
    refit: RefitSteps = RefitSteps()  # the lattice fits' refits' steps


@dataclass(frozen=True)
class ClassPath:
    signature: tuple[int, ...]
    polyline: np.ndarray  # (K, 2) the shortest simplified plan of this class
    length: float


@dataclass(frozen=True)
class Seed:
    genes: np.ndarray  # (2n,)
    signature: tuple[int, ...]  # of the fitted curve
    feasible: bool
    same_class: bool  # the fitted curve kept its plan's class
    retries: int
    over_bound: bool = False  # it turns tighter than the vehicle's bound (and may break more)
    # infeasible only because it turns tighter than the vehicle's bound: a start that the search smooths (with
    # a penalty of its relative excess), where an obstacle's crossing would stay
    turns_too_tight: bool = False
    # with SeedOptions.tighten, for a fit infeasible only by the bound: genes of a feasible refit of it to its own
    # curve, aimed inside the bound (TIGHTEN_AIMS), that join the population beside it
    tightened: np.ndarray | None = None

    @property
    def usable(self) -> bool:
        """In its plan's class and feasible, or infeasible only by the turning bound."""
        return self.same_class and (self.feasible or self.turns_too_tight)


@dataclass(frozen=True)
class SeedingReport:
    planner: str
    tries: int
    classes_found: int
    seeds: int
    seeds_feasible: int
    seeds_kept_class: int
    plans_not_monotone: int
    seconds_planning: float
    seconds_fitting: float
    lattice: dict | None = None  # the lattice source: front, proxy, front_size, members_fitted, feasible, ...
    limit: dict | None = None  # the limit source: levels, lengths, widest, corners, feasible, kept, seconds...
    dubins: dict | None = None  # the Dubins plans made when no seed turned within the bound: classes, feasible...
    iterations: int = 0  # OMPL's planner iterations, over all plans
    stopped_by: str = ""  # what ended planning (find_classes): classes | tries | iterations | time guard

    def as_dict(self) -> dict:
        return {k: (round(v, 4) if isinstance(v, float) else v) for k, v in self.__dict__.items()}


def polyline_length(p: np.ndarray) -> float:
    return float(np.sqrt((np.diff(p, axis=0) ** 2).sum(axis=1)).sum())


@dataclass(frozen=True)
class Planning:
    """What the OMPL part of seeding did: plans made, planner iterations used, and what stopped it:
    "classes", "tries" or "iterations" (counts: the same seed repeats), or "time guard" (it may not)."""

    tries: int
    iterations: int
    stopped_by: str


def find_classes(scenario: Scenario, planner: str, options: SeedOptions, seed: int, centres: np.ndarray,
                 progress: Progress, turning_radius: float = 0.0) -> tuple[list[ClassPath], Planning]:
    """Plan repeatedly (each try with its own derived seed) until `options.classes` classes, `options.tries`
    plans or `options.iterations` planner iterations in all; keep the shortest plan per homotopy class.
    Every stop is a count, so the same seed gives the same plans however loaded the machine is; the
    `options.seconds` guard (for a planner that never finishes) is the exception, and says so.
    `turning_radius` > 0: the plans turn no tighter (plan_once's Dubins plans)."""
    best: dict[tuple[int, ...], ClassPath] = {}
    deadline = time.perf_counter() + options.seconds
    tries, iterations, stopped_by = 0, 0, "tries"
    for attempt in range(options.tries):
        if len(best) >= options.classes:
            stopped_by = "classes"
            break
        if iterations >= options.iterations:
            stopped_by = "iterations"
            break
        if time.perf_counter() > deadline:
            stopped_by = "time guard"
            break
        tries += 1
        stats = PlanStats()
        polyline = plan_once(scenario.grid, scenario.start, scenario.goal, planner, seed * 1009 + attempt,
                             max_seconds=max(deadline - time.perf_counter(), 0.0), radius=scenario.radius,
                             max_iterations=min(PLAN_ITERATIONS, options.iterations - iterations), stats=stats,
                             turning_radius=turning_radius)
        iterations += stats.iterations
        if stats.guard:  # this plan was cut short by the clock: the loop stops at its next check
            stopped_by = "time guard"
        if polyline is not None:
            sig = signature(polyline, centres)  # after simplifying: a shortcut may change the side
            length = polyline_length(polyline)
            if sig not in best or length < best[sig].length:
                best[sig] = ClassPath(sig, polyline, length)
        progress.update(attempt + 1, f"classes {len(best)}")
    if stopped_by == "tries" and len(best) >= options.classes:  # the last plan found the last class
        stopped_by = "classes"
    return sorted(best.values(), key=lambda c: c.length), Planning(tries, iterations, stopped_by)


def fit_seed(rep: Representation, model: ObjectiveModel, grid: Grid, cls: ClassPath, centres: np.ndarray,
             first_retry: int = 1, rounds: int = FIT_ROUNDS, tighten: bool = False,
             refit_steps: RefitSteps | None = None, margins: tuple[float, ...] = FIT_MARGINS) -> Seed:
    """Fit the class's plan into genes. A plain least-squares fit cuts corners, so when it crosses an
    obstacle, turns tighter than the vehicle's bound or changes class, fit again: first, when it turns too
    tight under a turning radius of SMOOTHED_FROM cells or more, the plan smoothed to that radius
    (smoothed_polyline); then with obstacles in the objective: deviation from the plan plus a hinge on the
    curve's clearance (signed distance) below a margin beyond the vehicle's radius, growing the margin each
    retry, and (with a turning bound, a linear representation) a hinge on its curvature.
    `first_retry` > 1 starts the retries at that margin of FIT_MARGINS; `rounds`: the first fit's
    tangent-distance rounds. With `tighten`, when no fit is feasible but some only turn too tight, the one
    turning least is fitted to its own curve with the curvature aimed at TIGHTEN_AIMS of the bound; a refit
    that holds the bound comes back beside the fit as `Seed.tightened`. `refit_steps`: how the refits step
    (RefitSteps; None: scipy's trf, as a fresh run's). `margins`: the retries' clearance margins beyond the
    vehicle's radius."""
    steps = refit_steps or RefitSteps()
    genes = rep.fit(cls.polyline, rounds=rounds)
    seed = _judge(rep, model, genes, cls, centres, 0)
    if seed.feasible and seed.same_class:
        return seed
    tried = [seed]
    if seed.over_bound and 1.0 / model.max_curvature >= SMOOTHED_FROM:
        # a plan's corners, followed too closely: fit the plan smoothed to the turning radius
        for scale in SMOOTHING_SCALES:
            smoothed = smoothed_polyline(cls.polyline, scale / model.max_curvature)
            seed = _judge(rep, model, rep.fit(smoothed, rounds=rounds), cls, centres, 0)
            if seed.feasible and seed.same_class:
                return seed
            tried.append(seed)
    fit_count, check_count = fit_sample_counts(cls.length)
    pts = resample_polyline(cls.polyline, fit_count)
    u_fit, u_check = np.linspace(0.0, 1.0, len(pts)), np.linspace(0.0, 1.0, check_count)
    dense_work = (2 * len(pts) + check_count) * rep.n_var ** 2
    sparse = rep.linear and dense_work > (SPARSE_BANDED_ABOVE if steps.solver == "banded" else SPARSE_REFIT_ABOVE)
    if rep.linear:
        a_fit, a_check = rep.basis_at(u_fit), rep.basis_at(u_check)
    if sparse:  # the bases' non-zeros, for every retry's sparse Jacobian
        fit_entries, check_entries = _entries(a_fit), _entries(a_check)
    # the hinge keeps the margin beyond the vehicle's radius: the curve's body, not its centre line, clears
    margins = [margin + model.radius for margin in margins]
    turning = None  # (C' basis, C'' basis, the hinge's curvature) at BEND_SAMPLES points a span
    if tried[0].over_bound and rep.linear:  # only where the plain fit broke the bound: the others' refits stay
        bend_count = BEND_SAMPLES * (len(rep.breaks) - 1) + 1
        aim = WIDE_TURN_AIM if 1.0 / model.max_curvature >= SMOOTHED_FROM else CURVATURE_AIM
        turning = (rep.derivative_basis(bend_count, 1), rep.derivative_basis(bend_count, 2),
                   aim * model.max_curvature)

    def refit(start: np.ndarray, target: np.ndarray, margin: float, turning: tuple | None) -> np.ndarray:
        """Genes from `start` that follow `target` (fit points) clear of obstacles by `margin`, and with
        `turning`, within its curvature (least squares on the hinged residuals)."""
        def residuals(g: np.ndarray) -> np.ndarray:
            ctrl = rep.control_points(g[None])[0]
            if rep.linear:
                on_fit, on_check = a_fit @ ctrl, a_check @ ctrl
            else:
                on_fit, on_check = rep.evaluate(ctrl, u_fit), rep.evaluate(ctrl, u_check)
            deviation = (on_fit - target).ravel()
            clearance = grid.clearance_at(on_check)
            parts = [DEVIATION_WEIGHT * deviation, HINGE_WEIGHT * np.maximum(0.0, margin - clearance)]
            if turning is not None:
                parts.append(_curvature_hinge(ctrl, *turning)[0])
            return np.concatenate(parts)

        def jacobian(g: np.ndarray) -> np.ndarray:
            jac = _fit_jacobian(rep, grid, g, a_fit, a_check, margin)
            if turning is None:
                return jac
            rows, block = _curvature_jacobian(rep, g, turning)
            bend = np.zeros((len(turning[0]), rep.n_var))
            bend[rows] = block
            return np.vstack([jac, bend])

        def sparse_jacobian(g: np.ndarray) -> csr_matrix:
            jac = _sparse_fit_jacobian(rep, grid, g, a_fit, a_check, fit_entries, check_entries, margin)
            if turning is None:
                return jac
            rows, block = _curvature_jacobian(rep, g, turning)
            r, c = np.nonzero(block)
            bend = csr_matrix((block[r, c], (rows[r], c)), shape=(len(turning[0]), rep.n_var))
            return vstack([jac, bend], format="csr")

        # Loose tolerances: over case_b-e x 5 seeds, 1e-3 gives as many feasible seeds as 1e-5 (98) with
        # 44% fewer evaluations; 1e-2 loses some (94).
        # The monotone PP-spline has no analytic Jacobian here: least_squares differences the genes.
        xtol = REFIT_XTOL if steps.step_cells is None else steps.step_cells / max(float(np.linalg.norm(start)), 1.0)
        if steps.solver == "banded" and rep.linear:
            return least_squares_in_box(residuals, sparse_jacobian if sparse else jacobian, start, rep.lower,
                                        rep.upper, 30 * rep.n_var, ftol=1e-3, xtol=xtol)
        solver = {"jac": jacobian if rep.linear else "2-point"}
        if sparse:
            solver = {"jac": sparse_jacobian, "tr_solver": "lsmr", "tr_options": {"atol": 1e-10, "btol": 1e-10}}
        return least_squares(residuals, start, **solver, bounds=(rep.lower, rep.upper), max_nfev=30 * rep.n_var,
                             ftol=1e-3, xtol=xtol).x

    for retry, margin in list(enumerate(margins, start=1))[first_retry - 1:]:
        genes = refit(genes, pts, margin, turning)
        seed = _judge(rep, model, genes, cls, centres, retry)
        if seed.feasible and seed.same_class:
            return seed
        tried.append(seed)
        if seed.turns_too_tight and seed.same_class and tried[-2].turns_too_tight:
            break  # clear of obstacles twice running: a wider obstacle margin would not loosen the turn
    feasible = [s for s in tried if s.feasible]
    if feasible:
        return feasible[-1]
    usable = [s for s in tried if s.usable]
    if tighten and usable and turning is not None:
        closest = min(usable, key=lambda s: float(rep.max_curvature(s.genes[None])[0]))
        own = a_fit @ rep.control_points(closest.genes[None])[0]
        margin = margins[max(closest.retries, 1) - 1]  # the margin it was fitted at (a plain fit: the first)
        genes = closest.genes
        for aim in TIGHTEN_AIMS:
            genes = refit(genes, own, margin, turning[:2] + (aim * model.max_curvature,))
            seed = _judge(rep, model, genes, cls, centres, closest.retries)
            if seed.feasible and seed.same_class:
                return replace(usable[-1], tightened=genes)
    return usable[-1] if usable else tried[-1]


def smoothed_polyline(polyline: np.ndarray, sigma: float) -> np.ndarray:
    """`polyline (K, 2)` resampled every SMOOTHING_SPACING cells and smoothed by a Gaussian of `sigma` cells
    along its arc length, its ends kept: a grid plan's corners rounded to about that radius."""
    length = polyline_length(polyline)
    count = max(int(np.ceil(length / SMOOTHING_SPACING)) + 1, 3)
    points = resample_polyline(polyline, count)
    smoothed = gaussian_filter1d(points, sigma / (length / (count - 1)), axis=0, mode="nearest")
    smoothed[0], smoothed[-1] = points[0], points[-1]
    return smoothed


def fit_sample_counts(length: float) -> tuple[int, int]:
    """(points the refit follows, points whose clearance it checks) for a plan `length` cells long: 80 and
    250 on the paper's maps; on a longer route one every FIT_SPACING and CHECK_SPACING cells, so that a
    3000-cell route's turns and obstacles are seen as a 100-cell one's are."""
    return max(80, int(np.ceil(length / FIT_SPACING))), max(250, int(np.ceil(length / CHECK_SPACING)))


def _fit_jacobian(rep: Representation, grid: Grid, g: np.ndarray, a_fit: np.ndarray, a_check: np.ndarray,
                  margin: float) -> np.ndarray:
    """The Jacobian of fit_seed's residuals: the deviation rows are linear in the control points; the
    hinge rows take the clearance's gradient by central differences in the plane. Cheaper than
    least_squares' own finite differences in the genes (a residual evaluation per gene): one clearance
    lookup in all."""
    columns, active, slopes = _hinge_slopes(rep, grid, g, a_check, margin)
    n_dev = 2 * len(a_fit)
    jac = np.zeros((n_dev + len(a_check), rep.n_var))
    for c in (0, 1):  # deviation row 2i + c is coordinate c of fit point i
        jac[c:n_dev:2, c::2] = DEVIATION_WEIGHT * a_fit[:, columns]
    for c in (0, 1):
        jac[n_dev:, c::2] = -HINGE_WEIGHT * (active * slopes[c])[:, None] * a_check[:, columns]
    return jac


def _gene_columns(rep: Representation, g: np.ndarray) -> np.ndarray:
    """(n,) the basis column of each gene's control point (after the start; sorted by x when monotone)."""
    free = g.reshape(rep.n_free, 2)
    order = np.argsort(free[:, 0], kind="stable") if rep.monotone else np.arange(rep.n_free)
    position = np.empty(rep.n_free, dtype=np.int64)
    position[order] = np.arange(rep.n_free)
    return 1 + position


def _curvature_hinge(ctrl: np.ndarray, d1: np.ndarray, d2: np.ndarray, bound: float) -> tuple:
    """(residuals (C,), and for the Jacobian: C' (C, 2), C'' (C, 2), |C'|^2 (C,), the signed curvature (C,),
    active (C,)) of the curvature hinge CURVATURE_WEIGHT x max(0, |k| / bound - 1) at C parameters, for the
    curve with control points `ctrl (N, 2)` (`d1`, `d2`: its derivative bases there)."""
    v, a = d1 @ ctrl, d2 @ ctrl
    speed2 = np.maximum((v ** 2).sum(axis=1), 1e-18)
    kappa = (v[:, 0] * a[:, 1] - v[:, 1] * a[:, 0]) / speed2 ** 1.5
    excess = np.minimum(np.abs(kappa) / bound, 1001.0) - 1.0  # a cusp weighs as 1000, as in the objectives
    return CURVATURE_WEIGHT * np.maximum(excess, 0.0), v, a, speed2, kappa, excess > 0.0


def _curvature_jacobian(rep: Representation, g: np.ndarray, turning: tuple) -> tuple[np.ndarray, np.ndarray]:
    """(the hinge's active points (A,), its Jacobian's rows there (A, 2n)): k = (x'y'' - y'x'') / s^1.5
    with s = |C'|^2, so dk/dx' = y'' / s^1.5 - 3 k x' / s, dk/dy' = -x'' / s^1.5 - 3 k y' / s,
    dk/dx'' = -y' / s^1.5, dk/dy'' = x' / s^1.5; C' and C'' are the bases times the control points."""
    d1, d2, bound = turning
    columns = _gene_columns(rep, g)
    _, v, a, speed2, kappa, active = _curvature_hinge(rep.control_points(g[None])[0], d1, d2, bound)
    rows = np.flatnonzero(active)
    v, a, s, k = v[rows], a[rows], speed2[rows], kappa[rows]
    root = s ** -1.5
    scale = (CURVATURE_WEIGHT * np.sign(k) / bound)[:, None]
    b1, b2 = d1[rows][:, columns], d2[rows][:, columns]
    block = np.zeros((len(rows), rep.n_var))
    block[:, 0::2] = scale * ((a[:, 1] * root - 3.0 * k * v[:, 0] / s)[:, None] * b1 - (v[:, 1] * root)[:, None] * b2)
    block[:, 1::2] = scale * ((-a[:, 0] * root - 3.0 * k * v[:, 1] / s)[:, None] * b1 + (v[:, 0] * root)[:, None] * b2)
    return rows, block


def _hinge_slopes(rep: Representation, grid: Grid, g: np.ndarray, a_check: np.ndarray, margin: float
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(the basis column of each gene's control point (n,), which check points' hinges are active (C,), the
    clearance's slope in x and y at each check point (2, C))."""
    columns = _gene_columns(rep, g)
    q = a_check @ rep.control_points(g[None])[0]
    step = 1e-4
    shifts = np.array([[0.0, 0.0], [step, 0.0], [-step, 0.0], [0.0, step], [0.0, -step]])
    clearance = grid.clearance_at(q[None, :, :] + shifts[:, None, :])  # one lookup for all five
    active = margin - clearance[0] > 0.0
    slopes = np.array([(clearance[1 + 2 * c] - clearance[2 + 2 * c]) / (2.0 * step) for c in (0, 1)])
    return columns, active, slopes


def _entries(basis: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(rows, columns, values) of the non-zeros of a basis matrix (a B-spline row has four)."""
    rows, columns = np.nonzero(basis)
    return rows, columns, basis[rows, columns]


def _sparse_fit_jacobian(rep: Representation, grid: Grid, g: np.ndarray, a_fit: np.ndarray, a_check: np.ndarray,
                         fit_entries: tuple, check_entries: tuple, margin: float) -> csr_matrix:
    """`_fit_jacobian` as a sparse matrix, assembled from the bases' non-zeros (`_entries`) and the active
    hinges alone: the same entries and values, in the same order, as the dense one converted (that
    conversion scanned every entry of a 14,500 x 192 matrix at each step of a refit on a 4096 x 4096 map)."""
    columns, active, slopes = _hinge_slopes(rep, grid, g, a_check, margin)
    point_of = np.full(rep.n_free + 2, -1, dtype=np.int64)  # the gene point of each basis column; -1: an end
    point_of[columns] = np.arange(rep.n_free)
    rows, cols, values = [], [], []
    r, q, v = fit_entries
    point = point_of[q]
    keep = point >= 0
    r, point, v = r[keep], point[keep], DEVIATION_WEIGHT * v[keep]
    n_dev = 2 * len(a_fit)
    for c in (0, 1):
        rows.append(2 * r + c)
        cols.append(2 * point + c)
        values.append(v)
    r, q, v = check_entries
    point = point_of[q]
    keep = (point >= 0) & active[r]
    r, point, v = r[keep], point[keep], v[keep]
    for c in (0, 1):
        rows.append(n_dev + r)
        cols.append(2 * point + c)
        values.append(-HINGE_WEIGHT * slopes[c][r] * v)
    jac = csr_matrix((np.concatenate(values), (np.concatenate(rows), np.concatenate(cols))),
                     shape=(n_dev + len(a_check), rep.n_var))
    jac.sort_indices()
    jac.eliminate_zeros()
    return jac


def _judge(rep, model, genes, cls, centres, retry) -> Seed:
    metrics = model.measure_genes(rep, genes[None])
    # Counted crossings are exact on any polyline: the written path's (within 0.001 of the curve) will do.
    sig = signature(rep.polyline(genes), centres)
    # Over the bound as the search holds it (CURVATURE_MARGIN inside): a seed between the two would be
    # feasible as written but not to the search, which would drop it (a limit path's arcs of radius 0.5 sit
    # exactly on the default bound)
    over = model.max_curvature is not None and bool(
        rep.max_curvature(genes[None])[0] > model.max_curvature / (1.0 + CURVATURE_MARGIN))
    others_ok = bool(replace(metrics, curvature_excess=None).feasible[0])
    return Seed(genes, sig, others_ok and not over, sig == cls.signature, retry, over, over and others_ok)


def is_x_monotone(polyline: np.ndarray) -> bool:
    return bool(np.all(np.diff(polyline[:, 0]) >= -1e-9))


def lattice_members(n_free: int) -> int:
    """How many lattice front members to fit for `n_free` free control points: as many as the free points,
    between 8 and 24. A curve of few control points follows neighbouring members with nearly the same
    curve, so more add little (8, 12 and 24 members gave the same fronts on case_b and case_e at 8 free
    points), and there each fit costs most (several obstacle-aware refits); with many, more members reach
    more of the front (on a 64 x 64 map 22% blocked, 64 free points: 1.001 of the lattice front's
    hypervolume from 12 members, 1.005 from 24, 1.005 from 40; benchmarks/README.md, lattice seeding)."""
    return max(8, min(24, n_free))


class LatticeFitter:
    """Fits `members` of the lattice `plans`, spread along the front, into a scenario's representation, one at a
    time: fit(k, first_retry) is fit_lattice's k-th fit from that margin (fit_seed's `rounds`, `tighten`,
    `refit_steps`), wherever it is made. The plans and their classes (`chosen`) are found at the first use: in
    a replan's process beside it, where that process makes the fits, not before it starts."""

    def __init__(self, scenario: Scenario, plans: LatticePlans, members: int, rounds: int = FIT_ROUNDS,
                 tighten: bool = False, refit_steps: RefitSteps | None = None):
        self.scenario, self.plans, self.members = scenario, plans, members
        self.rounds, self.tighten, self.refit_steps = rounds, tighten, refit_steps
        self.rep, self.model = scenario.representation(), scenario.objective_model()  # one for all the fits
        self.count = len(plans.spread(members))
        self._chosen: tuple[list[ClassPath], np.ndarray] | None = None

    @property
    def chosen(self) -> list[ClassPath]:
        return self._plans_and_centres()[0]

    def fit(self, k: int, first_retry: int = 1) -> Seed:
        chosen, centres = self._plans_and_centres()
        return fit_seed(self.rep, self.model, self.scenario.grid, chosen[k], centres, first_retry, self.rounds,
                        self.tighten, self.refit_steps)

    def _plans_and_centres(self) -> tuple[list[ClassPath], np.ndarray]:
        if self._chosen is None:
            centres = representative_points(self.scenario.grid)
            self._chosen = [ClassPath(signature(self.plans.polylines[k], centres), self.plans.polylines[k],
                                      float(self.plans.values[k, 0])) for k in self.plans.spread(self.members)], centres
        return self._chosen


def fit_lattice(scenario: Scenario, plans: LatticePlans, members: int, rounds: int = FIT_ROUNDS,
                tighten: bool = False, refit_steps: RefitSteps | None = None,
                made_elsewhere: Callable[[int, int], Seed | None] | None = None) -> tuple[list[ClassPath], list[Seed]]:
    """Fit up to `members` lattice plans spread along the front: (the plans, their fits; `rounds`, `tighten`,
    `refit_steps`: fit_seed's). `made_elsewhere(k, first_retry)`: the k-th plan's fit from `first_retry` made
    elsewhere (a replan's process beside it), or None, when it is made here."""
    fitter = LatticeFitter(scenario, plans, members, rounds, tighten, refit_steps)
    fits: list[Seed] = []
    first_retry = 1
    for k in range(fitter.count):
        made = made_elsewhere(k, first_retry) if made_elsewhere is not None else None
        fits.append(made if made is not None else fitter.fit(k, first_retry))
        if fits[-1].feasible and fits[-1].same_class:
            # Neighbours along the front are alike: the next starts at the margin this one needed.
            first_retry = max(1, fits[-1].retries)
    return fitter.chosen, fits


class LimitFitter:
    """Fits the limit's paths into a scenario's representation, one at a time: fit(k) is the k-th plan's fit
    as fit_limit makes it (fit_seed: it depends on its plan alone), wherever it is made."""

    def __init__(self, scenario: Scenario, plans: LimitPlans, rounds: int = FIT_ROUNDS):
        self.rep, self.model, self.grid = scenario.representation(), scenario.objective_model(), scenario.grid
        self.centres = representative_points(scenario.grid)
        self.plans = [ClassPath(signature(polyline, self.centres), polyline, float(length))
                      for polyline, length in zip(plans.polylines, plans.lengths)]
        self.rounds = rounds

    def fit(self, k: int) -> Seed:
        return fit_seed(self.rep, self.model, self.grid, self.plans[k], self.centres, rounds=self.rounds)


def fit_limit(scenario: Scenario, plans: LimitPlans, rounds: int = FIT_ROUNDS) -> tuple[list[ClassPath], list[Seed]]:
    """Fit the limit's paths into the scenario's representation: (the plans, their fits)."""
    fitter = LimitFitter(scenario, plans, rounds)
    return fitter.plans, [fitter.fit(k) for k in range(len(fitter.plans))]


def seeded_population(scenario: Scenario, planner: str | None, pop_size: int, rng: np.random.Generator, seed: int,
                      options: SeedOptions, quiet: bool = True, lattice: LatticePlans | None = None,
                      limit: LimitPlans | None = None, limit_fits: Callable[[], tuple] | None = None,
                      lattice_fits: Callable[[int, int], Seed | None] | None = None
                      ) -> tuple[np.ndarray, tuple[str, ...], SeedingReport, ClassRegistry]:
    """Initial genes (pop_size, 2n) and their sources: fitted seeds (OMPL `planner`'s classes, the
    `lattice` front's members, the `limit`'s paths, any may be absent), perturbed copies, then random.
    `limit_fits`: what gives the limit's paths' fits as fit_limit makes them and how many of them were made
    beside this process (pipeline.LimitAhead), or None, when fit_limit makes them here. `lattice_fits`:
    fit_lattice's `made_elsewhere`."""
    rep = scenario.representation()
    model = scenario.objective_model()
    centres = representative_points(scenario.grid)
    classes, planning = [], Planning(0, 0, "")
    t0 = time.perf_counter()
    if planner is not None:
        progress = Progress(f"seeding ({planner})", options.tries, quiet=quiet)
        classes, planning = find_classes(scenario, planner, options, seed, centres, progress)
        progress.message(f"seeding ({planner}): {len(classes)} classes in {planning.tries} plans; fitting them to the "
                         f"{scenario.kind}")
    t1 = time.perf_counter()
    seeds = [(fit_seed(rep, model, scenario.grid, c, centres, rounds=options.fit_rounds), planner) for c in classes]
    t2 = time.perf_counter()
    lattice_report = None
    plans_fitted: list[ClassPath] = []
    if lattice is not None:
        members = options.lattice_members or lattice_members(rep.n_free)
        Progress("seeding (lattice)", 1, quiet=quiet).message(
            f"seeding (lattice): {len(lattice.polylines)} paths on the {lattice.method} lattice front; fitting "
            f"{min(members, len(lattice.polylines))} of them")
        plans_fitted, fits = fit_lattice(scenario, lattice, members, options.fit_rounds, options.tighten,
                                         options.refit, lattice_fits)
        kept = [s for s in fits if s.usable]  # every lattice seed in its class, feasible but perhaps for a turn
        seeds += [(s, "lattice") for s in kept]
        seeds += [(replace(s, genes=s.tightened, feasible=True, over_bound=False, turns_too_tight=False,
                           tightened=None), "lattice") for s in kept if s.tightened is not None]
        lattice_report = {
            "front": lattice.method, "why": lattice.why, "work": lattice.work, "proxy": lattice.proxy,
            "front_size": len(lattice.polylines),
            "members_fitted": len(fits), "feasible": sum(s.feasible for s in fits), "kept": len(kept),
            "turns_too_tight": sum(s.turns_too_tight for s in kept),
            **({"tightened": sum(s.tightened is not None for s in fits)} if options.tighten else {}),
            "seconds_front": round(lattice.seconds, 4), "seconds_fitting": round(time.perf_counter() - t2, 4),
        }
    limit_report = None
    if limit is not None:
        t3 = time.perf_counter()
        if len(limit.polylines):
            Progress("seeding (limit)", 1, quiet=quiet).message(
                f"seeding (limit): the shortest paths that keep {len(limit.levels)} clearance levels, up to "
                f"{limit.widest[0]:.4g} cells; fitting them")
        limit_fitted, fits, beside = limit_fits() if limit_fits is not None else \
            (*fit_limit(scenario, limit, options.fit_rounds), 0)
        kept = [s for s in fits if s.usable]
        seeds += [(s, "limit") for s in kept]
        plans_fitted += limit_fitted
        limit_report = {**limit.as_dict(), "feasible": sum(s.feasible for s in fits), "kept": len(kept),
                        "turns_too_tight": sum(s.turns_too_tight for s in kept),
                        # those made beside (pipeline.LimitAhead) cost the seeding only the wait for them
                        "seconds_fitting": round(time.perf_counter() - t3, 4), "fitted_beside": beside}
    dubins_report = None
    if planner in DUBINS_PLANNERS and scenario.turning_radius and not any(s.feasible for s, _ in seeds):
        # No seed turns within the bound (a wide turning radius: the plane plans' corners are too sharp to
        # fit): plan the classes again in OMPL's DubinsStateSpace, whose plans turn no tighter
        t4 = time.perf_counter()
        progress = Progress(f"seeding ({planner}, Dubins)", options.tries, quiet=quiet)
        turned, turned_planning = find_classes(scenario, planner, options, seed, centres, progress,
                                               turning_radius=scenario.turning_radius)
        fits = [fit_seed(rep, model, scenario.grid, c, centres, rounds=options.fit_rounds) for c in turned]
        seeds += [(s, f"{planner}-dubins") for s in fits]
        plans_fitted += turned
        dubins_report = {"why": "no seed turned within the bound", "classes": len(turned),
                         "tries": turned_planning.tries, "iterations": turned_planning.iterations,
                         "feasible": sum(s.feasible for s in fits), "seconds": round(time.perf_counter() - t4, 4)}
    registry = ClassRegistry()
    for c in sorted(classes + plans_fitted, key=lambda c: c.length):  # H1 is the shortest plan's class
        registry.label(c.signature)

    n_seeded = min(pop_size, max(len(seeds), int(round(options.fraction * pop_size)))) if seeds else 0
    genes, sources = [], []
    ordered = sorted(seeds, key=lambda s: (not s[0].feasible, not s[0].same_class))
    for s, source in ordered[:n_seeded]:
        genes.append(s.genes)
        sources.append(f"seed:{source}")
    k = 0
    while len(genes) < n_seeded:
        parent, source = ordered[k % len(ordered)]
        noisy = parent.genes + rng.normal(0.0, options.noise, parent.genes.shape)
        genes.append(np.clip(noisy, rep.lower, rep.upper))
        sources.append(f"perturbed:{source}")
        k += 1
    n_random = pop_size - len(genes)
    if n_random:
        genes.extend(rep.lower + rng.random((n_random, rep.n_var)) * (rep.upper - rep.lower))
        sources.extend(["random"] * n_random)
    ompl_seeds = [s for s, source in seeds if source == planner]
    report = SeedingReport(
        planner=planner or "none", tries=planning.tries, classes_found=len(classes), seeds=len(ompl_seeds),
        seeds_feasible=sum(s.feasible for s in ompl_seeds), seeds_kept_class=sum(s.same_class for s in ompl_seeds),
        plans_not_monotone=sum(not is_x_monotone(c.polyline) for c in classes) if scenario.monotone else 0,
        seconds_planning=t1 - t0, seconds_fitting=t2 - t1, lattice=lattice_report, iterations=planning.iterations,
        stopped_by=planning.stopped_by, limit=limit_report, dubins=dubins_report,
    )
    return np.array(genes), tuple(sources), report, registry

"""The refinement's CasADi/IPOPT method (`method = "nlp"`, refine/options.py): epsilon-constraint
steps for chosen front members, re-scored exactly. The default method is descent.py.

For a member with free control points P0, one nonlinear program over the free points P per objective:
- shorten: minimise the curve's length with the smooth safety at most its value at P0;
- make safer: minimise the smooth safety with the length at most its value at P0
(with several safety measures, one `safer:<measure>` step each, every other objective held at most
at its value at P0); all with the clearance (signed distance, a B-spline interpolant) of points sampled
along the curve at least a margin, the curve inside the map, start and goal fixed, and, for x-monotone
decoding, the free points kept in x order (a monotone PP-spline, y as a spline in x, moves its
waypoints in y only: with their x held, y is linear in them). Each result is scored with the exact
objectives and accepted only if it is feasible, not dominated by the member, and strictly better in
one objective; the best accepted step (by how much it dominates) wins. A failed or slow solve keeps
the member.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from hybridplan.io.scenario import Scenario
from hybridplan.model.grid import Grid
from hybridplan.model.metrics import representatives
from hybridplan.refine.options import RefineOptions

SAMPLES = 100  # points along the curve in the NLP (benchmarks/README.md compares 80-240 samples and 20-80 iterations)
MARGIN = 0.2  # cells of clearance kept in the NLP (the signed distance is approximate near corners)
LBFGS_HISTORY = 3  # IPOPT's quasi-Newton pairs (its default 6): each costs more linear solves per iteration
BACKTRACK = (1.0, 0.5, 0.25, 0.125)  # fractions of IPOPT's step tried, in order, under the exact objectives


@dataclass(frozen=True)
class RefineRecord:
    member: int  # index in the (length-sorted) front given to refine
    accepted: bool
    step: str  # "shorten" | "safer" (or "safer:<measure>" with several) | "-"
    before: tuple[float, ...]
    after: tuple[float, ...]
    ipopt_status: str
    iterations: int
    seconds: float

    def as_dict(self) -> dict:
        return {"member": self.member, "accepted": self.accepted, "step": self.step,
                "before": list(self.before), "after": list(self.after), "ipopt_status": self.ipopt_status,
                "iterations": self.iterations, "seconds": round(self.seconds, 4)}


def choose_members(values: np.ndarray, senses: tuple[str, ...], select: str) -> list[int]:
    """Indices into `values (K, M)` (sorted by length): knee,extremes | all | N evenly spread."""
    k = len(values)
    if k == 0:
        return []
    if select == "all":
        return list(range(k))
    if select.isdigit():
        n = max(1, min(int(select), k))
        return sorted(set(np.linspace(0, k - 1, n).round().astype(int).tolist()))
    reps = representatives(values, senses)
    return sorted({*reps.extremes, reps.knee})


def step_names(measures: tuple[str, ...]) -> tuple[str, ...]:
    """One epsilon-constraint step per objective: "shorten", then "safer" (one measure) or "safer:<m>"."""
    if len(measures) == 1:
        return ("shorten", "safer")
    return ("shorten", *(f"safer:{m}" for m in measures))


class Refiner:
    """Builds the smooth objectives once per scenario and solves the epsilon-constraint NLPs for any member."""

    def __init__(self, scenario: Scenario, options: RefineOptions):
        import casadi

        self.casadi = casadi
        self.scenario = scenario
        self.options = options
        self.rep = scenario.representation()
        self.model = scenario.objective_model(search=True)  # accepted steps keep the vehicle's radius, and more
        grid = scenario.grid

        self.clearance = casadi_cell_interpolant("clearance", grid.signed_distance).map(SAMPLES)
        self.fields = [casadi_cell_interpolant(m, surrogate_field(grid, m)).map(SAMPLES - 1)
                       for m in scenario.measures]
        self.steps = step_names(scenario.measures)
        if self.rep.linear:
            self.basis = casadi.DM(self.rep.basis(SAMPLES))
            if scenario.max_curvature is not None:  # C' and C'' at the samples, for the curvature constraint
                self.derivative_bases = tuple(casadi.DM(self.rep.derivative_basis(SAMPLES, order))
                                              for order in (1, 2))

    def _control_points(self, free):
        """Start, the free points, goal: the curve's (n + 2, 2) control points."""
        casadi = self.casadi
        return casadi.vertcat(casadi.DM(np.asarray(self.scenario.start)).T, free,
                              casadi.DM(np.asarray(self.scenario.goal)).T)

    def _curve(self, free, knots_x: np.ndarray | None, order: int = 0):
        """The curve's points (order 0), or its first or second derivative in u, at the samples.
        `knots_x`: a monotone PP-spline's waypoint x (start and goal included), held; None otherwise."""
        casadi = self.casadi
        ctrl = self._control_points(free)
        if self.rep.linear:
            return casadi.mtimes(self.basis if order == 0 else self.derivative_bases[order - 1], ctrl)
        # y(x) with the waypoints' x held: x along the curve is fixed and y is linear in the waypoints' y.
        u = np.linspace(0.0, 1.0, SAMPLES)
        x, a = self.rep.y_basis(knots_x, u, order)
        return casadi.horzcat(casadi.DM(x), casadi.mtimes(casadi.DM(a), ctrl[:, 1]))

    def _objectives(self, points) -> list:
        """The smooth objectives of a sampled curve, all minimised: length, then each safety measure."""
        return [casadi_length(points), *(casadi_safety(points, f, m)
                                          for f, m in zip(self.fields, self.scenario.measures))]

    def solve(self, free0: np.ndarray, step: str, deadline: float) -> tuple[np.ndarray | None, str, int]:
        """One epsilon-constraint step from free points `free0 (n, 2)`; returns (free, status, iterations)."""
        casadi = self.casadi
        opti = casadi.Opti()
        n = len(free0)
        free = opti.variable(n, 2)
        knots_x = None
        if not self.rep.linear:
            knots_x = np.concatenate([[self.scenario.start[0]], free0[:, 0], [self.scenario.goal[0]]])
            opti.subject_to(free[:, 0] == free0[:, 0])
        points = self._curve(free, knots_x)
        objectives = self._objectives(points)
        p0 = self._curve(casadi.DM(free0), knots_x)
        at_p0 = [float(casadi.evalf(v)) for v in self._objectives(p0)]
        chosen = self.steps.index(step)
        opti.minimize(objectives[chosen])
        for k, (value, value0) in enumerate(zip(objectives, at_p0)):
            if k != chosen:
                opti.subject_to(value <= value0 + (0.0 if k == 0 else 1e-9))
        # The member itself may pass closer than the margin somewhere (the search samples coarsely):
        # there, keep at least the clearance it already has, so the start point is feasible for IPOPT.
        clearance0 = np.asarray(self.clearance(casadi.evalf(p0).T)).ravel()  # the NLP's own interpolant
        margin = casadi.DM(np.minimum(MARGIN + self.scenario.radius, clearance0 - 1e-3)).T  # beyond the vehicle
        opti.subject_to(self.clearance(points.T) >= margin)
        (x_lo, y_lo), (x_hi, y_hi) = self.rep.lower[:2], self.rep.upper[:2]  # the genes' bounds
        opti.subject_to(opti.bounded(x_lo, free[:, 0], x_hi))
        opti.subject_to(opti.bounded(y_lo, free[:, 1], y_hi))
        if self.rep.monotone and n > 1:
            opti.subject_to(free[1:, 0] >= free[:-1, 0])
        bound = self.scenario.max_curvature
        if bound is not None:
            # curvature <= bound as the smooth |x'y'' - y'x''|^2 <= bound^2 |C'|^6 at the samples
            d1, d2 = self._curve(free, knots_x, 1), self._curve(free, knots_x, 2)
            cross = d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0]
            opti.subject_to(cross**2 <= bound**2 * casadi.sum2(d1 * d1) ** 3)
        opti.set_initial(free, free0)
        remaining = max(deadline - time.perf_counter(), 0.05)
        quiet = not self.options.verbose
        opti.solver("ipopt", {"print_time": False, "ipopt.sb": "yes"} if quiet else {},
                    {"print_level": 0 if quiet else 5, "max_iter": self.options.max_iter,
                     "hessian_approximation": "limited-memory", "limited_memory_max_history": LBFGS_HISTORY,
                     "max_cpu_time": remaining, "tol": 1e-6, "acceptable_tol": 1e-4})
        try:
            sol = opti.solve()
            stats = sol.stats()
            value = np.array(sol.value(free)).reshape(n, 2)
        except RuntimeError:
            stats = opti.stats()
            value = np.array(opti.debug.value(free)).reshape(n, 2)
            if not stats.get("success", False) and stats.get("return_status") not in (
                    "Solved_To_Acceptable_Level", "Maximum_Iterations_Exceeded", "Maximum_CpuTime_Exceeded"):
                return None, str(stats.get("return_status", "failed")), int(stats.get("iter_count", 0))
        if not np.all(np.isfinite(value)):
            return None, "nan", int(stats.get("iter_count", 0))
        return value, str(stats.get("return_status", "?")), int(stats.get("iter_count", 0))


def _gain(before: np.ndarray, after: np.ndarray) -> float:
    """Summed relative improvement of `after` over `before` (both minimised)."""
    return float(np.sum((before - after) / np.maximum(np.abs(before), 1e-9)))


def _dominates(a: np.ndarray, b: np.ndarray) -> bool:
    return bool(np.all(a <= b) and np.any(a < b))


def refine_members(scenario: Scenario, genes: np.ndarray, members: list[int], options: RefineOptions
                   ) -> tuple[dict[int, np.ndarray], list[RefineRecord]]:
    """Refine the chosen rows of `genes (K, 2n)`; returns {member: refined genes} for accepted ones."""
    refiner = Refiner(scenario, options)
    rep, model = refiner.rep, refiner.model
    deadline = time.perf_counter() + options.seconds
    accepted: dict[int, np.ndarray] = {}
    records = []
    for member in members:
        t0 = time.perf_counter()
        free0 = rep.control_points(genes[member][None])[0, 1:-1]
        before_m = model.measure_genes(rep, genes[member][None])
        before = model.minimised(before_m)[0]
        before_natural = model.natural(before_m)[0]
        best, best_step, status, iterations = None, "-", "skipped: time", 0  # best: (genes, minimised, natural)
        for step in refiner.steps:
            if time.perf_counter() >= deadline:
                break
            free, status_k, iters_k = refiner.solve(free0, step, deadline)
            iterations += iters_k
            status = status_k if best is None else status
            if free is None:
                continue
            # The surrogates and the sampled clearance only guide: walk back from IPOPT's point towards
            # the member until the exact objectives accept a point (feasible and improving).
            for t in BACKTRACK:
                candidate = rep.genes_of(free0 + t * (free - free0))
                m = model.measure_genes(rep, candidate[None])
                after = model.minimised(m)[0]
                if bool(m.feasible[0]) and not _dominates(before, after) and bool(np.any(after < before)):
                    if best is None or _gain(before, after) > _gain(before, best[1]):
                        best, best_step, status = (candidate, after, model.natural(m)[0]), step, status_k
                    break
        if best is not None:
            accepted[member] = best[0]
        after_natural = best[2] if best is not None else before_natural
        records.append(RefineRecord(member, best is not None, best_step, tuple(map(float, before_natural)),
                                    tuple(map(float, after_natural)), status, iterations, time.perf_counter() - t0))
    return accepted, records


# --- Smooth surrogates for gradient-based refinement -------------------------------------------------
# Built from the same grid fields as the exact objectives, smoothed so that a gradient exists. A
# surrogate only guides a refinement step; every refined path is re-scored exactly above.

SURROGATE_SIGMA = 0.7  # cells: Gaussian smoothing of the cell fields before interpolation


def surrogate_field(grid: Grid, safety: str) -> np.ndarray:
    """(H, W) smooth per-cell field whose line integral (potential, hindrance) or mean (visibility)
    along a path follows the exact measure."""
    from scipy import ndimage

    if safety == "potential":
        base = grid.potential
    elif safety == "visibility":
        base = grid.visibility
    else:  # hindrance: obstacle cells within the neighbourhood, a smooth density of nearby obstacles
        size = 2 * grid.constants.neighbourhood + 1
        base = ndimage.uniform_filter(grid.occupancy.astype(np.float64), size=size, mode="constant") * size * size
    return ndimage.gaussian_filter(np.asarray(base, dtype=np.float64), SURROGATE_SIGMA, mode="nearest")


def casadi_cell_interpolant(name: str, values: np.ndarray):
    """A cubic B-spline casadi interpolant of a (H, W) cell-centre field, called as f([x, y]).

    scipy fits the interpolating spline and casadi evaluates it: the same function as
    `casadi.interpolant(name, "bspline", ...)` (within 1e-12), whose own fit takes about 30 times longer.
    """
    import casadi
    from scipy.interpolate import RectBivariateSpline

    # A cubic needs four samples along each axis: a map narrower than that gets its edge cells repeated
    # outside it (the spline still passes through every cell centre of the map).
    h, w = values.shape
    (y0, y1), (x0, x1) = [(max(0, 4 - n) // 2, max(0, 4 - n) - max(0, 4 - n) // 2) for n in (h, w)]
    padded = np.pad(np.asarray(values, dtype=np.float64), ((y0, y1), (x0, x1)), mode="edge")
    spline = RectBivariateSpline(np.arange(-x0, w + x1) + 0.5, np.arange(-y0, h + y1) + 0.5, padded.T,
                                 kx=3, ky=3, s=0)
    knots_x, knots_y, coefficients = spline.tck
    # casadi takes the coefficients with the first (x) index fastest; scipy lists them y fastest.
    coefficients = coefficients.reshape(len(knots_x) - 4, len(knots_y) - 4).ravel(order="F")
    return casadi.Function.bspline(name, [knots_x.tolist(), knots_y.tolist()], coefficients.tolist(), [3, 3])


def casadi_safety(points, field_map, safety: str):
    """Smooth safety of the polyline `points` (casadi MX, M x 2) in the measure's minimised sense.

    `field_map` is `casadi_cell_interpolant(...).map(M - 1)` of `surrogate_field`: it takes the segment
    midpoints as a 2 x (M - 1) matrix. Potential and hindrance integrate the field along the path;
    visibility is the length-weighted mean, negated (the optimiser minimises).
    """
    import casadi

    d = points[1:, :] - points[:-1, :]
    seg = casadi.sqrt(casadi.sum2(d * d) + 1e-9)
    mid = 0.5 * (points[1:, :] + points[:-1, :])
    values = field_map(mid.T).T
    if safety == "visibility":
        return -casadi.sum1(values * seg) / casadi.sum1(seg)
    return casadi.sum1(values * seg)


def casadi_length(points):
    import casadi

    d = points[1:, :] - points[:-1, :]
    return casadi.sum1(casadi.sqrt(casadi.sum2(d * d) + 1e-9))

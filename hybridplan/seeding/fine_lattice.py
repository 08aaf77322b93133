"""The refined lattice's paths for the paper's potential: members of the refinement's front.

The paper's potential is the line integral of a field constant on each cell, so its best paths bend where
they cross from one cell to the next, and thread the cheap cells between the obstacles. The lattice the
seeding searches (cell centres, 16-connected) cannot bend inside a cell; the lattice of the centres of
cells 1 / FACTOR wide can, and its supported points beat the front a search from the coarse lattice's seeds
finds at the long, low-potential end (random-64-64-20: 7.87 at length 89.6, where the search's front ends at
8.15 and 83.4; benchmarks/README.md, "The refined lattice's paths"). Its moves keep MARGIN beyond the
vehicle's radius from every obstacle cell, so that a curve fitted to them, which cuts their corners by a few
hundredths of a cell, stays clear. Each path's corners are then rounded by arcs just wider than the turning
bound (`filleted`: a path of lines and arcs, which a B-spline with points about a cell apart follows to a few
hundredths of a cell) and fitted in the refinement's representation; the fits the search's model holds
feasible join the descent's front.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from hybridplan.io.scenario import Scenario
from hybridplan.model.curves import resample_polyline
from hybridplan.model.grid import Grid
from hybridplan.model.metrics import hypervolume, weakly_dominated
from hybridplan.seeding.homotopy import representative_points, signature
from hybridplan.seeding.lattice import build_lattice, cheapest_path, supported_front
from hybridplan.seeding.lattice_seeds import LatticePlans
from hybridplan.seeding.stage import ClassPath, RefitSteps, fit_seed, polyline_length

FACTOR = 3  # odd: the cell centres are points of the refined lattice, so it holds the coarse one's paths
MARGIN = 0.05  # cells kept from obstacle cells beyond the vehicle's radius
MAX_SEARCHES = 16  # weighted-sum searches of the refined lattice (its supported points)
# The supported points leave out the front's concave stretches, where another class of paths is best (on
# random-64-64-20 between lengths 76.5 and 79.5): CORRIDOR_PLANS of the coarse lattice's front are each
# refined within CORRIDOR cells of themselves, which keeps them in their class.
CORRIDOR_PLANS = 12
CORRIDOR = 1.0
FIT_SHORTER = 0.02  # what a fit may gain in length over its plan, for the plans the front already dominates
# Past this many refined cells (a map of about 170 x 170 cells) the lattice is not built: its weighted-sum
# searches settle most of it (the cheapest path's, with the weight on the potential, nearly all), and they
# outgrow the rest of the run. Measured on random maps with 15% obstacles (paths and fits): 128 x 128 3.2 + 2.1
# s in a 21 s run (hypervolume +8%), 170 x 170 5.2 + 2.1 s, 256 x 256 10.4 + 4.2 s, 480 x 480 44 + 8 s.
MAX_REFINED_CELLS = 1 << 18
TOO_LARGE = f"the map refined {FACTOR} x {FACTOR} has more than {MAX_REFINED_CELLS} cells"  # why it was not built
# Where the front stops short of the refined lattice's cheapest path (its cheapest keeps more than 1 /
# SHORT_OF times the plan's potential), the descent's representation is subdivided until its free points are
# at most FINE_LATTICE_SPACING apart along the longest path (cells): clutter-48-s12's fits at 47 free points,
# two cells apart, kept potential 0.93 for a plan of 0.61 (at 93: 0.69). Elsewhere more points only cost the
# descent iterations: case_e's front reaches potential 0 as the plans do, and at 113 points instead of 57 its
# descent ran 3 of its 5 iterations (hypervolume -0.3%).
FINE_LATTICE_SPACING = 1.25
SHORT_OF = 0.95
FILLET_SCALE = 1.05  # the corners' arcs over the turning bound's radius
# The fits' clearance margins beyond the vehicle's radius (stage.FIT_MARGINS is for OMPL's and the coarse
# lattice's plans, which pass obstacles at any distance; these keep MARGIN and follow the cheap cells
# closely: with the coarse margins random-64-64-20's fits kept potential 8.57 for a plan of 8.05)
FIT_MARGINS = (0.02, 0.05, 0.1)
FIT_ROUNDS = 0  # the plain least-squares fit: tangent-distance rounds put a hook at the start of a filleted plan


@dataclass(frozen=True)
class FinePlans:
    """The refined lattice's paths (supported points and corridors), in the map's cells, sorted by length."""

    values: np.ndarray  # (K, 2) the lattice's (length, potential) of each
    polylines: tuple[np.ndarray, ...]
    searches: int
    seconds: float

    def subset(self, indices: list[int]) -> FinePlans:
        """The plans at `indices` (in the order given), with the searches and seconds that found them all."""
        return FinePlans(self.values[indices].reshape(-1, 2), tuple(self.polylines[k] for k in indices),
                         self.searches, self.seconds)


def undominated(plans: FinePlans, front: np.ndarray) -> list[int]:
    """The indices of the `plans` that the paths `front (K, 2)` (length, potential) would not weakly dominate
    were they FIT_SHORTER shorter (their fits cut the lattice's zigzags), in order."""
    if not len(front):
        return list(range(len(plans.polylines)))
    return [int(k) for k in np.flatnonzero(~weakly_dominated(plans.values * [1.0 - FIT_SHORTER, 1.0], front))]


def uses_fine_lattice(scenario: Scenario) -> bool:
    """Whether the refined lattice's paths join the refinement: the paper's potential the only safety, a
    B-spline (the descent subdivides it to about a point a cell, which follows the paths' arcs)."""
    return (scenario.measures == ("potential",) and scenario.grid.constants.potential_model == "paper"
            and scenario.kind == "bspline" and not scenario.monotone)


def fine_lattice_plans(scenario: Scenario, coarse: LatticePlans | None = None,
                       front: np.ndarray | None = None, supported: bool = True) -> FinePlans | None:
    """Paths of the lattice refined FACTOR times, its moves clear of obstacle cells by the vehicle's radius
    and MARGIN: its supported points (unless not `supported`), and with the `coarse` lattice's front,
    CORRIDOR_PLANS of its plans spread along it, each refined within CORRIDOR cells of itself at its own
    trade-off (`_in_corridor`). With `front (K, 2)`, (length, potential) of the paths the refinement holds,
    only the paths it would not dominate were they FIT_SHORTER shorter (their fits cut the lattice's
    zigzags). None on a map of more than MAX_REFINED_CELLS refined cells."""
    t0 = time.perf_counter()
    grid = scenario.grid
    if grid.occupancy.size * FACTOR ** 2 > MAX_REFINED_CELLS:
        return None
    block = np.ones((FACTOR, FACTOR))
    occupancy = np.kron(grid.occupancy, block).astype(bool)
    # a field constant on each cell is so on its parts: the refined lattice's integrals are the map's
    field = np.kron(grid.potential, block)
    radius = FACTOR * (scenario.radius + MARGIN)
    start, goal = tuple(FACTOR * np.asarray(scenario.start)), tuple(FACTOR * np.asarray(scenario.goal))
    found, searches = [], 0
    if supported:
        hull = supported_front(build_lattice(Grid(occupancy), field, radius=radius), start, goal, MAX_SEARCHES)
        found, searches = list(zip(hull.values, hull.paths)), hull.labels
    if coarse is not None:
        for k in coarse.spread(CORRIDOR_PLANS):
            weight = _trade_off(coarse.values[:, :2], k)
            if weight is not None:
                searches += 1
                path = _in_corridor(occupancy, field, radius, FACTOR * coarse.polylines[k], start, goal, weight)
                if path is not None:
                    found.append(path)
    values = np.array([v for v, _ in found]).reshape(-1, 2) / FACTOR
    keep = np.ones(len(found), dtype=bool)
    _, first = np.unique(values, axis=0, return_index=True)  # a corridor's path may be a supported one
    keep[np.setdiff1d(np.arange(len(found)), first)] = False
    order = [k for k in np.argsort(values[:, 0], kind="stable") if keep[k]]
    plans = FinePlans(values[order], tuple(found[k][1] / FACTOR for k in order), searches, time.perf_counter() - t0)
    return plans if front is None else plans.subset(undominated(plans, front))


def gains_order(plans: FinePlans, front: np.ndarray, reference: np.ndarray, count: int) -> list[int]:
    """The indices of at most `count` of the `plans`, chosen one by one, each the plan that adds the most
    hypervolume (at `reference`, both objectives minimised) to the `front (K, 2)` and the plans chosen before
    it, in the order chosen. A plan that adds nothing is not chosen."""
    held = np.asarray(front, dtype=np.float64).reshape(-1, 2)
    chosen: list[int] = []
    for _ in range(min(count, len(plans.polylines))):
        base = hypervolume(held, reference)
        gains = [-1.0 if k in chosen else hypervolume(np.vstack([held, plans.values[k]]), reference) - base
                 for k in range(len(plans.polylines))]
        best = int(np.argmax(gains))
        if gains[best] <= 0.0:
            break
        chosen.append(best)
        held = np.vstack([held, plans.values[best]])
    return chosen


def _trade_off(values: np.ndarray, k: int) -> float | None:
    """The weight on the potential at which member k of a front `values (K, 2)` (sorted by length) trades
    length for potential as its neighbours do: the slope between them; None where the potential does not
    fall along them."""
    lo, hi = max(k - 1, 0), min(k + 1, len(values) - 1)
    fall = values[lo, 1] - values[hi, 1]
    return float(values[hi, 0] - values[lo, 0]) / fall if fall > 0.0 else None


def _in_corridor(occupancy: np.ndarray, field: np.ndarray, radius: float, plan: np.ndarray, start, goal,
                 weight: float) -> tuple[tuple[float, float], np.ndarray] | None:
    """The cheapest path in length + weight x potential on the refined lattice (`occupancy`, `field`, a
    vehicle's `radius`, all refined) through the cells within CORRIDOR map cells of `plan` (refined
    coordinates, from `start` to `goal`): the plan's own route, bent where the refined cells let it, as
    ((length, potential), polyline); None where the corridor has no path. The search runs on the plan's box
    grown past the corridor and the radius, so that a large map costs what its route does."""
    along = resample_polyline(plan, int(np.ceil(polyline_length(plan) / 0.25)) + 2)
    grow = int(np.ceil(CORRIDOR * FACTOR + radius)) + 2
    low = np.maximum(np.floor(along.min(axis=0)).astype(int) - grow, 0)
    high = np.minimum(np.floor(along.max(axis=0)).astype(int) + grow + 1, np.array(occupancy.shape[::-1]))
    box = (slice(low[1], high[1]), slice(low[0], high[0]))
    near = np.zeros(occupancy[box].shape, dtype=bool)
    cells = np.floor(along).astype(int) - low
    near[cells[:, 1], cells[:, 0]] = True
    outside = ndimage.distance_transform_edt(~near) > CORRIDOR * FACTOR
    lattice = build_lattice(Grid(occupancy[box] | outside), np.ascontiguousarray(field[box]), radius=radius)
    found = cheapest_path(lattice, tuple(np.asarray(start) - low), tuple(np.asarray(goal) - low), weight)
    return None if found is None else (found[0], found[1] + low)


def fine_lattice_members(scenario: Scenario, plans: FinePlans, refit_steps: RefitSteps | None = None) -> np.ndarray:
    """(K, 2n) genes of `scenario`'s representation: the plans filleted to the turning bound and fitted
    (stage.fit_seed with this module's margins and `refit_steps`; a fit infeasible only by the bound is
    tightened), those the search's model holds feasible."""
    fitter = MemberFitter(scenario, refit_steps)
    rows = [genes for genes in map(fitter.fit, plans.polylines) if genes is not None]
    return np.array(rows).reshape(len(rows), fitter.rep.n_var)


class MemberFitter:
    """fine_lattice_members' fit of one plan at a time: fit(polyline) depends on the plan alone, wherever it is
    made (replan_ahead.py makes some in a process beside the replan's search)."""

    def __init__(self, scenario: Scenario, refit_steps: RefitSteps | None = None):
        self.scenario = scenario
        self.rep, self.model = scenario.representation(), scenario.objective_model(search=True)
        self.grid, self.refit_steps = scenario.grid, refit_steps
        self.centres = representative_points(scenario.grid)
        self.radius = 0.0 if self.model.max_curvature is None else FILLET_SCALE / self.model.max_curvature

    def fit(self, polyline: np.ndarray) -> np.ndarray | None:
        """The genes (2n,) of the plan filleted and fitted (tightened where only the bound fails), or None
        where the search's model holds neither feasible."""
        plan = filleted(polyline, self.radius)
        seed = fit_seed(self.rep, self.model, self.grid,
                        ClassPath(signature(plan, self.centres), plan, polyline_length(plan)), self.centres,
                        rounds=FIT_ROUNDS, tighten=True, refit_steps=self.refit_steps, margins=FIT_MARGINS)
        for genes in (seed.genes, seed.tightened):
            if genes is not None and self.model.measure_genes(self.rep, genes[None]).feasible[0]:
                return genes
        return None


def filleted(polyline: np.ndarray, radius: float, spacing: float = 0.05) -> np.ndarray:
    """`polyline (K, 2)` with its corners rounded by arcs of `radius` (points `spacing` apart along them):
    a path of lines and arcs that turns no tighter than `radius` where its segments leave room for the arcs.
    Two corners whose arcs would overlap on the segment between them become one, where the segments on
    either side meet (`_unconflicted`); where they do not meet ahead within two cells, the arcs shrink."""
    path = _unconflicted(_without_straight_points(polyline), radius) if radius > 0.0 else polyline
    if radius <= 0.0 or len(path) < 3:
        return np.array(path, dtype=np.float64)
    seg = np.diff(path, axis=0)
    lengths = np.linalg.norm(seg, axis=1)
    unit = seg / lengths[:, None]
    out = [path[0]]
    for k in range(1, len(path) - 1):
        a, b = unit[k - 1], unit[k]
        turn = float(np.arccos(np.clip(a @ b, -1.0, 1.0)))
        tangent = min(radius * np.tan(turn / 2.0), lengths[k - 1] / 2.0, lengths[k] / 2.0)
        r = tangent / np.tan(turn / 2.0)
        p0, p1 = path[k] - a * tangent, path[k] + b * tangent
        side = np.sign(a[0] * b[1] - a[1] * b[0])  # left turn +1
        centre = p0 + side * r * np.array([-a[1], a[0]])
        a0 = np.arctan2(*(p0 - centre)[::-1])
        sweep = (np.arctan2(*(p1 - centre)[::-1]) - a0 + np.pi) % (2.0 * np.pi) - np.pi
        angles = a0 + sweep * np.linspace(0.0, 1.0, max(2, int(np.ceil(abs(sweep) * r / spacing)) + 1))
        out.extend(centre + r * np.column_stack([np.cos(angles), np.sin(angles)]))
    out.append(path[-1])
    return np.array(out)


def _without_straight_points(polyline: np.ndarray) -> np.ndarray:
    """The polyline's corners: repeated points and points on the straight line through their neighbours
    dropped (a lattice path has many)."""
    p = np.asarray(polyline, dtype=np.float64)
    p = p[np.concatenate([[True], np.linalg.norm(np.diff(p, axis=0), axis=1) > 1e-9])]
    keep = [0]
    for k in range(1, len(p) - 1):
        d1, d2 = p[k] - p[keep[-1]], p[k + 1] - p[k]
        if abs(d1[0] * d2[1] - d1[1] * d2[0]) > 1e-9 * np.linalg.norm(d1) * np.linalg.norm(d2) or d1 @ d2 < 0:
            keep.append(k)
    keep.append(len(p) - 1)
    return p[keep]


def _unconflicted(path: np.ndarray, radius: float) -> np.ndarray:
    """`path`'s corners with, while two corners' arcs of `radius` would overlap on the inner segment between
    them, the worst pair replaced by the point where the segments on either side meet (when they meet ahead
    of the pair, within two cells of it; a pair that does not keeps its arcs, shrunk)."""
    stuck: set[tuple[float, float]] = set()  # the first points of inner segments whose corners do not merge
    while len(path) > 3:
        seg = np.diff(path, axis=0)
        lengths = np.linalg.norm(seg, axis=1)
        unit = seg / lengths[:, None]
        turns = np.arccos(np.clip(np.sum(unit[:-1] * unit[1:], axis=1), -1.0, 1.0))  # at path[1:-1]
        tangents = radius * np.tan(np.minimum(turns, 3.0) / 2.0)
        need = np.zeros(len(lengths))
        need[:-1] += tangents
        need[1:] += tangents
        inner = [k for k in np.flatnonzero(need[1:-1] > lengths[1:-1]) + 1  # segment k: path[k] to path[k + 1]
                 if tuple(path[k]) not in stuck]
        if not inner:
            return path
        k = int(inner[int(np.argmax(need[inner] - lengths[inner]))])
        before, after = unit[k - 1], unit[k + 1]
        cross = before[0] * after[1] - before[1] * after[0]
        offset = path[k + 1] - path[k - 1]
        t = (offset[0] * after[1] - offset[1] * after[0]) / cross if abs(cross) > 1e-12 else -1.0
        meet = path[k - 1] + t * before  # where the segments on either side meet
        if t <= 0.0 or np.linalg.norm(meet - path[k]) > 2.0:
            stuck.add(tuple(path[k]))
            continue
        path = _without_straight_points(np.vstack([path[:k], meet[None], path[k + 2:]]))
    return path

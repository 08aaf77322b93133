"""The lattice seeding source: Pareto-optimal grid paths spread along the front, as plans to fit.

For the potential the front is exact (BOA* over the 16-connected lattice, `seeding/lattice.py`).
Hindrance, visibility and clearance are not sums along a path, so their front is searched over an
additive per-cell proxy, as its supported points (dichotomic weighted sums): hindrance by the obstacle
cells in each cell's neighbourhood, visibility and clearance by how far each cell's falls short of the
best cell's. The same supported search stands in for the exact one when that would need more than
MAX_LABELS labels, and on maps of more than EXACT_MAX_CELLS cells. Either way every path found is
then scored exactly in the scenario's own objectives, and only the non-dominated ones are kept.

With monotone decoding the lattice has only the moves that do not turn back in x (from the start's x
towards the goal's), so every plan is a path the representation can follow.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace

import numpy as np
from scipy import ndimage

from hybridplan.io.scenario import Scenario
from hybridplan.model.metrics import non_dominated, to_minimised
from hybridplan.seeding.lattice import build_lattice, exact_front, supported_front

# Past this many labels, BOA* gives way to the supported front (about 100 MB of labels).
MAX_LABELS = 2_000_000
# Past this many cells the supported front is searched from the start: BOA*'s two exact heuristics each
# settle every cell (8 s on a 2048 x 2048 map), and its labels outgrow MAX_LABELS there anyway, while an
# A* weighted-sum search settles the cells near the route (0.5 s). On the 1024 x 1024 benchmark map the
# exact front took 5.2 s, the supported one 1.4 s (benchmarks/README.md, building-size maps).
EXACT_MAX_CELLS = 1 << 19
# The weighted-sum searches on such a map: 2048 x 2048 ran 23 in 10 s for 12 front points; the seeding
# fits 8-24 of them.
LARGE_MAP_SEARCHES = 16


@dataclass(frozen=True)
class LatticePlans:
    """The lattice front in the scenario's exact objectives, sorted by length."""

    values: np.ndarray  # (K, 1 + M) natural objective values
    polylines: tuple[np.ndarray, ...]  # K paths (P, 2) from start to goal
    method: str  # "exact" or "supported" (how the front was searched)
    proxy: str  # the per-cell cost it was searched with
    seconds: float
    why: str = ""  # why this method (the supported front is approximate: its points on the hull alone)
    work: int = 0  # labels expanded (exact) or weighted-sum searches run (supported)

    def subset(self, indices) -> LatticePlans:
        """The members at `indices` (in order), with this front's method and record."""
        indices = [int(k) for k in indices]
        return replace(self, values=self.values[indices], polylines=tuple(self.polylines[k] for k in indices))

    def spread(self, count: int) -> list[int]:
        """Indices of up to `count` members spread evenly along the front in objective space (the
        shortest and the safest included): by arc length along the front drawn in the first two
        objectives, each scaled to [0, 1], so that a steep stretch, where the safety changes fast for
        little length, gets its share. For each of `count` evenly spaced targets, the nearest member
        not yet chosen."""
        n = len(self.polylines)
        if n <= count:
            return list(range(n))
        span = np.ptp(self.values[:, :2], axis=0)
        scaled = (self.values[:, :2] - self.values[:, :2].min(axis=0)) / np.where(span > 0, span, 1.0)
        along = np.concatenate([[0.0], np.cumsum(np.sqrt((np.diff(scaled, axis=0) ** 2).sum(axis=1)))])
        chosen: list[int] = []
        for target in np.linspace(0.0, along[-1], count):
            for k in np.argsort(np.abs(along - target), kind="stable"):
                if int(k) not in chosen:
                    chosen.append(int(k))
                    break
        return sorted(chosen)


def proxy_field(scenario: Scenario) -> tuple[np.ndarray, str]:
    """(H, W) the additive per-cell cost of the first safety measure, and its name."""
    grid = scenario.grid
    measure = scenario.measures[0]
    if measure == "potential":
        return grid.potential, "potential"
    if measure == "hindrance":
        size = 2 * grid.constants.neighbourhood + 1
        near = ndimage.convolve(grid.occupancy.astype(np.float64), np.ones((size, size)), mode="constant")
        return near, "obstacle cells in the neighbourhood"
    if measure == "clearance":  # nearness, falling to 0 at the map's widest clearance
        return grid.centre_distance.max() - grid.centre_distance, "clearance below the widest cell's"
    shortfall = grid.visibility.max() - grid.visibility
    return shortfall, "visibility below the best cell's"


def lattice_plans(scenario: Scenario, max_labels: int = MAX_LABELS, beyond: np.ndarray | None = None,
                  exact: bool = True) -> LatticePlans:
    """The scenario's lattice front, scored exactly (`LatticePlans`); empty when no lattice path exists.
    With `beyond (K, 2)`, (length, potential) of paths known already (a replan's kept members), the exact
    front holds only the paths none of them dominates (the supported front is searched whole). Without
    `exact`, the supported front alone (a replan whose previous map's exact front needed too many labels:
    on a 256 x 256 map of rooms the attempt took 2 s of a 6 s replan)."""
    started = time.perf_counter()
    grid = scenario.grid
    field, proxy = proxy_field(scenario)
    # x-monotone paths go from the start's x towards the goal's (a goal straight above: either way)
    direction = int(np.sign(scenario.goal[0] - scenario.start[0])) or 1
    lattice = build_lattice(grid, field, monotone=direction if scenario.monotone else 0, radius=scenario.radius)
    large = grid.width * grid.height > EXACT_MAX_CELLS
    front = None
    if scenario.measures[0] != "potential":
        why = "supported front over an additive proxy (the measure is not a sum along the path)"
    elif large:
        why = f"supported front (the map has more than {EXACT_MAX_CELLS} cells)"
    elif not exact:
        why = f"supported front (the exact one needed more than {max_labels} labels on the map before the change)"
    else:
        front = exact_front(lattice, scenario.start, scenario.goal, max_labels, beyond)
        why = "exact front (BOA*)" if front is not None else \
            f"supported front (the exact one would need more than {max_labels} labels)"
    if front is None:
        front = supported_front(lattice, scenario.start, scenario.goal, LARGE_MAP_SEARCHES if large else 64)
        if large:
            why += f", at most {LARGE_MAP_SEARCHES} searches"
    paths = list(front.paths)
    if paths:
        model = scenario.objective_model()
        longest = max(len(p) for p in paths)
        padded = np.array([np.vstack([p, np.repeat(p[-1:], longest - len(p), axis=0)]) for p in paths])
        metrics = model.measure_paths(padded)
        values = model.natural(metrics)
        keep = np.flatnonzero(metrics.feasible)
        keep = keep[non_dominated(to_minimised(values[keep], model.senses))]
        keep = keep[np.argsort(values[keep, 0], kind="stable")]
        paths, values = [paths[k] for k in keep], values[keep]
    else:
        values = np.zeros((0, scenario.objective_model().n_obj))
    return LatticePlans(values, tuple(paths), front.method, proxy, time.perf_counter() - started, why, front.labels)


# Exact reference fronts for potential scenarios: every Pareto-optimal (length, potential) pair over paths
# made of 16-connected moves between free cell centres (each move exact under the contract's definitions,
# none through an obstacle cell or a corner pinch). Spline fronts are compared against it by hypervolume:
# a ratio near 1 says the optimiser ends near the best that grid-aligned polylines can do (smooth curves
# can do better, so a ratio can exceed 1).
@dataclass(frozen=True)
class ReferenceFront:
    values: np.ndarray  # (K, 2) natural (length, potential), sorted by length
    labels_expanded: int
    paths: tuple[np.ndarray, ...] = ()  # K polylines (M, 2), start to goal


def reference_front(scenario: Scenario) -> ReferenceFront:
    """The exact bi-objective front of 16-connected cell-centre paths from start to goal (potential only);
    with a vehicle radius, over the moves that keep it (the lattice of the same disc)."""
    if scenario.measures != ("potential",):
        raise ValueError("exact reference fronts are defined for length against potential only")
    grid = scenario.grid
    lattice = build_lattice(grid, grid.potential, radius=scenario.radius)
    front = exact_front(lattice, scenario.start, scenario.goal, max_labels=1 << 62)
    return ReferenceFront(front.values, front.labels, front.paths)

"""The objective module: every stage scores paths here (CONTRACT section 2).

A path is a polyline through points sampled along the curve (at most 0.05 cell apart for the
contract's exact values), walked exactly cell by cell (cell_walk.py says how each measure is summed).
A model scores length and one or more safety measures (all in the same walk), and the penalties or
constraints of infeasibility: obstacle crossings, leaving the map, curvature, a vehicle radius.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np

from hybridplan.model.cell_walk import _MEASURE_CODE, STAMPS, _score_paths, _score_spans
from hybridplan.model.clearance import (
    intrusion_of_curves,
    intrusion_of_points,
    min_clearance_of_curves,
    min_clearance_of_points,
    polyline_clearance,
)
from hybridplan.model.curves import SAMPLE_SPACING, Representation
from hybridplan.model.curves.curvature import exact_max_curvature, sampled_max_curvature
from hybridplan.model.grid import Grid, read_only
from hybridplan.model.metrics import to_minimised
from hybridplan.model.threads import over_rows

SAFETY_MEASURES = ("potential", "hindrance", "visibility", "clearance")
# The search and refinement keep this much more than the vehicle's radius (cells) at their samples: the
# written path is within 0.001 cell of the curve, and between samples 0.05 cell apart the clearance dips
# below theirs by at most about 0.025^2 / (2 x the radius) near a corner.
RADIUS_MARGIN = 0.002
# The search's curvature (ObjectiveModel(exact_curvature=False)): samples a span, and how far inside the bound
# it holds them, so that what it calls feasible is feasible by the exact maximum too (a peak between samples)
SEARCH_CURVATURE_SAMPLES = 17
CURVATURE_MARGIN = 0.02
SENSE = {"length": "min", "potential": "min", "hindrance": "min", "visibility": "max", "clearance": "max"}
PENALTY_MODES = ("penalty", "constraint")


def natural_worst(measure: str, radius: float) -> float | None:
    """The worst value a feasible path can have in `measure`, where it is known: a feasible path keeps at
    least the vehicle's `radius` (cells), and can keep exactly that, so the clearance's worst is the radius
    (0 for a point). None for the measures whose worst depends on the map."""
    return float(radius) if measure == "clearance" else None

@dataclass(frozen=True)
class Metrics:
    """Per-path values for a batch, each (B,) but `safeties`."""

    length: np.ndarray
    safeties: np.ndarray  # (B, K) the model's K safety measures in their natural sense (visibility: the positive mean)
    crossings: np.ndarray  # int
    overshoot: np.ndarray
    curvature_excess: np.ndarray | None = None  # max curvature / bound - 1 where above a vehicle's bound
    intrusion: np.ndarray | None = None  # with a vehicle radius: length x depth within it (clearance.py)

    @property
    def safety(self) -> np.ndarray:
        """(B,) the first safety measure."""
        return self.safeties[:, 0]

    def rows(self, index) -> Metrics:
        """The metrics of the paths `index` picks, in that order."""
        excess = None if self.curvature_excess is None else self.curvature_excess[index]
        intrusion = None if self.intrusion is None else self.intrusion[index]
        return Metrics(self.length[index], self.safeties[index], self.crossings[index], self.overshoot[index], excess,
                       intrusion)

    @property
    def feasible(self) -> np.ndarray:
        ok = (self.crossings == 0) & (self.overshoot <= 0.0)
        if self.curvature_excess is not None:
            ok &= self.curvature_excess <= 0.0
        return ok if self.intrusion is None else ok & (self.intrusion <= 0.0)

    @property
    def violation(self) -> np.ndarray:
        v = self.crossings + self.overshoot
        if self.curvature_excess is not None:
            v = v + self.curvature_excess
        return v if self.intrusion is None else v + self.intrusion


def stacked(first: Metrics, second: Metrics) -> Metrics:
    """The metrics of two batches scored by the same model, one after the other."""
    def both(a, b):
        return None if a is None else np.concatenate([a, b])

    return Metrics(both(first.length, second.length), both(first.safeties, second.safeties),
                   both(first.crossings, second.crossings), both(first.overshoot, second.overshoot),
                   both(first.curvature_excess, second.curvature_excess), both(first.intrusion, second.intrusion))


class ObjectiveModel:
    """Scores paths on one grid: length and one or more safety measures; penalties or constraints for
    infeasibility. Objective k + 1 is safety measure k."""

    def __init__(self, grid: Grid, safety: str | Sequence[str], penalty_mode: str = "penalty",
                 penalty_weight: float = 100.0, max_curvature: float | None = None, radius: float = 0.0,
                 margin: float = 0.0, exact_curvature: bool = True):
        measures = (safety,) if isinstance(safety, str) else tuple(safety)
        for m in measures:
            if m not in SAFETY_MEASURES:
                raise ValueError(f"unknown safety measure {m!r}")
        if not measures or len(set(measures)) != len(measures):
            raise ValueError(f"safety measures must be distinct and at least one: {measures!r}")
        if penalty_mode not in PENALTY_MODES:
            raise ValueError(f"unknown penalty mode {penalty_mode!r}")
        self.grid = grid
        self.measures = measures
        self.penalty_mode = penalty_mode
        self.penalty_weight = float(penalty_weight)
        self.max_curvature = max_curvature  # 1/cell; None: no turning limit
        # Exact: the largest curvature of every span (curvature.exact_max_curvature, what a front is certified
        # by). Otherwise the search's form: SEARCH_CURVATURE_SAMPLES a span, held CURVATURE_MARGIN inside.
        self.exact_curvature = exact_curvature
        self.radius = float(radius)  # the vehicle's, in cells: feasible paths keep it from obstacles and the boundary
        # The sampled scoring keeps `margin` more than the radius (the search's and refinement's models,
        # RADIUS_MARGIN), so that what they call feasible keeps the radius exactly as written too (`certify`).
        self._search_radius = self.radius + float(margin) if self.radius > 0.0 else 0.0
        self._occ = np.ascontiguousarray(grid.occupancy, dtype=np.bool_)
        # (starts, cells, fine) of clearance.near_obstacles, for the intrusion: computed once per grid and radius
        self._near = grid.near_obstacles(self._search_radius) if self.radius > 0.0 else None
        self._codes = np.array([_MEASURE_CODE[m] for m in measures], dtype=np.int64)
        self._hindrance = "hindrance" in measures  # only then do the kernels mark neighbourhoods (Stamps)
        self._clearance_column = measures.index("clearance") if "clearance" in measures else None
        unused = read_only(np.zeros((1, 1)))  # stands in for a field the chosen measures never read
        self._potential = grid.potential if "potential" in measures else unused
        self._visibility = grid.visibility if "visibility" in measures else unused

    @property
    def safety(self) -> str:
        """The first safety measure."""
        return self.measures[0]

    @property
    def search_radius(self) -> float:
        """The clearance this model's feasible paths keep at its samples: the radius, and the margin."""
        return self._search_radius

    @property
    def n_obj(self) -> int:
        return 1 + len(self.measures)

    @property
    def names(self) -> tuple[str, ...]:
        return ("length", *self.measures)

    @property
    def senses(self) -> tuple[str, ...]:
        return ("min", *(SENSE[m] for m in self.measures))

    def _outputs(self, b: int):
        return np.empty(b), np.empty((b, len(self.measures))), np.empty(b, dtype=np.int64), np.empty(b)

    def measure_paths(self, paths: np.ndarray) -> Metrics:
        """Exact metrics of the polylines `paths (B, M, 2)`; dense paths give the contract's values. With a
        vehicle radius, the intrusion too, sampled at most 0.05 cell apart (`certify` is exact)."""
        paths = np.ascontiguousarray(paths, dtype=np.float64)
        walked = self._walk_paths(paths)
        if self._clearance_column is None and self.radius <= 0.0:
            return walked
        distance = self.grid.centre_distance
        dense = [_densified(path, SAMPLE_SPACING) for path in paths]
        if self._clearance_column is not None:
            walked.safeties[:, self._clearance_column] = [min_clearance_of_points(self._occ, distance, points)
                                                          for points in dense]
        if self.radius <= 0.0:
            return walked
        intrusion = np.array([intrusion_of_points(self._occ, *self._near, d, self._search_radius) for d in dense])
        return replace(walked, intrusion=intrusion)

    def _walk_paths(self, paths: np.ndarray) -> Metrics:
        """The exact walk of the polylines `paths (B, M, 2)`: everything but the radius."""
        length, safety, crossings, overshoot = self._outputs(len(paths))

        def rows(lo: int, hi: int) -> None:
            visit, near, first = STAMPS.take(self._occ.size, hi - lo, self._hindrance)
            _score_paths(paths[lo:hi], self._occ, self._potential, self._visibility, self._codes,
                         self.grid.constants.neighbourhood, visit, near, first, length[lo:hi], safety[lo:hi],
                         crossings[lo:hi], overshoot[lo:hi])

        over_rows(len(paths), rows)
        return Metrics(length, safety, crossings, overshoot)

    def clearance(self, path: np.ndarray) -> float:
        """The exact clearance of the polyline `path (M, 2)`: its smallest distance to an obstacle cell or to
        the map's boundary, negative off the map (clearance.polyline_clearance)."""
        return float(polyline_clearance(self._occ, self.grid.centre_distance, np.ascontiguousarray(path, np.float64)))

    def certify(self, path: np.ndarray) -> bool:
        """Whether the polyline `path (M, 2)` is feasible exactly as given: it enters no obstacle cell, passes
        no pinch and stays on the map (the objectives' exact walk), and keeps the vehicle's radius."""
        if not self._walk_paths(np.ascontiguousarray(path[None], dtype=np.float64)).feasible[0]:
            return False
        return self.radius <= 0.0 or self.clearance(path) >= self.radius

    def measure_genes(self, rep: Representation, genes: np.ndarray, spacing: float = SAMPLE_SPACING) -> Metrics:
        """Metrics of the curves that `genes (B, 2n)` decode to, sampled at most `spacing` apart.

        At the contract's 0.05 these are the exact values. The search may sample more coarsely:
        segments are still cut exactly at cell boundaries, only the chord's distance from the curve grows.
        """
        coefs = np.ascontiguousarray(rep.coefficients(rep.control_points(genes)), dtype=np.float64)
        length, safety, crossings, overshoot, intrusion, kappa = self._score_curves(
            coefs, spacing, self.radius > 0.0, self.max_curvature is not None)
        excess = None
        if self.max_curvature is not None:
            bound = self.max_curvature if self.exact_curvature else self.max_curvature / (1.0 + CURVATURE_MARGIN)
            # Relative excess, so that it weighs like a fraction of a crossed cell; a cusp counts as 1000.
            excess = np.maximum(np.minimum(kappa / bound, 1001.0) - 1.0, 0.0)
        return Metrics(length, safety, crossings, overshoot, excess, intrusion)

    def measure_coefficients(self, coefs: np.ndarray, spacing: float = SAMPLE_SPACING
                             ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(length, safeties, crossings, overshoot) of the piecewise-cubic curves `coefs (B, S, 4, 2)`
        (`Representation.coefficients`), sampled at most `spacing` apart; no curvature check."""
        return self._score_curves(np.ascontiguousarray(coefs, dtype=np.float64), spacing, False)[:4]

    def _score_curves(self, coefs: np.ndarray, spacing: float, with_intrusion: bool,
                      with_curvature: bool = False) -> tuple:
        """(length, safeties, crossings, overshoot, intrusion or None, largest curvature or None) of the curves
        `coefs (B, S, 4, 2)`: every kernel on each thread's rows (threads.over_rows); the curvature exact or
        sampled as `exact_curvature` says."""
        length, safety, crossings, overshoot = self._outputs(len(coefs))
        clearance = np.empty(len(coefs)) if self._clearance_column is not None else None
        intrusion = np.empty(len(coefs)) if with_intrusion else None
        curvature = np.empty(len(coefs)) if with_curvature else None
        spacing = float(spacing)

        def rows(lo: int, hi: int) -> None:
            part = coefs[lo:hi]
            visit, near, first = STAMPS.take(self._occ.size, hi - lo, self._hindrance)
            _score_spans(part, spacing, self._occ, self._potential, self._visibility, self._codes,
                         self.grid.constants.neighbourhood, visit, near, first, length[lo:hi], safety[lo:hi],
                         crossings[lo:hi], overshoot[lo:hi])
            if clearance is not None:
                min_clearance_of_curves(self._occ, self.grid.centre_distance, part, spacing, clearance[lo:hi])
            if intrusion is not None:
                intrusion_of_curves(self._occ, *self._near, part, spacing, self._search_radius, intrusion[lo:hi])
            if curvature is not None:
                if self.exact_curvature:
                    exact_max_curvature(part, curvature[lo:hi])
                else:
                    sampled_max_curvature(part, SEARCH_CURVATURE_SAMPLES, curvature[lo:hi])

        over_rows(len(coefs), rows)
        if clearance is not None:
            safety[:, self._clearance_column] = clearance
        return length, safety, crossings, overshoot, intrusion, curvature

    def minimised(self, metrics: Metrics) -> np.ndarray:
        """(B, 1 + K) objectives as the optimiser minimises them, without penalties."""
        return to_minimised(self.natural(metrics), self.senses)

    def natural(self, metrics: Metrics) -> np.ndarray:
        """(B, 1 + K) objectives in their natural values (visibility positive)."""
        return np.column_stack([metrics.length, metrics.safeties])

    def penalised(self, metrics: Metrics) -> np.ndarray:
        """(B, 1 + K) what NSGA-II minimises in penalty mode: each objective plus weight x violation."""
        f = self.minimised(metrics)
        if self.penalty_mode == "penalty":
            f = f + self.penalty_weight * metrics.violation[:, None]
        return f


def _densified(path: np.ndarray, spacing: float) -> np.ndarray:
    """The polyline `path (M, 2)` with points inserted so that consecutive ones are at most `spacing` apart."""
    seg = np.diff(path, axis=0)
    steps = np.maximum(1, np.ceil(np.linalg.norm(seg, axis=1) / spacing)).astype(np.int64)
    # segment k's points: path[k] + (j / n) (path[k + 1] - path[k]) for j < n = steps[k], all at once
    k = np.repeat(np.arange(len(seg)), steps)
    n = steps[k]
    j = np.arange(len(k)) - np.repeat(np.cumsum(steps) - steps, steps)
    points = path[k] + (j / n)[:, None] * seg[k]
    return np.ascontiguousarray(np.vstack([points, path[-1:]]), dtype=np.float64)

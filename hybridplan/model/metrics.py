"""Front quality in minimised objectives: non-dominated filtering and exact hypervolume (any number of
objectives; two and three in practice)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np


def non_dominated(f: np.ndarray) -> np.ndarray:
    """Indices of the rows of `f (B, M)` (minimised) that no other row dominates; duplicates kept once.
    For two objectives the indices come sorted by the first objective."""
    f = np.asarray(f, dtype=np.float64)
    if len(f) == 0:
        return np.zeros(0, dtype=np.int64)
    if f.shape[1] == 2:
        order = np.lexsort((f[:, 1], f[:, 0]))
        keep = []
        best_second = np.inf
        for k in order:
            if f[k, 1] < best_second:
                keep.append(k)
                best_second = f[k, 1]
        return np.array(keep, dtype=np.int64)
    # Any M: lexicographic order puts every dominator of a row before it, so one pass against the rows
    # kept so far decides (an exact duplicate of a kept row is dominated-or-equal and dropped).
    order = np.lexsort(f.T[::-1])
    kept: list[int] = []
    for k in order:
        if kept and np.any(np.all(f[kept] <= f[k], axis=1)):
            continue
        kept.append(int(k))
    return np.array(sorted(kept), dtype=np.int64)


def weakly_dominated(f: np.ndarray, by: np.ndarray) -> np.ndarray:
    """(N,) bool: whether some row of `by (K, M)` is no worse than row n of `f (N, M)` in every objective
    (both minimised)."""
    return np.all(np.asarray(by)[None, :, :] <= np.asarray(f)[:, None, :], axis=2).any(axis=1)


def thin_front(f: np.ndarray, cap: int, reference: Sequence[float] | np.ndarray) -> np.ndarray:
    """Indices of at most `cap` rows of the non-dominated `f (B, M)` (minimised), sorted.

    Two objectives: the row whose own share of the hypervolume (the rectangle only it dominates,
    bounded by its neighbours and `reference`) is smallest goes, again and again, so what is lost is
    as little as a greedy choice can make it. More objectives: the most crowded row goes (the smallest
    sum of gaps to its neighbours along each objective, in objectives scaled to the front's range).
    """
    f = np.asarray(f, dtype=np.float64)
    keep = np.arange(len(f))
    if len(f) <= cap:
        return keep
    if f.shape[1] == 2:
        ref = np.asarray(reference, dtype=np.float64)
        keep = keep[np.lexsort((f[:, 1], f[:, 0]))]
        while len(keep) > cap:
            x, y = f[keep, 0], f[keep, 1]
            share = (np.append(x[1:], ref[0]) - x) * (np.insert(y[:-1], 0, ref[1]) - y)
            keep = np.delete(keep, int(np.argmin(share)))
        return np.sort(keep)
    scaled = (f - f.min(axis=0)) / np.maximum(np.ptp(f, axis=0), 1e-12)
    while len(keep) > cap:
        crowding = np.zeros(len(keep))
        for m in range(f.shape[1]):
            order = np.argsort(scaled[keep, m], kind="stable")
            v = scaled[keep[order], m]
            gaps = np.full(len(keep), np.inf)
            gaps[1:-1] = v[2:] - v[:-2]  # the extremes along any objective are never removed
            crowding[order] += gaps
        keep = np.delete(keep, int(np.argmin(crowding)))
    return np.sort(keep)


def _hypervolume_2d_sorted(front: np.ndarray, ref: np.ndarray) -> float:
    widths = np.diff(np.append(front[:, 0], ref[0]))
    return float((widths * (ref[1] - front[:, 1])).sum())


def hypervolume(f: np.ndarray, reference: Sequence[float] | np.ndarray) -> float:
    """Volume dominated by the rows of `f (B, M)` (minimised) and bounded by `reference (M,)`.

    Two objectives: the staircase area. More: slices along the last objective, each slice the
    hypervolume of the rows at or below it in one objective fewer (exact; O(B^2 log B) for three).
    """
    ref = np.asarray(reference, dtype=np.float64).reshape(-1)
    f = np.asarray(f, dtype=np.float64).reshape(-1, len(ref))
    f = f[np.all(f < ref, axis=1)]
    if len(f) == 0:
        return 0.0
    f = f[non_dominated(f)]
    if len(ref) == 1:
        return float(ref[0] - f[:, 0].min())
    if len(ref) == 2:
        return _hypervolume_2d_sorted(f, ref)
    f = f[np.argsort(f[:, -1], kind="stable")]
    levels = np.append(f[:, -1], ref[-1])
    volume = 0.0
    for k in range(len(f)):
        depth = levels[k + 1] - levels[k]
        if depth > 0:
            volume += depth * hypervolume(f[:k + 1, :-1], ref[:-1])
    return volume


def hypervolume_2d(f: np.ndarray, reference: tuple[float, float] | np.ndarray) -> float:
    """Area dominated by the rows of `f (B, 2)` (minimised) and bounded by `reference`."""
    return hypervolume(np.asarray(f, dtype=np.float64).reshape(-1, 2), reference)


def natural_hypervolume(values, senses: Sequence[str], reference) -> float:
    """Hypervolume of natural objective values (B, M) at a natural reference point; 0 for no values."""
    values = np.asarray(values, dtype=np.float64).reshape(-1, len(senses))
    if len(values) == 0:
        return 0.0
    return hypervolume(to_minimised(values, senses), to_minimised(np.asarray(reference), senses)[0])


def to_minimised(natural: np.ndarray, senses: Sequence[str]) -> np.ndarray:
    """Natural objective values (B, M) -> minimised ones (maximised columns negated)."""
    natural = np.asarray(natural, dtype=np.float64).reshape(-1, len(senses))
    sign = np.array([-1.0 if s == "max" else 1.0 for s in senses])
    return natural * sign


# The derived hypervolume reference lies this share beyond the worst value of the front it comes from.
REFERENCE_MARGIN = 0.1


def reference_beyond(values: np.ndarray, senses: Sequence[str],
                     known_worst: Sequence[float | None] | None = None) -> tuple[float, ...]:
    """A reference point in natural units just beyond the worst of `values (K, M)` in every objective:
    1.1 x the largest of a minimised one (the rule the paper cases' points follow), 0.9 x the smallest
    of a maximised one. A minimised objective whose worst is 0 (every path clear of every obstacle) gets
    1: a reference at 0 would give every front the hypervolume 0. An objective whose natural worst is
    known (`known_worst[m]` not None: a feasible path's clearance is never below the vehicle's radius)
    gets that worst, so that no feasible path falls outside the reference."""
    values = np.asarray(values, dtype=np.float64)
    point = []
    for m, (column, sense) in enumerate(zip(values.T, senses)):
        if known_worst is not None and known_worst[m] is not None:
            point.append(float(known_worst[m]))
        elif sense == "min":
            worst = float(column.max())
            point.append((1.0 + REFERENCE_MARGIN) * worst if worst > 0 else 1.0)
        else:
            point.append((1.0 - REFERENCE_MARGIN) * float(column.min()))
    return tuple(point)


@dataclass(frozen=True)
class Representatives:
    """Indices (into the length-sorted front) of the paper's representative paths: the best in each
    objective (`extremes`: shortest, then safest in each safety measure) and the knee."""

    extremes: tuple[int, ...]
    knee: int

    @property
    def shortest(self) -> int:
        return self.extremes[0]

    @property
    def safest(self) -> int:
        """Safest in the first safety measure."""
        return self.extremes[1]


def representatives(values: np.ndarray, senses: tuple[str, ...]) -> Representatives:
    """Best in each objective, and the knee, with every objective scaled to [0, 1] (values (K, M)
    sorted by length). Two objectives: the knee is the point farthest from the line through the two
    extremes. More: the point nearest the ideal point (each objective at its best)."""
    f = values * np.array([1.0 if s == "min" else -1.0 for s in senses])
    extremes = tuple(int(k) for k in np.argmin(f, axis=0))
    span = f.max(axis=0) - f.min(axis=0)
    span[span == 0] = 1.0
    g = (f - f.min(axis=0)) / span
    if f.shape[1] > 2:
        return Representatives(extremes, int(np.argmin(np.linalg.norm(g, axis=1))))
    a, b = g[extremes[0]], g[extremes[1]]
    d = b - a
    if np.allclose(d, 0):
        return Representatives(extremes, extremes[0])
    distance = np.abs(d[0] * (g[:, 1] - a[1]) - d[1] * (g[:, 0] - a[0])) / np.hypot(*d)
    return Representatives(extremes, int(np.argmax(distance)))

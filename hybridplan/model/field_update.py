"""A grid's fields after some cells changed, recomputed only in windows around the change: the distance
transforms, the neighbour counts, the potential, the signed distance and the near-obstacle lists, each
equal bit for bit to what the changed grid computes from scratch (tests/test_planner.py). A robot's map
changes in a few cells at a time: on a 2048 x 2048 map the transforms and the potential took 1.2 s whole and
0.3 s in windows (most of it copying the arrays), on a 1536 x 1536 one a radius's near-obstacle lists 0.71 s
whole and 0.0025 s in a window.

Why a window is exact, for a distance transform D (each cell's distance to the nearest source cell: an
obstacle for the distance to obstacles, a free cell for the distance to free space):
- a cell whose old D is below its distance to the changed cells' bounding box keeps it: its nearest source
  is no changed cell, so it is still there, and every new source lies farther than it;
- the others (the affected cells) are recomputed by a transform of a larger window around them, and a
  value found there is the map's when it is no larger than the distance to the nearest cell outside that
  window (no source beyond it can be nearer); the window grows until every affected cell passes.
Distances are square roots of sums of integer squares, so the same nearest distance gives the same bits
whichever window found it.
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage

from hybridplan.model.clearance import near_obstacles_in
from hybridplan.model.grid import Grid, neighbour_counts, potential_field, signed_field

# The first window's margin around the affected cells, in cells, and its growth factor when a window's
# transform cannot certify every affected cell
FIRST_MARGIN = 4
GROWTH = 2


def _box_distance_squared(shape: tuple[int, int], box: tuple[int, int, int, int]) -> np.ndarray:
    """(H, W): the squared Euclidean distance from each cell's centre to the nearest centre in `box` (j0,
    j1, i0, i1; half-open), 0 inside it."""
    j0, j1, i0, i1 = box
    jj = np.arange(shape[0], dtype=np.float64)
    ii = np.arange(shape[1], dtype=np.float64)
    dy = np.maximum(np.maximum(j0 - jj, jj - (j1 - 1)), 0.0)
    dx = np.maximum(np.maximum(i0 - ii, ii - (i1 - 1)), 0.0)
    return dy[:, None] ** 2 + dx[None, :] ** 2


def bounding_box(mask: np.ndarray) -> tuple[int, int, int, int] | None:
    """(j0, j1, i0, i1), half-open, of the True cells of `mask`; None when there are none."""
    rows, cols = np.flatnonzero(mask.any(axis=1)), np.flatnonzero(mask.any(axis=0))
    if not len(rows):
        return None
    return int(rows[0]), int(rows[-1]) + 1, int(cols[0]), int(cols[-1]) + 1


def grown(box: tuple[int, int, int, int], margin: int, shape: tuple[int, int]) -> tuple[int, int, int, int]:
    j0, j1, i0, i1 = box
    return max(j0 - margin, 0), min(j1 + margin, shape[0]), max(i0 - margin, 0), min(i1 + margin, shape[1])


def updated_transform(old: np.ndarray, is_source: np.ndarray, changed: np.ndarray) -> np.ndarray:
    """`scipy.ndimage.distance_transform_edt(~is_source)` of the changed map, from the `old` one's: the
    distance from every cell to the nearest `is_source` cell, recomputed only where `changed` cells can
    have moved it (the module's docstring). `is_source` must hold at least one cell."""
    box = bounding_box(changed)
    if box is None:
        return old
    # both squares are integers (old's within rounding): a tie counts as affected
    affected = old * old > _box_distance_squared(old.shape, box) - 0.5
    area = bounding_box(affected)
    margin = max(FIRST_MARGIN, int(np.ceil(old[area[0]:area[1], area[2]:area[3]].max(initial=0.0))) + 1)
    new = old.copy()
    while True:
        window = grown(area, margin, old.shape)
        j0, j1, i0, i1 = window
        sources = is_source[j0:j1, i0:i1]
        whole = window == (0, old.shape[0], 0, old.shape[1])
        if sources.any():
            local = ndimage.distance_transform_edt(~sources)
            # the distance from each cell to the nearest cell outside the window (none past the map's edge)
            jj = np.arange(j0, j1)[:, None]
            ii = np.arange(i0, i1)[None, :]
            beyond = np.full(local.shape, np.inf)
            for gap, at_edge in ((jj - j0 + 1, j0 == 0), (j1 - jj, j1 == old.shape[0]),
                                 (ii - i0 + 1, i0 == 0), (i1 - ii, i1 == old.shape[1])):
                if not at_edge:
                    beyond = np.minimum(beyond, gap)
            a0, a1, b0, b1 = area[0] - j0, area[1] - j0, area[2] - i0, area[3] - i0
            inner = affected[area[0]:area[1], area[2]:area[3]]
            if whole or np.all(local[a0:a1, b0:b1][inner] <= beyond[a0:a1, b0:b1][inner]):
                target = new[area[0]:area[1], area[2]:area[3]]
                target[inner] = local[a0:a1, b0:b1][inner]
                return new
        elif whole:
            raise ValueError("updated_transform: no source cell on the map")
        margin *= GROWTH


def updated_neighbours(old: np.ndarray, occupancy: np.ndarray, changed: np.ndarray) -> np.ndarray:
    """Grid.obstacle_neighbours of the changed map from the old one's: the counts of the cells next to a
    changed cell, recounted."""
    box = bounding_box(changed)
    if box is None:
        return old
    j0, j1, i0, i1 = grown(box, 1, old.shape)  # the cells whose count can change
    c0, c1, d0, d1 = grown(box, 2, old.shape)  # and the cells their counts read
    local = neighbour_counts(occupancy[c0:c1, d0:d1])
    new = old.copy()
    new[j0:j1, i0:i1] = local[j0 - c0:j1 - c0, i0 - d0:i1 - d0]
    return new


def updated_near_obstacles(old: tuple[np.ndarray, np.ndarray, int], occupancy: np.ndarray, radius: float,
                           changed: np.ndarray) -> tuple[np.ndarray, np.ndarray, int]:
    """Grid.near_obstacles(radius) of the changed map from the old one's (starts, cells, fine): the lists of
    the sub-cells within reach of a changed cell recomputed (clearance.near_obstacles_in), the others kept."""
    starts, cells, fine = old
    box = bounding_box(changed)
    if box is None:
        return old
    h, w = occupancy.shape
    j0, j1, i0, i1 = grown(box, int(np.ceil(radius)) + 1, occupancy.shape)  # the kernel's reach
    window_starts, window_cells = near_obstacles_in(occupancy, float(radius), fine, j0, j1, i0, i1)
    # the window's sub-cells, as indices of the map's row-major sub-cells
    rows = np.arange(j0 * fine, j1 * fine)[:, None] * (w * fine)
    inside = (rows + np.arange(i0 * fine, i1 * fine)[None, :]).ravel()
    counts = np.diff(starts)
    new_counts = counts.copy()
    new_counts[inside] = np.diff(window_starts)
    new_starts = np.zeros(len(starts), dtype=np.int64)
    np.cumsum(new_counts, out=new_starts[1:])
    out = np.empty(new_starts[-1], dtype=np.int64)
    # every entry goes to its sub-cell's new start plus its rank within the sub-cell's list
    owner = np.repeat(np.arange(len(counts)), counts)
    replaced = np.zeros(len(counts), dtype=bool)
    replaced[inside] = True
    keep = ~replaced[owner]
    rank = np.arange(len(cells)) - starts[owner]
    out[new_starts[owner[keep]] + rank[keep]] = cells[keep]
    local_owner = np.repeat(np.arange(len(inside)), np.diff(window_starts))  # in the window's own order
    out[new_starts[inside[local_owner]] + np.arange(len(window_cells)) - window_starts[local_owner]] = window_cells
    return new_starts, out, fine


def _read_only(array: np.ndarray) -> np.ndarray:
    array.setflags(write=False)
    return array


def _spliced(old: np.ndarray, box: tuple[int, int, int, int] | None, compute) -> np.ndarray:
    """`old` with the cells of `box` replaced by `compute(window slices)`: an elementwise field recomputed
    where its inputs changed."""
    if box is None:
        return old
    j0, j1, i0, i1 = box
    new = old.copy()
    new[j0:j1, i0:i1] = compute((slice(j0, j1), slice(i0, i1)))
    return _read_only(new)


def changed_grid(old: Grid, occupancy: np.ndarray) -> Grid:
    """The grid of the changed map `occupancy`, with each field `old` has computed already (distance
    transforms, neighbour counts, potential, signed distance, near-obstacle lists per radius) carried over
    and recomputed in windows around the changed cells; the others are computed when first asked for, as on
    any grid. (The lattice's barred moves live in seeding: lattice.carry_barred_moves.)"""
    new = Grid(occupancy, old.constants)
    changed = old.occupancy != new.occupancy
    cache, fields = old.__dict__, new.__dict__
    if not changed.any():  # the same map: every field as it is (the per-radius caches in dictionaries of its own)
        fields.update({k: dict(v) if isinstance(v, dict) else v for k, v in cache.items()
                       if k not in ("occupancy", "constants")})
        return new
    occ = new.occupancy
    near = fields.setdefault("_near_obstacles", {})
    for radius, lists in cache.get("_near_obstacles", {}).items():
        near[radius] = updated_near_obstacles(lists, occ, radius, changed)
    # a transform needs a source cell before and after (scipy's on a map without one is not a distance)
    if "centre_distance" in cache and old.occupancy.any() and occ.any():
        fields["centre_distance"] = _read_only(updated_transform(old.centre_distance, occ, changed))
    if "free_distance" in cache and not old.occupancy.all() and not occ.all():
        fields["free_distance"] = _read_only(updated_transform(old.free_distance, ~occ, changed))
    if "obstacle_neighbours" in cache:
        fields["obstacle_neighbours"] = updated_neighbours(old.obstacle_neighbours, occ, changed)
    if "potential" in cache:
        name = "centre_distance" if old.constants.potential_model == "inflation" else "obstacle_neighbours"
        source, before = getattr(new, name), getattr(old, name)
        fields["potential"] = _spliced(old.potential, bounding_box(changed | (source != before)),
                                       lambda w: potential_field(old.constants, occ[w], source[w]))
    if "signed_distance" in cache:
        to_obstacle, to_free = new.centre_distance, new.free_distance
        moved = changed | (to_obstacle != old.centre_distance) | (to_free != old.free_distance)
        fields["signed_distance"] = _spliced(old.signed_distance, bounding_box(moved),
                                             lambda w: signed_field(occ[w], to_obstacle[w], to_free[w]))
    return new

"""Grid: the occupancy of a map and the per-cell fields computed from it once, on first use.

Fields follow CONTRACT section 2: the potential field, the per-cell visibility from isovist rays, and
the connectivity of free cells. Every stage reads them from here, so each is computed once per map.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
from numba import njit
from scipy import ndimage

from hybridplan.model.clearance import near_obstacles


def read_only(array: np.ndarray, dtype=np.float64) -> np.ndarray:
    """A C-contiguous read-only view of `array` as `dtype` (a copy only if it is not one already).

    Numba compiles a kernel once per argument type, and a read-only array is another type than a writable
    one: the grid's fields are read-only, so every other array the kernels read is passed read-only too
    (a writable stand-in field had cost two more compilations of the two scoring kernels, 40 s)."""
    view = np.ascontiguousarray(array, dtype=dtype).view()
    view.setflags(write=False)
    return view


@dataclass(frozen=True)
class FieldConstants:
    """The paper's constants; scenario options with these defaults."""

    obstacle_potential: float = 1.0
    neighbour_potential: float = 0.15
    rays: int = 16
    visibility_box: int = 5  # rays are capped at the (box x box) square centred on the cell
    neighbourhood: int = 1  # hindrance counts obstacles within this many cells (1 = 8-neighbourhood)
    # The potential field's model: "paper" (above) or "inflation", nav2's inflation layer. Its distances
    # are in cells here (a scenario converts metres): cost 1 within the inscribed radius (the vehicle's),
    # exp(-cost_scaling_factor x (d - inscribed)) out to inflation_radius, 0 beyond.
    potential_model: str = "paper"
    inflation_radius: float = 3.0
    cost_scaling_factor: float = 1.0
    inscribed_radius: float = 0.0


def ray_cells(angle: float, cap: float) -> list[tuple[int, int, float]]:
    """Cells a ray from a cell's centre crosses before `cap`, as (di, dj, distance where it enters).

    The same offsets hold for every cell, because every ray starts at a cell centre; so the
    visibility of all cells is found by looking these few offsets up in the occupancy array.
    Cells the ray only touches at a corner are not entered.
    """
    c, s = np.cos(angle), np.sin(angle)
    c = 0.0 if abs(c) < 1e-12 else c
    s = 0.0 if abs(s) < 1e-12 else s
    ts = [0.0, cap]
    for d, start in ((c, 0.5), (s, 0.5)):
        if d == 0.0:
            continue
        k = np.arange(-int(cap) - 2, int(cap) + 3)
        t = (k - start) / d
        ts.extend(t[(t > 0) & (t < cap)].tolist())
    ts = np.unique(np.round(ts, 12))
    cells: list[tuple[int, int, float]] = []
    for a, b in zip(ts[:-1], ts[1:]):
        if b - a <= 1e-9:
            continue
        m = 0.5 * (a + b)
        di, dj = int(np.floor(0.5 + m * c)), int(np.floor(0.5 + m * s))
        if (di, dj) != (0, 0) and (not cells or cells[-1][:2] != (di, dj)):
            cells.append((di, dj, float(a)))
    return cells


def ray_corners(angle: float, cap: float) -> list[tuple[int, int, float]]:
    """Grid corner points a ray from a cell's centre passes through before `cap`, as (di, dj, distance):
    the corner (di, dj) relative to the cell's lower-left corner. The ray stops there if the corner is a
    pinch (two diagonally opposite obstacle cells meet at it: CONTRACT section 1). Of the 16 rays only
    those at 45 degrees pass through corners (a ray from a centre meets one only where tan(angle) is a
    ratio of odd integers)."""
    c, s = np.cos(angle), np.sin(angle)
    c = 0.0 if abs(c) < 1e-12 else c
    s = 0.0 if abs(s) < 1e-12 else s
    if c == 0.0 or s == 0.0:
        return []
    k = np.arange(-int(cap) - 2, int(cap) + 3)
    t = (k - 0.5) / c  # where the ray meets each vertical grid line x = k
    y = 0.5 + t * s
    on = (t > 1e-9) & (t < cap - 1e-9) & (np.abs(y - np.round(y)) < 1e-9)
    return [(int(di), int(round(dj)), float(d)) for di, dj, d in zip(k[on], y[on], t[on])]


@dataclass(frozen=True, eq=False)
class Grid:
    """Occupancy `occ (H, W)` (occ[j, i], j from the bottom) and its cached fields."""

    occupancy: np.ndarray
    constants: FieldConstants = field(default_factory=FieldConstants)

    def __post_init__(self) -> None:
        occ = np.ascontiguousarray(self.occupancy, dtype=bool)
        occ.setflags(write=False)
        object.__setattr__(self, "occupancy", occ)

    @property
    def height(self) -> int:
        return self.occupancy.shape[0]

    @property
    def width(self) -> int:
        return self.occupancy.shape[1]

    @property
    def obstacle_count(self) -> int:
        return int(self.occupancy.sum())

    def cell_of(self, point: tuple[float, float]) -> tuple[int, int]:
        return int(np.floor(point[0])), int(np.floor(point[1]))

    def inside(self, point: tuple[float, float]) -> bool:
        return 0.0 <= point[0] <= self.width and 0.0 <= point[1] <= self.height

    def is_free_point(self, point: tuple[float, float]) -> bool:
        """Inside the map and in a free cell (a point on the far edge belongs to the last cell)."""
        if not self.inside(point):
            return False
        i, j = self.cell_of_clamped(point)
        return not self.occupancy[j, i]

    @cached_property
    def obstacle_neighbours(self) -> np.ndarray:
        """(H, W) int: obstacle cells among the 8 neighbours of each cell (cells off the map count as free)."""
        return neighbour_counts(self.occupancy)

    @cached_property
    def potential(self) -> np.ndarray:
        """(H, W) float: P = obstacle_potential on obstacles. Elsewhere, by the paper's model,
        neighbour_potential x obstacle neighbours; by nav2's inflation model, with d the distance from the
        cell's centre to the nearest obstacle cell's (nav2's cell distance), 1 where d <= the inscribed
        radius, exp(-cost_scaling_factor x (d - inscribed)) where d <= inflation_radius, 0 beyond."""
        inflation = self.constants.potential_model == "inflation"
        field_ = potential_field(self.constants, self.occupancy,
                                 self.centre_distance if inflation else self.obstacle_neighbours)
        field_.setflags(write=False)
        return field_

    @cached_property
    def visibility(self) -> np.ndarray:
        """(H, W) float: mean length of the capped isovist rays cast from each cell's centre."""
        k = self.constants
        half = k.visibility_box / 2.0
        h, w = self.occupancy.shape
        jj, ii = np.mgrid[0:h, 0:w]
        total = np.zeros((h, w))
        for r in range(k.rays):
            angle = 2.0 * np.pi * r / k.rays
            cap = half / max(abs(np.cos(angle)), abs(np.sin(angle)))
            length = np.full((h, w), cap)
            for di, dj, enter in ray_cells(angle, cap):
                ci, cj = ii + di, jj + dj
                off_map = (ci < 0) | (ci >= w) | (cj < 0) | (cj >= h)
                blocked = off_map.copy()
                on = ~off_map
                blocked[on] = self.occupancy[cj[on], ci[on]]
                np.minimum(length, np.where(blocked, enter, np.inf), out=length)
            for di, dj, at in ray_corners(angle, cap):
                ci, cj = ii + di, jj + dj
                on = (ci >= 0) & (ci <= w) & (cj >= 0) & (cj <= h)
                pinched = np.zeros((h, w), dtype=bool)
                pinched[on] = self.pinches[cj[on], ci[on]]
                np.minimum(length, np.where(pinched, at, np.inf), out=length)
            total += length
        vis = total / k.rays
        vis.setflags(write=False)
        return vis

    @cached_property
    def pinches(self) -> np.ndarray:
        """(H + 1, W + 1) bool: corner point (i, j) is shared by two diagonally opposite obstacle cells."""
        occ = np.pad(self.occupancy, 1)  # cells off the map are free: no pinch on the boundary
        return (occ[:-1, :-1] & occ[1:, 1:]) | (occ[1:, :-1] & occ[:-1, 1:])

    @cached_property
    def signed_distance(self) -> np.ndarray:
        """(H, W) float at cell centres: distance to the obstacle boundary, positive in free space.

        From the Euclidean distance transforms between cell centres, shifted by half a cell so that
        bilinear interpolation between a free and an adjacent obstacle centre is zero on their shared
        edge. A smooth guide for fitting and refinement; the exact objectives never use it.
        """
        # the same transform as centre_distance (1.2 s at 4096 x 4096): computed once
        sdf = signed_field(self.occupancy, self.centre_distance, self.free_distance)
        sdf.setflags(write=False)
        return sdf

    @cached_property
    def free_distance(self) -> np.ndarray:
        """(H, W) float: from each obstacle cell's centre to the nearest free cell's (0 on free cells)."""
        distance = ndimage.distance_transform_edt(self.occupancy)
        distance.setflags(write=False)
        return distance

    @cached_property
    def centre_distance(self) -> np.ndarray:
        """(H, W) float: from each cell's centre to the nearest obstacle cell's centre (0 on obstacles; the
        map's width plus height on a map with none). It bounds the exact clearance of clearance.py."""
        if self.occupancy.any():
            distance = ndimage.distance_transform_edt(~self.occupancy)
        else:  # no obstacle at all: scipy would measure to a phantom point beyond a corner
            distance = np.full(self.occupancy.shape, float(self.width + self.height))
        distance = np.ascontiguousarray(distance, dtype=np.float64)
        distance.setflags(write=False)
        return distance

    def near_obstacles(self, radius: float) -> tuple[np.ndarray, np.ndarray, int]:
        """(starts, cells, fine): per sub-cell 1 / fine wide, the obstacle cells nearer than `radius`
        (clearance.near_obstacles), computed once per radius. Finer sub-cells leave fewer points to
        measure, but list more cells: a quarter of a cell for a radius up to 2 cells, half up to 4, whole
        cells beyond, and on maps of more than 2^22 cells."""
        cache = self.__dict__.setdefault("_near_obstacles", {})  # a frozen dataclass keeps its __dict__ open
        if radius not in cache:
            fine = 1 if self.occupancy.size > (1 << 22) else 4 if radius <= 2.0 else 2 if radius <= 4.0 else 1
            cache[radius] = (*near_obstacles(self.occupancy, float(radius), fine), fine)
        return cache[radius]

    def clearance_at(self, points: np.ndarray) -> np.ndarray:
        """Bilinear interpolation of `signed_distance` at points (..., 2); off the map it keeps falling."""
        pts = np.asarray(points, dtype=np.float64)
        x, y = pts[..., 0] - 0.5, pts[..., 1] - 0.5
        inside = _bilinear(self.signed_distance, np.ravel(x), np.ravel(y)).reshape(x.shape)
        # Outside [0, W] x [0, H], subtract how far out the point is, so leaving the map is never clear.
        out = np.maximum(0.0, -pts[..., 0]) + np.maximum(0.0, pts[..., 0] - self.width) \
            + np.maximum(0.0, -pts[..., 1]) + np.maximum(0.0, pts[..., 1] - self.height)
        edge = np.minimum.reduce([pts[..., 0], self.width - pts[..., 0], pts[..., 1], self.height - pts[..., 1]])
        return np.minimum(inside, edge) - out

    @cached_property
    def free_components(self) -> np.ndarray:
        """(H, W) int: label of the 4-connected free region of each free cell (0 on obstacles).

        4-connected because a continuous path can pass between two diagonal obstacle cells only
        through their shared corner, with zero clearance; Moving AI's rule (no corner cutting) agrees.
        """
        labels, _ = ndimage.label(~self.occupancy)
        return labels

    @cached_property
    def obstacle_components(self) -> tuple[np.ndarray, int]:
        """(labels (H, W), count): 8-connected groups of obstacle cells, labelled 1..count."""
        labels, count = ndimage.label(self.occupancy, structure=np.ones((3, 3), dtype=int))
        return labels, int(count)

    def connected(self, a: tuple[float, float], b: tuple[float, float]) -> bool:
        """Whether free points a and b lie in the same free region."""
        la = self.free_components[self.cell_of_clamped(a)[::-1]]
        lb = self.free_components[self.cell_of_clamped(b)[::-1]]
        return bool(la != 0 and la == lb)

    def cell_of_clamped(self, point: tuple[float, float]) -> tuple[int, int]:
        i, j = self.cell_of(point)
        return min(max(i, 0), self.width - 1), min(max(j, 0), self.height - 1)


def neighbour_counts(occupancy: np.ndarray) -> np.ndarray:
    """Grid.obstacle_neighbours of `occupancy` (any window of a map: cells beyond it count as free)."""
    kernel = np.ones((3, 3), dtype=np.int64)
    kernel[1, 1] = 0
    return ndimage.convolve(occupancy.astype(np.int64), kernel, mode="constant", cval=0)


def potential_field(constants: FieldConstants, occupancy: np.ndarray, source: np.ndarray) -> np.ndarray:
    """Grid.potential on `occupancy` (any window of a map) from its `source`: the centre distance for
    nav2's inflation model, the obstacle neighbour counts for the paper's."""
    k = constants
    if k.potential_model == "inflation":
        d = source
        field_ = np.where(d <= k.inscribed_radius, 1.0, np.exp(-k.cost_scaling_factor * (d - k.inscribed_radius)))
        field_[d > k.inflation_radius] = 0.0
    else:
        field_ = k.neighbour_potential * source.astype(np.float64)
    field_[occupancy] = k.obstacle_potential
    return field_


def signed_field(occupancy: np.ndarray, to_obstacle: np.ndarray, to_free: np.ndarray) -> np.ndarray:
    """Grid.signed_distance on `occupancy` (any window of a map) from its two distance transforms."""
    return np.where(occupancy, -to_free + 0.5, to_obstacle - 0.5)


@njit(cache=True, nogil=True)
def _bilinear(values, x, y):
    """Bilinear interpolation of `values (H, W)` at index coordinates (x along W, y along H), edge values
    continued outside: scipy's map_coordinates(order=1, mode="nearest"), without its per-call cost
    (the seeding fit calls this hundreds of times)."""
    h, w = values.shape
    out = np.empty(len(x))
    for k in range(len(x)):
        cx = min(max(x[k], 0.0), w - 1.0)
        cy = min(max(y[k], 0.0), h - 1.0)
        i0 = min(int(cx), w - 2) if w > 1 else 0
        j0 = min(int(cy), h - 2) if h > 1 else 0
        i1 = min(i0 + 1, w - 1)
        j1 = min(j0 + 1, h - 1)
        fx = cx - i0
        fy = cy - j0
        out[k] = ((1.0 - fy) * ((1.0 - fx) * values[j0, i0] + fx * values[j0, i1])
                  + fy * ((1.0 - fx) * values[j1, i0] + fx * values[j1, i1]))
    return out

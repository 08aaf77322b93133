"""Obstacles of any shape (shapely 2.x): parsing `[[obstacles]]`, rasterising them onto the grid on which
the paper's cell objectives are computed, and certifying paths against the true shapes.

Shapes are in the same cell units as the map (CONTRACT section 1). A cell is an obstacle when a shape
covers any part of it (more than its boundary): so a path that crosses no obstacle cell crosses no
shape either, and the certificate below checks that against the shapes themselves.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import shapely

from hybridplan.errors import InputError

KINDS = ("polygon", "rectangle", "circle")


def _point(v: Any) -> bool:
    return (isinstance(v, list) and len(v) == 2
            and all(isinstance(c, (int, float)) and not isinstance(c, bool) and np.isfinite(c) for c in v))


def _ring(v: Any) -> bool:
    return isinstance(v, list) and len(v) >= 3 and all(_point(p) for p in v)


def parse_obstacles(items: Any, where: str) -> shapely.Geometry | None:
    """The union of the `[[obstacles]]` tables, or None when there are none."""
    if items is None:
        return None
    if not isinstance(items, list) or not all(isinstance(i, dict) for i in items):
        raise InputError(f"{where}: 'obstacles' must be an array of tables ([[obstacles]])")
    shapes = []
    for k, item in enumerate(items, start=1):
        name = f"obstacles[{k}]"
        kind = item.get("type")
        allowed = {"polygon": {"type", "points", "holes"}, "rectangle": {"type", "min", "max"},
                   "circle": {"type", "center", "radius"}}
        if kind not in KINDS:
            raise InputError(f"{where}: key '{name}.type' = {kind!r} is not allowed; allowed: {' | '.join(KINDS)}")
        extra = sorted(set(item) - allowed[kind])
        if extra:
            raise InputError(f"{where}: unknown key '{name}.{extra[0]}' for a {kind}; known keys: "
                             f"{', '.join(sorted(allowed[kind]))}")
        if kind == "polygon":
            if not _ring(item.get("points")):
                raise InputError(f"{where}: key '{name}.points' must list at least 3 [x, y] points")
            holes = item.get("holes", [])
            if not isinstance(holes, list) or not all(_ring(h) for h in holes):
                raise InputError(f"{where}: key '{name}.holes' must be a list of rings of [x, y] points")
            shape = shapely.Polygon(item["points"], holes)
        elif kind == "rectangle":
            lo, hi = item.get("min"), item.get("max")
            if not (_point(lo) and _point(hi) and lo[0] < hi[0] and lo[1] < hi[1]):
                raise InputError(f"{where}: keys '{name}.min' and '{name}.max' must be [x, y] with min < max")
            shape = shapely.box(lo[0], lo[1], hi[0], hi[1])
        else:
            centre, radius = item.get("center"), item.get("radius")
            if not (_point(centre) and isinstance(radius, (int, float)) and not isinstance(radius, bool)
                    and radius > 0):
                raise InputError(f"{where}: a circle needs '{name}.center' = [x, y] and '{name}.radius' > 0")
            shape = shapely.Point(centre).buffer(float(radius), quad_segs=32)
        if not shape.is_valid or shape.area <= 0:
            raise InputError(f"{where}: {name} is not a valid shape ({shapely.is_valid_reason(shape)})")
        shapes.append(shape)
    return shapely.union_all(shapes) if shapes else None


def rasterise(shapes: shapely.Geometry, width: int, height: int) -> np.ndarray:
    """(H, W) bool: cells whose interior a shape overlaps (touching a cell's edge or corner does not count)."""
    jj, ii = np.mgrid[0:height, 0:width]
    boxes = shapely.box(ii.ravel(), jj.ravel(), ii.ravel() + 1.0, jj.ravel() + 1.0)
    shapely.prepare(shapes)
    hit = shapely.intersects(shapes, boxes) & ~shapely.touches(shapes, boxes)
    return hit.reshape(height, width)


@dataclass(frozen=True)
class Certificate:
    certified: bool  # the path as a LineString meets no shape
    clearance: float  # exact distance from the path to the nearest shape


def certify(path: np.ndarray, shapes: shapely.Geometry) -> Certificate:
    line = shapely.LineString(path)
    return Certificate(not shapely.intersects(line, shapes), float(shapely.distance(line, shapes)))

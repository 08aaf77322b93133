"""Spline paths: genes (B, 2n) -> control points (B, n+2, 2) -> dense paths (B, M, 2), and fit().

One interface, `Representation` (base.py), and a class per curve kind, each owning its decoding and
derivatives:
- `ClampedBSpline` (bspline.py, kind `bspline`): clamped uniform B-spline of order 4 (cubic) over start,
  n free control points, goal. With monotone decoding the control points are sorted by x between the
  start's and the goal's x, and the curve is x-monotone (a B-spline's x(u) is monotone when its control
  points' x are).
- `NaturalPPSpline` (ppspline.py, kind `ppspline`, free decoding): C2 natural cubic spline through start,
  n free waypoints, goal, parametric in a uniform parameter.
- `YOfXPPSpline` (ppspline.py, kind `ppspline`, monotone decoding): y as a C2 natural cubic spline in x,
  through the waypoints sorted by x (the paper's monotone representation): x-monotone by construction.
Genes are laid out [x1, y1, x2, y2, ...]. `Representation(kind, n_free, start, goal, width, height,
monotone)` gives the class of that kind and decoding. The fits (fitting.py) work through the interface.
A new kind is one new subclass of `Representation`.
"""

from hybridplan.model.curves.base import (
    KINDS,
    PATH_TOLERANCE,
    SAMPLE_SPACING,
    LinearRepresentation,
    Representation,
    representation_of,
)
from hybridplan.model.curves.bspline import ClampedBSpline
from hybridplan.model.curves.fitting import FIT_TANGENT_WEIGHT, resample_polyline
from hybridplan.model.curves.ppspline import NaturalPPSpline, YOfXPPSpline

__all__ = ["FIT_TANGENT_WEIGHT", "KINDS", "PATH_TOLERANCE", "SAMPLE_SPACING", "ClampedBSpline", "LinearRepresentation",
           "NaturalPPSpline", "Representation", "YOfXPPSpline", "representation_of", "resample_polyline"]

"""The largest curvature of piecewise-cubic curves, exactly: from each span's polynomial, not from samples.

A span C(t) = a0 + a1 t + a2 t^2 + a3 t^3 (t in [0, 1]) has curvature k(t) = c(t) / s(t)^(3/2) with
c = x'y'' - y'x'' (degree 2: the cubic terms cancel) and s = |C'|^2 (degree 4). Where s > 0 the span's
largest |k| is at an end or where d(k^2)/dt = c (2 c' s - 3 c s') / s^4 vanishes, so at a root of the
quintic q = 2 c' s - 3 c s' (the roots of c are zeros of k). Where the speed vanishes (a root of s', the
speed's minimum) the curve stops and may turn back: a cusp, infinite curvature. So the candidates are the
span's ends and the roots in (0, 1) of q and of s'; the roots are isolated by the Bernstein form's sign
changes (Descartes' rule: none, no root; one, exactly one) and bisected to 1e-13. No sample can miss a peak.
"""
from __future__ import annotations

import numpy as np
from numba import njit

CUSP_SPEED = 1e-9  # |C'| at or below this (cells per unit parameter) is a cusp: the curvature is infinite
_MAX_INTERVALS = 256  # subdivisions per polynomial before the remaining intervals' midpoints are taken as candidates
_TOL = 1e-13  # bisection width in t
_STACK = 64  # intervals a root search holds at once
_POLYS = 11  # the polynomials a span's search builds


@njit(cache=True, nogil=True)
def _horner(p: np.ndarray, n: int, t: float) -> float:
    v = 0.0
    for k in range(n, -1, -1):
        v = v * t + p[k]
    return v


@njit(cache=True, nogil=True)
def _sign_changes(b: np.ndarray, n: int) -> int:
    changes, last = 0, 0.0
    for k in range(n + 1):
        if b[k] != 0.0:
            if last != 0.0 and (b[k] > 0.0) != (last > 0.0):
                changes += 1
            last = b[k]
    return changes


@njit(cache=True, nogil=True)
def _roots_in_unit(p: np.ndarray, n: int, out: np.ndarray, count: int, work: np.ndarray) -> int:
    """Append to `out` (from index `count`) the roots in (0, 1) of the power-form polynomial p[0..n]; return
    the new count. Bernstein subdivision isolates them; an interval that still has several sign changes after
    _MAX_INTERVALS subdivisions (a polynomial that is zero to rounding) gives its midpoint. `work` (_STACK + 6
    rows of at least _STACK) is scratch, allocated once a batch by exact_max_curvature: allocated here, a span's
    two searches spent most of their time making their arrays."""
    scale = 0.0
    for k in range(n + 1):
        scale = max(scale, abs(p[k]))
    if scale == 0.0:
        return count
    stack_b, stack_lo, stack_hi = work[:_STACK], work[_STACK, :_STACK], work[_STACK + 1, :_STACK]
    bb, left, right, mixed = work[_STACK + 2], work[_STACK + 3], work[_STACK + 4], work[_STACK + 5]
    # Bernstein coefficients on [0, 1]: b_i = sum_{j <= i} C(i, j) / C(n, j) p_j
    for i in range(n + 1):
        acc = 0.0
        for j in range(i + 1):
            cij, cnj = 1.0, 1.0
            for m in range(j):
                cij *= (i - m) / (m + 1.0)
                cnj *= (n - m) / (m + 1.0)
            acc += cij / cnj * p[j]
        stack_b[0, i] = acc / scale
    stack_lo[0], stack_hi[0] = 0.0, 1.0
    top, visited = 1, 0
    while top > 0:
        top -= 1
        for k in range(n + 1):
            bb[k] = stack_b[top, k]
        lo, hi = stack_lo[top], stack_hi[top]
        changes = _sign_changes(bb, n)
        if changes == 0:
            continue
        visited += 1
        if changes == 1:
            flo, fhi = _horner(p, n, lo), _horner(p, n, hi)
            if flo == 0.0 or fhi == 0.0 or (flo > 0.0) == (fhi > 0.0):
                # the root is at an end (a candidate already) or rounding: take the middle too
                out[count] = 0.5 * (lo + hi)
                count += 1
                continue
            a, z = lo, hi
            while z - a > _TOL:
                mid = 0.5 * (a + z)
                fm = _horner(p, n, mid)
                if (fm > 0.0) == (flo > 0.0):
                    a, flo = mid, fm
                else:
                    z = mid
            out[count] = 0.5 * (a + z)
            count += 1
            continue
        if visited > _MAX_INTERVALS or top + 2 > _STACK or hi - lo < 1e-12:
            out[count] = 0.5 * (lo + hi)
            count += 1
            continue
        # de Casteljau at the middle: the two halves' Bernstein coefficients
        for k in range(n + 1):
            mixed[k] = bb[k]
        for r in range(n + 1):
            left[r] = mixed[0]
            right[n - r] = mixed[n - r]
            for k in range(n - r):
                mixed[k] = 0.5 * (mixed[k] + mixed[k + 1])
        mid = 0.5 * (lo + hi)
        for k in range(n + 1):
            stack_b[top, k] = right[k]
        stack_lo[top], stack_hi[top] = mid, hi
        top += 1
        for k in range(n + 1):
            stack_b[top, k] = left[k]
        stack_lo[top], stack_hi[top] = lo, mid
        top += 1
    return count


@njit(cache=True, nogil=True)
def _polymul(a: np.ndarray, na: int, b: np.ndarray, nb: int, out: np.ndarray) -> None:
    for k in range(na + nb + 1):
        out[k] = 0.0
    for i in range(na + 1):
        for j in range(nb + 1):
            out[i + j] += a[i] * b[j]


@njit(cache=True, nogil=True)
def _span_max(a1x, a2x, a3x, a1y, a2y, a3y, candidates, poly, work) -> float:
    """The largest |curvature| on t in [0, 1] of a span whose derivative is (a1 + 2 a2 t + 3 a3 t^2). `poly`
    (_POLYS, 6) and `work` (_roots_in_unit's) are scratch."""
    px, py, c, sx, sy, s = poly[0], poly[1], poly[2], poly[3], poly[4], poly[5]
    ds, dc, first, second, q = poly[6], poly[7], poly[8], poly[9], poly[10]
    px[0], px[1], px[2] = a1x, 2.0 * a2x, 3.0 * a3x
    py[0], py[1], py[2] = a1y, 2.0 * a2y, 3.0 * a3y
    c[0], c[1], c[2] = (px[0] * py[1] - py[0] * px[1], 2.0 * (px[0] * py[2] - py[0] * px[2]),
                        px[1] * py[2] - py[1] * px[2])
    _polymul(px, 2, px, 2, sx)
    _polymul(py, 2, py, 2, sy)
    for k in range(5):
        s[k] = sx[k] + sy[k]
    ds[0], ds[1], ds[2], ds[3] = s[1], 2.0 * s[2], 3.0 * s[3], 4.0 * s[4]
    dc[0], dc[1] = c[1], 2.0 * c[2]
    _polymul(dc, 1, s, 4, first)
    _polymul(c, 2, ds, 3, second)
    for k in range(6):
        q[k] = 2.0 * first[k] - 3.0 * second[k]
    candidates[0], candidates[1] = 0.0, 1.0
    count = _roots_in_unit(q, 5, candidates, 2, work)
    count = _roots_in_unit(ds, 3, candidates, count, work)
    worst = 0.0
    for k in range(count):
        t = candidates[k]
        speed2 = _horner(s, 4, t)
        if speed2 <= CUSP_SPEED * CUSP_SPEED:
            return np.inf
        worst = max(worst, abs(_horner(c, 2, t)) / speed2 ** 1.5)
    return worst


@njit(cache=True, nogil=True)
def exact_max_curvature(coef: np.ndarray, out: np.ndarray) -> np.ndarray:
    """`out (B,)`: the largest |curvature| (1/cell) of each curve with span coefficients `coef (B, S, 4, 2)`
    (Representation.coefficients: a0 .. a3 per span); infinite at a cusp."""
    candidates = np.zeros(4 * _MAX_INTERVALS + 200)  # each root search adds at most 2 x _MAX_INTERVALS + 64
    poly = np.zeros((_POLYS, 6))
    work = np.zeros((_STACK + 6, max(_STACK, 6)))
    for b in range(coef.shape[0]):
        worst = 0.0
        for s in range(coef.shape[1]):
            k = _span_max(coef[b, s, 1, 0], coef[b, s, 2, 0], coef[b, s, 3, 0],
                          coef[b, s, 1, 1], coef[b, s, 2, 1], coef[b, s, 3, 1], candidates, poly, work)
            worst = max(worst, k)
            if worst == np.inf:
                break
        out[b] = worst
    return out


@njit(cache=True, nogil=True)
def sampled_max_curvature(coef: np.ndarray, samples_per_span: int, out: np.ndarray) -> np.ndarray:
    """`out (B,)`: the largest |curvature| of each curve at `samples_per_span` evenly spaced parameters of
    every span of `coef (B, S, 4, 2)`; infinite where |C'| <= CUSP_SPEED. The search's cheap form: between
    samples a peak can be missed, so the search holds it a margin inside the bound and exact_max_curvature
    decides."""
    step = 1.0 / (samples_per_span - 1)
    for b in range(coef.shape[0]):
        worst = 0.0
        for s in range(coef.shape[1]):
            a1x, a2x, a3x = coef[b, s, 1, 0], coef[b, s, 2, 0], coef[b, s, 3, 0]
            a1y, a2y, a3y = coef[b, s, 1, 1], coef[b, s, 2, 1], coef[b, s, 3, 1]
            for k in range(samples_per_span):
                tk = k * step
                dx = a1x + (2.0 * a2x + 3.0 * a3x * tk) * tk
                dy = a1y + (2.0 * a2y + 3.0 * a3y * tk) * tk
                ddx = 2.0 * a2x + 6.0 * a3x * tk
                ddy = 2.0 * a2y + 6.0 * a3y * tk
                speed2 = dx * dx + dy * dy
                if speed2 <= CUSP_SPEED * CUSP_SPEED:
                    worst = np.inf
                    break
                worst = max(worst, abs(dx * ddy - dy * ddx) / (speed2 * np.sqrt(speed2)))  # pow() is 4x slower
            if worst == np.inf:
                break
        out[b] = worst
    return out

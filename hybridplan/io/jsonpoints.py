"""Fast JSON text for long point lists: a front's paths are ~10^5-10^6 coordinates, and turning them
into Python floats for the json module costs about a second per front (benchmarks/README.md).

`points_json(p, digits)` gives the same JSON value as `json.dumps(np.round(p, digits).tolist())`: each
coordinate is written as its nearest multiple of 10^-digits in plain decimal, trailing zeros dropped.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, nogil=True)
def _write_number(buf, pos, q, digits, scale):
    """Write the integer q / 10^digits (scale = 10^digits) as a decimal at buf[pos:]; returns the new
    position."""
    if q < 0:
        buf[pos] = 45  # '-'
        pos += 1
        q = -q
    whole, frac = q // scale, q % scale
    # the whole part, digits reversed into place
    start = pos
    while True:
        buf[pos] = 48 + whole % 10
        pos += 1
        whole //= 10
        if whole == 0:
            break
    buf[start:pos] = buf[start:pos][::-1].copy()
    if frac == 0:
        buf[pos] = 46  # '.'
        buf[pos + 1] = 48
        return pos + 2
    buf[pos] = 46
    pos += 1
    while frac % 10 == 0:  # drop trailing zeros
        frac //= 10
        digits -= 1
    for k in range(digits - 1, -1, -1):
        buf[pos + k] = 48 + frac % 10
        frac //= 10
    return pos + digits


@njit(cache=True, nogil=True)
def _format(q, digits, scale):
    # at most 20 characters a number (sign, 12 whole digits, '.', up to 6 decimals) plus "[", ",", "]," each point
    buf = np.empty(q.shape[0] * (2 * 20 + 4) + 2, np.uint8)
    pos = 0
    buf[pos] = 91  # '['
    pos += 1
    for k in range(q.shape[0]):
        if k > 0:
            buf[pos] = 44  # ','
            buf[pos + 1] = 32  # ' ', as json.dumps separates items
            pos += 2
        buf[pos] = 91
        pos += 1
        pos = _write_number(buf, pos, q[k, 0], digits, scale)
        buf[pos] = 44
        buf[pos + 1] = 32
        pos += 2
        pos = _write_number(buf, pos, q[k, 1], digits, scale)
        buf[pos] = 93  # ']'
        pos += 1
    buf[pos] = 93
    return buf[:pos + 1]


def points_json(points: np.ndarray, digits: int = 6) -> str:
    """JSON text of `points (M, 2)` rounded to 10^-digits, digits 0 to 6 (finite values below 1e12 in size)."""
    p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    if not np.isfinite(p).all() or np.abs(p).max(initial=0.0) >= 1e12:
        raise ValueError("points_json takes finite coordinates below 1e12")
    if not 0 <= digits <= 6:
        raise ValueError("points_json writes 0 to 6 decimals")
    scale = 10**digits
    return _format(np.rint(p * scale).astype(np.int64), digits, scale).tobytes().decode("ascii")

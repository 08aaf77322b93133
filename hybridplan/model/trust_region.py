"""Nonlinear least squares in a box by Gauss-Newton steps in a trust region, each step solved exactly on the
band of J'J (Cholesky factorisations of J'J + lam I, Newton's method on lam: More & Sorensen's step).

The obstacle-aware refits of a seed (seeding.stage.fit_seed) have a few hundred residuals for each of one to
four hundred genes, and each residual moves the genes of four control points: J'J is a band seven wide.
scipy's `least_squares` (trf) takes an SVD of the dense J at every step (4 ms at 600 x 96), or on a sparse
one hundreds of LSMR iterations in Python (20 ms a step at 1,800 x 382); here a step's few banded
factorisations take a quarter of a millisecond at 96 genes. A step is clipped to the box, which the refits'
bounds (the map's frame, which a fitted seed stays well inside) rarely touch, where trf reflects off it. The
step rule and the stopping tests are the usual ones (Nocedal & Wright, ch. 4 and 10; `ftol` and `xtol` mean
what they mean to scipy)."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from scipy.linalg import lapack
from scipy.sparse import coo_matrix, issparse

SHRINK_BELOW, GROW_ABOVE = 0.25, 0.75  # the step's ratio of actual to predicted reduction
SECULAR_TOLERANCE = 1e-3  # relative, on the step's length at the trust region's boundary
SECULAR_ITERATIONS = 40


def upper_band(normal) -> np.ndarray:
    """A symmetric matrix (an array or a sparse matrix) in LAPACK's upper band storage, as narrow as its
    non-zeros allow: band[u + i - j, j] = A[i, j] for i <= j."""
    if not issparse(normal):  # an array's diagonals, copied (a coo matrix of it took twice the step's time)
        normal = np.asarray(normal)
        rows, cols = np.nonzero(np.triu(normal))
        width = int((cols - rows).max()) if len(rows) else 0
        band = np.zeros((width + 1, normal.shape[0]))
        for d in range(width + 1):
            band[width - d, d:] = np.diagonal(normal, d)
        return band
    coo = coo_matrix(normal)
    upper = coo.row <= coo.col
    rows, cols, values = coo.row[upper], coo.col[upper], coo.data[upper]
    width = int((cols - rows).max()) if len(rows) else 0
    band = np.zeros((width + 1, normal.shape[0]))
    np.add.at(band, (width + rows - cols, cols), values)
    return band


def boundary_step(band: np.ndarray, gradient: np.ndarray, radius: float) -> np.ndarray:
    """The minimiser p of g.p + p.A p / 2 over |p| <= `radius`, A positive semi-definite in upper `band`
    storage: the Gauss-Newton step where it is short enough, else -(A + lam I)^-1 g with lam > 0 such that
    |p| = radius (Newton's method on 1/|p(lam)| - 1/radius, which is nearly linear in lam)."""
    diagonal = band[-1]
    # a zero eigenvalue (a gene no residual moves) would make the Gauss-Newton step infinite
    floor = 1e-12 * max(float(diagonal.max()), 1e-300)
    lam = 0.0
    p = np.zeros_like(gradient)
    # LAPACK's banded Cholesky called directly (what scipy.linalg's cholesky_banded and cho_solve_banded call:
    # the same factors; their argument checks took half a refit's step time at 96 genes)
    for _ in range(SECULAR_ITERATIONS):
        shifted = band.copy()
        shifted[-1] += lam + floor
        factor, info = lapack.dpbtrf(shifted, overwrite_ab=1)
        if info != 0:  # not positive definite to rounding: shift further
            lam = max(2.0 * lam, 1e-9 * float(diagonal.max()))
            continue
        p = -lapack.dpbtrs(factor, gradient)[0]
        norm = float(np.linalg.norm(p))
        if (lam == 0.0 and norm <= radius) or abs(norm - radius) <= SECULAR_TOLERANCE * radius:
            break
        curvature = float(p @ lapack.dpbtrs(factor, p)[0])  # -d|p|^2/dlam / 2
        lam = max(lam + (norm / radius - 1.0) * norm ** 2 / curvature, 0.0)
    return p


def least_squares_in_box(residuals: Callable[[np.ndarray], np.ndarray], jacobian: Callable, x0: np.ndarray,
                         lower: np.ndarray, upper: np.ndarray, max_evaluations: int, ftol: float,
                         xtol: float) -> np.ndarray:
    """x in [lower, upper] from `x0` that makes |residuals(x)|^2 small. `jacobian(x)` is an array or a sparse
    matrix. Stops after `max_evaluations` residual evaluations, when an accepted step lowers the cost by less
    than `ftol` of it (and the model predicted it well), or when a step is shorter than `xtol` (xtol + |x|)."""
    x = np.clip(np.asarray(x0, dtype=float), lower, upper)
    r = residuals(x)
    cost = 0.5 * float(r @ r)

    def model_at(x: np.ndarray, r: np.ndarray) -> tuple:
        jac = jacobian(x)
        normal = jac.T @ jac
        return normal, upper_band(normal), np.asarray(jac.T @ r).ravel()

    normal, band, gradient = model_at(x, r)
    radius = max(float(np.linalg.norm(x)), 1.0)
    evaluations = 1
    while evaluations < max_evaluations:
        step = np.clip(x + boundary_step(band, gradient, radius), lower, upper) - x
        trial = residuals(x + step)
        evaluations += 1
        trial_cost = 0.5 * float(trial @ trial)
        predicted = -float(gradient @ step + 0.5 * step @ (normal @ step))
        actual = cost - trial_cost
        ratio = actual / predicted if predicted > 0.0 else 0.0
        length = float(np.linalg.norm(step))
        if ratio < SHRINK_BELOW:
            radius = SHRINK_BELOW * length
        elif ratio > GROW_ABOVE and length > 0.95 * radius:
            radius *= 2.0
        short = length < xtol * (xtol + float(np.linalg.norm(x)))
        if actual > 0.0:
            converged = short or (actual < ftol * cost and ratio > SHRINK_BELOW)
            x, r, cost = x + step, trial, trial_cost
            if converged:
                break
            normal, band, gradient = model_at(x, r)
        elif short:
            break
    return x

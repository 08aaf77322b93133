"""model/trust_region.py: Gauss-Newton steps in a trust region, in a box (the replans' refits)."""

import numpy as np
from scipy.sparse import csr_matrix

from hybridplan.model.trust_region import boundary_step, least_squares_in_box, upper_band

WIDE = (np.full(8, -1e6), np.full(8, 1e6))


def test_a_linear_problem_ends_at_the_least_squares_solution():
    rng = np.random.default_rng(3)
    a, b = rng.normal(size=(50, 8)), rng.normal(size=50)
    x = least_squares_in_box(lambda x: a @ x - b, lambda x: a, np.zeros(8), *WIDE, 100, 1e-12, 1e-12)
    expected, *_ = np.linalg.lstsq(a, b, rcond=None)
    assert np.allclose(x, expected, atol=1e-8)


def test_the_box_holds_and_a_separable_problem_ends_at_its_clipped_minimum():
    """r = x - t: the minimum over the box is t clipped to it, coordinate by coordinate."""
    target = np.array([3.0, -4.0, 0.5, 2.0])
    lower, upper = np.array([-1.0, -1.0, -1.0, -1.0]), np.array([1.0, 1.0, 1.0, 3.0])
    x = least_squares_in_box(lambda x: x - target, lambda x: np.eye(4), np.zeros(4), lower, upper, 100, 1e-12,
                             1e-12)
    assert np.allclose(x, np.clip(target, lower, upper), atol=1e-9)


def test_rosenbrock_reaches_its_minimum():
    """The banana valley (r = (10 (y - x^2), 1 - x), minimum (1, 1)): steps the trust region must shorten."""
    def residuals(v):
        return np.array([10.0 * (v[1] - v[0] ** 2), 1.0 - v[0]])

    def jacobian(v):
        return np.array([[-20.0 * v[0], 10.0], [-1.0, 0.0]])

    x = least_squares_in_box(residuals, jacobian, np.array([-1.2, 1.0]), np.full(2, -10.0), np.full(2, 10.0), 500,
                             1e-14, 1e-14)
    assert np.allclose(x, [1.0, 1.0], atol=1e-6)


def test_the_boundary_step_is_the_gauss_newton_step_or_the_damped_one_of_the_radius():
    """Inside the radius: -A^-1 g. Beyond it: |p| = radius and A p + g = -lam p with lam >= 0 (the trust
    region's optimality condition). A banded A (each residual moving three neighbouring genes) is stored as
    its band, and the step is the same from a sparse copy."""
    rng = np.random.default_rng(7)
    j = np.zeros((30, 12))
    for row in range(30):
        first = row % 10
        j[row, first:first + 3] = rng.normal(size=3)
    a, g = j.T @ j, rng.normal(size=12)
    band = upper_band(a)
    assert band.shape == (3, 12) and np.array_equal(upper_band(csr_matrix(a)), band)
    newton = -np.linalg.solve(a, g)
    assert np.allclose(boundary_step(band, g, 2.0 * np.linalg.norm(newton)), newton, rtol=1e-8)
    radius = 0.3 * np.linalg.norm(newton)
    p = boundary_step(band, g, radius)
    assert abs(np.linalg.norm(p) / radius - 1.0) < 2e-3
    lam = -(a @ p + g) / p
    assert np.allclose(lam, lam.mean(), rtol=1e-6) and lam.mean() > 0.0

"""Mode shapes against Table 1, their normalisation, and Table 5's support modulus."""

import numpy as np
import pytest

from fst_ros.model import analysis, modes


def test_free_free_roots_and_coefficients_match_table_1():
    roots = modes.free_free_roots(4)
    # Table 1: eps_m l_s for m = 3..5 (printed to 5 decimals, 10.99560 truncated from 10.995608),
    # and (2m - 3) pi / 2 for m = 6.
    np.testing.assert_allclose(roots[:3], [4.73004, 7.85320, 10.99560], atol=1e-5)
    assert roots[3] == pytest.approx(9 * np.pi / 2, abs=2e-6)
    coefficients = modes.free_free_coefficients(roots)
    np.testing.assert_allclose(coefficients[:3], [0.982502, 1.000777, 0.999966], atol=6e-7)
    assert coefficients[3] == pytest.approx(1.0, abs=2e-6)  # printed 1.000000, the asymptote; exact 1.0000014
    # They are roots of cosh(x) cos(x) = 1 to machine precision.
    np.testing.assert_allclose(np.cosh(roots) * np.cos(roots), 1.0, atol=1e-9)


def test_every_slab_mode_has_mean_square_one_and_they_are_orthogonal():
    length = 1.25
    nodes, weights = np.polynomial.legendre.leggauss(80)
    x = 0.5 * length * (nodes + 1)
    shapes = modes.slab_mode_shapes(x, length, modes.MAX_SLAB_MODES)
    gram = (shapes * (0.5 * weights)[:, None]).T @ shapes  # (1 / l_s) integral X_m X_n dx
    np.testing.assert_allclose(gram, np.eye(modes.MAX_SLAB_MODES), atol=1e-9)


def test_free_free_modes_satisfy_free_end_conditions():
    # X'' and X''' vanish at both ends for the flexible modes (free-free beam).
    length, h = 1.25, 1e-3
    x = np.array([0.0, 2 * h, 4 * h, length - 4 * h, length - 2 * h, length])
    shapes = modes.slab_mode_shapes(x, length, 5)[:, 2:]
    curvature_start = (shapes[0] - 2 * shapes[1] + shapes[2]) / (2 * h) ** 2
    curvature_end = (shapes[3] - 2 * shapes[4] + shapes[5]) / (2 * h) ** 2
    eps = modes.free_free_roots(3) / length
    # Curvature scale is eps^2 * X (~ eps^2 * 2): demand it be tiny relative to that.
    assert np.all(np.abs(curvature_start) < 0.02 * eps**2)
    assert np.all(np.abs(curvature_end) < 0.02 * eps**2)


def test_rail_modes_vanish_at_the_supports():
    phi = modes.rail_mode_shapes(np.array([0.0, 104.0]), 104.0, 70)
    assert np.abs(phi).max() < 1e-12


@pytest.mark.parametrize(
    "kp, kb, printed",
    [(25e6, 5.8e6, 7.28), (100e6, 5.8e6, 8.45), (200e6, 5.8e6, 8.68), (25e6, 4.4e6, 5.78), (25e6, 2.9e6, 4.01)],
)
def test_table_5_support_modulus(kp, kb, printed):
    u = analysis.support_modulus(kp, 0.65, kb, 0.65) / 1e6
    # Series springs give 7.24, 8.43, 8.67, 5.76, 4.00 MN/m^2: within 0.6 % of the printed
    # values (the paper prints 8.45 where the series formula gives 8.43).
    assert u == pytest.approx(printed, rel=6e-3)
    expected = 1 / (1 / (kp / 0.65) + 1 / (kb / 0.65)) / 1e6
    assert u == pytest.approx(expected, rel=1e-12)

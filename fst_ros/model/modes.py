"""Mode shapes of the rail and of the floating slabs.

Rail (eq. 2): a simply supported Euler beam of length ``l`` with
``phi_k(x) = sin(k pi x / l)``, modal mass ``m_r l / 2`` and circular
frequency ``omega_k^2 = (E_r I_r / m_r) (k pi / l)^4`` (eq. 3).

Endless track (docs/ENDLESS.md): the modelled rail (section and lead zones) is closed on
itself, a ring of length ``L``, with the periodic basis ``phi_0 = 1 / sqrt(2)``,
``phi_(2n-1) = cos(2 n pi x / L)``, ``phi_(2n) = sin(2 n pi x / L)`` (n = 1 .. N).  Every
mode has mean square 1/2 over L, as the sine modes have over l, so the modal mass is
``m_r L / 2`` for every mode, and ``omega^2 = (E_r I_r / m_r) (2 n pi / L)^4`` (0 for phi_0,
which the clips carry).  Its point flexibility ``sum_k phi_k(x)^2 / k_k`` does not depend on
x (``cos^2 + sin^2 = 1``), whereas the truncated sine series' does, by a ripple of period
``l / n_modes`` that grows towards the pinned ends.

Slab (eq. 5, Table 1): a free-free Euler beam of length ``l_s`` with the
rigid modes ``X_1 = 1`` (bounce) and ``X_2 = sqrt(3) (1 - 2 x / l_s)``
(pitch) and the flexible modes
``X_m = cosh(eps_m x) + cos(eps_m x) - C_m (sinh(eps_m x) + sin(eps_m x))``
for ``m >= 3``, where ``eps_m l_s`` is the ``(m-2)``-th positive root of
``cosh(x) cos(x) = 1`` and ``C_m = (cosh - cos) / (sinh - sin)`` at that
root.  Every mode has mean square 1 over the slab, so every modal mass is
the slab mass ``M_s`` (eq. 6).

Positions ``x`` are in metres; mode shapes are dimensionless.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import brentq

#: Largest number of slab modes: beyond it cosh/sinh cancellation costs digits.
MAX_SLAB_MODES = 10


def rail_wavenumbers(length: float, n_modes: int, periodic: bool = False) -> np.ndarray:
    """Return each rail mode's wavenumber (rad/m): ``k pi / l``, or (periodic) ``2 n pi / L`` with n = 0, 1, 1, 2, 2, ..."""
    if periodic:
        if n_modes % 2 != 1:
            raise ValueError(f"a periodic rail basis has an odd number of modes (1 + 2 N), got {n_modes}")
        return (np.arange(n_modes) + 1) // 2 * (2.0 * np.pi / length)
    return np.arange(1, n_modes + 1) * (np.pi / length)


def rail_mode_shapes(x: np.ndarray, length: float, n_modes: int, periodic: bool = False) -> np.ndarray:
    """Return ``phi_k(x)`` (eq. 2; periodic: the ring's basis above) as an array of shape ``x.shape + (n_modes,)``."""
    phase = np.multiply.outer(np.asarray(x, dtype=float), rail_wavenumbers(length, n_modes, periodic))
    if not periodic:
        return np.sin(phase)
    shapes = np.where(np.arange(n_modes) % 2 == 1, np.cos(phase), np.sin(phase))
    shapes[..., 0] = np.sqrt(0.5)
    return shapes


def rail_mode_slopes(x: np.ndarray, length: float, n_modes: int, periodic: bool = False) -> np.ndarray:
    """Return ``d phi_k / dx`` (1/m), shape ``x.shape + (n_modes,)``."""
    wavenumber = rail_wavenumbers(length, n_modes, periodic)
    phase = np.multiply.outer(np.asarray(x, dtype=float), wavenumber)
    if not periodic:
        return np.cos(phase) * wavenumber
    return np.where(np.arange(n_modes) % 2 == 1, -np.sin(phase), np.cos(phase)) * wavenumber


def rail_mirror_signs(n_modes: int, periodic: bool = False) -> np.ndarray:
    """Return ``phi_k(l - x) / phi_k(x)``: +1 for odd, -1 for even sine modes; periodic: +1 for phi_0 and cos, -1 for sin."""
    if not periodic:
        return np.where(np.arange(n_modes) % 2 == 0, 1.0, -1.0)
    signs = np.where(np.arange(n_modes) % 2 == 1, 1.0, -1.0)
    signs[0] = 1.0
    return signs


def rail_shift_signs(n_modes: int, periodic: bool = False) -> np.ndarray:
    """Return ``phi_k(x + l/2) / phi_k(x)`` where it is the same for every x, else 0.

    Sine modes: ``sin(k pi (x + l/2) / l) = (-1)^(k/2) sin(k pi x / l)`` for even k; for odd k the shift turns
    the sine into a cosine (0).  Periodic: every mode of wavenumber ``2 n pi / L`` takes ``(-1)^n`` (phi_0: +1).
    """
    if periodic:
        n = (np.arange(n_modes) + 1) // 2
        return np.where(n % 2 == 0, 1.0, -1.0)
    k = np.arange(1, n_modes + 1)
    return np.where(k % 2 == 1, 0.0, np.where(k % 4 == 0, 1.0, -1.0))


def rail_omega_squared(
    youngs_modulus: float, second_moment: float, mass_per_length: float, length: float, n_modes: int,
    periodic: bool = False,
) -> np.ndarray:
    """Return the squared circular frequencies (rad^2/s^2) of the rail modes (eq. 3)."""
    return youngs_modulus * second_moment / mass_per_length * rail_wavenumbers(length, n_modes, periodic) ** 4


def free_free_roots(n_roots: int) -> np.ndarray:
    """Return the first ``n_roots`` positive roots of ``cosh(x) cos(x) = 1`` (Table 1, eps_m l_s)."""
    def g(x: float) -> float:
        return np.cos(x) - 1.0 / np.cosh(x)

    # g changes sign between j pi and (j + 1) pi (cos does, 1/cosh is tiny), one root each.
    roots = [brentq(g, j * np.pi, (j + 1) * np.pi, xtol=1e-15) for j in range(1, n_roots + 1)]
    return np.array(roots)


def free_free_coefficients(roots: np.ndarray) -> np.ndarray:
    """Return ``C_m = (cosh r - cos r) / (sinh r - sin r)`` for each root ``r`` (Table 1)."""
    roots = np.asarray(roots, dtype=float)
    return (np.cosh(roots) - np.cos(roots)) / (np.sinh(roots) - np.sin(roots))


def slab_mode_shapes(x_local: np.ndarray, slab_length: float, n_modes: int) -> np.ndarray:
    """Return ``X_m(x)`` (eq. 5) at slab-local positions, shape ``x_local.shape + (n_modes,)``.

    ``x_local`` runs from 0 at one end of the slab to ``slab_length`` at the other.
    """
    if not 1 <= n_modes <= MAX_SLAB_MODES:
        raise ValueError(f"slab modes must be in [1, {MAX_SLAB_MODES}], got {n_modes}")
    x = np.asarray(x_local, dtype=float)
    xi = x / slab_length
    shapes = np.empty(x.shape + (n_modes,))
    shapes[..., 0] = 1.0
    if n_modes >= 2:
        shapes[..., 1] = np.sqrt(3.0) * (1.0 - 2.0 * xi)
    if n_modes >= 3:
        roots = free_free_roots(n_modes - 2)
        coefficients = free_free_coefficients(roots)
        # 1 - C_m without cancellation (sinh - cosh = -exp(-r)); it is ~exp(-r) and multiplies exp(r) below.
        one_minus_c = (np.cos(roots) - np.sin(roots) - np.exp(-roots)) / (np.sinh(roots) - np.sin(roots))
        for m, (root, c, c_defect) in enumerate(zip(roots, coefficients, one_minus_c, strict=True), start=2):
            arg = root * xi
            # cosh - C sinh written without the cancellation of two large numbers.
            hyperbolic = 0.5 * (c_defect * np.exp(arg) + (1.0 + c) * np.exp(-arg))
            shapes[..., m] = hyperbolic + np.cos(arg) - c * np.sin(arg)
    return shapes


def slab_omega_squared(
    youngs_modulus: float, second_moment: float, mass: float, length: float, n_modes: int
) -> np.ndarray:
    """Return squared circular frequencies of the slab modes, ``E_s I_s l_s eps_m^4 / M_s`` (eq. 6).

    The two rigid modes have zero elastic stiffness (they ride on the bearings).
    """
    omega2 = np.zeros(n_modes)
    if n_modes >= 3:
        eps = free_free_roots(n_modes - 2) / length
        omega2[2:] = youngs_modulus * second_moment * length * eps**4 / mass
    return omega2

"""The force laws of the model, in one place.

Sign convention (the paper's): every displacement and velocity is positive
downward.  Each law is written with arithmetic only, so the same function
serves the compiled kernel (scalars) and post-processing (numpy arrays).

* Rail clip (rail seat force F_rs, eq. 4): spring-damper between the rail
  and the slab; > 0 compresses the clip (rail pushed onto the slab), < 0 is
  uplift.
* Slab bearing (supporting force F_sf, eq. 4): spring-damper between the
  slab and rigid subgrade; > 0 pushes on the subgrade.
* Wheel-rail contact (P_j, after eq. 8): one-sided linear spring Kc; no
  tension, so a wheel above the rail carries nothing.
* Primary suspension (eq. 7-8): spring-damper between the sprung mass and
  the wheel; > 0 compresses the suspension.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, inline="always")
def clip_force(stiffness, damping, rail_deflection, slab_deflection, rail_velocity, slab_velocity):
    """Rail seat force ``Cp (dZr - dZs) + Kp (Zr - Zs)`` (N), eq. 4."""
    return stiffness * (rail_deflection - slab_deflection) + damping * (rail_velocity - slab_velocity)


@njit(cache=True, inline="always")
def bearing_force(stiffness, damping, slab_deflection, slab_velocity):
    """Slab supporting force ``Cb dZs + Kb Zs`` (N) transmitted to the subgrade, eq. 4."""
    return stiffness * slab_deflection + damping * slab_velocity


@njit(cache=True, inline="always")
def contact_force(stiffness, wheel_deflection, rail_deflection):
    """Wheel-rail force ``Kc max(Zw - Zr, 0)`` (N), the contact law after eq. 8."""
    overlap = wheel_deflection - rail_deflection
    return stiffness * np.maximum(overlap, 0.0)


@njit(cache=True, inline="always")
def suspension_force(stiffness, damping, body_deflection, wheel_deflection, body_velocity, wheel_velocity):
    """Primary suspension force ``K1 (Zv - Zw) + C1 (dZv - dZw)`` (N), eq. 7-8."""
    return stiffness * (body_deflection - wheel_deflection) + damping * (body_velocity - wheel_velocity)

"""What the compiled kernel reads: the vehicle and boundary codes and :class:`KernelData` (SI units).

:mod:`fst_ros.model.system` fills it from a model; :mod:`fst_ros.model.kernel` (the right-hand side
and the RK4 loop) and :mod:`fst_ros.model.wheel_kernel` (the wheels and vehicles) read it.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

EIGHTH_CAR, SPRUNG_MASS, MOVING_FORCE, HALF_CAR = 0, 1, 2, 3
SIMPLY_SUPPORTED, ENDLESS = 0, 1
#: Vehicle coordinates of one half car: carbody bounce, pitch; two bogies, bounce, pitch; four wheels.
HALF_CAR_DOF = 10


class KernelData(NamedTuple):
    """Everything the kernel needs, as flat arrays and floats (SI units)."""

    rail_omega2: np.ndarray  # (nr,) rad^2/s^2, eq. 3
    rail_inv_modal_mass: float  # 2 / (m_r l), eq. 3
    length: float  # l, m
    slab_omega2: np.ndarray  # (mns,) eq. 6
    slab_inv_mass: float  # 1 / M_s, eq. 6
    n_slabs: int
    n_clips: int
    # The clips' rail mode tables, split by symmetry (see kernel.rhs); row c of either is rail mode
    # rail_mode_order[c].  Either every mode is a "pair" mode: phi at the first half of the clips, first the
    # n_pair_even modes with phi_k(l - x) = +phi_k(x), then those with -phi_k(x) (the quad table is (0, 0)); or,
    # on the ring when its clips come in fours, every mode is a "quad" mode, +-itself under the half shift
    # x -> x + L/2 too (modes.rail_shift_signs): phi at the first quarter of the clips, in four classes by
    # (mirror sign, shift sign) = (+, +), (+, -), (-, +), (-, -), rows quad_classes[i] to quad_classes[i + 1]
    # (the pair table then has no rows).  TrackModel.kernel_data says why the sine basis keeps pairs only.
    clip_phi_pair: np.ndarray  # (pair modes, ceil(nc / 2)), rows in rail_mode_order
    clip_phi_quad: np.ndarray  # (quad modes, nc / 4), rows in rail_mode_order after the pair modes
    rail_mode_order: np.ndarray  # (nr,) int64: row c of the tables is rail mode rail_mode_order[c]
    n_pair_even: int
    quad_classes: np.ndarray  # (5,) int64: where each quad class starts in clip_phi_quad's rows, and its end
    clip_phi: np.ndarray  # (nc, nr) phi_k at every clip in mode order (the mixed-damping correction's table)
    clip_shape: np.ndarray  # (clips per slab, mns) X_m at each clip of a slab (same on every slab)
    clip_stiffness: float  # Kp, N/m
    clip_damping: float  # Cp, N s/m
    bearing_shape: np.ndarray  # (bearings per slab, mns) X_m at each bearing of a slab
    bearing_stiffness: float  # Kb, N/m
    bearing_damping: float  # Cb, N s/m
    vehicle_kind: int
    wheel_offsets: np.ndarray  # (nw,) m
    speed: float  # m/s
    sprung_mass: float  # kg
    wheel_mass: float  # kg
    suspension_stiffness: float  # N/m
    suspension_damping: float  # N s/m
    contact_stiffness: float  # N/m
    axle_force: float  # N, moving force
    gravity: float  # m/s^2
    # Endless track (docs/ENDLESS.md): a wheel's position is s + wheel_table[0, j] and it loads the rail
    # only while wheel_table[1, j] is 1; fst_ros.model.traffic sets both at step boundaries.
    boundary: int  # SIMPLY_SUPPORTED or ENDLESS
    wheel_table: np.ndarray  # (2, nw): position at s = 0 (m), on the modelled rail (1.0) or not (0.0)
    section_start: float  # m, where the published section starts on the modelled rail
    section_length: float  # m
    # Contact law and excitation (docs/EXCITATION.md); appended, so the fields above keep their places.
    contact_law: int  # forces.LINEAR or forces.HERTZ
    hertz_coefficient: float  # G, m/N^(2/3)
    # One array for all excitation data: every array field the wheel loop reads costs reference
    # counting on each call, also where a smooth rail never uses it (measured: +1.3 us per RK4 step
    # per array on the paper track).  excitation[:n_grid] is r (m) on the uniform grid (> 0 rail top
    # lower, 0 outside); then per flat i, at n_grid + 4 i: wheel index, length L, depth D, first contact (m).
    excitation: np.ndarray
    excited: bool  # any irregularity (scale != 0) or any flat switched on; else excitation is never read
    irregularity_start: float  # m, x of excitation[0]
    irregularity_step: float  # m
    n_grid: int  # grid points (0: no irregularity)
    irregularity_scale: float  # factor on r (0 = off)
    n_flats: int  # flats switched on
    wheel_circumference: float  # 2 pi R, m
    # Half car (per rail side; docs/VEHICLES.md).  Every car of a train is the same.
    carbody_mass: float  # kg, W_car / 2
    carbody_pitch_inertia: float  # kg m^2, half the car's
    bogie_mass: float  # kg, M_b / 2
    bogie_pitch_inertia: float  # kg m^2, half a bogie's
    secondary_stiffness: float  # K2, N/m, per secondary suspension
    secondary_damping: float  # C2, N s/m
    bogie_arms: np.ndarray  # (2,) m, rear and front bogie centre ahead of the carbody centre
    axle_arms: np.ndarray  # (4,) m, each axle of a car ahead of its bogie's centre
    rail_periodic: bool  # the endless ring's periodic rail modes (modes.py), not eq. 2's sines
    contact_flexibility: float  # m/N, the rail's residual flexibility in series with the contact (0: off)
    # A live change of irregularity_scale fades in (docs/EXCITATION.md, "Live"): over fade_length metres of
    # the rear axle's travel from fade_start, the factor on r goes from fade_from to irregularity_scale
    # along a raised cosine (fade_length 0: no fade).
    fade_from: float
    fade_start: float  # m, rear axle position s (model coordinates)
    fade_length: float  # m
    # Degraded supports (track.faults, docs/FAULTS.md); appended like the fields above.  Only read with
    # ``faulted`` (some factor != 1), so a healthy track runs the clip and bearing passes as before.
    # fault_data[:n_clips]: each clip's stiffness factor f_k, the factor on its whole force (exact when its
    # damping factor f_c is the same); [n_clips + b ns + slab]: the stiffness Kb f_k (N/m) of bearing b of a
    # slab (ns slabs, nb bearings in all; slab-minor, as the bearing pass runs), [n_clips + nb + b ns + slab]
    # its damping Cb f_c (N s/m); then per clip with f_c != f_k, at n_clips + 2 nb + 2 r: the
    # clip's index and Cp (f_c - f_k) (N s/m), the damping the scaled force lacks (n_mixed_clips of them).
    faulted: bool
    fault_data: np.ndarray
    n_mixed_clips: int

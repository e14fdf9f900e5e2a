"""Compiled right-hand side of the coupled equations (eq. 9-12) and the RK4 loop.

State ``y = [u, du/dt]`` with displacements
``u = [q_1..q_nr (rail, eq. 2), A (slabs, eq. 5), vehicle]``; the slab modes are
stored mode-major, ``A[m * n_slabs + slab]``, so slab loops vectorise; vehicle
vehicle coordinates ``[Z_v1, Z_w1, Z_v2, Z_w2, ...]`` (eighth car, eq. 7-8),
``[Z_v1, Z_v2, ...]`` (sprung mass) or, per car of a half-car train,
``[Z_c, theta_c, Z_b1, theta_b1, Z_b2, theta_b2, Z_w1..Z_w4]`` (docs/VEHICLES.md);
a moving force has none.  Everything is positive downward; a pitch ``theta`` is
positive nose (front, +x) down, so a point ``xi`` ahead of a body's centre sits at
``Z + xi theta``.  ``s`` is the position (m) of the rear axle; axle ``j`` is at
``s + wheel_offsets[j]``; on an endless track (docs/ENDLESS.md) ``s`` is the distance run, wheel
``j`` is at ``s + wheel_table[0, j]`` and loads the rail while ``wheel_table[1, j]`` is 1.  The
force laws are those of :mod:`fst_ros.model.forces`.
"""

from __future__ import annotations

from numba import njit

from .clip_kernel import clip_damping_corrections, quad_coupling, table_times, table_transposed_times
from .forces import bearing_force
from .kernel_data import (  # noqa: F401 - re-exported: the kernel's data and codes are imported from here
    EIGHTH_CAR,
    ENDLESS,
    HALF_CAR,
    HALF_CAR_DOF,
    MOVING_FORCE,
    SIMPLY_SUPPORTED,
    SPRUNG_MASS,
    KernelData,
)
from .wheel_kernel import (  # noqa: F401 - re-exported beside rhs
    contact_offset,
    half_car_rhs,
    irregularity_factor,
    ring_mode_values,
    vehicle_rhs,
    wheel_mode_values,
    wheel_on_rail,
    wheel_rail_load,
)


@njit(cache=True, fastmath=True, inline="always")
def scratch_offsets(nr, ns, nsm, n_clips, nw):
    """Where :func:`rhs` keeps, in its scratch vector, the clip loads, the per-wheel block (7 rows of nw: x, rail
    deflection, velocity, slope, load, ground, on the rail) and every bearing's force; :func:`fold_extremes`
    reads them there.  The whole layout, in order: generalised forces on the rail and slab modes (n_track); the
    rail's combined vector and the clips' forces on the rail modes, in split order (nr each); the clip loads
    (n_clips); the mirror passes' halves (2 rows of ceil(n_clips / 2)); the slabs' combined vector
    (n_slabs x slab modes); two bearing positions' deflections and velocities on every slab (4 n_slabs); the
    wheel block; where ``wheel_phi`` was evaluated (nw); the bearing forces; the ring's quad passes' quarters
    (4 rows of floor(n_clips / 4), :func:`fst_ros.model.clip_kernel.quad_coupling`).  TrackModel.n_scratch is its length.
    From counts (nr rail modes, ns slabs of nsm modes, nw wheels), not from the kernel data: every array field
    read from it costs reference counting."""
    n_slab_dof = ns * nsm
    clips = nr + n_slab_dof + 2 * nr
    wheels = clips + n_clips + 2 * ((n_clips + 1) // 2) + n_slab_dof + 4 * ns
    bearings = wheels + 8 * nw
    return clips, wheels, bearings


@njit(cache=True, fastmath=True, inline="always")
def rhs(y, s, d, out, scratch, wheel_phi, wheel_dphi, in_contact):
    """Write dy/dt into ``out`` for state ``y`` with the rear axle at ``s`` (eq. 9-12).

    ``scratch`` (TrackModel.n_scratch, layout :func:`scratch_offsets`), ``wheel_phi`` and ``wheel_dphi``
    (nw, nr) are work arrays (the scratch's positions at which ``wheel_phi`` holds the mode values start at
    zeros, a position no wheel on the rail has); ``in_contact[j]`` is set to 1.0 where wheel j presses on
    the rail (or ground), else 0.0.  Inlined into its callers: the call itself (the data tuple passed by
    value) cost about 0.4 us of a 4.5 us right-hand side.
    """
    # Every array field is read into a local once: each read of an array from ``d`` costs a reference count
    # increment and decrement, which inside the loops below cost more than the arithmetic (measured: the
    # last two loops, 600 multiply-adds, took 4.4 us of a 10.7 us right-hand side on the paper track).
    rail_omega2 = d.rail_omega2
    slab_omega2 = d.slab_omega2
    clip_shape = d.clip_shape
    bearing_shape = d.bearing_shape
    wheel_offsets = d.wheel_offsets
    wheel_table = d.wheel_table
    order = d.rail_mode_order
    pair_table = d.clip_phi_pair  # (pair modes, rows): each pass below runs along the clips
    quad_table = d.clip_phi_quad  # (quad modes, quarter)
    quad_classes = d.quad_classes
    faulted = d.faulted
    scale = d.fault_data
    n = y.shape[0] // 2
    nr = rail_omega2.shape[0]
    nsm = slab_omega2.shape[0]
    ns = d.n_slabs
    n_clips = d.n_clips
    n_track = nr + ns * nsm
    q = y[:nr]
    dq = y[n : n + nr]
    slab = y[nr:n_track]  # A[m * ns + slab]: slab modes are stored mode-major
    dslab = y[n + nr : n + n_track]
    out[:n] = y[n:]
    rows = (n_clips + 1) // 2
    quarter = n_clips // 4
    nw = wheel_offsets.shape[0]
    clip0, wheel0, bearing0 = scratch_offsets(nr, ns, nsm, n_clips, nw)
    force_on = scratch[:n_track]  # generalised forces on rail modes, then slab modes
    combined = scratch[n_track : n_track + nr]
    rail_from_clips = scratch[n_track + nr : clip0]
    clip_load = scratch[clip0 : clip0 + n_clips]
    at = clip0 + n_clips
    even_part = scratch[at : at + rows]  # per first-half clip: the mirror-even modes' share, then F_i + F_i'
    odd_part = scratch[at + rows : at + 2 * rows]  # the mirror-odd modes' share, then F_i - F_i'
    at += 2 * rows
    slab_combined = scratch[at : at + ns * nsm]
    at += ns * nsm
    z_slab = scratch[at : at + ns]  # a bearing's deflection on every slab, then its force
    v_slab = scratch[at + ns : at + 2 * ns]
    z_other = scratch[at + 2 * ns : at + 3 * ns]  # the second bearing's, when both are done in one pass
    v_other = scratch[at + 3 * ns : at + 4 * ns]
    wheels = scratch[wheel0 : wheel0 + 7 * nw]
    wheel_x = scratch[wheel0 + 7 * nw : bearing0]  # where wheel_phi was evaluated
    bps = bearing_shape.shape[0] if ns > 0 else 0
    bearing_load = scratch[bearing0 : bearing0 + ns * bps]  # bearing i = slab * bps + b (read by fold_extremes)
    quad_part = scratch[bearing0 + ns * bps : bearing0 + ns * bps + 4 * quarter]  # the ring's (quad_coupling)
    force_on[:] = 0.0

    # Rail clips (eq. 4): F = Kp (Zr - Zs) + Cp (dZr - dZs), the law of forces.clip_force.
    # It is linear, so each side's share is formed from one combined modal vector
    # (Kp q + Cp dq for the rail, Kp A + Cp dA for the slabs); then -F phi goes onto
    # the rail modes (eq. 3) and +F X onto the slab modes (eq. 6).  Every slab carries
    # the same clips at the same local positions (clip i = slab * cps + c).
    kp, cp = d.clip_stiffness, d.clip_damping
    cps = clip_shape.shape[0] if ns > 0 else 0
    for c in range(nr):
        k = order[c]
        combined[c] = kp * q[k] + cp * dq[k]
        rail_from_clips[c] = 0.0
    for j in range(ns * nsm):
        slab_combined[j] = kp * slab[j] + cp * dslab[j]
    clip_load[:] = 0.0
    if cps == 2:  # two clips a slab (every preset): both in one pass, so the interleaved clip loads vectorise
        for m in range(nsm):
            s0, s1 = clip_shape[0, m], clip_shape[1, m]
            for sl in range(ns):
                share = slab_combined[m * ns + sl]
                clip_load[2 * sl] -= s0 * share
                clip_load[2 * sl + 1] -= s1 * share
    else:
        for c in range(cps):
            for m in range(nsm):
                shape = clip_shape[c, m]
                for sl in range(ns):
                    clip_load[sl * cps + c] -= shape * slab_combined[m * ns + sl]
    # The clips lie symmetrically about l/2, where phi_k(l - x) = sign_k phi_k(x) (sign +1 for odd and -1 for
    # even sine mode numbers; the ring: +1 for phi_0 and the cosines, -1 for the sines; modes.rail_mirror_signs).
    # With the modes split by that sign (rows [0, ne) mirror-even, [ne, nr) mirror-odd), clip i and its
    # mirror i' share one row of phi: with a = row_even . combined_even and b = row_odd . combined_odd, the
    # rail's share at i is a + b and at i' is a - b; back onto the modes, -(F_i + F_i') row_even and
    # -(F_i - F_i') row_odd.  Each entry of the half table is one multiply-add each way: half the work of
    # pairing the rows alone (the first two butterflies of the sine transform the table is).  A degraded clip's
    # force is the healthy one times its stiffness factor (fault_data[:n_clips]), applied before the way back.
    # On the ring every mode is also +-itself under the half shift, and quad_coupling uses it as well.
    if pair_table.shape[0] < nr:  # the ring's quad modes (TrackModel.kernel_data)
        quad_coupling(quad_table, quad_classes, combined, clip_load, quad_part, rail_from_clips, faulted, scale)
    else:
        ne = d.n_pair_even
        n_pairs = n_clips // 2
        table_times(pair_table, 0, ne, combined, even_part)
        table_times(pair_table, ne, nr, combined, odd_part)
        for i in range(rows):
            a, b = even_part[i], odd_part[i]
            if i < n_pairs:
                mirror = n_clips - 1 - i
                near = clip_load[i] + a + b
                far = clip_load[mirror] + a - b
                if faulted:
                    near *= scale[i]
                    far *= scale[mirror]
                clip_load[i] = near
                clip_load[mirror] = far
                even_part[i] = near + far
                odd_part[i] = near - far
            else:  # the middle clip (odd count) is its own mirror
                near = clip_load[i] + a + b
                if faulted:
                    near *= scale[i]
                clip_load[i] = near
                even_part[i] = near
                odd_part[i] = near
        table_transposed_times(pair_table, 0, ne, even_part, rail_from_clips)
        table_transposed_times(pair_table, ne, nr, odd_part, rail_from_clips)
    if faulted and d.n_mixed_clips > 0:
        clip_damping_corrections(d, dq, dslab, clip_load, rail_from_clips)
    for c in range(nr):
        force_on[order[c]] = rail_from_clips[c]
    if cps == 2:  # as above; each slab mode takes its first clip's force, then its second's
        for m in range(nsm):
            s0, s1 = clip_shape[0, m], clip_shape[1, m]
            for sl in range(ns):
                j = nr + m * ns + sl
                force_on[j] = (force_on[j] + s0 * clip_load[2 * sl]) + s1 * clip_load[2 * sl + 1]
    else:
        for c in range(cps):
            for m in range(nsm):
                shape = clip_shape[c, m]
                for sl in range(ns):
                    force_on[nr + m * ns + sl] += shape * clip_load[sl * cps + c]

    # Slab bearings: F_sf from slab to subgrade (eq. 4), -F X on the slab (eq. 6).
    if bps == 2:  # two bearings a slab (every preset): both in one pass along the slabs, the same sums as below
        for sl in range(ns):
            z_slab[sl] = 0.0
            v_slab[sl] = 0.0
            z_other[sl] = 0.0
            v_other[sl] = 0.0
        for m in range(nsm):
            s0, s1 = bearing_shape[0, m], bearing_shape[1, m]
            for sl in range(ns):
                a, da = slab[m * ns + sl], dslab[m * ns + sl]
                z_slab[sl] += s0 * a
                v_slab[sl] += s0 * da
                z_other[sl] += s1 * a
                v_other[sl] += s1 * da
        if faulted:  # degraded bearings: each its own Kb, Cb (stored bearing-major, see KernelData)
            ib = n_clips
            ic = ib + 2 * ns
            for sl in range(ns):
                first = bearing_force(scale[ib + sl], scale[ic + sl], z_slab[sl], v_slab[sl])
                second = bearing_force(scale[ib + ns + sl], scale[ic + ns + sl], z_other[sl], v_other[sl])
                z_slab[sl], z_other[sl] = first, second
                bearing_load[2 * sl] = first
                bearing_load[2 * sl + 1] = second
        else:
            kb, cb = d.bearing_stiffness, d.bearing_damping
            for sl in range(ns):
                first = bearing_force(kb, cb, z_slab[sl], v_slab[sl])
                second = bearing_force(kb, cb, z_other[sl], v_other[sl])
                z_slab[sl], z_other[sl] = first, second
                bearing_load[2 * sl] = first
                bearing_load[2 * sl + 1] = second
        for m in range(nsm):
            s0, s1 = bearing_shape[0, m], bearing_shape[1, m]
            for sl in range(ns):
                j = nr + m * ns + sl
                force_on[j] = (force_on[j] - s0 * z_slab[sl]) - s1 * z_other[sl]
    else:
        for b in range(bps):
            z_slab[:] = 0.0
            v_slab[:] = 0.0
            for m in range(nsm):
                shape = bearing_shape[b, m]
                for sl in range(ns):
                    z_slab[sl] += shape * slab[m * ns + sl]
                    v_slab[sl] += shape * dslab[m * ns + sl]
            if faulted:  # degraded bearings: each its own Kb, Cb (stored bearing-major, see KernelData)
                ib = n_clips + b * ns
                ic = ib + ns * bps
                for sl in range(ns):
                    z_slab[sl] = bearing_force(scale[ib + sl], scale[ic + sl], z_slab[sl], v_slab[sl])
                    bearing_load[sl * bps + b] = z_slab[sl]
            else:
                kb, cb = d.bearing_stiffness, d.bearing_damping
                for sl in range(ns):
                    z_slab[sl] = bearing_force(kb, cb, z_slab[sl], v_slab[sl])
                    bearing_load[sl * bps + b] = z_slab[sl]
            for m in range(nsm):
                shape = bearing_shape[b, m]
                for sl in range(ns):
                    force_on[nr + m * ns + sl] -= shape * z_slab[sl]

    # Wheels, track side: the rail under each wheel (eq. 2).  Off the rail a wheel rests on rigid ground.
    at_x = wheels[0:nw]
    z_rail = wheels[nw : 2 * nw]
    v_rail = wheels[2 * nw : 3 * nw]
    slope = wheels[3 * nw : 4 * nw]
    load = wheels[4 * nw : 5 * nw]
    ground = wheels[5 * nw : 6 * nw]
    on = wheels[6 * nw : 7 * nw]  # 1.0 where the wheel loads the modelled rail
    endless = d.boundary == ENDLESS
    periodic = d.rail_periodic
    length = d.length
    slopes = d.vehicle_kind == SPRUNG_MASS  # only the sprung mass's damper reads the rail slope
    for j in range(nw):
        # Whether wheel j loads the modelled rail (wheel_kernel.wheel_on_rail, with the tables in locals).
        if endless:
            x = s + wheel_table[0, j]
            on_rail = wheel_table[1, j] > 0.5
        else:
            x = s + wheel_offsets[j]
            on_rail = 0.0 < x < length
        at_x[j] = x
        on[j] = 1.0 if on_rail else 0.0
        z_rail[j] = 0.0
        v_rail[j] = 0.0
        slope[j] = 0.0
        ground[j] = 1.0 if endless and not on_rail else 0.0
        if on_rail:
            phi = wheel_phi[j]
            dphi = wheel_dphi[j]
            if x != wheel_x[j]:  # RK4 stages 2-3 (and 4 with the next step's 1) share positions
                if periodic:
                    ring_mode_values(x, length, phi, dphi, slopes)
                else:
                    wheel_mode_values(x, length, phi, dphi, slopes)
                wheel_x[j] = x
            z, v = 0.0, 0.0
            for k in range(nr):
                z += phi[k] * q[k]
                v += phi[k] * dq[k]
            z_rail[j], v_rail[j] = z, v
            if slopes:
                sl = 0.0
                for k in range(nr):
                    sl += dphi[k] * q[k]
                slope[j] = sl

    # Vehicle side: wheel-rail loads P_j and the vehicle's accelerations (eq. 7-8).
    factor = irregularity_factor(d, s) if d.excited else 0.0
    vehicle_rhs(y, n, n_track, d, at_x, z_rail, v_rail, slope, ground, load, in_contact, out, factor)

    # +P_j phi(x_pj) on the rail modes (eq. 3).
    for j in range(nw):
        if on[j] > 0.5:
            phi = wheel_phi[j]
            p = load[j]
            for k in range(nr):
                force_on[k] += p * phi[k]

    inv_rail = d.rail_inv_modal_mass
    for k in range(nr):
        out[n + k] = -rail_omega2[k] * q[k] + inv_rail * force_on[k]
    inv_slab = d.slab_inv_mass
    for m in range(nsm):
        omega2 = slab_omega2[m]
        for sl in range(ns):
            j = m * ns + sl
            out[n + nr + j] = -omega2 * slab[j] + inv_slab * force_on[nr + j]


@njit(cache=True, fastmath=True, inline="always")
def _fold(peaks, i, value, t):
    """Fold ``value`` at time ``t`` into column ``i`` of ``peaks``: row 0 the maximum, 1 the minimum, 2 the time of the maximum."""
    if value > peaks[0, i]:
        peaks[0, i] = value
        peaks[2, i] = t
    if value < peaks[1, i]:
        peaks[1, i] = value


@njit(cache=True, fastmath=True)
def fold_extremes(peaks, scratch, rates, y, rail_probes, rate_index, d, t):
    """Fold the values at a step start into ``peaks`` (3, m) (layout: :class:`fst_ros.model.peaks.Extremes`).

    Reads what :func:`rhs` just left for this state: the clip loads, every bearing's force and, per
    wheel, its position, contact load and ground flag in ``scratch``, and dy/dt in ``rates``.  Columns:
    the clips, the bearings; per wheel the contact load while it loads the modelled rail, the same while
    it is in the middle half of the section, and while it is on the section; ``rail_probes`` rows
    (phi_k at a point: the rail deflection there); ``rates[rate_index]`` (accelerations).
    """
    nr = d.rail_omega2.shape[0]
    ns = d.n_slabs
    nc = d.n_clips
    nb = ns * d.bearing_shape.shape[0] if ns > 0 else 0
    nw = d.wheel_offsets.shape[0]
    clip0, wheels, bearing0 = scratch_offsets(nr, ns, d.slab_omega2.shape[0], nc, nw)
    for i in range(nc):
        _fold(peaks, i, scratch[clip0 + i], t)
    for i in range(nb):
        _fold(peaks, nc + i, scratch[bearing0 + i], t)
    col = nc + nb
    lo = d.section_start
    hi = d.section_start + d.section_length
    middle_from = lo + 0.25 * d.section_length
    middle_to = lo + 0.75 * d.section_length
    for j in range(nw):
        if scratch[wheels + 5 * nw + j] > 0.5:  # on the endless track's virtual ground: not on the modelled rail
            continue
        x = scratch[wheels + j]
        load = scratch[wheels + 4 * nw + j]
        _fold(peaks, col + j, load, t)
        if middle_from < x < middle_to:
            _fold(peaks, col + nw + j, load, t)
        if lo < x < hi:
            _fold(peaks, col + 2 * nw + j, load, t)
    col += 3 * nw
    for p in range(rail_probes.shape[0]):
        z = 0.0
        for k in range(nr):
            z += rail_probes[p, k] * y[k]
        _fold(peaks, col + p, z, t)
    col += rail_probes.shape[0]
    for r in range(rate_index.shape[0]):
        _fold(peaks, col + r, rates[rate_index[r]], t)


@njit(cache=True, fastmath=True, nogil=True)
def rk4_advance(y, s, dt, n_steps, d, work, gen, wheel_phi, wheel_dphi, contact, counters, peaks, rail_probes, rate_index, t_start):
    """Advance ``y`` in place by ``n_steps`` classical RK4 steps of ``dt``; return the new ``s``.

    ``work`` is (5, len(y)) scratch.  ``contact`` (3, nw): row 0 the contact
    flags at the previous step start, rows 1-2 scratch.  ``counters`` (nw, 2)
    accumulates, per wheel, [separations, separations in the middle half of the
    rail].  On a smooth track a wheel stays on the rail away from the ends;
    repeated separations there are the signature of RK4 contact chatter.
    ``peaks`` (3, m) accumulates the extremes at every step start (:func:`fold_extremes`;
    m = 0: none), the step starting at ``t_start + i dt``.

    Runs without the GIL, so a thread stepping the model leaves the others free.
    """
    tmp = work[4]
    ny = y.shape[0]
    nw = contact.shape[1]
    previous, current, scratch = contact[0], contact[1], contact[2]
    endless = d.boundary == ENDLESS
    wheel_table, wheel_offsets = d.wheel_table, d.wheel_offsets
    middle_from = d.section_start + 0.25 * d.section_length
    middle_to = d.section_start + 0.75 * d.section_length
    speed = d.speed
    sixth = dt / 6.0
    track = peaks.shape[1] > 0
    for step in range(n_steps):
        # The four stages through one call site of the (inlined) right-hand side, k_i = work[i]:
        # k1 = f(y, s), k2 = f(y + dt/2 k1, s + v dt/2), k3 = f(y + dt/2 k2, s + v dt/2), k4 = f(y + dt k3, s + v dt).
        for stage in range(4):
            h = 0.0 if stage == 0 else (dt if stage == 3 else 0.5 * dt)
            rhs(y if stage == 0 else tmp, s + speed * h, d, work[stage], gen, wheel_phi, wheel_dphi,
                current if stage == 0 else scratch)
            if stage == 0:
                if track:  # true extremes: every step start, from what rhs has just computed (docs/MONITORING.md)
                    fold_extremes(peaks, gen, work[0], y, rail_probes, rate_index, d, t_start + step * dt)
                for j in range(nw):
                    if previous[j] > 0.5 and current[j] < 0.5:
                        counters[j, 0] += 1.0
                        x = s + (wheel_table[0, j] if endless else wheel_offsets[j])
                        if middle_from < x < middle_to:
                            counters[j, 1] += 1.0
                    previous[j] = current[j]
            if stage < 3:
                h = dt if stage == 2 else 0.5 * dt
                k = work[stage]
                for i in range(ny):
                    tmp[i] = y[i] + h * k[i]
        k1, k2, k3, k4 = work[0], work[1], work[2], work[3]
        for i in range(ny):
            y[i] += sixth * (k1[i] + 2.0 * (k2[i] + k3[i]) + k4[i])
        s += speed * dt
    return s

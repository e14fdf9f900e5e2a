"""Compiled rail/clip coupling of :func:`fst_ros.model.kernel.rhs` (eq. 3-4, 9-10): the passes over the clip tables
(the mirror-split half table, the ring's quarter table) and the damping correction of clips whose damping factor
differs from their stiffness factor.  The table layouts are KernelData's; the clip force law is eq. 4
(:func:`fst_ros.model.forces.clip_force`).
"""

from __future__ import annotations

from numba import njit


@njit(cache=True, fastmath=True)
def table_times(table, first, last, vector, out):
    """out[i] = sum over c in [first, last) of table[c, i] vector[c]: columns two at a time, each an axpy along i."""
    rows = table.shape[1]
    out[:] = 0.0
    c = first
    while c + 1 < last:
        col_a, col_b = table[c], table[c + 1]
        w_a, w_b = vector[c], vector[c + 1]
        for i in range(rows):
            out[i] += col_a[i] * w_a + col_b[i] * w_b
        c += 2
    if c < last:
        col_a, w_a = table[c], vector[c]
        for i in range(rows):
            out[i] += col_a[i] * w_a


@njit(cache=True, fastmath=True)
def table_transposed_times(table, first, last, vector, out):
    """out[c] -= sum over i of table[c, i] vector[i] for c in [first, last): two dot products along i at a time."""
    rows = table.shape[1]
    c = first
    while c + 1 < last:
        col_a, col_b = table[c], table[c + 1]
        acc_a = 0.0
        acc_b = 0.0
        for i in range(rows):
            acc_a += col_a[i] * vector[i]
            acc_b += col_b[i] * vector[i]
        out[c] -= acc_a
        out[c + 1] -= acc_b
        c += 2
    if c < last:
        col_a = table[c]
        acc_a = 0.0
        for i in range(rows):
            acc_a += col_a[i] * vector[i]
        out[c] -= acc_a


@njit(cache=True, fastmath=True)
def quad_coupling(table, classes, combined, clip_load, part, rail_from_clips, faulted, scale):
    """The rail/clip coupling of :func:`rhs` on the ring, where every rail mode is +-itself under both the mirror
    M: x -> L - x and the half shift S: x -> x + L/2 (modes.rail_mirror_signs, modes.rail_shift_signs), and the
    evenly spaced clips (a multiple of 4) map onto clips: i, M i = n - 1 - i, S i = n/2 + i and MS i = n/2 - 1 - i
    share one row of phi, with the signs (1, m, t, m t) of a mode of mirror sign m and shift sign t.  Per class
    (rows ``classes[c]`` to ``classes[c + 1]`` of ``table``, phi at the first quarter of the clips, in the order
    (m, t) = (+, +), (+, -), (-, +), (-, -)) one pass gives that class's share a_mt at the first-quarter clips, the
    four clips' rail deflections are the signed sums of the four shares, and back onto the modes each class
    takes G_mt = F_i + m F_Mi + t F_Si + m t F_MSi.  Each table entry is one multiply-add each way: a quarter of
    the work of the whole table (the first butterflies of the Fourier transform the ring's table is).  On
    entry ``clip_load`` holds the slab side's share of each clip's force; on return the whole force (times the
    clip's stiffness factor when ``faulted``), and ``rail_from_clips`` (zero on entry) has -G phi added."""
    n_clips = clip_load.shape[0]
    quarter = n_clips // 4
    half = n_clips // 2
    for c in range(4):
        table_times(table, classes[c], classes[c + 1], combined, part[c * quarter : (c + 1) * quarter])
    for i in range(quarter):
        j = half - 1 - i  # MS i
        mi = n_clips - 1 - i  # M i
        si = half + i  # S i
        pp, pm = part[i], part[quarter + i]
        mp, mm = part[2 * quarter + i], part[3 * quarter + i]
        f_i = clip_load[i] + ((pp + pm) + (mp + mm))
        f_mi = clip_load[mi] + ((pp + pm) - (mp + mm))
        f_si = clip_load[si] + ((pp - pm) + (mp - mm))
        f_j = clip_load[j] + ((pp - pm) - (mp - mm))
        if faulted:
            f_i *= scale[i]
            f_mi *= scale[mi]
            f_si *= scale[si]
            f_j *= scale[j]
        clip_load[i] = f_i
        clip_load[mi] = f_mi
        clip_load[si] = f_si
        clip_load[j] = f_j
        part[i] = (f_i + f_mi) + (f_si + f_j)
        part[quarter + i] = (f_i + f_mi) - (f_si + f_j)
        part[2 * quarter + i] = (f_i - f_mi) + (f_si - f_j)
        part[3 * quarter + i] = (f_i - f_mi) - (f_si - f_j)
    for c in range(4):
        table_transposed_times(table, classes[c], classes[c + 1], part[c * quarter : (c + 1) * quarter],
                                rail_from_clips)


@njit(cache=True, fastmath=True)
def clip_damping_corrections(d, dq, dslab, clip_load, rail_from_clips):
    """Add, for each clip whose damping factor f_c differs from its stiffness factor f_k, the damping its
    scaled force ``f_k (Kp (Zr - Zs) + Cp (dZr - dZs))`` lacks: ``Cp (f_c - f_k) (dZr - dZs)`` (eq. 4), to its
    load and, as in :func:`rhs`, -F phi to the rail modes (``rail_from_clips``, in the tables' order; the slab
    modes take it from ``clip_load``)."""
    table = d.clip_phi  # (n_clips, nr), mode order
    order = d.rail_mode_order
    clip_shape = d.clip_shape
    e = d.fault_data
    nr = table.shape[1]
    ns = d.n_slabs
    n_clips = d.n_clips
    cps = clip_shape.shape[0]
    nsm = clip_shape.shape[1]
    base = n_clips + 2 * ns * d.bearing_shape.shape[0]
    for r in range(d.n_mixed_clips):
        i = int(e[base + 2 * r])
        row = table[i]
        rate = 0.0
        for k in range(nr):
            rate += row[k] * dq[k]
        sl, ci = i // cps, i % cps
        for m in range(nsm):
            rate -= clip_shape[ci, m] * dslab[m * ns + sl]
        extra = e[base + 2 * r + 1] * rate
        clip_load[i] += extra
        for c in range(nr):
            rail_from_clips[c] -= row[order[c]] * extra

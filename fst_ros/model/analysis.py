"""Linear analyses of the model: static states (eq. 13-14) and the RK4 stability limit."""

from __future__ import annotations

import numpy as np
import scipy.linalg

from .kernel import EIGHTH_CAR, HALF_CAR, SPRUNG_MASS
from .system import TrackModel


def contact_preload(model: TrackModel, rear_position: float, stiffness: float) -> np.ndarray:
    """Generalised force of the contact springs' offsets r(x_j) + f_j (irregularity, wheel defect).

    The contact force k (Z_w - Z_r - r - f) of wheel j with e_j = d(Z_w - Z_r)/du adds
    ``k (r + f) e_j`` to the right-hand side of K u = f; zero without excitation.
    """
    force = np.zeros(model.n_dof)
    if model.vehicle_kind not in (EIGHTH_CAR, HALF_CAR):
        return force
    offsets = model.contact_offsets(rear_position)
    phi, _ = model.wheel_rail_shapes(rear_position)
    wheel_dof = model.wheel_dof()
    for j, offset in enumerate(offsets):
        if offset != 0.0:
            force[wheel_dof[j]] += stiffness * offset
            force[: model.n_rail_modes] -= stiffness * offset * phi[j]
    return force


def static_state(model: TrackModel, rear_position: float) -> np.ndarray:
    """State y = [u, 0] of static equilibrium under gravity with the vehicle at ``rear_position``.

    Every wheel is in contact (its static load presses it onto the rail); linear solve K u = f with
    the contact law's secant stiffness at the static load, so each wheel carries its static load P0
    at the law's compression (P0 / Kc, or G P0^(2/3) for Hertz) above the irregularity and defect under it.
    """
    kc = model.contact_stiffness_at(tangent=False)
    _, _, stiffness, force = model.linear_system(rear_position, kc)
    y = np.zeros(2 * model.n_dof)
    y[: model.n_dof] = np.linalg.solve(stiffness, force + contact_preload(model, rear_position, kc))
    return y


def zero_state(model: TrackModel, rear_position: float) -> np.ndarray:
    """Undeformed track at rest, the vehicle at rest in static equilibrium on a rigid rail."""
    kc = model.contact_stiffness_at(tangent=False)
    _, _, stiffness, force = model.linear_system(rear_position, kc)
    force = force + contact_preload(model, rear_position, kc)
    y = np.zeros(2 * model.n_dof)
    veh = model.vehicle_slice
    if veh.stop > veh.start:
        y[veh] = np.linalg.solve(stiffness[veh, veh], force[veh])
    return y


def initial_state(model: TrackModel) -> np.ndarray:
    """The configured initial state (``solver.initial``) at the configured start position."""
    start = model.initial_position()
    if model.config.solver.initial == "static":
        y = static_state(model, start)
        if model.endless:
            _add_quasi_steady_velocity(model, y, start)
        return y
    return zero_state(model, start)


def _add_quasi_steady_velocity(model: TrackModel, y: np.ndarray, positions: np.ndarray) -> None:
    """Endless track: the train has been running, so its static field moves with it at the speed v.

    Track velocities v dU/dx_j summed over the wheels on the rail (U the static response to the load
    at x_j); each wheel moves with the rail under it: v times the x-derivative of the deflection under it,
    and of the irregularity and flat under it (docs/ENDLESS.md, "Irregularity and wheel flats").
    """
    n, nt, nr = model.n_dof, model.n_track_dof, model.n_rail_modes
    x = model.wheel_positions(positions)
    on = model.on_model(x)
    if not on.any():
        return
    speed = model.config.vehicle.speed
    _, k_track = model.track_matrices
    slopes = np.zeros((nt, int(on.sum())))
    slopes[:nr] = model.static_wheel_load * model.rail_slopes(x[on]).T
    y[n : n + nt] += speed * scipy.linalg.cho_solve(scipy.linalg.cho_factor(k_track), slopes).sum(axis=1)
    phi = model.rail_shapes(x[on])
    dphi = model.rail_slopes(x[on])
    rate = phi @ y[n : n + nr] + speed * dphi @ y[:nr]
    from .traffic import _contact_offset_along, shift_wheel  # the one place that knows a wheel's vehicle DOFs

    for wheel, v_k in zip(np.flatnonzero(on), rate, strict=True):
        _, slope = _contact_offset_along(model, x, int(wheel))  # and with the irregularity and flat along its path
        shift_wheel(model, y, int(wheel), 0.0, float(v_k + speed * slope))


def static_rail_deflection(model: TrackModel, rear_positions: np.ndarray, x: float) -> np.ndarray:
    """Static rail deflection (m) at ``x`` for each vehicle position (the (Z_r)_sta of eq. 13).

    In static equilibrium each axle carries exactly its static load, so the track
    alone is solved under those point loads: K_track u = sum_j P_0 phi(x_pj).
    """
    # K_track is symmetric, so phi(x) . u = phi(x) . K^-1 f = w . f with w = K^-1 [phi(x), 0]: one solve for
    # the influence vector w (Maxwell-Betti reciprocity), then per state P_0 sum_j w_rail . phi(x_pj), the
    # shapes evaluated only for axles on the rail (a solve per output state was 0.6 s of a line_fst run).
    _, k_track = model.track_matrices
    probe = np.zeros(model.n_track_dof)
    probe[: model.n_rail_modes] = model.rail_shapes(x)
    influence = scipy.linalg.cho_solve(scipy.linalg.cho_factor(k_track), probe)[: model.n_rail_modes]
    rear_positions = np.atleast_1d(np.asarray(rear_positions, dtype=float))
    if model.endless:  # positions per wheel (NaN off the modelled rail), one row per state
        rear_positions = np.atleast_2d(rear_positions)
    x_axles = model.wheel_positions(rear_positions)
    on_rail = model.on_model(x_axles)
    at_axles = np.zeros(x_axles.shape)
    at_axles[on_rail] = model.rail_shapes(x_axles[on_rail]) @ influence
    return model.static_wheel_load * at_axles.sum(axis=1)


def state_matrix(model: TrackModel, rear_position: float, contact_load: float | None = None) -> np.ndarray:
    """First-order matrix A of dy/dt = A y + b, linearised with every wheel in contact.

    The contact spring is the law's tangent stiffness at ``contact_load`` (N; default the static
    wheel load): Kc, or 1.5 P^(1/3) / G for Hertz.
    """
    kc = model.contact_stiffness_at(contact_load, tangent=True)
    mass, damping, stiffness, _ = model.linear_system(rear_position, kc)
    n = model.n_dof
    a = np.zeros((2 * n, 2 * n))
    a[:n, n:] = np.eye(n)
    a[n:, :n] = -stiffness / mass[:, None]
    a[n:, n:] = -damping / mass[:, None]
    return a


def rk4_ray_limit(eigenvalues: np.ndarray) -> np.ndarray:
    """Largest h with |R(h lambda)| <= 1 along each eigenvalue's ray (R the RK4 polynomial).

    |R(h lambda)|^2 - 1 is a polynomial in h with zero constant term; its
    smallest positive root is the limit.  Eigenvalues with a positive real part
    (a physically growing mode) or zero give +inf.
    """
    lam = np.asarray(eigenvalues, dtype=complex)
    taylor = np.array([1.0, 1.0, 1 / 2, 1 / 6, 1 / 24])
    limits = np.full(lam.shape, np.inf)
    for i, value in enumerate(lam):
        magnitude = abs(value)
        if magnitude == 0.0 or value.real > 1e-9 * magnitude:
            continue
        # Work in r = h |lambda| along the unit direction d: the limit is r* / |lambda|.
        direction = complex(min(value.real, 0.0), value.imag) / magnitude
        a = taylor * direction ** np.arange(5)
        coeffs = np.zeros(9)
        for j in range(5):
            for k in range(5):
                coeffs[j + k] += (a[j] * np.conj(a[k])).real
        roots = np.roots(coeffs[:0:-1])  # (|R|^2 - 1) / r, highest power first
        # Near the imaginary axis the low-order coefficients vanish and np.roots returns
        # spurious roots near 0; the RK4 boundary is at r >= 2.5 in the left half-plane.
        real = np.sort(roots[(np.abs(roots.imag) < 1e-6) & (roots.real > 1.0)].real)
        for r in real:
            if abs(np.polyval(taylor[::-1], (r * 1.0001) * direction)) > 1.0:
                limits[i] = r / magnitude
                break
    return limits


#: The RK4 stability boundary's distance from 0 over the closed left half-plane lies between 2.6156 (at about
#: 123 degrees) and 2.9601 (at 98 degrees): rk4_ray_limit of unit eigenvalues at every angle.  An eigenvalue
#: smaller than 2.6156 / 2.9601 = 0.8836 of the largest magnitude therefore allows a longer step than the largest
#: one does and cannot set the limit; the search below keeps every eigenvalue down to 0.85 of it.
CANDIDATE_SHARE = 0.85


def limiting_eigenvalues(a: np.ndarray) -> np.ndarray:
    """The eigenvalues of ``a`` that can set the RK4 limit: every one with |lambda| >= CANDIDATE_SHARE x max |lambda|
    (and some below).  ARPACK's implicitly restarted Arnoldi (``scipy.sparse.linalg.eigs``, largest magnitude,
    relative tolerance 1e-12) finds the k largest, k doubled from 16 until the smallest found lies below that
    share; LAPACK's dense ``eigvals`` of all of them for a small matrix or if ARPACK does not converge.  The start
    vector is pseudo-random with a fixed seed: runs repeat, and it has a component along every eigenvector (a
    vector of ones has none along the modes odd about the rail's midpoint, whose eigenvalues the search would then
    never find).  The few largest cost about a tenth of the dense solution (line_fst's 874 x 874 matrix: 0.28-0.35
    against 2.9 s, the limit the same to 1e-12)."""
    from scipy.sparse.linalg import ArpackNoConvergence, eigs  # on demand: only the analyses need it

    n = a.shape[0]
    start = np.random.default_rng(20261220).standard_normal(n)
    k = 16
    while 4 * k <= n:
        try:
            values = eigs(a, k=k, which="LM", v0=start, tol=1e-12, return_eigenvectors=False)
        except ArpackNoConvergence:
            break
        magnitude = np.abs(values)
        if magnitude.min() < CANDIDATE_SHARE * magnitude.max():
            return values
        k *= 2
    return np.linalg.eigvals(a)


def stability_limit(model: TrackModel, n_positions: int = 1, contact_load: float | None = None) -> float:
    """RK4 step limit (s) of the linearised system, the minimum over vehicle positions on its path.

    The largest eigenvalue (the wheel on the contact spring Kc against the rail's
    local modal mass) sets it; it varies by about 1 % with the axle positions.  With Hertz
    contact the spring is the tangent stiffness at ``contact_load`` (default the static load);
    it grows as P^(1/3), so a higher peak force lowers the limit (see simulate.run's re-check).

    The positions lie on the path while the train is on the rail (the section, endless): from its start, or
    from its front axle's arrival at x = 0 if it starts before that, to the front axle at the end.  A train
    starting far before the rail would otherwise be looked at with no wheel on the contact spring, whose
    limit is several times the true one.
    """
    start = model.config.vehicle.start_position
    span = max(model.passage_duration(), 0.0) * model.config.vehicle.speed  # the front axle to the rail's end
    arrival = max(start, -float(model.train_offsets.max()))
    span = max(start + span - arrival, 0.0)
    positions = arrival + span * (np.arange(n_positions) + 0.5) / n_positions
    if model.endless:  # one train on the section, along the same path (other wheel slots on their virtual ground)
        positions = [model.train_positions(model.section_offset + p) for p in positions]
    limit = np.inf
    for s in positions:
        eigenvalues = limiting_eigenvalues(state_matrix(model, s if model.endless else float(s), contact_load))
        limit = min(limit, float(rk4_ray_limit(eigenvalues).min()))
    return limit


def support_modulus(clip_stiffness: float, clip_spacing: float, bearing_stiffness: float, bearing_spacing: float) -> float:
    """Modulus u of the track support (N/m^2), Table 5: Kp/Hp and Kb/Hb in series."""
    return 1.0 / (clip_spacing / clip_stiffness + bearing_spacing / bearing_stiffness)


def natural_frequencies(model: TrackModel, rear_position: float | None = None, with_vehicle: bool = False) -> np.ndarray:
    """Undamped natural frequencies (Hz), ascending, of the track (or track + vehicle)."""
    if with_vehicle:
        mass, _, stiffness, _ = model.linear_system(
            model.initial_position() if rear_position is None else rear_position
        )
    else:
        _, stiffness = model.track_matrices
        mass = model.mass_diagonal[: model.n_track_dof]
    scale = 1.0 / np.sqrt(mass)
    omega2 = scipy.linalg.eigvalsh(0.5 * (stiffness + stiffness.T) * np.outer(scale, scale))
    return np.sqrt(np.clip(omega2, 0.0, None)) / (2 * np.pi)


__all__ = [
    "EIGHTH_CAR",
    "HALF_CAR",
    "SPRUNG_MASS",
    "initial_state",
    "natural_frequencies",
    "rk4_ray_limit",
    "stability_limit",
    "state_matrix",
    "support_modulus",
    "static_rail_deflection",
    "static_state",
    "zero_state",
]

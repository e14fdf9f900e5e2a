"""The compiled right-hand side (kernel.rhs: the mirror-split clip table, the ring's quarter table
(quad_coupling), the two-clip and two-bearing slab passes, stride-4 mode recurrences, the inlined stages)
against eq. 9-12 assembled independently as dense matrices (matrices.py's track and suspension matrices, with
the degraded supports' own coefficients) with the contact law written out here, to 1e-10: paper, endless,
half-car, Hertz, rough-rail, flat and faulted cases, wheels in contact and, on the endless track, slots on the
virtual ground."""

import numpy as np
import pytest

from fst_ros.model import analysis, modes, response
from fst_ros.model.config import load_config
from fst_ros.model.system import TrackModel

ROUGH = [{"kind": "random", "spectrum": "fra_class_4", "seed": 3, "wavelength_min": 1.0, "wavelength_max": 30.0}]
FLAT = [{"wheel": 1, "length": 0.06, "first_contact": 40.0}]
# Failed, softened and stiffened clips and bearings, and clips whose damping factor differs from their stiffness
# factor (the kernel's separate damping corrections) in both halves of the section (its mirror pairs).
FAULTS = [{"component": "clip", "from": 20.0, "to": 21.5, "stiffness_factor": 0.0},
          {"component": "clip", "from": 33.0, "to": 34.0, "stiffness_factor": 0.5, "damping_factor": 2.0},
          {"component": "clip", "from": 80.0, "to": 81.0, "stiffness_factor": 1.5, "damping_factor": 0.2},
          {"component": "bearing", "from": 40.0, "to": 42.0, "stiffness_factor": 0.0},
          {"component": "bearing", "from": 60.0, "to": 61.0, "stiffness_factor": 0.3, "damping_factor": 1.7}]
CASES = {
    "paper": ("paper_fst", {}),
    "endless": ("line_fst", {}),
    # 79 slabs: 190 clips on the ring, not a multiple of 4, so the ring takes the mirror-split table.
    "endless_mirror_pairs_only": ("line_fst", {"track.n_slabs": 79}),
    "half_car": ("line_fst", {"vehicle.kind": "half_car"}),
    "hertz": ("paper_fst", {"contact.law": "hertz"}),
    "half_car_hertz_endless": ("line_fst", {"vehicle.kind": "half_car", "contact.law": "hertz"}),
    "rough_rail": ("paper_fst", {"track.irregularity": ROUGH}),
    "flat": ("paper_fst", {"contact.law": "hertz", "vehicle.wheel_defects": FLAT}),
    "rough_endless_flat": ("line_fst", {"track.irregularity": ROUGH, "vehicle.wheel_defects": FLAT}),
    "faulted": ("paper_fst", {"track.faults": FAULTS}),
    "faulted_endless_half_car_hertz": ("line_fst", {"track.faults": FAULTS, "vehicle.kind": "half_car",
                                                    "contact.law": "hertz"}),
}


def _law(model, compression):
    """The contact force P (N) for compression d (m), after eq. 8 / Hertz, written out independently."""
    c = model.config.contact
    d = np.maximum(compression, 0.0)
    if c.law == "hertz":
        return (d / model.hertz_coefficient) ** 1.5
    return c.stiffness * d


def _positions(model, rear):
    """The kernel's position argument: the rear axle (finite), or per wheel slot (endless) one train at ``rear``,
    a second one 30 m ahead of it with only its rear wheels on the modelled rail, the rest NaN (virtual ground)."""
    if not model.endless:
        return rear
    x = np.full(model.n_wheels, np.nan)
    per = model.wheels_per_train
    x[:per] = rear + model.train_offsets
    x[per : 2 * per] = rear + 30.0 + model.train_offsets
    return np.where(model.on_model(x), x, np.nan)


def _offsets(model, position, x, on):
    """r(x_j) + f_j under each wheel on the rail, 0 on the virtual ground."""
    if not model.endless:
        return np.where(on, model.contact_offsets(position), 0.0)
    return np.where(on, model.contact_offsets(np.where(on, x, 0.0)), 0.0)


def _expected(model, y, position):
    """M^-1 (f - K u - C du + contact) with the dense matrices of every spring but the contacts (contact
    stiffness 0) and the contact forces P_j of the law: +P_j phi(x_j) on the rail modes, -P_j on wheel j."""
    mass, damping, stiffness, force = model.linear_system(position, contact_stiffness=0.0)
    n = model.n_dof
    acc = force - stiffness @ y[:n] - damping @ y[n:]
    x = model.wheel_positions(position)
    on = model.on_model(x)
    phi, _ = model.wheel_rail_shapes(position)
    z_rail = phi @ y[: model.n_rail_modes]
    offsets = _offsets(model, position, x, on)
    wheel = model.wheel_dof()
    load = _law(model, y[wheel] - z_rail - offsets)  # off the rail: the smooth virtual ground (z = 0)
    acc[: model.n_rail_modes] += phi.T @ np.where(on, load, 0.0)
    np.add.at(acc, wheel, -load)
    return acc / mass


@pytest.mark.parametrize("case", list(CASES))
def test_kernel_equals_dense_equations(case):
    preset, overrides = CASES[case]
    model = TrackModel(load_config(preset=preset, overrides={"vehicle.start_position": 30.0, **overrides}))
    assert model.kernel_data.faulted == ("track.faults" in overrides)
    # Which clip coupling the case runs: the quarter table on the ring when its clips come in fours.
    assert (model.kernel_data.clip_phi_quad.shape[0] > 0) == (model.endless and len(model.clip_x) % 4 == 0)
    if model.faulted:
        assert model.kernel_data.n_mixed_clips > 0
    rng = np.random.default_rng(5)
    n = model.n_dof
    rear = 30.3 + model.section_offset
    position = _positions(model, rear)
    y = np.array(analysis.static_state(model, position), dtype=float)
    y[: model.n_track_dof] += rng.normal(scale=1e-4, size=model.n_track_dof)
    y[n:] += rng.normal(scale=1e-2, size=n)
    # Each wheel pressed 20-60 um into its contact (on the rail or the ground): every contact carries load.
    x = model.wheel_positions(position)
    on = model.on_model(x)
    z_rail = model.wheel_rail_shapes(position)[0] @ y[: model.n_rail_modes]
    offsets = _offsets(model, position, x, on)
    y[model.wheel_dof()] = z_rail + offsets + rng.uniform(2e-5, 6e-5, size=model.n_wheels)
    expected = _expected(model, y, position)
    got = response.derivatives(model, y, position)
    np.testing.assert_array_equal(got[:n], y[n:])
    for block in (model.rail_slice, model.slab_slice, model.vehicle_slice):
        scale = np.abs(expected[block]).max()
        np.testing.assert_allclose(got[n:][block], expected[block], rtol=0, atol=1e-10 * scale)


def test_paper_presets_keep_the_papers_step_and_line_fst_takes_the_contacts_own():
    """paper_fst and paper_validation step at the paper's 40 us and 100 us; line_fst at dt auto: a whole number of
    steps per 1 ms output, at most half the RK4 limit and more than a third of it (the next whole number would do)."""
    from fst_ros.model import simulate

    assert load_config(preset="paper_fst").solver.dt == 4e-5
    assert load_config(preset="paper_validation").solver.dt == 1e-4
    for law in ("linear", "hertz"):
        model = TrackModel(load_config(preset="line_fst", overrides={"contact.law": law}))
        assert model.config.solver.dt == "auto"
        plan = simulate.plan_steps(model)
        per_output = 1e-3 / plan.dt
        assert abs(per_output - round(per_output)) < 1e-9
        assert plan.dt_limit / 3 < plan.dt <= plan.dt_limit / 2
        if law == "hertz":  # the softer contact's limit (667 us against 84.5 us) carries the step with it
            assert plan.dt >= 5 * 4e-5


@pytest.mark.parametrize("preset", ["paper_fst", "line_fst"])
def test_the_tables_symmetries_hold_at_the_clips(preset):
    """The signs the clip tables are split by (modes.rail_mirror_signs, rail_shift_signs), against the mode shapes
    written out here at the model's own clips: phi_k(l - x) = m_k phi_k(x), and phi_k(x + l/2) = t_k phi_k(x)
    wherever t_k is not 0 (sine modes: the even ones; the ring: all of them)."""
    model = TrackModel(load_config(preset=preset))
    length, nr, x = model.length, model.n_rail_modes, model.clip_x
    if model.endless:
        n = (np.arange(nr) + 1) // 2
        def shapes(at):
            phase = np.multiply.outer(at, 2.0 * np.pi * n / length)
            out = np.where(np.arange(nr) % 2 == 1, np.cos(phase), np.sin(phase))
            out[:, 0] = np.sqrt(0.5)
            return out
    else:
        def shapes(at):
            return np.sin(np.multiply.outer(at, np.arange(1, nr + 1) * np.pi / length))
    mirror = modes.rail_mirror_signs(nr, model.rail_periodic)
    shift = modes.rail_shift_signs(nr, model.rail_periodic)
    np.testing.assert_allclose(shapes(length - x), shapes(x) * mirror, rtol=0, atol=1e-12)
    half = x[: len(x) // 2]
    keep = shift != 0
    np.testing.assert_allclose(shapes(half + 0.5 * length)[:, keep], shapes(half)[:, keep] * shift[keep], rtol=0,
                               atol=1e-12)
    assert keep.sum() == (nr if model.endless else nr // 2)
    # Where the shift is 0 it is no symmetry: some clip's value is neither +phi nor -phi.
    moved, here = shapes(half + 0.5 * length)[:, ~keep], shapes(half)[:, ~keep]
    assert (np.abs(np.abs(moved) - np.abs(here)).max(axis=0) > 1e-3).all()

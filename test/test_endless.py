"""The endless track (docs/ENDLESS.md): no entry or exit transients, the section as part of a longer track.

References are the paper's finite model (its middle half) and a three times longer finite model
with the section in its middle, integrated by the same kernel but without any of the endless
machinery (no lead zones, no traffic, no superposition).
"""

from __future__ import annotations

import numpy as np
import pytest

from fst_ros.model import analysis, response, simulate
from fst_ros.model.config import ConfigError, load_config
from fst_ros.model.solver import RK4Solver
from fst_ros.model.system import TrackModel
from fst_ros.model.traffic import Traffic

P0 = 67382.4375  # (5978.75 + 890) kg * 9.81 m/s^2


@pytest.mark.parametrize(
    ("overrides", "words"),
    [
        ({"track.boundary": "open"}, "track.boundary = 'open'"),
        ({"track.boundary": "endless", "track.entry_distance": 10.4}, "track.entry_distance = 10.4"),
        ({"track.boundary": "endless", "track.kind": "simply_supported_beam"}, "needs track.kind"),
        ({"vehicle.headway": -1.0}, "vehicle.headway = -1.0"),
    ],
)
def test_bad_endless_values_are_refused_in_one_line(overrides, words):
    with pytest.raises(ConfigError) as err:
        load_config(preset="paper_fst", overrides=overrides)
    assert words in str(err.value) and "\n" not in str(err.value)


def test_a_train_starting_far_before_the_section_runs_at_the_contact_step_limit():
    """The step limit is looked at with the train on the section, wherever it starts: a short line's train 80 m
    before it (none of its wheels on the modelled rail at the middle of its path) had been given the limit without
    contact springs, 3.5 times the true one, and its first wheel on the rail went out of the envelope."""
    short = {"track.n_slabs": 16, "track.rail.modes": 14, "vehicle.speed": 50.0, "solver.duration": 1.6}
    model = TrackModel(load_config(preset="line_fst", overrides={**short, "vehicle.start_position": -80.0}))
    # The whole train on the section, every wheel on its contact spring: the limit of the full spectrum.
    on_section = model.train_positions(model.section_offset + 0.5)
    assert np.isfinite(on_section[: model.wheels_per_train]).all()
    everything = np.linalg.eigvals(analysis.state_matrix(model, on_section))
    assert analysis.stability_limit(model) == pytest.approx(analysis.rk4_ray_limit(everything).min(), rel=0.01)
    result = simulate.run(model.config)
    assert result.status == "running", result.message
    peak = simulate.summary(result)["contact_force_max_whole_run"]
    assert 0.9 < peak / P0 < 1.3  # a smooth rail: near the static wheel load


@pytest.mark.parametrize("speed", [22.0, 60.0])
def test_paper_track_endless_has_no_entry_or_exit_spike(speed):
    """paper_fst with track.boundary = endless; the train comes from the line and leaves it again.

    Its wheels start on the virtual ground 30 m before the section, so every one is brought
    onto the model (and, after the section, off it again).  Measured (docs/ENDLESS.md): whole
    run / middle half 1.0006 at 22 m/s, 1.0058 at 60 m/s.
    """
    contact_tolerance = 0.01
    finite = simulate.summary(simulate.run(load_config(preset="paper_fst", overrides={"vehicle.speed": speed})))
    section = 104.0
    config = load_config(preset="paper_fst", overrides={
        "vehicle.speed": speed, "track.boundary": "endless", "vehicle.start_position": -30.0,
        "vehicle.headway": 1000.0, "solver.duration": (section + 42.0) / speed,
    })
    result = simulate.run(config)
    ch = simulate.channels(result)
    s = simulate.summary(result, ch)
    x = ch["wheel_position"][:, :4]
    assert np.isnan(x[0]).all(), "the train starts off the modelled rail"
    assert not np.isfinite(ch["contact_force"][-1, :4]).any(), "all four wheels have left the modelled rail"
    assert s["contact_force_max_whole_run"] <= (1 + contact_tolerance) * s["contact_force_max"]
    assert s["contact_force_max_whole_run"] < 1.03 * P0
    assert s["contact_separations"] == [0] * len(s["contact_separations"])
    assert s["midpoint_rail_deflection_max"] == pytest.approx(finite["midpoint_rail_deflection_max"], rel=0.01)
    assert s["mid_clip_force_max"] == pytest.approx(finite["mid_clip_force_max"], rel=0.02)


@pytest.mark.parametrize(("modes", "clip_tol", "deflection_tol", "peak_tol"), [(21, 0.025, 0.03, 0.015), (42, 0.01, 0.01, 0.005)])
def test_section_matches_a_three_times_longer_finite_model(modes, clip_tol, deflection_tol, peak_tol):
    """A 24-slab section (31.2 m, ``modes`` rail modes) against a 72-slab finite rail (3 x ``modes``:
    the same shortest wavelength) with the section in its middle; one train at 22 m/s crosses it.

    The long model starts its train in static equilibrium, 9.2 m before the section, at rest: that
    start (no quasi-steady velocity) shakes the track for about 0.3 s, so the comparison begins
    after it.  The two rails are truncated modal series of different bases (the endless ring's
    periodic modes, the long rail's sines), and their difference is that truncation: measured
    (docs/ENDLESS.md) at 21 modes (the paper's density), clip forces 1.7 % of their peak and rail
    deflection 2.1 %; at 42 modes 0.74 % and 0.44 %.  Tolerances about 1.5 x those (at 42 modes,
    with a floor of 1 %).
    """
    speed, n_slabs = 22.0, 24
    length = n_slabs * 1.3
    rear = -29.2  # front axle 9.2 m before the section: all four wheels come on through the lead-in
    duration = (length + 2.0 - rear) / speed
    common = {"vehicle.speed": speed, "solver.duration": duration}
    ref = simulate.run(load_config(preset="paper_fst", overrides={
        **common, "track.n_slabs": 3 * n_slabs, "track.rail.modes": 3 * modes, "vehicle.start_position": length + rear}))
    end = simulate.run(load_config(preset="paper_fst", overrides={
        **common, "track.n_slabs": n_slabs, "track.rail.modes": modes, "track.boundary": "endless",
        "vehicle.start_position": rear, "vehicle.headway": 1000.0}))
    mr, me = ref.model, end.model
    # The ring's 1 + 2 N periodic modes reach the section's shortest wavelength: L / N ~ 2 l / modes.
    n_pairs = (me.n_rail_modes - 1) // 2
    assert me.length == pytest.approx(length + 2 * 10.4) and me.n_rail_modes % 2 == 1
    assert abs(n_pairs - modes * me.length / (2 * length)) <= 0.5
    after = ref.t >= 0.3
    clips = np.flatnonzero((mr.clip_x > length) & (mr.clip_x < 2 * length))
    f_ref = response.clip_forces(mr, ref.states)[after][:, clips]
    f_end = response.clip_forces(me, end.states)[after][:, me.section_clips]
    assert f_ref.shape == f_end.shape
    assert np.abs(f_end - f_ref).max() < clip_tol * f_ref.max()
    assert f_end.max() == pytest.approx(f_ref.max(), rel=peak_tol)
    x = np.linspace(0.0, length, 27)
    z_ref = response.rail_deflection(mr, ref.states[after], x + length)
    z_end = response.rail_deflection(me, end.states[after], x + me.section_offset)
    assert np.abs(z_end - z_ref).max() < deflection_tol * z_ref.max()
    x_ref = mr.wheel_positions(ref.rear_positions[after]) - length
    x_end = me.to_section(end.rear_positions[after][:, :4])
    on = (x_ref > 0) & (x_ref < length)
    assert np.abs(x_end - x_ref)[on].max() < 1e-6
    p_ref = simulate.channels(ref)["contact_force"][after]
    p_end = simulate.channels(end)["contact_force"][after][:, :4]
    assert np.abs(p_end - p_ref)[on].max() < 0.005 * P0


def test_trains_follow_each_other_forever_at_a_fixed_size():
    """Fourteen trains at 50 m/s with headway 0.1 s on a short section: wheel slots are reused, the
    state and the traffic's arrays keep their size, and every train meets the section as the last."""
    config = load_config(preset="paper_fst", overrides={
        "track.n_slabs": 16, "track.rail.modes": 14, "track.boundary": "endless", "vehicle.speed": 50.0,
        "vehicle.start_position": -30.0, "vehicle.headway": 0.1, "solver.dt": 4e-5})
    model = TrackModel(config)
    plan = simulate.plan_steps(model)
    solver = RK4Solver(model, analysis.initial_state(model), plan.dt, plan.dt_limit,
                       config.vehicle.start_position + model.section_offset)
    traffic = Traffic(solver, config.vehicle.headway)
    size, slots = solver.y.size, traffic.slot_train.size
    pitch = 20.0 + 50.0 * 0.1  # m between successive front axles
    period = round(pitch / 50.0 / plan.dt)  # steps from one train to the next: 12500
    peaks, used = [], set()
    for _ in range(14):
        peak = 0.0
        for _ in range(period // 50):
            traffic.advance(solver, 50)
            p = response.contact_forces(model, solver.y, solver.position)
            on = model.on_section(solver.position)
            peak = max(peak, float(np.where(on, p, 0.0).max()))
            used.update(int(s) for s in np.flatnonzero(traffic.slot_train >= 0))
        peaks.append(peak)
    assert solver.y.size == size and traffic.slot_train.size == slots and solver.wheel_table.shape == (2, model.n_wheels)
    first = (16 * 1.3 + 30.0) / 50.0  # s: the first train's rear axle leaves the section
    assert traffic.passages == int(np.floor((solver.t - first) / (pitch / 50.0) + 1e-9)) + 1
    assert traffic.trains >= 14
    assert used == set(range(slots)), "slots are taken in turn"
    steady = np.array(peaks[4:])
    assert np.all(np.abs(steady / steady[0] - 1) < 0.005), peaks
    assert steady.max() < 1.05 * P0


# ---------------------------------------------------------------------------------------------
# Live: sim_node with its default preset (line_fst), observed over DDS from this process.

def _rss_kib(pid: int) -> int:
    for line in open(f"/proc/{pid}/status"):  # noqa: SIM115
        if line.startswith("VmRSS:"):
            return int(line.split()[1])
    raise AssertionError("no VmRSS")


def test_live_default_line_runs_trains_in_a_row(ros_env, venv_bin, tmp_path):
    """Passages at real time x2: no contact force spike over any RK4 step, every passage like the last, memory flat
    from 1 to 10; then ``cars`` 2: the line runs empty and two-car trains follow (their contact forces as smooth).

    Trains follow every 1.109 s (20 m train, headway 0.2 s at 22 m/s: 24.4 m from front axle to front
    axle); the first one's rear axle leaves the section at t1 = (104 + 30) / 22 s.  Passage k's
    window is [t1 + (k - 1) T, t1 + k T]: the traffic is periodic, so the clip forces of a window are
    those of the one before (after the first trains, which arrive on an empty track).  The peaks are
    those of ``clip/force_peak`` and ``wheel/contact_force_peak`` (extremes over every step between
    two sets), so what is compared does not hang on where the 50 Hz sets fall.
    """
    pytest.importorskip("rclpy")
    from test_sim_node import Probe, SimProcess

    probe = Probe(extra=("clip/force_peak", "wheel/contact_force_peak"), depth=1000)
    process = SimProcess(venv_bin, ros_env, tmp_path, ("real_time_factor:=2.0", "headway:=0.2"), None)
    try:
        probe.spin_until(lambda: all(n in probe.last for n in ("clip/force_peak", "wheel/contact_force", "clock", "diagnostics")),
                         what="the first messages")

        def passages() -> int:
            values = {kv.key: kv.value for kv in probe.last["diagnostics"].status[0].values}
            return int(values["passages"])

        probe.spin_until(lambda: passages() >= 1, 120.0, "the first passage")
        rss_1 = _rss_kib(process.proc.pid)
        probe.spin_until(lambda: passages() >= 10, 300.0, "ten passages")
        rss_10 = _rss_kib(process.proc.pid)
        probe.spin_until(lambda: passages() >= 12, 120.0, "two more passages, to spare")
        # Another train length: the trains on the line run off it, then two-car trains (5 slots x 8 wheels).
        ok, reason = probe.set_parameter("cars", 2)
        assert ok, reason
        switched = passages()
        probe.spin_until(lambda: len(probe.last["wheel/contact_force"].data) == 40 and passages() > switched + 1, 120.0,
                         "a passage of the two-car train")
    finally:
        probe.close()
        code, output = process.stop()
    assert code == 0 and "Traceback" not in output, output
    assert "applies to the next train, once the trains on the line have left it" in output, output
    assert "next train: 2 car(s), 40 wheels" in output, output
    rows = [len(m.data) for _, m in probe.history["wheel/contact_force"]]
    assert set(rows) == {32, 40} and rows.index(40) > len(rows) - 1 - rows[::-1].index(32), "32 rows, then 40"
    # Columns max | min of every wheel on the section (NaN off it).
    extremes = np.concatenate([np.asarray(m.data).reshape(-1, 2) for _, m in probe.history["wheel/contact_force_peak"]])
    assert np.isfinite(extremes).all(axis=1).sum() > 1000, "wheels were on the section"
    assert np.nanmax(extremes[:, 0]) < 1.05 * P0 and np.nanmin(extremes[:, 1]) > 0.95 * P0
    assert abs(rss_10 - rss_1) < 4 * 1024, f"RSS {rss_1} KiB after 1 passage, {rss_10} KiB after 10"

    clock_wall = np.array([stamp for stamp, _ in probe.history["clock"]])
    clock_sim = np.array([m.clock.sec + 1e-9 * m.clock.nanosec for _, m in probe.history["clock"]])
    t1, period = (104.0 + 30.0) / 22.0, (20.0 + 22.0 * 0.2) / 22.0
    window = lambda t: int(np.floor((t - t1) / period)) + 1  # noqa: E731
    sets = {}  # window -> the sets of it (one /clock each)
    for t in clock_sim:
        sets[window(t)] = sets.get(window(t), 0) + 1
    peaks, counts = {}, {}
    for stamp, msg in probe.history["clip/force_peak"]:
        i = int(np.searchsorted(clock_wall, stamp))  # the /clock of the same set comes right after it
        if i < len(clock_sim):
            k = window(clock_sim[i])
            peaks[k] = max(peaks.get(k, -np.inf), float(np.max(np.asarray(msg.data).reshape(-1, 2)[:, 0])))
            counts[k] = counts.get(k, 0) + 1
    # The subscriptions keep 1000 messages, so this process stalling loses none; a window is compared only if it
    # has the peaks of all its sets (give or take the set on its edge).
    whole = [k for k in range(3, 12) if counts.get(k, 0) >= sets.get(k, 0) - 1 > 0]
    pairs = [(peaks[k - 1], peaks[k]) for k in range(4, 12) if k in whole and k - 1 in whole]
    assert len(pairs) >= 5, (counts, sets, clock_sim[-1])
    print(f"RSS {rss_1} KiB after passage 1, {rss_10} KiB after 10; contact force {np.nanmin(extremes):.1f}.."
          f"{np.nanmax(extremes):.1f} N; peak clip force per window {peaks}; changes "
          f"{[f'{100 * (b / a - 1):+.3f} %' for a, b in pairs]}")
    for before, after in pairs:
        assert after == pytest.approx(before, rel=0.01), (peaks, counts)


def test_endless_cycle_reports_each_passage_once_and_counts_on_after_a_reset():
    """The live runner's train cycle on an endless track, without threads: a short section at 50 m/s."""
    from fst_ros.live.trains import EndlessCycle

    config = load_config(preset="paper_fst", overrides={
        "track.n_slabs": 16, "track.rail.modes": 14, "track.boundary": "endless", "vehicle.speed": 50.0,
        "vehicle.start_position": -30.0, "solver.dt": 4e-5})
    model = TrackModel(config)

    def new_solver() -> RK4Solver:
        return RK4Solver(model, analysis.initial_state(model), 4e-5, 1e-4, config.vehicle.start_position + model.section_offset)

    cycle = EndlessCycle(headway=0.1)
    solver = new_solver()
    cycle.attach(solver)
    events = []
    for _ in range(60):  # 60 x 1000 steps = 2.4 s: the first rear axle leaves at 1.016 s, then one every 0.5 s
        cycle.advance(solver, 1000)
        events.append(cycle.after_chunk(solver, model))
    assert events.count("left") == cycle.passages == 3
    cycle.headway = 1.0  # the waiting train is re-spaced: 20 + 50 m behind the last one's rear axle
    solver = new_solver()  # ~/reset
    cycle.reset()
    cycle.attach(solver)
    for _ in range(70):  # 2.8 s
        cycle.advance(solver, 1000)
        events.append(cycle.after_chunk(solver, model))
    # After the reset the first rear axle leaves at 1.016 s again and the next 70 m (1.4 s) later, at
    # 2.416 s (with the old headway 0.1 s, 25 m apart, four would have left by 2.8 s).
    assert events.count("left") == cycle.passages == 3 + 2


def _one_train_from_the_line(overrides: dict, speed: float = 22.0, past: float = 12.0) -> dict:
    """paper_fst on the endless track, one train from 30 m before the section until its rear axle is ``past`` m beyond it."""
    config = load_config(preset="paper_fst", overrides={
        "vehicle.speed": speed, "track.boundary": "endless", "vehicle.start_position": -30.0,
        "vehicle.headway": 1000.0, **overrides})
    front = max(config.vehicle.axle_offsets) + (config.vehicle.cars - 1) * config.vehicle.car_spacing
    config = config.replace(**{"solver.duration": (104.0 + 30.0 + past + front - 20.0) / speed})
    result = simulate.run(config)
    ch = simulate.channels(result)
    return {"summary": simulate.summary(result, ch), "channels": ch, "model": result.model}


def test_hertz_contact_enters_the_endless_track_without_a_spike():
    """Hertz contact: the wheel is set at entry at its Hertz compression G P0^(2/3) (86 um here), not the
    linear P0 / Kc (0.84 um)."""
    run = _one_train_from_the_line({"contact.law": "hertz"})
    s, model = run["summary"], run["model"]
    assert model.contact_law != 0  # forces.HERTZ
    assert s["contact_force_max_whole_run"] <= 1.02 * s["contact_force_max"]
    assert s["contact_force_max_whole_run"] < 1.03 * P0
    assert s["contact_separations"] == [0] * len(s["contact_separations"])


def test_a_two_car_train_on_the_endless_track_has_no_entry_spike():
    """vehicle.cars = 2 on the endless track: a slot holds the whole train (8 axles), every wheel enters smoothly."""
    run = _one_train_from_the_line({"vehicle.cars": 2})
    s, model, ch = run["summary"], run["model"], run["channels"]
    assert model.wheels_per_train == 8 and model.n_wheels == 8 * model.n_train_slots
    on = np.isfinite(ch["wheel_position"][:, :8]).any(axis=0)
    assert on.all(), "all eight wheels of the first train came onto the modelled rail"
    assert s["contact_force_max_whole_run"] <= 1.02 * s["contact_force_max"]
    assert s["contact_force_max_whole_run"] < 1.03 * P0
    assert s["contact_separations"] == [0] * len(s["contact_separations"])


def test_the_ring_basis_is_uniform_and_the_samplers_use_the_modelled_rail():
    """The endless ring's point flexibility is the same everywhere (the sine basis' is not), and the
    section samplers evaluate the modelled rail's modes at section x + lead zone."""
    from fst_ros.model.sampling import ProfileSampler

    config = load_config(preset="line_fst")
    model = TrackModel(config)
    x = np.linspace(0.0, model.length, 2001)
    for periodic, spread in ((True, 1e-12), (False, 0.05)):
        phi = (model.rail_shapes(x) if periodic else
               np.sin(np.multiply.outer(x, np.arange(1, model.n_rail_modes + 1)) * np.pi / model.length))
        omega2 = config.track.rail.youngs_modulus * config.track.rail.second_moment / config.track.rail.mass_per_length * (
            (np.arange(model.n_rail_modes) + 1) // 2 * 2 * np.pi / model.length if periodic
            else np.arange(1, model.n_rail_modes + 1) * np.pi / model.length) ** 4
        flexible = omega2 > 0
        point = (phi[:, flexible] ** 2 / omega2[flexible]).sum(axis=1)
        inner = (x > 0.1 * model.length) & (x < 0.9 * model.length)
        ratio = point[inner].max() / point[inner].min() - 1
        assert (ratio < spread) if periodic else (ratio > spread), (periodic, ratio)
    rng = np.random.default_rng(3)
    y = np.zeros(2 * model.n_dof)
    y[: model.n_rail_modes] = rng.normal(size=model.n_rail_modes) * 1e-4
    sampler = ProfileSampler(model)
    at = np.array([0.0, 13.7, 52.0, 104.0])
    expected = y[0] * np.sqrt(0.5) + sum(
        y[2 * n - 1] * np.cos(2 * np.pi * n * (at + 10.4) / model.length)
        + y[2 * n] * np.sin(2 * np.pi * n * (at + 10.4) / model.length) for n in range(1, (model.n_rail_modes + 1) // 2))
    np.testing.assert_allclose(sampler.rail_deflection_at(at)(y), expected, rtol=1e-10, atol=1e-15)
    np.testing.assert_allclose(response.rail_deflection(model, y, at + model.section_offset), expected, rtol=1e-10, atol=1e-15)


def test_another_train_length_on_the_endless_line_comes_once_the_line_has_run_empty():
    """What the live runner does on a ``cars`` change (EndlessCycle.hold, trains.next_train, attach): no more
    trains are placed, the trains on the line run off it, then a two-car train comes on the track as it was."""
    from fst_ros.live.trains import EndlessCycle, next_train, train_start

    config = load_config(preset="line_fst", overrides={"vehicle.headway": 0.2})
    model = TrackModel(config)
    dt = 4e-5
    start, y0 = train_start(model)
    solver = RK4Solver(model, y0, dt, 8.45e-5, start)
    cycle = EndlessCycle(0.2)
    cycle.attach(solver)
    cycle.advance(solver, int(2.0 / dt))  # trains 1 and 2 on the line, the third waiting
    cycle.hold(solver)
    placed = cycle._traffic.trains
    loads, steps = [], 0
    while not cycle.empty:
        cycle.advance(solver, 500)
        steps += 500
        assert steps < int(10.0 / dt), "the line never ran empty"
        assert cycle._traffic.trains == placed, "no train is placed while held"
    assert cycle.passages == placed
    two = TrackModel(config.replace(**{"vehicle.cars": 2}))
    old_track = np.concatenate([solver.y[: model.n_track_dof], solver.y[model.n_dof : model.n_dof + model.n_track_dof]])
    solver = next_train(solver, two, dt, 8.45e-5)
    new_track = np.concatenate([solver.y[: two.n_track_dof], solver.y[two.n_dof : two.n_dof + two.n_track_dof]])
    np.testing.assert_array_equal(new_track, old_track)  # the track state carries over
    cycle.attach(solver)
    assert cycle.passages == placed and not cycle.empty
    while cycle.passages < placed + 1:
        cycle.advance(solver, 125)  # 5 ms
        x = two.to_section(solver.position)
        on = np.isfinite(x) & (x >= 0.0) & (x <= 104.0)
        if on.any():
            loads.extend(response.contact_forces(two, solver.y[None], solver.position[None])[0, on])
        assert solver.t < 30.0, "the two-car train never passed"
    loads = np.asarray(loads)
    print(f"held after {placed} trains, empty after {steps * dt:.2f} s; two-car train: {len(loads)} loads, "
          f"{loads.min():.1f}..{loads.max():.1f} N")
    assert two.wheels_per_train == 8 and len(loads) > 1000
    assert loads.max() < 1.01 * P0 and loads.min() > 0.99 * P0, (loads.min(), loads.max())

"""The coupled floating-slab model: kernel vs assembled equations, statics, stability, paper results."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import bad_file

from fst_ros.model import analysis, response, simulate
from fst_ros.model.config import ConfigError, load_config
from fst_ros.model.sampling import ProfileSampler
from fst_ros.model.solver import RK4Solver, StabilityError
from fst_ros.model.system import TrackModel


@pytest.fixture(scope="module")
def fst():
    return TrackModel(load_config(preset="paper_fst"))


@pytest.fixture(scope="module")
def fst_limit(fst):
    return analysis.stability_limit(fst)


def _perturbed_in_contact(model, rear, rng):
    """A random state near static equilibrium in which every wheel still presses on the rail."""
    y = analysis.static_state(model, rear)
    n = model.n_dof
    y[: model.n_track_dof] += rng.normal(scale=2e-4, size=model.n_track_dof)
    y[n : n + model.n_track_dof] += rng.normal(scale=1e-2, size=model.n_track_dof)
    y[n + model.n_track_dof :] += rng.normal(scale=1e-2, size=n - model.n_track_dof)
    z_rail = response.rail_at_wheels(model, y, rear)
    if model.vehicle_kind == 0:
        y[model.n_track_dof + 1 : n : 2] = z_rail + 2e-6  # wheels pressed 2 um into the contact spring
    return y


@pytest.mark.parametrize(
    "preset, overrides",
    [
        ("paper_fst", {}),
        # Odd clip counts exercise the kernel's mirror pairing: 3 pairs (6 clips); 2 pairs + a middle clip.
        ("paper_fst", {"track.n_slabs": 3, "vehicle.axle_offsets": [0.0, 1.0]}),
        ("paper_fst", {"track.n_slabs": 5, "track.clip.spacing": 1.3, "track.rail.modes": 9, "vehicle.axle_offsets": [0.0]}),
        ("paper_validation", {"vehicle.suspension_damping": 5e4}),  # exercises the convected damper term
        ("paper_validation", {"vehicle.kind": "moving_force", "vehicle.axle_offsets": [0.0, 3.0]}),
    ],
)
def test_kernel_equals_assembled_linear_equations(preset, overrides):
    """The compiled RHS (loops over clips, bearings, wheels) equals M^-1 (f - K u - C du) of eq. 9-12
    built independently as dense matrices, for random states with every wheel in contact."""
    model = TrackModel(load_config(preset=preset, overrides=overrides))
    rng = np.random.default_rng(1)
    for rear in (0.4 * model.length, 0.1 * model.length + 0.123):
        y = _perturbed_in_contact(model, rear, rng)
        mass, damping, stiffness, force = model.linear_system(rear)
        n = model.n_dof
        expected = (force - stiffness @ y[:n] - damping @ y[n:]) / mass
        got = response.derivatives(model, y, rear)
        np.testing.assert_allclose(got[:n], y[n:], rtol=0, atol=0)
        np.testing.assert_allclose(got[n:], expected, rtol=1e-9, atol=1e-9 * np.abs(expected).max())


def test_static_equilibrium_carries_the_train_through_clips_and_bearings(fst):
    rear = 30.0  # all four wheels on the rail, far from the ends
    y = analysis.static_state(fst, rear)
    total = 4 * fst.static_wheel_load
    assert fst.static_wheel_load == pytest.approx((5978.75 + 890.0) * 9.81)
    # The rail is simply supported at its ends, so a sliver of the load goes there; the rest
    # passes through the clips to the slabs, and through the bearings to the subgrade.
    assert response.clip_forces(fst, y).sum() == pytest.approx(total, rel=2e-3)
    assert response.bearing_forces(fst, y).sum() == pytest.approx(total, rel=2e-3)
    np.testing.assert_allclose(response.contact_forces(fst, y, rear), fst.static_wheel_load, rtol=1e-9)
    # The fast track-only static solve (eq. 13) agrees with the full one.
    mid = analysis.static_rail_deflection(fst, np.array([rear]), 52.0)[0]
    assert mid == pytest.approx(response.rail_deflection(fst, y, 52.0), rel=1e-9)


def test_stability_limit_is_where_the_rk4_amplification_crosses_one(fst, fst_limit):
    # Independent check: spectral radius of the RK4 amplification matrix R(h A) of the linearised system.
    a = analysis.state_matrix(fst, 0.5 * (fst.length - 20.0))
    eigenvalues = np.linalg.eigvals(a)

    def radius(h):
        z = h * eigenvalues
        return np.abs(1 + z + z**2 / 2 + z**3 / 6 + z**4 / 24).max()

    assert radius(0.995 * fst_limit) <= 1.0 + 1e-12
    assert radius(1.01 * fst_limit) > 1.0
    # docs/MODEL.md: about 85 us for Kc = 8e10.
    assert 75e-6 < fst_limit < 95e-6
    assert analysis.rk4_ray_limit(np.array([1j]))[0] == pytest.approx(2 * np.sqrt(2), rel=1e-12)


@pytest.mark.parametrize("preset, overrides", [
    ("paper_fst", {}),
    ("paper_fst", {"contact.law": "hertz", "vehicle.kind": "half_car"}),
    ("paper_fst", {"track.faults": [{"component": "bearing", "from": 51.0, "to": 53.0, "stiffness_factor": 0.0}],
                   "track.clip.damping": 0.0}),
    ("paper_fst", {"track.bearing.stiffness": 5.8e8, "contact.stiffness": 1.0e8}),
    ("line_fst", {}),
    ("paper_validation", {}),
])
def test_stability_limit_from_the_largest_eigenvalues_is_that_of_the_whole_spectrum(preset, overrides):
    """stability_limit takes the few largest eigenvalues (ARPACK): the limit is the one LAPACK's whole spectrum gives,
    and every eigenvalue that could set it (|lambda| within 0.8836 of the largest, the RK4 boundary's radius ratio
    over the left half-plane) is among those it kept."""
    model = TrackModel(load_config(preset=preset, overrides=overrides))
    position = model.config.vehicle.start_position + 0.5 * max(model.passage_duration(), 0.0) * model.config.vehicle.speed
    if model.endless:
        position = model.train_positions(model.section_offset + position)
    a = analysis.state_matrix(model, position)
    everything = np.linalg.eigvals(a)
    kept = analysis.limiting_eigenvalues(a)
    assert analysis.rk4_ray_limit(kept).min() == pytest.approx(analysis.rk4_ray_limit(everything).min(), rel=1e-9)
    largest = np.abs(everything).max()
    for value in everything[np.abs(everything) >= 0.8836 * largest]:
        assert np.abs(kept - value).min() <= 1e-9 * largest, value
    assert analysis.stability_limit(model) == pytest.approx(analysis.rk4_ray_limit(everything).min(), rel=1e-9)


def test_dt_above_the_limit_is_refused(fst, fst_limit):
    y0 = analysis.initial_state(fst)
    with pytest.raises(StabilityError, match="above the RK4 stability limit"):
        RK4Solver(fst, y0, 1.01 * fst_limit, fst_limit, 0.0)
    cfg = load_config(preset="paper_fst", overrides={"solver.dt": 1.01 * fst_limit})
    with pytest.raises(StabilityError):
        simulate.plan_steps(TrackModel(cfg), fst_limit)


def test_forced_unstable_run_is_flagged_as_chatter_and_stable_run_is_not(fst_limit):
    def run(factor):
        dt = factor * fst_limit
        cfg = load_config(
            preset="paper_fst",
            overrides={"solver.dt": dt, "solver.output_interval": 20 * dt, "solver.duration": 1.0, "solver.allow_unstable": True},
        )
        return simulate.summary(simulate.run(cfg, dt_limit=fst_limit))

    # Above the limit the contact force grows until the envelope watch stops the run, the step named as the cause;
    # the wheels leave the rail again and again on the way (the chatter flag, where the watch has not stopped the
    # run yet).  The growth starts from round-off, so when it gets there (0.04-0.75 s at 1.25-1.35 times the
    # limit), and whether in the middle half of the rail, changes with the kernel's order of summation.
    unstable = run(1.3)
    assert unstable["status"] == "out_of_range" and "above the RK4 stability limit" in unstable["message"], unstable["message"]
    assert unstable["contact_chatter"] or min(unstable["contact_separations"]) >= 5, unstable["contact_separations"]
    stable = run(0.95)
    assert stable["contact_chatter"] is False
    assert stable["contact_separations_interior"] == [0, 0, 0, 0]


@pytest.fixture(scope="module")
def passage(fst_limit):
    """The paper_fst passage at 22 m/s, dt = 40 us (Section 4)."""
    result = simulate.run(load_config(preset="paper_fst"), dt_limit=fst_limit)
    return result, simulate.summary(result)


def test_paper_fst_passage_reproduces_section_4(passage):
    result, summary = passage
    assert result.status == "running"
    # Section 4: maximum midpoint deflection about 3.5 mm; Fig. 13: clip force about 19 kN down and 1 kN up.
    assert summary["midpoint_rail_deflection_max"] == pytest.approx(3.5e-3, rel=0.05)
    assert summary["mid_clip_force_max"] == pytest.approx(19e3, rel=0.1)
    assert -1.5e3 < summary["mid_clip_force_min"] < -0.5e3
    # Dynamics add a little to the static deflection at this speed (eq. 13), contact force likewise (eq. 14).
    assert 0 < summary["impact_factor"] < 0.1
    assert 0 < summary["contact_force_increase_rate"] < 10
    assert summary["contact_chatter"] is False


def test_halving_dt_changes_the_deflection_by_less_than_1e_3(passage, fst_limit):
    _, summary = passage
    fine = simulate.run(load_config(preset="paper_fst", overrides={"solver.dt": 2e-5}), dt_limit=fst_limit)
    fine_max = simulate.summary(fine)["midpoint_rail_deflection_max"]
    assert abs(fine_max - summary["midpoint_rail_deflection_max"]) < 1e-3 * fine_max


def test_cli_run_writes_summary_and_timeseries(tmp_path):
    out = tmp_path / "run"
    proc = subprocess.run(
        [sys.executable, "-m", "fst_ros.cli", "run", "--preset", "paper_validation", "--out", str(out),
         "--set", "track.rail.modes=3", "--snapshots", "0.45"],
        capture_output=True, text=True, timeout=300,
    )
    assert proc.returncode == 0, proc.stderr
    summary = json.loads((out / "summary.json").read_text())
    for key in ("midpoint_rail_deflection_max", "midpoint_rail_deflection_time", "sprung_mass_acceleration_max_abs",
                "dt", "dt_limit", "steps", "wall_time_s", "real_time_factor", "config"):
        assert key in summary
    assert summary["config"]["track"]["rail"]["modes"] == 3
    data = np.load(out / "timeseries.npz")
    assert data["t"].shape == data["midpoint_rail_deflection"].shape
    # The summary's peak is over every RK4 step; the samples (every output_interval) can only be at or below it.
    sampled = data["midpoint_rail_deflection"].max()
    assert sampled <= summary["midpoint_rail_deflection_max"] <= sampled * 1.001
    assert data["rail_profile"].shape == (1, data["profile_x"].size)


def test_cli_run_of_a_train_that_never_reaches_the_rail_writes_strict_json(tmp_path):
    """A run too short for the train to reach the rail has no impact factor or contact peak: null, not NaN or
    -Infinity, which strict JSON readers (jq, JavaScript) refuse."""
    out = tmp_path / "run"
    proc = subprocess.run(
        [sys.executable, "-m", "fst_ros.cli", "run", "--preset", "paper_fst", "--out", str(out),
         "--set", "vehicle.start_position=-100", "--set", "solver.duration=0.1", "--set", "track.rail.modes=10"],
        capture_output=True, text=True, timeout=300,
    )
    assert proc.returncode == 0, proc.stderr

    def refuse(word):
        raise AssertionError(f"summary.json holds {word}")

    summary = json.loads((out / "summary.json").read_text(), parse_constant=refuse)
    assert summary["status"] == "running"
    assert summary["impact_factor"] is None and summary["contact_force_max"] is None
    assert summary["static_midpoint_rail_deflection_max"] == 0.0  # no axle on the rail


@pytest.mark.parametrize(
    "override, words",
    [
        ("track.slab.mass=-5", ["track.slab.mass", "-5", ">= 100"]),
        # Absurd values that ran as healthy before the plausible ranges (issue 22): refused with the range and its source.
        ("track.clip.stiffness=1e-300", ["track.clip.stiffness = 1e-300", ">= 1e+06 and <= 1e+10 (N/m)", "plausible range",
                                         "rail fastenings", "Othman"]),
        ("track.bearing.stiffness=1e-3", ["track.bearing.stiffness = 0.001", ">= 100000", "slab bearings", "Table 5"]),
        ("track.slab.mass=1", ["track.slab.mass = 1.0", ">= 100 and <= 200000 (kg)", "one slab, per rail"]),
        ("vehicle.speed=0", ["vehicle.speed", "0", "> 0"]),
        ("vehicle.speed=.nan", ["vehicle.speed", "nan", "finite"]),
        ("track.clip.stifness=1e8", ["track.clip.stifness", "unknown key", "stiffness"]),
        ("track.rail.modes=seventy", ["track.rail.modes", "seventy", "integer"]),
        ("solver.dt=1e-3", ["dt", "stability limit"]),
    ],
)
def test_cli_refuses_bad_values_with_one_line(tmp_path, override, words):
    proc = subprocess.run(
        [sys.executable, "-m", "fst_ros.cli", "run", "--preset", "paper_fst", "--set", override, "--out", str(tmp_path)],
        capture_output=True, text=True, timeout=300,
    )
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    for word in words:
        assert word in lines[0]
    assert not (tmp_path / "summary.json").exists()


def test_yaml_reads_exponents_without_a_dot_as_numbers(tmp_path):
    path = tmp_path / "c.yaml"
    path.write_text("track:\n  clip: {stiffness: 25e6}\nsolver: {dt: 4e-5}\n")
    cfg = load_config(path)
    assert cfg.track.clip.stiffness == 25e6
    assert cfg.solver.dt == 4e-5


def test_broken_config_files_are_refused_with_where(tmp_path):
    broken = tmp_path / "broken.yaml"
    broken.write_text("track: [1\n")
    with pytest.raises(ConfigError, match=r"broken.yaml.*not valid YAML at line 2"):
        load_config(broken)
    listing = tmp_path / "list.yaml"
    listing.write_text("- a\n")
    with pytest.raises(ConfigError, match="must be a YAML mapping"):
        load_config(listing)
    with pytest.raises(ConfigError, match="track.clip = 3: must be a mapping"):
        load_config(overrides={"track.clip": 3})


def test_a_key_glued_to_its_value_is_refused_with_the_missing_space(tmp_path):
    # YAML reads {kind:random} as the key "kind:random" with no value.
    with pytest.raises(ConfigError, match=r"'kind:random' reads as one key with no value: YAML needs a space after ':' \(kind: random\)"):
        load_config(preset="line_fst", overrides=["track.irregularity=[{kind:random,spectrum:fra_class_4}]"])
    glued = tmp_path / "glued.yaml"
    glued.write_text("track:\n  irregularity: [{kind:dip, depth: 0.001}]\n")
    with pytest.raises(ConfigError, match=r"glued.yaml.*'kind:dip' reads as one key"):
        load_config(glued)
    spaced = load_config(preset="line_fst", overrides=["track.irregularity=[{kind: random, spectrum: fra_class_4}]"])
    assert spaced.track.irregularity[0]["kind"] == "random"


def test_profile_sampler_matches_the_model_responses():
    """The node's precomputed sampler gives what the general response functions give."""
    model = TrackModel(load_config(preset="paper_fst", overrides=["track.clip.stiffness=3.0e+7"]))
    y = analysis.static_state(model, 30.0)
    y[model.n_dof:] = np.random.default_rng(1).normal(scale=1e-3, size=model.n_dof)
    sampler = ProfileSampler(model)
    np.testing.assert_allclose(sampler.rail_deflection(y), response.rail_deflection(model, y, sampler.rail_x), atol=1e-15)
    np.testing.assert_allclose(sampler.slab_deflection(y), response.slab_deflection(model, y, sampler.slab_x), atol=1e-15)
    np.testing.assert_allclose(sampler.clip_forces(model, y), response.clip_forces(model, y), rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(sampler.bearing_forces(model, y), response.bearing_forces(model, y), rtol=1e-12, atol=1e-9)
    z_body, z_wheel = response.vehicle_coordinates(model, y)
    state = sampler.vehicle_state(y, 30.0)
    np.testing.assert_array_equal(state[:, 0], 30.0 + model.wheel_offsets)
    np.testing.assert_array_equal(state[:, 1], z_body)
    np.testing.assert_array_equal(state[:, 2], z_wheel)
    assert np.isfinite(sampler.slab_deflection(y)).all()


@pytest.mark.parametrize("kind, words", [
    ("/dev/zero", "is a character device; must be a regular file"),
    ("fifo", "is a FIFO (named pipe); must be a regular file"),
    ("dir", "is a directory; must be a regular file"),
    pytest.param("", "must be a YAML mapping of config keys, got an empty file", id="empty"),
    pytest.param("- track\n- vehicle\n", "must be a YAML mapping of config keys, got list", id="list"),
])
def test_config_that_is_not_a_regular_mapping_file_exits_2(tmp_path, kind, words):
    """Only regular files are read (a FIFO is never opened, /dev/zero never read); an empty or non-mapping config exits 2."""
    path = Path(kind) if kind.startswith("/dev/") else bad_file(tmp_path / "config.yaml", kind)
    proc = subprocess.run([sys.executable, "-m", "fst_ros.cli", "run", "--config", str(path), "--out", str(tmp_path / "out")],
                          capture_output=True, text=True, timeout=60)
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2 and len(lines) == 1 and words in lines[0] and repr(str(path)) in lines[0], proc.stderr

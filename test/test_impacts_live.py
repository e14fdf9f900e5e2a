"""Wheel impact records over DDS: sim_node's ~/wheel/impacts holds one record per wheel per passage over the
section, a wheel flat's record matches the offline run's true peak, and /diagnostics counts them."""

from __future__ import annotations

import re

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy")
from conftest import write_config  # noqa: E402

from fst_ros import topics  # noqa: E402
from fst_ros.live.impacts import COLUMNS  # noqa: E402
from fst_ros.model import simulate  # noqa: E402
from fst_ros.model.config import load_config  # noqa: E402
from fst_ros.model.system import TrackModel  # noqa: E402

WAIT = 240.0  # s of wall time: generous for a loaded 2-core machine
IMPACTS = topics.WHEEL_IMPACTS.name
OFFSETS = np.array([0.0, 2.5, 17.5, 20.0])  # the paper's 1/8 car axles (m from the rear axle)

# A short paper track (20 slabs, 26 m) crossed by one train: the front axle (wheel 3) at 20.5 m at t = 0 carries a
# 50 mm flat hitting at 22.0 m (t = 0.075 s) and one turn (2.90 m) later; the rear axle leaves the rail at 1.275 s.
FLAT = {"track.n_slabs": 20, "track.rail.modes": 18, "vehicle.speed": 20.0, "vehicle.start_position": 0.5,
        "vehicle.wheel_defects": [{"wheel": 3, "kind": "flat", "length": 0.05, "first_contact": 22.0}],
        "contact.law": "hertz", "solver.dt": 4e-5}
# A short endless line (16 slabs, 20.8 m section) with trains every 0.5 s at 50 m/s (test_endless's fast case:
# the 20 m trains 0.1 s = 5 m apart). The first train's front axle reaches the section at 1.2 s, 2.4 s of wall
# time at half real time: a lead for the probe's discovery on a loaded machine.
LINE = {"track.n_slabs": 16, "track.rail.modes": 14, "vehicle.speed": 50.0, "vehicle.start_position": -80.0}


def records(probe) -> np.ndarray:
    rows = [np.array(msg.data).reshape([d.size for d in msg.layout.dim]) for _, msg in probe.history[IMPACTS]]
    return np.concatenate(rows) if rows else np.zeros((0, len(COLUMNS)))


def diagnostics(probe) -> dict[str, str]:
    return {kv.key: kv.value for kv in probe.last["diagnostics"].status[0].values} if "diagnostics" in probe.last else {}


def run_node(venv_bin, ros_env, tmp_path, preset: str, overrides: dict, done, rate: str, extra: tuple[str, ...] = ()):
    from test_sim_node import Probe, SimProcess
    config = write_config(tmp_path / "config.yaml", overrides)
    # The probe's subscriptions exist before the node does, so they match its writers while it builds the model:
    # impact records are events (volatile), and the tests count the first train's.
    probe = Probe(extra=(IMPACTS,), depth=1000)
    process = SimProcess(venv_bin, ros_env, tmp_path, (f"preset:={preset}", f"config:={config}", "publish_rate:=50.0",
                                                       f"real_time_factor:={rate}", "visualization:=false", *extra), None)
    try:
        probe.spin_until(lambda: done(probe), WAIT, "the impact records")
    finally:
        code, output = process.stop()
        probe.node.destroy_node()
        rclpy.try_shutdown()
    assert "Traceback" not in output, output
    return probe


def test_a_wheel_flat_impact_record_matches_the_offline_true_peak(ros_env, venv_bin, tmp_path):
    probe = run_node(venv_bin, ros_env, tmp_path, "paper_fst", FLAT, rate="0.25",
                     done=lambda p: len(records(p)) >= 4 and int(diagnostics(p).get("impacts", "0")) >= 4)
    rows = records(probe)[:4]  # the first train's (the next one enters after the headway)
    msg = probe.history[IMPACTS][0][1]
    assert [d.label for d in msg.layout.dim] == ["impact", "|".join(COLUMNS)]
    # The page documents the wire (as test_views checks the pages of the streams): type and layout labels.
    from test_views import ticked, topic_pages
    _, rows_of_page, _ = topic_pages()[topics.absolute(IMPACTS)]
    assert ticked(rows_of_page["Type"])[0] == "std_msgs/msg/Float64MultiArray"
    assert re.findall(r"label `([^`]+)`", rows_of_page["Layout"]) == [d.label for d in msg.layout.dim]
    train, wheel, peak, x, ratio, t = rows.T
    # One record per wheel of the one train (train 0), each once.
    assert len(rows) == 4 and sorted(wheel) == [0, 1, 2, 3] and np.all(train == 0)
    flat = rows[wheel == 3][0]
    # The offline run while wheel 3 is on the rail (it leaves at 0.275 s; beyond the rail's end its flat hits the rigid
    # ground at 0.365 s, which the summary's whole-run peak of a finite rail counts and a record of the section not).
    offline = simulate.summary(simulate.run(load_config(preset="paper_fst", overrides={**FLAT, "solver.duration": 0.3})))
    assert flat[2] == pytest.approx(offline["contact_force_max_whole_run"], rel=0.02)
    # At one of the two impacts, and where the front axle was at that time (20.5 m + 20 m/s t).
    assert min(abs(flat[3] - 22.0), abs(flat[3] - 24.9)) < 0.15
    assert flat[3] == pytest.approx(20.5 + 20.0 * flat[5], abs=1e-6)
    static = TrackModel(load_config(preset="paper_fst", overrides=FLAT)).static_wheel_load
    assert np.allclose(ratio, peak / static, rtol=1e-12) and flat[4] > 2.0
    assert np.all((ratio[wheel != 3] > 0.9) & (ratio[wheel != 3] < 1.5))  # the round wheels: near their static load
    # /diagnostics: the count and the largest record of those it counts (the next train's flat hits too).
    diag = diagnostics(probe)
    counted = records(probe)[: int(diag["impacts"])]
    assert len(counted) == int(diag["impacts"])
    best = counted[np.argmax(counted[:, 2])]
    assert float(diag["impact_max_force_n"]) == pytest.approx(best[2], rel=1e-5)
    assert float(diag["impact_max_ratio"]) == pytest.approx(best[4], rel=1e-5)
    assert (int(diag["impact_max_wheel"]), int(diag["impact_max_train"])) == (3, int(best[0]))


def test_one_record_per_wheel_per_passage_on_the_endless_line(ros_env, venv_bin, tmp_path):
    def done(p):
        passages = int(diagnostics(p).get("passages", "0"))
        return passages >= 3 and diagnostics(p).get("impacts") == str(len(records(p)))

    probe = run_node(venv_bin, ros_env, tmp_path, "line_fst", LINE, rate="0.5", done=done, extra=("headway:=0.1",))
    rows = records(probe)
    train, wheel, peak, x, ratio, t = rows.T
    keys = list(zip(train.astype(int), wheel.astype(int), strict=True))
    assert len(set(keys)) == len(keys), "a wheel reported twice in one passage"
    passed = sorted(set(train.astype(int)))
    assert passed[:3] == [0, 1, 2]
    for n in passed[:3]:  # the trains that have left the section: every wheel once
        assert sorted(wheel[train == n]) == [0, 1, 2, 3], n
        # x on the section, and where wheel j of the train was at t: rear axle + its offset, the train at 50 m/s.
        mine = train == n
        assert np.all((x[mine] > 0.0) & (x[mine] < 20.8))
        assert np.ptp(x[mine] - 50.0 * t[mine] - OFFSETS[wheel[mine].astype(int)]) < 1e-6
    assert np.all((ratio > 0.8) & (ratio < 1.3))  # a smooth rail: near the static wheel load
    # Trains every (20 m + 50 m/s 0.1 s) / 50 m/s = 0.5 s: wheel j of train n+1 peaks about 0.5 s after train n's.
    for j in range(4):
        tj = [t[(train == n) & (wheel == j)][0] for n in passed[:3]]
        assert np.all(np.abs(np.diff(tj) - 0.5) < 0.3), tj

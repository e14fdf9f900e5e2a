"""The Rerun views of the monitoring topics (fst_ros/record/monitor_views.py), fed the messages in the shape sim_node
publishes them (docs/MONITORING.md, msg_docs): every sensor sample at its own time, band levels as bar charts named by
layout/sensors, the force peaks, the impact records; read back with Rerun's own reader and checked by `rerun rrd
verify`; fst-replay of a bag of the same messages gives the same entities; and the contact forces of a longer
train (a live `cars` change) are drawn, not skipped."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest

rr = pytest.importorskip("rerun")
from recording_helpers import rrd_rows  # noqa: E402
from rerun.chunk import RrdReader  # noqa: E402

from fst_ros import topics  # noqa: E402
from fst_ros.record import rerun_views  # noqa: E402

NS = "/fst_sim"
RATE = 2000.0  # Hz: sensor a
SET = 0.02  # s: a set every 20 ms of simulation (publish_rate 50 at real time)
SENSORS = [{"name": "acc_mid", "kind": "acceleration", "on": "slab", "x": 52.0, "wheel": None, "rate": RATE, "noise": 0.0,
            "seed": 1, "lowpass": None},
           {"name": "clip_30", "kind": "clip_force", "on": "rail", "x": 30.0, "wheel": None, "rate": 1000.0, "noise": 0.0,
            "seed": 2, "lowpass": None}]
NOMINAL = np.array([1, 1.25, 1.6, 2, 2.5, 3.15, 4, 5, 6.3, 8, 10, 12.5, 16, 20, 25, 31.5, 40, 50, 63, 80, 100, 125, 160,
                    200, 250, 315, 400, 500, 630, 800])
EXACT = 1000.0 * 10.0 ** (np.arange(-30, 0) / 10.0)  # IEC 61260-1 base-10 centres, 1 Hz to 800 Hz


def messages(seconds: float, wheels=lambda t: 32):
    """(topic, t, data, dims) in the order and shape sim_node sends them: per set the streams, then the batches."""
    yield f"{NS}/layout/sensors", 0.0, json.dumps(SENSORS), None
    yield f"{NS}/layout/band_centres", 0.0, np.column_stack([EXACT, NOMINAL]).ravel(), [("band", 30), ("exact|nominal", 2)]
    done = {s["name"]: 0 for s in SENSORS}
    for k in range(1, round(seconds / SET) + 1):
        t = k * SET
        n = wheels(t)
        contact = 60e3 + 1e3 * np.sin(np.arange(n) + t)
        yield f"{NS}/wheel/contact_force", t, contact, [("wheel", n)]
        yield f"{NS}/wheel/contact_force_peak", t, np.column_stack([contact + 5e3, contact - 5e3]).ravel(), [("wheel", n), ("max|min", 2)]
        yield f"{NS}/clip/force_peak", t, np.tile([20e3, -1e3], 160), [("clip", 160), ("max|min", 2)]
        state = np.zeros((n, 7))
        state[:, 0] = np.arange(n) * 2.5
        yield f"{NS}/vehicle/state", t, state.ravel(), [("wheel", n), (topics.VEHICLE_STATE.labels[1], 7)]
        yield f"{NS}/vehicle/body_state", t, np.full(n // 4 * 6, np.nan), [("car", n // 4), (topics.BODY_STATE.labels[1], 6)]
        for sensor in SENSORS:  # the samples k / rate in (t - SET, t]
            rate, name = sensor["rate"], sensor["name"]
            last = int(np.floor(t * rate + 1e-9))
            ts = np.arange(done[name] + 1, last + 1) / rate
            done[name] = last
            yield f"{NS}/sensors/{name}", t, np.column_stack([ts, np.sin(2 * np.pi * 40 * ts)]).ravel(), [("sample", ts.size), ("t|value", 2)]
        if k % 25 == 0:  # the band levels, twice a second of simulation; NaN above the 1 kHz sensor's Nyquist
            levels = np.vstack([np.linspace(60, 90, 30), np.r_[np.linspace(100, 110, 26), [np.nan] * 4]])
            yield f"{NS}/sensors/bands", t, levels.ravel(), [("sensor", 2), ("band", 30)]
        if k == 40:
            yield f"{NS}/wheel/impacts", t, np.array([[0, 3, 244759.0, 22.07, 3.63, 0.078], [0, 2, 90160.0, 19.57, 1.34, 0.079]]).ravel(), \
                [("impact", 2), ("train|wheel|peak_force|x|ratio|t", 6)]


def feed(path, stream) -> rerun_views.TrackViews:
    rec = rerun_views.open_stream(path).rec
    views = rerun_views.TrackViews(rec)
    for topic, t, data, dims in stream:
        views.add(topic, t, data, dims)
    views.close()
    return views


def sensor_times(path, entity: str) -> np.ndarray:
    """The sim_time of every row of ``entity``, read with Rerun's chunk reader."""
    out = []
    for chunk in RrdReader(str(path)).stream():
        if chunk.entity_path == entity and not chunk.is_static:
            out.append(chunk.to_record_batch().column("sim_time").to_numpy())
    return np.sort(np.concatenate(out)).astype("timedelta64[ns]").astype(np.int64) * 1e-9


def verify(path) -> None:
    result = subprocess.run([os.path.join(os.path.dirname(sys.executable), "rerun"), "rrd", "verify", str(path)],
                            capture_output=True, text=True, timeout=120, env=dict(os.environ, RERUN_ANALYTICS="off"))
    assert result.returncode == 0, result.stdout + result.stderr


def test_monitoring_topics_become_sensor_series_band_charts_peaks_and_impacts(tmp_path):
    path = tmp_path / "monitor.rrd"
    views = feed(path, messages(1.0))
    verify(path)
    rows = rrd_rows(path)
    # Every sample at its own time: 2000 rows over 1 s for the 2 kHz sensor, 1000 for the 1 kHz one.
    assert rows["/monitor/sensors/acc_mid"] == 2000 and rows["/monitor/sensors/clip_30"] == 1000
    np.testing.assert_allclose(sensor_times(path, "/monitor/sensors/acc_mid"), np.arange(1, 2001) / RATE, atol=1e-9)
    # A bar chart per sensor, named by layout/sensors, one per bands message.
    assert rows["/monitor/bands/acc_mid"] == 2 and rows["/monitor/bands/clip_30"] == 2
    assert rows["/monitor/peaks/clip"] == 50 and rows["/monitor/wheels/peak"] == 50
    assert rows["/monitor/wheels/impacts"] == 2 and rows["/monitor/impact_log"] == 2
    assert views.monitor.shown().sensors == ("acc_mid", "clip_30") and views.monitor.shown().impacts
    np.testing.assert_allclose(sensor_times(path, "/monitor/wheels/impacts"), [0.078, 0.079], atol=1e-9)


def chunk_counts(path) -> dict[str, int]:
    """Chunks per entity on sim_time, read with Rerun's chunk reader."""
    counts: dict[str, int] = {}
    for chunk in RrdReader(str(path)).stream():
        if not chunk.is_static and "sim_time" in chunk.timeline_names:
            counts[chunk.entity_path] = counts.get(chunk.entity_path, 0) + 1
    return counts


def test_a_full_buffer_is_sent_alone_so_each_chunk_holds_a_whole_batch(tmp_path):
    """The SDK keeps an entry per chunk of the .rrd (for its footer) until the recording ends (msg_docs/recording.md,
    "Memory over hours"): an entity's full buffer is sent on its own, not with every other entity's few rows, so an
    entity has its rows / batch size chunks, rounded up (the last one sent at close)."""
    path = tmp_path / "batches.rrd"
    feed(path, messages(30.0))
    verify(path)
    rows, chunks = rrd_rows(path), chunk_counts(path)
    assert rows["/series/contact_force"] == 1500 and rows["/monitor/sensors/acc_mid"] == 60000
    batch = rerun_views.TrackViews.SERIES_BATCH
    for entity in ("/series/contact_force", "/monitor/wheels/peak", "/monitor/peaks/clip"):
        assert chunks[entity] == -(-rows[entity] // batch), (entity, chunks[entity], rows[entity])
    batch = rerun_views.MonitorViews.SAMPLE_BATCH  # a batch is sent once it holds at least this many samples
    for entity in ("/monitor/sensors/acc_mid", "/monitor/sensors/clip_30"):
        assert chunks[entity] == -(-rows[entity] // batch), (entity, chunks[entity], rows[entity])


def test_the_monitoring_panels_are_there_only_with_their_data(tmp_path):
    path = tmp_path / "plain.rrd"
    plain = (m for m in messages(0.2) if "sensors" not in m[0] and "peak" not in m[0] and "impacts" not in m[0])
    views = feed(path, plain)
    assert views.monitor.shown() == rerun_views.Shown()
    assert not any(entity.startswith("/monitor") for entity in rrd_rows(path))


def test_a_longer_train_is_drawn_not_skipped(tmp_path):
    """32 wheels, then (a live `cars` change) 40: every contact-force row is drawn, of either length."""
    path = tmp_path / "cars.rrd"
    views = feed(path, messages(1.0, wheels=lambda t: 32 if t < 0.5 else 40))  # add raises for a row it skips
    assert views._n_wheels == 40
    verify(path)
    assert rrd_rows(path)["/series/contact_force"] == 50 and rrd_rows(path)["/monitor/wheels/peak"] == 50
    # A foreign row (neither the vehicle's wheel count nor a whole number of cars) is still refused.
    rec = rerun_views.open_stream(tmp_path / "odd.rrd").rec
    odd = rerun_views.TrackViews(rec)
    for topic, t, data, dims in messages(0.1):
        odd.add(topic, t, data, dims)
    odd.add(f"{NS}/layout/band_centres", 0.2, np.zeros(0), [("band", 0), ("exact|nominal", 2)])  # no sensors: no bands
    with pytest.raises(rerun_views.OddMessageError, match="values, expected one per wheel"):
        odd.add(f"{NS}/wheel/contact_force", 0.2, np.ones(33), [("wheel", 33)])
    odd.close()


def test_a_live_train_length_change_is_recorded_into_the_views_without_a_skip(ros_env, venv_bin, tmp_path):
    """sim_node on a short endless line with a 2 kHz sensor, the recorder writing bag and .rrd; `cars` 1 -> 2 live: the
    next trains have 24 wheel slots instead of 16 (3 slots of 8 wheels on this 20.8 m section, 4 of 4 before), and the
    recorder's views draw every contact-force row of both, every sensor sample, every impact record; fst-replay of
    the bag gives the same rows."""
    pytest.importorskip("rclpy")
    from conftest import end_process
    from test_sim_node import Probe, SimProcess

    config = tmp_path / "line.yaml"
    config.write_text("track: {n_slabs: 16, rail: {modes: 14}}\nvehicle: {speed: 50.0, start_position: -30.0}\n"
                      "sensors: [{name: acc_mid, kind: acceleration, on: slab, x: 10.0, rate: 2000.0}]\n")
    sim = SimProcess(venv_bin, ros_env, tmp_path, ("preset:=line_fst", f"config:={config}", "headway:=0.1",
                                                   "real_time_factor:=0.5", "visualization:=false"), None)
    bag, rrd = tmp_path / "bag", tmp_path / "run.rrd"
    log = open(tmp_path / "rec.log", "w")  # noqa: SIM115
    recorder = subprocess.Popen([str(venv_bin / "recorder_node"), "-o", str(bag), "--rrd", str(rrd)], env=ros_env,
                                stdout=log, stderr=subprocess.STDOUT)
    probe = Probe(extra=("wheel/impacts",), depth=1000)
    try:
        probe.wait_ready()
        # The recorder subscribes to each topic as it discovers it, and each subscription matches on its own: wait
        # for the three whose rows are counted below, or the first trains' records may come before it listens.
        # Subscribers wanted: the recorder, and the probe on the two it subscribes to itself.
        watched = {f"{NS}/wheel/contact_force": 2, f"{NS}/wheel/impacts": 2, f"{NS}/sensors/acc_mid": 1}
        probe.spin_until(lambda: all(probe.node.count_subscribers(t) >= n for t, n in watched.items()), 120.0,
                         "the recorder")
        probe.spin_for(1.0)
        assert probe.set_parameter("cars", 2.0)[0]
        sizes = lambda: [len(m.data) for _, m in probe.history["wheel/contact_force"]]  # noqa: E731
        # Until a two-car train's wheels (4-7 of a train) have left the section: records while the recorder records.
        records = lambda: [np.asarray(m.data).reshape(-1, 6) for _, m in probe.history["wheel/impacts"]]  # noqa: E731
        probe.spin_until(lambda: sizes().count(24) >= 50 and any((r[:, 1] >= 4).any() for r in records()), 240.0,
                         "the two-car trains' impact records")
        assert sizes()[0] == 16
    finally:
        code = end_process(recorder)
        log.close()
        sim.stop()
        probe.node.destroy_node()
        import rclpy
        rclpy.try_shutdown()
    output = (tmp_path / "rec.log").read_text()
    assert code == 0 and "skipped" not in output, output
    verify(rrd)
    from rosbags.highlevel import AnyReader
    with AnyReader([bag]) as reader:
        def decoded(topic):
            conns = [c for c in reader.connections if c.topic == f"{NS}/{topic}"]
            return [np.asarray(reader.deserialize(raw, c.msgtype).data) for c, _, raw in reader.messages(connections=conns)]
        lengths = [len(data) for data in decoded("wheel/contact_force")]
        samples = sum(len(data) // 2 for data in decoded("sensors/acc_mid"))
        impacts = sum(len(data) // 6 for data in decoded("wheel/impacts"))
        peaks = len(decoded("wheel/contact_force_peak"))
        bands = len(decoded("sensors/bands"))
    assert set(lengths) == {16, 24}
    rows = rrd_rows(rrd)
    assert rows["/series/contact_force"] == len(lengths)  # every row of both trains drawn
    assert rows["/monitor/wheels/peak"] == peaks
    assert rows["/monitor/sensors/acc_mid"] == samples >= 500  # every sample (2 kHz) the bag has
    assert rows["/monitor/wheels/impacts"] == impacts >= 4  # at least the first train's wheels, one record each
    assert rows["/monitor/bands/acc_mid"] == bands >= 1  # the band levels, named by layout/sensors
    replayed = tmp_path / "replayed.rrd"
    out = subprocess.run([venv_bin / "fst-replay", bag, "--rrd", replayed, "--no-progress"], capture_output=True, text=True,
                         timeout=240)
    assert out.returncode == 0 and "skipped" not in out.stderr, out.stdout + out.stderr
    verify(replayed)
    assert rrd_rows(replayed) == rows

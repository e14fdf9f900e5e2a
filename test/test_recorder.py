"""recorder_node against a live sim_node (separate processes), read back with independent readers.

Bags are read with rosbags' AnyReader, .rrd files checked with `rerun rrd verify` and read with
rerun's own chunk reader; the test's own rclpy subscriber is the reference for the values.
"""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import end_process
from recording_helpers import Browser, chromium, rrd_rows

from fst_ros.model.config import load_config
from fst_ros.model.system import TrackModel

pytest.importorskip("rclpy")
pytest.importorskip("rosbags")

NS = "/fst_sim"
FLOAT_ARRAY = "std_msgs/msg/Float64MultiArray"
DOCUMENTED = {
    f"{NS}/rail/deflection": FLOAT_ARRAY,
    f"{NS}/slab/deflection": FLOAT_ARRAY,
    f"{NS}/clip/force": FLOAT_ARRAY,
    f"{NS}/bearing/force": FLOAT_ARRAY,
    f"{NS}/wheel/contact_force": FLOAT_ARRAY,
    f"{NS}/vehicle/state": FLOAT_ARRAY,
    f"{NS}/vehicle/body_state": FLOAT_ARRAY,
    f"{NS}/clip/force_peak": FLOAT_ARRAY,
    f"{NS}/bearing/force_peak": FLOAT_ARRAY,
    f"{NS}/wheel/contact_force_peak": FLOAT_ARRAY,
    f"{NS}/wheel/impacts": FLOAT_ARRAY,
    f"{NS}/layout/rail_x": FLOAT_ARRAY,
    f"{NS}/layout/slab_x": FLOAT_ARRAY,
    f"{NS}/layout/clip_x": FLOAT_ARRAY,
    f"{NS}/layout/bearing_x": FLOAT_ARRAY,
    f"{NS}/layout/irregularity": FLOAT_ARRAY,
    f"{NS}/layout/faults": FLOAT_ARRAY,
    # The sensors' layouts and band levels exist without sensors too (nothing on sensors/bands then).
    f"{NS}/layout/sensors": "std_msgs/msg/String",
    f"{NS}/layout/band_centres": FLOAT_ARRAY,
    f"{NS}/sensors/bands": FLOAT_ARRAY,
    f"{NS}/view/markers": "visualization_msgs/msg/MarkerArray",
    f"{NS}/view/rail": "sensor_msgs/msg/PointCloud2",
    f"{NS}/view/slab": "sensor_msgs/msg/PointCloud2",
    f"{NS}/view/clips": "sensor_msgs/msg/PointCloud2",
    f"{NS}/view/bearings": "sensor_msgs/msg/PointCloud2",
    "/clock": "rosgraph_msgs/msg/Clock",
    "/diagnostics": "diagnostic_msgs/msg/DiagnosticArray",
}
PUBLISH_RATE = 50.0  # Hz, sim_node's default
WAIT = 60.0  # s: generous bound for any wait on the shared 2-core machine (a failure, not a pause)


class Listener:
    """The test's own subscriber (rail deflection and /clock), spun on a background thread."""

    def __init__(self) -> None:
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from rosgraph_msgs.msg import Clock
        from std_msgs.msg import Float64MultiArray

        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node("recorder_test_listener", context=self.context)
        qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        self.rail: list[np.ndarray] = []
        self.clock_ns: list[int] = []
        self.node.create_subscription(Float64MultiArray, f"{NS}/rail/deflection", lambda m: self.rail.append(np.array(m.data)), qos)
        self.node.create_subscription(Clock, "/clock", lambda m: self.clock_ns.append(m.clock.sec * 10**9 + m.clock.nanosec), qos)
        from diagnostic_msgs.msg import DiagnosticArray

        self.recorder_status: list = []  # fst_recorder's own DiagnosticStatus messages
        self.node.create_subscription(
            DiagnosticArray, "/diagnostics", lambda m: self.recorder_status.extend(s for s in m.status if s.name == "fst_recorder"), qos
        )
        self._publishers: dict = {}
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._thread = threading.Thread(target=self.executor.spin, daemon=True)
        self._thread.start()

    def wait(self, condition, what: str, timeout: float = WAIT) -> None:
        deadline = time.monotonic() + timeout
        while not condition():
            if time.monotonic() > deadline:
                raise AssertionError(f"timed out waiting for {what}")
            time.sleep(0.05)

    def publish(self, topic: str, msg) -> None:
        """Publish ``msg`` on ``topic`` from the test (reliable, like fst_sim), waiting for the recorder to match."""
        from rclpy.qos import QoSProfile, ReliabilityPolicy

        if topic not in self._publishers:
            self._publishers[topic] = self.node.create_publisher(type(msg), topic, QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
            self.wait(lambda: self._publishers[topic].get_subscription_count() >= 1, f"the recorder subscribed to the test's {topic} publisher")
        self._publishers[topic].publish(msg)

    def subscribers(self, topic: str) -> int:
        return self.node.count_subscribers(topic)

    def publishers(self, topic: str) -> int:
        return self.node.count_publishers(topic)

    def close(self) -> None:
        self.executor.shutdown(timeout_sec=2.0)
        self.node.destroy_node()
        self.context.try_shutdown()
        self._thread.join(timeout=5.0)


@contextlib.contextmanager
def process(args: list, env: dict, log: Path):
    """A child process that is always ended (SIGINT, then SIGKILL), also when the test fails."""
    with open(log, "wb") as out:
        proc = subprocess.Popen([str(a) for a in args], env=env, stdout=out, stderr=subprocess.STDOUT)
        try:
            yield proc
        finally:
            end_process(proc)


@contextlib.contextmanager
def live_recording(ros_env, venv_bin: Path, tmp_path: Path, extra: tuple = (), bag: Path | None = None, rrd: Path | None = None):
    """sim_node + the test's listener + recorder_node, all discovered; yields (listener, recorder, bag, rrd)."""
    bag, rrd = bag or tmp_path / "run", rrd or tmp_path / "run.rrd"
    outputs = ["-o", bag] + (["--rrd", rrd] if "--no-rrd" not in extra else [])
    listener = Listener()
    try:
        with process([venv_bin / "sim_node"], ros_env, tmp_path / "sim.log"):
            listener.wait(lambda: len(listener.clock_ns) > 0, "sim_node's first /clock")
            with process([venv_bin / "recorder_node", *outputs, *extra], ros_env, tmp_path / "rec.log") as rec:
                def recorder_subscribed() -> bool:
                    mine = {f"{NS}/rail/deflection", "/clock"}
                    return all(listener.subscribers(t) >= 1 + (t in mine) for t in DOCUMENTED)

                listener.wait(recorder_subscribed, "recorder subscriptions on every documented topic")
                yield listener, rec, bag, rrd
    finally:
        listener.close()


def record_for(listener: Listener, sim_seconds: float) -> None:
    start = len(listener.clock_ns)
    listener.wait(lambda: len(listener.clock_ns) - start >= sim_seconds * PUBLISH_RATE, f"{sim_seconds} s of simulation")


def stop(proc: subprocess.Popen, signum: int) -> int:
    proc.send_signal(signum)
    return proc.wait(timeout=WAIT)


def read_bag(path: Path):
    from rosbags.highlevel import AnyReader

    with AnyReader([path]) as reader:
        conns = {c.topic: c for c in reader.connections}
        messages: dict[str, list] = {t: [] for t in conns}
        for conn, timestamp, raw in reader.messages():
            messages[conn.topic].append((timestamp, reader.deserialize(raw, conn.msgtype)))
    return conns, messages


def assert_file_order_and_rosbag2_record(bag: Path) -> None:
    """Read the .mcap in file order with the mcap package's own reader: log times never go back;
    the ``rosbag2`` metadata record is there, as rosbag2_storage_mcap writes it, and says what metadata.yaml says."""
    import yaml
    from mcap.reader import make_reader

    (mcap,) = bag.glob("*.mcap")
    with open(mcap, "rb") as stream:
        reader = make_reader(stream)
        times = [message.log_time for _, _, message in reader.iter_messages(log_time_order=False)]
        records = [m for m in reader.iter_metadata() if m.name == "rosbag2"]
    assert len(times) > 100
    assert np.all(np.diff(times) >= 0), "log times go back in file order"
    assert records and set(records[-1].metadata) == {"serialized_metadata"}
    inside = yaml.safe_load(records[-1].metadata["serialized_metadata"])
    beside = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert inside == beside
    assert inside["message_count"] == len(times)


def mcap_check_problems(venv_bin: Path, mcap: Path) -> dict[str, str]:
    """``rerun mcap check --full``: topic -> the issues of every row it marks PROBLEM."""
    result = subprocess.run([venv_bin / "rerun", "mcap", "check", "--full", mcap], capture_output=True, text=True, timeout=WAIT,
                            env=dict(os.environ, RERUN_ANALYTICS="off"))
    assert result.returncode == 0, result.stdout + result.stderr
    problems = {}
    for line in result.stdout.splitlines():
        fields = line.split(maxsplit=4)
        if fields and fields[0] == "PROBLEM":
            problems[fields[3]] = fields[4] if len(fields) > 4 else ""
    return problems


def rewritten_by_rosbags(bag: Path, topics: list[str], out: Path) -> Path:
    """The messages of ``topics`` written again by rosbags' own rosbag2 writer (an independent one)."""
    from rosbags.highlevel import AnyReader
    from rosbags.rosbag2 import StoragePlugin, Writer

    with AnyReader([bag]) as reader, Writer(out, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        chosen = [c for c in reader.connections if c.topic in topics]
        made = {c.id: writer.add_connection(c.topic, c.msgtype, typestore=reader.typestore) for c in chosen}
        for conn, timestamp, raw in reader.messages(connections=chosen):
            writer.write(made[conn.id], timestamp, raw)
    return next(out.glob("*.mcap"))


def rrd_verify(venv_bin: Path, path: Path) -> subprocess.CompletedProcess:
    return subprocess.run([venv_bin / "rerun", "rrd", "verify", path], capture_output=True, text=True, timeout=WAIT)


def contiguous_in(needle: list[np.ndarray], haystack: list[np.ndarray]) -> bool:
    """``needle`` occurs as a contiguous run of ``haystack`` (exact values)."""
    for start in range(len(haystack) - len(needle) + 1):
        if all(np.array_equal(a, b) for a, b in zip(needle, haystack[start : start + len(needle)], strict=True)):
            return True
    return False


def test_live_bag_has_documented_topics_and_the_values_received(ros_env, venv_bin, tmp_path):
    with live_recording(ros_env, venv_bin, tmp_path) as (listener, rec, bag, rrd):
        record_for(listener, 2.0)
        code = stop(rec, signal.SIGINT)
    log = (tmp_path / "rec.log").read_text()
    assert code == 0, log
    assert "Traceback" not in log

    conns, messages = read_bag(bag)
    assert {t: c.msgtype for t, c in conns.items()} == DOCUMENTED
    assert conns[f"{NS}/layout/rail_x"].ext.offered_qos_profiles[0].durability.name == "TRANSIENT_LOCAL"
    assert conns[f"{NS}/rail/deflection"].ext.offered_qos_profiles[0].reliability.name == "RELIABLE"

    clocks = [m.clock.sec * 10**9 + m.clock.nanosec for _, m in messages["/clock"]]

    # /diagnostics has one time base, simulation time: fst_sim's statuses and the recorder's own.
    stamps = {}
    for _, m in messages["/diagnostics"]:
        for status in m.status:
            stamps.setdefault(status.name, []).append(m.header.stamp.sec * 10**9 + m.header.stamp.nanosec)
    assert {"fst_sim: simulation", "fst_recorder"} <= set(stamps), stamps.keys()
    for name, values in stamps.items():
        assert all(0 <= v <= clocks[-1] + 10**9 for v in values), (name, values)  # never wall-clock time (~1.8e18 ns)
    # In the bag's order the header stamps never go back (the recorder's statuses are written at the /clock they
    # carry), and each of the recorder's statuses is there once (not again from its own /diagnostics subscription).
    order = [m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for _, m in messages["/diagnostics"]]
    assert order == sorted(order), order
    own = [(t, {kv.key: kv.value for kv in s.values}["messages written"]) for t, m in messages["/diagnostics"]
           for s in m.status if s.name == "fst_recorder"]
    assert len(set(own)) == len(own), own

    # Rerun's own check of the file: nothing on any topic but the PointCloud2 views, whose rows its
    # decoder reports as unordered chunks in any bag (the same report for the same messages written by rosbags).
    (mcap,) = bag.glob("*.mcap")
    problems = mcap_check_problems(venv_bin, mcap)
    clouds = sorted(t for t, c in conns.items() if c.msgtype == "sensor_msgs/msg/PointCloud2")
    assert set(problems) <= set(clouds), problems
    independent = mcap_check_problems(venv_bin, rewritten_by_rosbags(bag, clouds, tmp_path / "clouds_by_rosbags"))
    assert {t: "unordered chunks" in p for t, p in problems.items()} == {t: "unordered chunks" in independent[t] for t in problems}

    # sim_node publishes one set of profiles and one /clock per tick, at publish_rate of wall time.
    # At least the 2 s of ticks the test waited for, and exactly the ticks the test's subscriber saw
    # in that span: a contiguous run of its /clock values, none missing, none extra.
    assert len(clocks) >= 2.0 * PUBLISH_RATE - 3
    first = listener.clock_ns.index(clocks[0])
    assert listener.clock_ns[first : first + len(clocks)] == clocks
    for topic in ("rail/deflection", "slab/deflection", "clip/force", "bearing/force", "wheel/contact_force", "vehicle/state"):
        times = [t for t, _ in messages[f"{NS}/{topic}"]]
        # Each of the recorder's subscriptions matches its publisher on its own, a few ticks apart on a quiet machine
        # and up to a few hundred ms on a loaded one: every topic is in the bag for most of the recording.
        assert len(times) >= len(clocks) // 2, (topic, len(times), len(clocks))
        # No tick lost in between, and each message stamped with its own tick's /clock:
        ticks = [c for c in clocks if times[0] <= c <= times[-1]]
        assert [t for t in times if t <= clocks[-1]] == ticks, topic
    for topic in ("rail_x", "slab_x", "clip_x", "bearing_x"):
        assert len(messages[f"{NS}/layout/{topic}"]) == 1
    assert_file_order_and_rosbag2_record(bag)

    # Log times are simulation times: each /clock at its own value, each profile at its tick's clock.
    assert [t for t, _ in messages["/clock"]] == clocks
    rail_times = [t for t, _ in messages[f"{NS}/rail/deflection"]]
    assert set(rail_times[:-1]) <= set(clocks)
    # Decoded values equal what the test's own subscriber received (a contiguous run of it).
    rail = [np.asarray(m.data) for _, m in messages[f"{NS}/rail/deflection"]]
    assert rail and contiguous_in(rail, listener.rail)
    assert rail[0].size == messages[f"{NS}/layout/rail_x"][0][1].data.size

    result = rrd_verify(venv_bin, rrd)
    assert result.returncode == 0, result.stdout + result.stderr
    rows = rrd_rows(rrd)
    assert rows["/series/midpoint/rail"] == len(rail)
    assert rows["/series/contact_force"] == len(messages[f"{NS}/wheel/contact_force"])
    assert 0 < rows["/track/deflection/rail"] <= len(rail)

    # The replay of this bag shows the same entities and the same number of profile frames.
    replayed = tmp_path / "replayed.rrd"
    out = subprocess.run([venv_bin / "fst-replay", bag, "--rrd", replayed], capture_output=True, text=True, timeout=WAIT)
    assert out.returncode == 0, out.stdout + out.stderr
    result = rrd_verify(venv_bin, replayed)
    assert result.returncode == 0, result.stdout + result.stderr
    assert rrd_rows(replayed) == rows


def test_sigterm_leaves_a_complete_bag(ros_env, venv_bin, tmp_path):
    with live_recording(ros_env, venv_bin, tmp_path) as (listener, rec, bag, rrd):
        record_for(listener, 1.5)
        code = stop(rec, signal.SIGTERM)
    assert code == 0, (tmp_path / "rec.log").read_text()
    conns, messages = read_bag(bag)
    import yaml

    info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    counted = {e["topic_metadata"]["name"]: e["message_count"] for e in info["topics_with_message_count"]}
    assert counted == {t: len(m) for t, m in messages.items()}
    assert info["message_count"] == sum(counted.values()) > 0
    assert rrd_verify(venv_bin, rrd).returncode == 0


def test_sigkill_bag_replays_to_within_a_second_of_the_kill(ros_env, venv_bin, tmp_path):
    with live_recording(ros_env, venv_bin, tmp_path) as (listener, rec, bag, rrd):
        record_for(listener, 3.0)
        rec.kill()
        rec.wait(timeout=WAIT)
        killed_at = listener.clock_ns[-1] * 1e-9  # the simulation time when the recorder died
    replayed = tmp_path / "killed.rrd"
    out = subprocess.run([venv_bin / "fst-replay", bag, "--rrd", replayed], capture_output=True, text=True, timeout=WAIT)
    assert out.returncode == 3, out.stdout + out.stderr  # replayed, but the bag is damaged
    assert "stopped at byte" in out.stderr
    assert rrd_verify(venv_bin, replayed).returncode == 0

    from rerun.chunk import RrdReader

    times = []
    for chunk in RrdReader(str(replayed)).stream():
        if chunk.entity_path == "/series/midpoint/rail" and not chunk.is_static:
            times += chunk.to_record_batch().column("sim_time").cast("int64").to_pylist()
    assert times
    # Chunks are flushed every second of wall time (real_time_factor 1): allow the writer's lag on a busy machine.
    assert killed_at - max(times) * 1e-9 <= 1.6


def float_array(values, *dims):
    from std_msgs.msg import Float64MultiArray, MultiArrayDimension

    msg = Float64MultiArray(data=[float(v) for v in values])
    msg.layout.dim = [MultiArrayDimension(label=label, size=size, stride=size) for label, size in dims]
    return msg


def test_foreign_messages_are_skipped_reported_and_recording_goes_on(ros_env, venv_bin, tmp_path):
    contact, state = f"{NS}/wheel/contact_force", f"{NS}/vehicle/state"
    with live_recording(ros_env, venv_bin, tmp_path) as (listener, rec, bag, rrd):
        record_for(listener, 0.5)
        for _ in range(3):  # 3 values on a topic of one value per wheel slot, and a vehicle state without a layout
            listener.publish(contact, float_array([1.0, 2.0, 3.0], ("wheel", 3)))
        listener.publish(state, float_array([1.0, 2.0]))
        foreign_at = listener.clock_ns[-1]

        def warned() -> bool:
            last = listener.recorder_status[-1] if listener.recorder_status else None
            return last is not None and last.level == b"\x01" and {kv.key: kv.value for kv in last.values}.get("skipped") == "4"

        listener.wait(warned, "fst_recorder's WARN status counting the 4 skipped messages")
        record_for(listener, 1.0)  # recording goes on
        code = stop(rec, signal.SIGINT)
    log = (tmp_path / "rec.log").read_text()
    assert code == 0, log
    assert "Traceback" not in log
    assert f"{contact}: message skipped by the Rerun views" in log
    values = {kv.key: kv.value for kv in listener.recorder_status[-1].values}
    wheels = TrackModel(load_config(preset="line_fst")).n_wheels  # sim_node's default: 8 train slots x 4 wheels
    assert values[f"skipped {contact}"].startswith(f"3 (last: 3 values, expected one per wheel ({wheels}))")
    assert values[f"skipped {state}"].startswith("1 ")

    conns, messages = read_bag(bag)  # the bag keeps what was on the wire, foreign messages included
    sizes = [m.data.size for _, m in messages[contact]]
    assert sizes.count(3) == 3
    # Still recording a second of ticks later (in ticks: a loaded machine runs the simulation below real time).
    assert sum(t > foreign_at for t, _ in messages[contact]) >= PUBLISH_RATE // 2
    assert rrd_verify(venv_bin, rrd).returncode == 0
    assert rrd_rows(rrd)["/series/contact_force"] == len(sizes) - 3

    replayed = tmp_path / "replayed.rrd"
    out = subprocess.run([venv_bin / "fst-replay", bag, "--rrd", replayed], capture_output=True, text=True, timeout=WAIT)
    assert out.returncode == 0, out.stdout + out.stderr
    assert f"skipped 3 message(s) on {contact}" in out.stderr
    assert f"skipped 1 message(s) on {state}" in out.stderr
    assert rrd_rows(replayed) == rrd_rows(rrd)


@contextlib.contextmanager
def mounted_tmpfs(path: Path, options: str):
    """A tmpfs mounted at ``path`` for the test (needs root and mount rights; skipped otherwise)."""
    path.mkdir()
    result = subprocess.run(["mount", "-t", "tmpfs", "-o", options, "tmpfs", str(path)], capture_output=True, text=True)
    if result.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here ({result.stderr.strip() or 'mount failed'})")
    try:
        yield path
    finally:
        subprocess.run(["umount", "-l", str(path)], check=False)


def test_full_disk_ends_the_recording_at_once_with_a_readable_bag(ros_env, venv_bin, tmp_path):
    # Chunks every 0.2 s, so that some are complete before the disk fills (also with the 3D view topics on).
    with mounted_tmpfs(tmp_path / "small", "size=6m") as small:
        extra = ("--flush-interval", "0.2")
        with live_recording(ros_env, venv_bin, tmp_path, extra=extra, bag=small / "run") as (listener, rec, bag, rrd):
            start = time.monotonic()
            code = rec.wait(timeout=WAIT)  # 50 Hz of profiles fill 6 MB within seconds
            took = time.monotonic() - start
        log = (tmp_path / "rec.log").read_text()
        assert code == 1, log
        assert took < 20, log
        assert "Traceback" not in log
        errors = [line for line in log.splitlines() if "write error" in line]
        assert len(errors) == 1 and "No space left on device" in errors[0], log
        # Everything up to the last complete flush is in a bag that rosbags opens (metadata.yaml and all).
        conns, messages = read_bag(bag)
        import yaml

        info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
        counted = {e["topic_metadata"]["name"]: e["message_count"] for e in info["topics_with_message_count"]}
        assert counted == {t: len(m) for t, m in messages.items() if m}
        assert len(messages["/clock"]) >= 10
        assert not (bag / ".fst_ros_reserve").exists()
        assert rrd_verify(venv_bin, rrd).returncode == 0  # the .rrd (on another disk) is finished too

        # A bag that cannot be set up on the full disk leaves neither a directory nor an open file.
        import os

        from fst_ros.record.bag import BagWriter

        with open(small / "filler", "wb") as filler:
            free = os.statvfs(small)
            with contextlib.suppress(OSError):
                os.posix_fallocate(filler.fileno(), 0, free.f_bavail * free.f_frsize)
        open_files = len(os.listdir("/proc/self/fd"))
        with pytest.raises(OSError):
            BagWriter(small / "again")
        assert not (small / "again").exists()
        assert len(os.listdir("/proc/self/fd")) == open_files


def run_recorder(venv_bin: Path, env: dict, *args) -> subprocess.CompletedProcess:
    return subprocess.run([venv_bin / "recorder_node", *map(str, args)], env=env, capture_output=True, text=True, timeout=WAIT)


def test_outputs_that_cannot_be_created_are_refused_and_nothing_is_left(ros_env, venv_bin, tmp_path):
    def refused(result: subprocess.CompletedProcess, words: str) -> None:
        lines = result.stderr.strip().splitlines()
        assert result.returncode == 2, result.stdout + result.stderr
        assert len(lines) == 1 and words in lines[0] and "Traceback" not in result.stderr, result.stderr

    help_text = run_recorder(venv_bin, ros_env, "--help")
    assert help_text.returncode == 0 and help_text.stdout.startswith("usage: recorder_node"), help_text.stderr
    assert "--serve" in help_text.stdout and "Exit status" in help_text.stdout

    refused(run_recorder(venv_bin, ros_env, "-o", tmp_path / "f", "--duration", "-3"), "--duration must be a positive")
    assert not (tmp_path / "f").exists()

    existing = tmp_path / "old.rrd"
    existing.write_bytes(b"keep me")
    refused(run_recorder(venv_bin, ros_env, "-o", tmp_path / "a", "--rrd", existing), "already exists")
    assert existing.read_bytes() == b"keep me" and not (tmp_path / "a").exists()

    refused(run_recorder(venv_bin, ros_env, "-o", tmp_path / "b", "--rrd", tmp_path), "is a directory")
    assert not (tmp_path / "b").exists()

    (tmp_path / "bag_exists").mkdir()
    refused(run_recorder(venv_bin, ros_env, "-o", tmp_path / "bag_exists", "--rrd", tmp_path / "c.rrd"), "already exists")
    assert not (tmp_path / "c.rrd").exists()

    with mounted_tmpfs(tmp_path / "ro", "ro,size=64k") as read_only:
        refused(run_recorder(venv_bin, ros_env, "-o", tmp_path / "d", "--rrd", read_only / "d.rrd"), "cannot be created")
        assert not (tmp_path / "d").exists()
        refused(run_recorder(venv_bin, ros_env, "-o", read_only / "e", "--rrd", tmp_path / "e.rrd"), "Read-only file system")
        assert not (tmp_path / "e.rrd").exists() and not (read_only / "e").exists()


RAIL_BLUE = (31, 119, 180)  # rerun_views' colour of the rail profile


def profile_pixels(png: Path, colour: tuple[int, int, int] = RAIL_BLUE) -> int:
    """Pixels of ``colour`` (within a small tolerance) in the deflection view: the upper left quarter of the page."""
    from PIL import Image

    image = np.asarray(Image.open(png).convert("RGB"), dtype=int)
    height, width, _ = image.shape
    view = image[int(0.05 * height) : int(0.35 * height), : int(0.6 * width)]
    return int((np.abs(view - np.array(colour)).max(axis=2) <= 40).sum())


def viewers_show_the_track(pages: dict[str, str], tmp_path: Path) -> None:
    """Open each page (name -> URL) in its own headless Chromium, all at once, and wait until the
    Rerun web viewer on each draws the rail profile; the screenshots stay in ``tmp_path``."""
    browsers = {}
    try:
        for name, url in pages.items():
            browsers[name] = Browser(url)
        waiting = dict(browsers)
        deadline = time.monotonic() + 150
        while waiting:
            time.sleep(1.0)
            for name, browser in list(waiting.items()):
                shot = browser.screenshot(tmp_path / f"{name}.png")
                if profile_pixels(shot) > 200:
                    del waiting[name]
            assert time.monotonic() < deadline, f"no rail profile drawn on {sorted(waiting)} after 150 s"
        for name, browser in browsers.items():
            # The page's own status: the viewer application is loaded (no loading or error text left).
            text = browser.evaluate("document.body ? document.body.innerText : ''") or ""
            assert browser.evaluate("document.title") == "Rerun Viewer", name
            assert "Loading" not in text and "error" not in text.lower(), (name, text[:300])
            assert browser.evaluate("document.querySelectorAll('canvas').length") >= 1, name
    finally:
        for browser in browsers.values():
            browser.close()


def test_live_web_viewer_and_a_running_grpc_server_show_the_track(ros_env, venv_bin, tmp_path):
    """recorder_node --serve (its own web viewer) and --connect (a `rerun --serve-grpc` on loopback,
    looked at through a web viewer of its own) at once: both pages draw the rail while the bag grows."""
    pytest.importorskip("PIL")
    if chromium() is None:
        pytest.skip("no chromium (Debian package 'chromium', installed by .ci/setup)")
    from urllib.parse import quote

    from fst_ros.record.viewers import free_port, rerun_executable

    grpc_port, web_port = free_port(), free_port()
    connect_url = f"rerun+http://127.0.0.1:{grpc_port}/proxy"
    rerun = rerun_executable()  # the viewer binary itself, so that ending the process ends the server
    server = [rerun, "--serve-grpc", "--bind", "127.0.0.1", "--port", grpc_port]
    web = [rerun, "--serve-web", "--bind", "127.0.0.1", "--web-viewer-port", web_port, connect_url]  # only the page
    with process(server, ros_env, tmp_path / "grpc.log"), process(web, ros_env, tmp_path / "web.log"):
        extra = ("--no-rrd", "--serve", "--connect", connect_url)
        with live_recording(ros_env, venv_bin, tmp_path, extra=extra) as (listener, rec, bag, _):
            log = tmp_path / "rec.log"
            listener.wait(lambda: "Rerun web viewer: http://127.0.0.1:" in log.read_text(), "the served viewer's address")
            served = next(w for w in log.read_text().split() if w.startswith("http://127.0.0.1:"))
            viewers_show_the_track({"served": served, "connected": f"http://127.0.0.1:{web_port}/?url={quote(connect_url, safe='')}"}, tmp_path)
            seen_at = listener.clock_ns[-1]
            record_for(listener, 0.5)
            code = stop(rec, signal.SIGINT)
    assert code == 0, log.read_text()
    _, messages = read_bag(bag)
    assert max(t for t, _ in messages["/clock"]) >= seen_at  # recording went on all along
    import socket
    from urllib.parse import urlparse

    with socket.socket() as sock:  # the served viewer ended with the recorder
        assert sock.connect_ex(("127.0.0.1", urlparse(served).port)) != 0


def test_recording_across_a_sim_node_restart_keeps_both_runs_on_one_timeline(ros_env, venv_bin, tmp_path):
    """sim_node killed and started again under a running recorder: the bag's log times stay monotonic, every message's
    log time is its simulation time plus its run's offset (run 1: 0; run 2: one clock period after run 1's last /clock,
    as msg_docs/recording.md says, and in metadata.yaml), both runs are complete, the recorder warns once, fst-replay
    reads both."""
    import yaml

    bag = tmp_path / "restart"
    sim_args = [venv_bin / "sim_node", "--ros-args", "-p", "preset:=paper_fst"]
    listener = Listener()
    try:
        with process(sim_args, ros_env, tmp_path / "sim1.log") as first:
            listener.wait(lambda: len(listener.clock_ns) > 0, "the first sim_node's /clock", timeout=3 * WAIT)
            with process([venv_bin / "recorder_node", "-o", bag, "--no-rrd"], ros_env, tmp_path / "rec.log") as rec:
                listener.wait(lambda: listener.subscribers("/clock") >= 2 and listener.subscribers(f"{NS}/rail/deflection") >= 2,
                              "the recorder's subscriptions")
                record_for(listener, 1.0)
                first.kill()
                first.wait(timeout=WAIT)
                killed_at = len(listener.clock_ns)
                with process(sim_args, ros_env, tmp_path / "sim2.log"):
                    listener.wait(lambda: len(listener.clock_ns) > killed_at + 2 * PUBLISH_RATE, "2 s of the second run", timeout=3 * WAIT)
                    time.sleep(0.5)  # the recorder's reorder window: what the listener has, the recorder has written
                    assert stop(rec, signal.SIGINT) == 0
    finally:
        listener.close()
    # The test's own runs: where its /clock goes back (a last clock of run 1 may arrive after the kill returned).
    heard = list(listener.clock_ns)
    (restart,) = [i for i in range(1, len(heard)) if heard[i] < heard[i - 1]]
    run1, run2 = heard[:restart], heard[restart:]
    assert_file_order_and_rosbag2_record(bag)
    conns, messages = read_bag(bag)
    clocks = [(stamp, msg.clock.sec * 10**9 + msg.clock.nanosec) for stamp, msg in messages["/clock"]]
    back = [i for i in range(1, len(clocks)) if clocks[i][1] < clocks[i - 1][1]]
    assert len(back) == 1, "one restart: /clock goes back once"
    split = back[0]
    offsets = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]["custom_data"]["run_offsets_ns"]
    offset = [int(v) for v in offsets.split(",")]
    assert len(offset) == 2 and offset[0] == 0
    spacing = clocks[split - 1][0] - clocks[split - 2][0]
    assert offset[1] == clocks[split - 1][0] + spacing - clocks[split][1], "the documented offset: one clock period after run 1"
    assert all(stamp == sim + offset[0] for stamp, sim in clocks[:split]) and all(stamp == sim + offset[1] for stamp, sim in clocks[split:])
    recorded1 = [sim for _, sim in clocks[:split]]
    assert recorded1 == [v for v in run1 if recorded1[0] <= v <= recorded1[-1]], "run 1 without a gap to the kill"
    assert recorded1[-1] == run1[-1] or len(run1) - run1.index(recorded1[-1]) <= 2, "run 1 to its last /clock"
    recorded2 = [sim for _, sim in clocks[split:]]
    # Run 2 from the moment the recorder's subscription matched the new publisher (volatile: what the new node sent
    # before that is nobody's to record; a few ticks on a quiet machine, more on a loaded one), then without a gap.
    # The test's subscription matches on its own, before or after the recorder's: compared from the later of the two.
    both = max(recorded2[0], run2[0])  # /clock increases within a run
    assert both in recorded2 and both in run2, ("run 2's first clocks", recorded2[:3], run2[:3])
    start_rec, start2 = recorded2.index(both), run2.index(both)
    assert recorded2[start_rec:] == run2[start2:start2 + len(recorded2) - start_rec], "run 2 without a gap"
    assert len(recorded2) - start_rec >= PUBLISH_RATE // 2
    # Every profile's log time is its simulation time + its run's offset: on its run's clock grid.
    run_of = lambda stamp: 1 if stamp >= clocks[split][0] else 0  # noqa: E731
    grids = [{sim for _, sim in clocks[:split]}, set(recorded2)]
    rail = messages[f"{NS}/rail/deflection"]
    assert sum(run_of(s) for s, _ in rail) >= PUBLISH_RATE and sum(1 - run_of(s) for s, _ in rail) >= PUBLISH_RATE
    # (A profile after the last recorded /clock is put on the grid beyond it when the recording ends, as documented.)
    off_grid = [(stamp, run_of(stamp)) for stamp, _ in rail
                if stamp <= clocks[-1][0] and stamp - offset[run_of(stamp)] not in grids[run_of(stamp)]]
    assert not off_grid, off_grid[:5]
    log = (tmp_path / "rec.log").read_text()
    assert log.count("/clock went back") == 1 and "run 2 recorded at its simulation time +" in log, log
    replay = subprocess.run([venv_bin / "fst-replay", bag, "--rrd", tmp_path / "replay.rrd"], capture_output=True, text=True, timeout=300)
    assert replay.returncode == 0, replay.stderr
    shown = float(replay.stdout.split(" s of simulation")[0].rsplit(", ", 1)[1])
    span = (rail[-1][0] - rail[0][0]) * 1e-9  # fst-replay counts the profiles' span, from run 1 into run 2
    assert span - 1e-6 <= shown <= (clocks[-1][0] - clocks[0][0]) * 1e-9 + 0.1, ("both runs on one timeline", shown, span)

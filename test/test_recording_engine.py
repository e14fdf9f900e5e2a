"""The recorder's engine (``fst_ros.record.recorder.RecordingSink``) on its own, without a node or DDS: it is
handed raw CDR bytes with their source and receive times, as recorder_node's callbacks hand them, and the
bag it writes is read back with rosbags' AnyReader (a reader the project did not write)."""

from __future__ import annotations

import pytest

SEC = 1_000_000_000


def test_engine_stamps_each_message_with_the_clock_that_closes_its_step_and_writes_in_log_time_order(tmp_path):
    pytest.importorskip("rclpy")  # rclpy's CDR serialisation, the node's decoder
    from rclpy.serialization import deserialize_message, serialize_message
    from rosbags.highlevel import AnyReader
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import Float64MultiArray

    from fst_ros.record.bag import message_definition, qos_dict
    from fst_ros.record.recorder import RecorderOptions, RecordingSink

    def clock(t_ns: int) -> bytes:
        msg = Clock()
        msg.clock.sec, msg.clock.nanosec = divmod(t_ns, SEC)
        return serialize_message(msg)

    def profile(value: float) -> bytes:
        return serialize_message(Float64MultiArray(data=[value, value]))

    qos = [qos_dict("reliable", "volatile", "keep_last", 10)]
    sink = RecordingSink(RecorderOptions(tmp_path / "bag", rrd=None), deserialize_message, Clock)
    sink.add_topic("/fst_sim/rail/deflection", "std_msgs/msg/Float64MultiArray", Float64MultiArray, qos,
                   message_definition("std_msgs/msg/Float64MultiArray"))
    sink.add_topic("/clock", "rosgraph_msgs/msg/Clock", Clock, qos, message_definition("rosgraph_msgs/msg/Clock"))
    # Three steps as fst_sim publishes them (profiles, then the step's /clock), source times in ns of wall time; the
    # second step's profile arrives after its clock and after the third step's profile (another DDS reader thread).
    # All are queued before the writer thread starts: a thread that ran meanwhile and was descheduled for 0.5 s (a
    # loaded machine) would release the third profile by HOLD_TIMEOUT with the second step's clock.
    sink.put("/fst_sim/rail/deflection", profile(1.0), source_ns=100, receive_ns=1000)
    sink.put("/clock", clock(2 * SEC), source_ns=101, receive_ns=1001)
    sink.put("/clock", clock(2 * SEC + 20_000_000), source_ns=151, receive_ns=1002)
    sink.put("/fst_sim/rail/deflection", profile(3.0), source_ns=200, receive_ns=1003)
    sink.put("/fst_sim/rail/deflection", profile(2.0), source_ns=150, receive_ns=1004)
    sink.put("/clock", clock(2 * SEC + 40_000_000), source_ns=201, receive_ns=1005)
    sink.start()
    sink.close()

    with AnyReader([tmp_path / "bag"]) as reader:
        written = [(conn.topic, stamp, reader.deserialize(raw, conn.msgtype)) for conn, stamp, raw in reader.messages()]
    profiles = [(stamp, float(msg.data[0])) for topic, stamp, msg in written if topic.endswith("rail/deflection")]
    clocks = [stamp for topic, stamp, _ in written if topic == "/clock"]
    assert clocks == [2 * SEC, 2 * SEC + 20_000_000, 2 * SEC + 40_000_000]
    # Each profile carries the simulation time of the first clock published at or after it (by source time),
    # whatever the order it arrived in.
    assert profiles == [(2 * SEC, 1.0), (2 * SEC + 20_000_000, 2.0), (2 * SEC + 40_000_000, 3.0)]
    stamps = [stamp for _, stamp, _ in written]
    assert stamps == sorted(stamps), "written in log-time order"
    assert sink.bag.message_count == 6 and sink.error is None


def test_the_recorders_own_statuses_are_written_at_the_clock_they_carry_after_that_times_messages(tmp_path):
    """recorder_node stamps its status with the latest /clock it received and hands it over right after
    publishing it (put_own): written at that clock's log time, after the messages stamped with it, so that
    /diagnostics keeps its header stamps in order beside fst_sim's statuses, however far the writer thread lags
    (here: everything is queued before the thread starts)."""
    pytest.importorskip("rclpy")
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
    from rclpy.serialization import deserialize_message, serialize_message
    from rosbags.highlevel import AnyReader
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import Float64MultiArray

    from fst_ros.record.bag import message_definition, qos_dict
    from fst_ros.record.recorder import RecorderOptions, RecordingSink

    def clock(t_ns: int) -> bytes:
        msg = Clock()
        msg.clock.sec, msg.clock.nanosec = divmod(t_ns, SEC)
        return serialize_message(msg)

    def status(name: str, t_ns: int) -> bytes:
        msg = DiagnosticArray(status=[DiagnosticStatus(name=name)])
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(t_ns, SEC)
        return serialize_message(msg)

    qos = [qos_dict("reliable", "volatile", "keep_last", 10)]
    sink = RecordingSink(RecorderOptions(tmp_path / "bag", rrd=None), deserialize_message, Clock)
    for topic, msgtype, cls in (("/fst_sim/rail/deflection", "std_msgs/msg/Float64MultiArray", Float64MultiArray),
                                ("/clock", "rosgraph_msgs/msg/Clock", Clock),
                                ("/diagnostics", "diagnostic_msgs/msg/DiagnosticArray", DiagnosticArray)):
        sink.add_topic(topic, msgtype, cls, qos, message_definition(msgtype))
    ms = 1_000_000
    # fst_sim stamps a status with its solver's time, between the /clock before it and the one after it.
    sink.put("/diagnostics", status("fst_sim", 1995 * ms), source_ns=90, receive_ns=1000)
    sink.put("/fst_sim/rail/deflection", serialize_message(Float64MultiArray(data=[1.0])), source_ns=100, receive_ns=1001)
    sink.put("/clock", clock(2000 * ms), source_ns=101, receive_ns=1002)
    sink.put("/diagnostics", status("fst_sim", 2010 * ms), source_ns=120, receive_ns=1003)
    sink.put_own("/diagnostics", status("fst_recorder", 2000 * ms), sent_ns=125)  # the last /clock it received: 2.0 s
    sink.put("/clock", clock(2020 * ms), source_ns=151, receive_ns=1004)
    sink.put_own("/diagnostics", status("fst_recorder", 2020 * ms), sent_ns=160)
    sink.put("/clock", clock(2040 * ms), source_ns=201, receive_ns=1005)
    sink.start()
    sink.close()

    with AnyReader([tmp_path / "bag"]) as reader:
        written = [(conn.topic, log_ns, reader.deserialize(raw, conn.msgtype)) for conn, log_ns, raw in reader.messages()]
    diagnostics = [(log_ns, msg.status[0].name, msg.header.stamp.sec * SEC + msg.header.stamp.nanosec)
                   for topic, log_ns, msg in written if topic == "/diagnostics"]
    assert diagnostics == [(2000 * ms, "fst_sim", 1995 * ms), (2000 * ms, "fst_recorder", 2000 * ms),
                           (2020 * ms, "fst_sim", 2010 * ms), (2020 * ms, "fst_recorder", 2020 * ms)]
    log_times = [log_ns for _, log_ns, _ in written]
    assert log_times == sorted(log_times) and sink.bag.late == 0


def test_bag_writer_keeps_chunk_indexes_packed_with_the_summary_unchanged(tmp_path, monkeypatch):
    """Memory flat over hours: the writer keeps each chunk's index as its summary record's bytes, not as objects.

    The file is byte for byte what mcap's own Writer (its chunk indexes as objects) writes for the same
    records; mcap's reader finds every chunk through the summary, rosbags reads every message, and
    `rerun mcap check --full` finds nothing wrong.  What a chunk costs until the bag closes is measured
    with tracemalloc: at most twice its index record (23 channels: 307 B; mcap's objects took 2.2 kB).
    """
    import shutil
    import subprocess
    import sys
    import tracemalloc
    from pathlib import Path

    from mcap.reader import make_reader
    from rosbags.highlevel import AnyReader

    from fst_ros.record.bag import writer as bag_writer

    topics = [f"/fst_sim/t{k}" for k in range(23)]

    def record(path, chunks: int, measure_from: int | None = None) -> tuple[bag_writer.BagWriter, float]:
        bag = bag_writer.BagWriter(path, flush_interval=1e9)
        for topic in topics:
            bag.add_topic(topic, "std_msgs/msg/Float64MultiArray")
        payload = bytes(4) + (2).to_bytes(4, "little") + bytes(8) + bytes(16)  # a CDR Float64MultiArray: no dims, 2 values
        before = 0
        for i in range(chunks):
            if i == measure_from:
                tracemalloc.start()
                before = tracemalloc.get_traced_memory()[0]
            for topic in topics:
                bag.write(topic, payload, i * 20_000_000, 10**18 + i)
            bag.flush()  # one chunk
        per_chunk = 0.0
        if measure_from is not None:
            per_chunk = (tracemalloc.get_traced_memory()[0] - before) / (chunks - measure_from)
            tracemalloc.stop()
        bag.close()
        return bag, per_chunk

    chunks = 1200
    packed, per_chunk = record(tmp_path / "packed" / "run", chunks, measure_from=200)
    assert packed.packed_indexes
    assert per_chunk <= 2 * bag_writer.chunk_index_bytes(len(topics)), per_chunk
    monkeypatch.setattr(bag_writer, "_pack_chunk_indexes", lambda writer: False)  # mcap's own bookkeeping, for reference
    plain, _ = record(tmp_path / "plain" / "run", chunks)
    assert not plain.packed_indexes
    assert packed.mcap_path.read_bytes() == plain.mcap_path.read_bytes()

    with open(packed.mcap_path, "rb") as stream:
        reader = make_reader(stream)
        summary = reader.get_summary()
        assert len(summary.chunk_indexes) == summary.statistics.chunk_count == chunks
        assert [c.message_start_time for c in summary.chunk_indexes] == [i * 20_000_000 for i in range(chunks)]
        assert sum(1 for _ in reader.iter_messages()) == chunks * len(topics)  # found through the chunk indexes
    with AnyReader([packed.directory]) as reader:
        assert sum(1 for _ in reader.messages()) == chunks * len(topics)
    rerun = shutil.which("rerun", path=str(Path(sys.executable).parent))
    if rerun is not None:
        check = subprocess.run([rerun, "mcap", "check", "--full", str(packed.mcap_path)], capture_output=True, text=True, timeout=120)
        assert check.returncode == 0, check.stdout + check.stderr

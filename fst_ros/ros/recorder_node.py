"""``ros2 run fst_ros recorder_node``: record what ``fst_sim`` publishes to a bag and a Rerun recording.

    recorder_node [-o BAG_DIR] [--rrd OUT.rrd | --no-rrd] [--spawn] [--connect URL] [--serve]
                  [--namespace /fst_sim] [--duration SIM_S] [--frame-interval S] [--flush-interval S]
                  [ROS args]

The face of :class:`fst_ros.record.recorder.RecordingSink` (the engine: time stamps, order, bag
and views; its module says how a message's log time is found), as ``sim_node`` is the face of
:mod:`fst_ros.live`: this module finds the topics, subscribes and hands the bytes over.

Topics: every topic under ``--namespace`` plus ``/clock`` and ``/diagnostics``, found by polling the
graph (a topic that appears later is added then), each subscribed with its publishers' QoS
(reliable / transient local when they all offer it) and raw, so the bag holds the bytes as sent.
Any message type that can be imported is recorded, with its schema.

Threads: the executor's callbacks only queue (topic, bytes, source time, receive time); the
engine's writer thread stamps, writes the bag (a chunk closed every ``--flush-interval`` s, so a
SIGKILL loses at most that much) and feeds the Rerun views.

Faults: a message the Rerun views cannot use (wrong size, layout, type) is still written to the bag,
skipped by the views, counted per topic, logged and reported on ``/diagnostics`` (status
``fst_recorder``, WARN); recording goes on. A write error (disk full, I/O) stops the recorder at
once: both files are finished with what was written before it, one line says why, exit 1.

Exit status: 0 stopped by SIGINT/SIGTERM or ``--duration``; 1 write error; 2 bad arguments or an
output that cannot be created (nothing is left behind then; existing files are never overwritten).
"""

from __future__ import annotations

import argparse
import importlib
import signal
import sys
import threading
import time
from collections import deque
from datetime import datetime
from pathlib import Path

import numpy as np

from .. import topics
from ..record.bag import message_definition, qos_dict
from ..record.recorder import RecorderOptions, RecordingSink
from .cli import one_line

EXTRA_TOPICS = (topics.CLOCK, topics.DIAGNOSTICS)
DISCOVERY_PERIOD = 0.2  # s between graph polls (a topic found late misses its first messages)
SUBSCRIPTION_DEPTH = 200  # reader history: absorbs the writer thread's pauses (chunk compression)
DIAGNOSTICS_PERIOD = 1.0  # s between the recorder's own /diagnostics statuses
EXIT_WRITE_ERROR, EXIT_USAGE = 1, 2


# ---------------------------------------------------------------------------------------------
# The node
# ---------------------------------------------------------------------------------------------
def _qos_name(policy) -> str:
    return policy.name.lower()


def _message_class(msgtype: str) -> type:
    package, namespace, name = msgtype.split("/")
    return getattr(importlib.import_module(f"{package}.{namespace}"), name)


def _make_node_class():
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    from rclpy.clock import Clock, ClockType
    from rclpy.node import Node
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
    from rclpy.serialization import deserialize_message, serialize_message
    from rosgraph_msgs.msg import Clock as ClockMsg

    class Recorder(Node):
        """Discovers the simulator's topics and hands every message to a :class:`RecordingSink`."""

        def __init__(self, sink: RecordingSink, namespace: str) -> None:
            super().__init__(topics.RECORDER_NAME)
            self._sink = sink
            self._prefix = namespace.rstrip("/") + "/"
            self._recorded: dict[str, object] = {}
            self._steady = Clock(clock_type=ClockType.STEADY_TIME)
            self._diagnostics = self.create_publisher(DiagnosticArray, topics.DIAGNOSTICS, 10)
            self._clock_data: bytes | None = None  # the latest /clock received (serialised)
            self._clock_stamp = (0, 0)  # (sec, nanosec) of the latest one that decoded
            #: The recorder's statuses as published: their copies coming back through the /diagnostics subscription are
            #: not recorded again (the sink writes each once, see publish_status). Bounded: without a subscription yet,
            #: none come back.
            self._own_sent: deque[bytes] = deque(maxlen=16)
            self._discover()
            self._timer = self.create_timer(DISCOVERY_PERIOD, self._discover, clock=self._steady)
            self._diagnostics_timer = self.create_timer(DIAGNOSTICS_PERIOD, self.publish_status, clock=self._steady)

        @property
        def recorded_topics(self) -> list[str]:
            return sorted(topic for topic, sub in self._recorded.items() if sub is not None)

        def _wanted(self, topic: str) -> bool:
            return topic.startswith(self._prefix) or topic in EXTRA_TOPICS

        def _discover(self) -> None:
            for topic, types in self.get_topic_names_and_types():
                if topic in self._recorded or not self._wanted(topic) or len(types) != 1:
                    continue
                publishers = [p for p in self.get_publishers_info_by_topic(topic) if p.node_name != self.get_name()]
                if not publishers:
                    continue
                self._subscribe(topic, types[0], publishers)

        def _subscribe(self, topic: str, msgtype: str, publishers: list) -> None:
            try:
                msg_class = _message_class(msgtype)
                definition = message_definition(msgtype)
            except (ImportError, AttributeError, ValueError, OSError) as err:
                self.get_logger().warning(f"not recording {topic}: message type {msgtype} is not installed ({err})")
                self._recorded[topic] = None
                return
            offered = [p.qos_profile for p in publishers]
            reliable = all(q.reliability == ReliabilityPolicy.RELIABLE for q in offered)
            latched = all(q.durability == DurabilityPolicy.TRANSIENT_LOCAL for q in offered)
            qos = QoSProfile(
                history=HistoryPolicy.KEEP_LAST,
                depth=SUBSCRIPTION_DEPTH,
                reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
                durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
            )
            profiles = [
                qos_dict(_qos_name(q.reliability), _qos_name(q.durability), _qos_name(q.history), q.depth) for q in offered
            ]
            self._sink.add_topic(topic, msgtype, msg_class, profiles, definition)
            put = self._sink.put

            def on_message(data: bytes, info: dict, topic: str = topic) -> None:
                put(topic, data, info["source_timestamp"], time.time_ns())

            def on_clock(data: bytes, info: dict) -> None:
                put(topics.CLOCK, data, info["source_timestamp"], time.time_ns())
                self._clock_data = data  # decoded when a status is stamped with it

            def on_diagnostics(data: bytes, info: dict) -> None:
                if data in self._own_sent:  # the recorder's own status: the sink has it already (put_own)
                    self._own_sent.remove(data)
                    return
                put(topics.DIAGNOSTICS, data, info["source_timestamp"], time.time_ns())

            callback = {topics.CLOCK: on_clock, topics.DIAGNOSTICS: on_diagnostics}.get(topic, on_message)
            self._recorded[topic] = self.create_subscription(msg_class, topic, callback, qos, raw=True)
            self.get_logger().info(f"recording {topic} [{msgtype}]")

        def report_skip(self, topic: str, reason: str, count: int) -> None:
            """Log the first unusable message of a topic, then every 100th."""
            if count == 1 or count % 100 == 0:
                self.get_logger().warning(
                    f"{topic}: message skipped by the Rerun views ({reason}); still written to the bag; {count} skipped on this topic"
                )

        def publish_status(self) -> None:
            """The recorder's own status on /diagnostics: OK while every message is used, WARN once
            messages were skipped (per-topic counts and the last reason)."""
            sink = self._sink
            skipped = dict(sink.skipped)
            total = sum(skipped.values())
            status = DiagnosticStatus(name=topics.RECORDER_NAME, hardware_id=str(sink.options.bag))
            if sink.error is not None:
                status.level, status.message = DiagnosticStatus.ERROR, f"stopped: write error: {sink.error}"
            elif total:
                status.level = DiagnosticStatus.WARN
                status.message = f"recording; {total} message(s) the views could not use were skipped on {len(skipped)} topic(s)"
            else:
                status.level, status.message = DiagnosticStatus.OK, "recording"
            values = [
                ("bag", str(sink.options.bag)),
                ("topics", str(len(self.recorded_topics))),
                ("messages written", str(sink.bag.message_count)),
                ("skipped", str(total)),
            ]
            values += [(f"skipped {topic}", f"{n} (last: {sink.skip_reasons.get(topic, '')})") for topic, n in sorted(skipped.items())]
            if sink.stream is not None and sink.stream.describe():
                values.append(("rerun", sink.stream.describe()))
            status.values = [KeyValue(key=k, value=v) for k, v in values]
            array = DiagnosticArray(status=[status])
            # Stamped in simulation time, as fst_sim stamps its statuses (one time base on the topic): the latest /clock
            # received. It is written to the bag at that clock's log time (put_own), so that the topic's header stamps
            # keep their order there. Before the first /clock it has no simulation time (stamp 0) and is not recorded.
            clocked = self._clock_data is not None and self._decode_clock()
            array.header.stamp.sec, array.header.stamp.nanosec = self._clock_stamp
            data = serialize_message(array)
            self._own_sent.append(data)
            self._diagnostics.publish(data)
            if clocked:
                sink.put_own(topics.DIAGNOSTICS, data, time.time_ns())

        def _decode_clock(self) -> bool:
            """Decode the latest /clock received into ``_clock_stamp``; False if it is not a Clock (the sink skips it too)."""
            try:
                clock = deserialize_message(self._clock_data, ClockMsg).clock
            except Exception:  # noqa: BLE001 - foreign bytes on /clock
                return False
            self._clock_stamp = (clock.sec, clock.nanosec)
            return True

    return Recorder


# ---------------------------------------------------------------------------------------------
# Command line
# ---------------------------------------------------------------------------------------------
_EPILOG = """\
Outputs are never overwritten: an existing bag directory or --rrd file is refused (exit 2),
and nothing is left behind when an output cannot be created.
Rerun viewers (any combination, besides the .rrd): --spawn starts a native viewer on a free
loopback port; --connect URL streams to a running viewer or `rerun --serve-grpc`
(e.g. rerun+http://127.0.0.1:9876/proxy); --serve hosts the Rerun web viewer on a free
loopback port and prints its address.
ROS parameters: none (the node is configured by these options; --ros-args are passed to rclpy).
Exit status: 0 stopped by SIGINT/SIGTERM or --duration, 1 a write error (disk full, I/O;
both files are finished with what was written before it), 2 bad arguments or outputs.
"""


def _seconds(name: str, allow_zero: bool = False):
    """argparse type for a finite number of seconds, > 0 (or >= 0 with ``allow_zero``), naming the option."""
    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be a number of seconds, got {text!r}") from None
        if not np.isfinite(value) or value < 0 or (value == 0 and not allow_zero):
            allowed = "a finite number of seconds >= 0" if allow_zero else "a positive, finite number of seconds"
            raise argparse.ArgumentTypeError(f"{name} must be {allowed}, got {text!r}")
        return value

    return parse


class _OneLineParser(argparse.ArgumentParser):
    """Bad arguments: one line naming the problem (not the usage block), exit 2."""

    def error(self, message: str):
        self.exit(EXIT_USAGE, f"{self.prog}: {message} (see --help)\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _OneLineParser(
        prog="recorder_node",
        description="Record fst_sim's topics to an MCAP bag (rosbag2 layout) and a Rerun .rrd.",
        epilog=_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("-o", "--output", type=Path, help="bag directory to create (default: fst_YYYYmmdd-HHMMSS)")
    parser.add_argument("--rrd", type=Path, help="Rerun recording to write (default: BAG_DIR.rrd beside the bag)")
    parser.add_argument("--no-rrd", action="store_true", help="write no .rrd file")
    parser.add_argument("--spawn", action="store_true", help="also stream to a native Rerun viewer started here")
    parser.add_argument("--connect", metavar="URL", help="also stream to a running Rerun viewer / gRPC server at URL")
    parser.add_argument("--serve", action="store_true", help="also serve the Rerun web viewer on loopback and stream into it")
    parser.add_argument("--namespace", default=topics.NAMESPACE, help="record every topic under this namespace (default %(default)s)")
    parser.add_argument("--duration", type=_seconds("--duration"), help="stop after this many seconds of simulation time")
    parser.add_argument(
        "--frame-interval", type=_seconds("--frame-interval", allow_zero=True), default=0.04,
        help="profile frames in the .rrd at most every S of simulation time (default %(default)s; 0: all)",
    )
    parser.add_argument(
        "--flush-interval", type=_seconds("--flush-interval"), default=1.0,
        help="close a bag chunk at least every S of wall time (default %(default)s): a SIGKILL loses at most that",
    )
    return parser


def parse_args(argv: list[str]) -> RecorderOptions:
    parser = build_parser()
    args = parser.parse_args(argv)
    bag = args.output or Path(datetime.now().strftime("fst_%Y%m%d-%H%M%S"))
    if args.no_rrd and args.rrd:
        parser.error("--rrd and --no-rrd exclude each other")
    rrd = None if args.no_rrd else (args.rrd or bag.with_name(bag.name + ".rrd"))
    if args.connect is not None and not args.connect.startswith(("rerun://", "rerun+http://", "rerun+https://")):
        parser.error(f"--connect {args.connect!r}: expected a URL like rerun+http://127.0.0.1:9876/proxy")
    return RecorderOptions(
        bag, rrd, args.spawn, args.namespace, args.duration, args.frame_interval, args.flush_interval, args.connect, args.serve
    )


def main(args: list[str] | None = None) -> None:
    argv = sys.argv if args is None else args
    if any(a in ("-h", "--help") for a in argv[1:]) and "--ros-args" not in argv:
        build_parser().parse_args(["--help"])  # prints usage, exits 0, before ROS starts

    import rclpy
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
    from rclpy.serialization import deserialize_message
    from rclpy.signals import SignalHandlerOptions
    from rclpy.utilities import remove_ros_args
    from rosgraph_msgs.msg import Clock

    options = parse_args(remove_ros_args(argv)[1:])
    stop = threading.Event()
    fatal: list[BaseException] = []
    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, lambda *_: stop.set())
    rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
    node_ref: list = []

    def on_fatal(err: BaseException) -> None:
        fatal.append(err)
        stop.set()

    def on_new_run(text: str) -> None:  # once per restart of fst_sim (the writer thread)
        if node_ref:
            node_ref[0].get_logger().warning(text)

    def on_skip(topic: str, reason: str, count: int) -> None:
        if node_ref:
            node_ref[0].report_skip(topic, reason, count)

    try:
        sink = RecordingSink(options, deserialize_message, Clock, on_duration_reached=stop.set, on_fatal=on_fatal, on_skip=on_skip,
                             on_new_run=on_new_run)
    except (OSError, ValueError) as err:
        print(f"recorder_node: {one_line(err)}", file=sys.stderr)
        rclpy.try_shutdown()
        sys.exit(EXIT_USAGE)
    sink.start()  # from here on, the finally below finishes both files whatever happens
    code = 0
    node = executor = None
    topics_seen: list[str] = []
    try:
        node = _make_node_class()(sink, options.namespace)
        node_ref.append(node)
        if sink.stream is not None and sink.stream.describe():
            print(f"recorder_node: {sink.stream.describe()}", flush=True)
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        while not stop.is_set() and rclpy.ok():
            executor.spin_once(timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            topics_seen = node.recorded_topics
            if fatal:
                node.publish_status()  # the ERROR status, once
        if executor is not None:
            executor.shutdown(timeout_sec=1.0)
        if node is not None:
            node.destroy_node()
        try:
            sink.close()
        except Exception as err:  # noqa: BLE001 - the files are finished; report in one line
            kept = f"; the bag keeps what its last flush wrote ({options.bag})"
            print(f"recorder_node: recording stopped: write error: {one_line(err)}{kept}", file=sys.stderr, flush=True)
            code = EXIT_WRITE_ERROR
        rclpy.try_shutdown()
    rrd = f" and {options.rrd}" if options.rrd else ""
    skipped = sum(sink.skipped.values())
    notes = f"; {skipped} message(s) not shown in the views (see the log)" if skipped else ""
    if sink.bag.late:
        notes += f"; {sink.bag.late} message(s) arrived after later ones were written and carry the latest time written"
    print(f"recorder_node: {sink.bag.message_count} messages on {len(topics_seen)} topics -> {options.bag}{rrd}{notes}", flush=True)
    sys.exit(code)


if __name__ == "__main__":
    main()

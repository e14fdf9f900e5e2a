"""The recorder's engine (ROS-free; ``recorder_node`` is its face): stamp, order and write what it is handed.

:class:`RecordingSink` consumes, on its own thread, the messages the node's callbacks hand it
(topic, raw bytes, source time, receive time), and owns the bag writer
(:class:`fst_ros.record.bag.BagWriter`) and the Rerun views
(:class:`fst_ros.record.rerun_views.TrackViews`).

Time: a message's log time is the simulation time of the first ``/clock`` published at or after
it (by the publishers' source timestamps): ``fst_sim`` publishes each step's profiles and then its
``/clock``, so profiles and the clock of one step share a time stamp. The MCAP publish time is
the publisher's send time (the source timestamp, wall clock), as rosbag2's MCAP storage writes it;
log time is a non-decreasing function of it, so the two timelines order a topic's messages alike.
Messages before the first ``/clock`` wait for it (and get
its time); in a recording without any ``/clock`` the receive time is the log time.
Stamped messages wait :data:`REORDER_WINDOW` s and are written in log-time order. The recorder's own
statuses (:meth:`RecordingSink.put_own`) are written at the latest ``/clock`` handed over before them,
the one whose simulation time they carry as their header stamp.

Runs: when ``/clock`` goes back (``fst_sim`` restarted), a new run begins; its log times are its
simulation times plus a run offset that puts its first ``/clock`` one clock period after the last
one of the run before (msg_docs/recording.md, "Restarts"), so the bag's log time stays monotonic and
each run keeps its own timeline.  ``on_new_run(text)`` is called once per new run; the offsets go
into the bag's ``custom_data`` (``run_offsets_ns``).

Decoding is the caller's (``decode(data, msg_class)``: rclpy's ``deserialize_message`` in the
node), so nothing here imports ROS.
"""

from __future__ import annotations

import bisect
import ctypes
import ctypes.util
import heapq
import itertools
import queue
import shutil
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .. import topics
from . import classify
from .bag import BagWriter

HOLD_TIMEOUT = 0.5  # s a message waits for the /clock after it before it is stamped with the latest one
MAX_HELD_WITHOUT_CLOCK = 20_000  # messages kept until the first /clock (layouts and statuses come before it); beyond: receive time
REORDER_WINDOW = 0.25  # s of wall time a stamped message waits, so that late arrivals are written in log-time order
#: s of wall time between two flushes of the Rerun views (TrackViews.flush): each flush makes one chunk per entity with
#: new rows, and the SDK keeps an entry per chunk (about 315 B) for the .rrd's footer until the recording ends. Writing
#: only the .rrd: 10 s (about 6 chunks a minute per entity); with a viewer attached (--spawn, --connect, --serve): 0.5 s,
#: so that the live picture follows the simulation.
VIEWS_FLUSH_INTERVAL = 10.0
LIVE_VIEWS_FLUSH_INTERVAL = 0.5
TRIM_INTERVAL = 30.0  # s of wall time between hand-backs of the C library's free memory (_trim_heap)
#: Bytes of messages after which a bag chunk closes before its --flush-interval: larger than a second of fst_sim at
#: 50 Hz (3.5 MB), so that the flush closes the chunks. The bag's summary keeps an index record per chunk (77 B and 10 B
#: per topic in it) in memory until the bag closes: 0.014 MiB/min in a 45-minute 50 Hz soak, 0.053 with 1 MiB chunks.
BAG_CHUNK_SIZE = 8 << 20


@dataclass(frozen=True)
class RecorderOptions:
    bag: Path
    rrd: Path | None
    spawn: bool = False
    namespace: str = topics.NAMESPACE
    duration: float | None = None
    frame_interval: float = 0.04
    flush_interval: float = 1.0
    connect: str | None = None
    serve: bool = False

    @property
    def views_wanted(self) -> bool:
        return self.rrd is not None or self.spawn or self.connect is not None or self.serve

    @property
    def views_flush_interval(self) -> float:
        """Wall time (s) between two flushes of the Rerun views: short with a live viewer, long for the .rrd alone."""
        live = self.spawn or self.connect is not None or self.serve
        return LIVE_VIEWS_FLUSH_INTERVAL if live else VIEWS_FLUSH_INTERVAL


@dataclass
class _Held:
    topic: str
    data: bytes
    source_ns: int
    receive_ns: int
    queued: float

    @property
    def sent_ns(self) -> int:
        return _sent(self.source_ns, self.receive_ns)


class RecordingSink:
    """Consumes the callbacks' queue on its own thread; owns the bag writer and the Rerun views.

    ``decode(data, msg_class)`` turns a message's bytes into a message of ``msg_class`` (the class
    given with :meth:`add_topic`, or ``clock_type`` for ``/clock``, whose ``clock`` has ``sec`` and
    ``nanosec``).  ``on_fatal`` is called (from the writer thread) when writing fails;
    ``on_skip(topic, reason, count)`` for every message the views could not use.
    """

    def __init__(
        self,
        options: RecorderOptions,
        decode: Callable[[bytes, type], object],
        clock_type: type,
        on_duration_reached: Callable[[], None] | None = None,
        on_fatal: Callable[[BaseException], None] | None = None,
        on_skip: Callable[[str, str, int], None] | None = None,
        on_new_run: Callable[[str], None] | None = None,
    ) -> None:
        from . import rerun_views  # the Rerun SDK loads only when a recorder is made

        if options.views_wanted:
            _use_system_arrow_pool()

        self._decode, self._clock_type = decode, clock_type
        self.options = options
        self.queue: queue.SimpleQueue = queue.SimpleQueue()
        self._rrd_claimed = False
        if options.rrd is not None:
            _claim_new_file(options.rrd)  # fails (nothing created) if it exists or cannot be written
            self._rrd_claimed = True
        try:
            self.bag = BagWriter(options.bag, flush_interval=options.flush_interval, chunk_size=BAG_CHUNK_SIZE,
                                 custom_data={"log_time": "simulation time (/clock)"})
        except BaseException:
            self._release_rrd()
            raise
        self.views = None
        self.stream = None
        if options.views_wanted:
            try:
                # The batcher's own tick is longer than the views' flush, which sends its rows (one chunk per entity).
                self.stream = rerun_views.open_stream(
                    options.rrd, spawn=options.spawn, recording_id=f"live:{options.bag.name}", connect=options.connect, serve=options.serve,
                    batch_seconds=2 * options.views_flush_interval,
                )
            except BaseException:
                self.bag.close()
                shutil.rmtree(options.bag, ignore_errors=True)
                self._release_rrd()
                raise
            self.views = rerun_views.TrackViews(self.stream.rec, frame_interval=options.frame_interval)
        self._types: dict[str, type] = {}
        self._clocks: deque[tuple[int, int]] = deque(maxlen=256)  # (source ns, sim ns), in arrival order
        self._held: deque[_Held] = deque()
        self._ordered: list[tuple[int, int, float, str, bytes, int]] = []  # heap: (log ns, seq, queued, topic, data, receive ns)
        self._sequence = itertools.count()
        self._first_sim_ns: int | None = None
        #: Runs: the offset (ns) added to the simulation time of the run being recorded, each run's offset, and the
        #: last /clock's simulation time and log time with the spacing before it.
        self._offset_ns = 0
        self.run_offsets_ns: list[int] = [0]
        self._last_clock: tuple[int, int, int] | None = None  # (sim ns, log ns, spacing ns)
        self._on_new_run = on_new_run
        self._on_duration_reached = on_duration_reached
        self._on_fatal = on_fatal
        self._on_skip = on_skip
        self.skipped: dict[str, int] = {}
        self.skip_reasons: dict[str, str] = {}
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="fst_recorder_writer", daemon=True)
        self.error: BaseException | None = None

    def _release_rrd(self) -> None:
        if self._rrd_claimed and self.options.rrd is not None:
            self.options.rrd.unlink(missing_ok=True)
            self._rrd_claimed = False

    def start(self) -> None:
        self._thread.start()

    def add_topic(self, topic: str, msgtype: str, msg_class: type, qos: list[dict], definition: str) -> None:
        self.queue.put(("topic", topic, msgtype, msg_class, qos, definition))

    def put(self, topic: str, data: bytes, source_ns: int, receive_ns: int) -> None:
        """Called from the executor's callbacks: only hands the message over."""
        self.queue.put((topic, data, source_ns, receive_ns))

    def put_own(self, topic: str, data: bytes, sent_ns: int) -> None:
        """A message the recorder publishes itself (its status on ``/diagnostics``), handed over by the thread
        that runs the subscriptions' callbacks, right after it is published.

        It is written at the log time of the latest ``/clock`` handed over before it: the writer thread takes
        the queue in order, so that is the ``/clock`` the publisher last received when it stamped the message
        (its header stamp is that clock's simulation time), however far the writer thread lags behind. It
        follows the messages already stamped with that time. Nothing is written before the topic is added.
        """
        self.queue.put(("own", topic, data, sent_ns))

    def close(self) -> None:
        """Stop the thread after it has written everything queued, then finalise both files.

        Raises the writer's error, if it had one (the files are finished all the same).
        """
        self._stop.set()
        self._thread.join()
        if self.error is not None:
            raise self.error

    # -- thread ------------------------------------------------------------------------------
    def _run(self) -> None:
        last_views_flush = last_trim = time.monotonic()
        views_interval = self.options.views_flush_interval
        try:
            while True:
                try:
                    item = self.queue.get(timeout=0.1)
                except queue.Empty:
                    if self._stop.is_set():
                        break
                    item = None
                if item is not None:
                    self._handle(item)
                now = time.monotonic()
                if self._clocks:
                    self._release(queued_before=now - HOLD_TIMEOUT)
                else:  # no simulation time yet: wait for it (a wall-clock stamp now would precede every later one)
                    while len(self._held) > MAX_HELD_WITHOUT_CLOCK:
                        held = self._held.popleft()
                        self._stamped(held.topic, held.data, held.receive_ns, held.sent_ns)
                self._drain(queued_before=now - REORDER_WINDOW)
                self.bag.flush_if_due()
                if self.views is not None and now - last_views_flush > views_interval:
                    self.views.flush()
                    last_views_flush = now
                if now - last_trim > TRIM_INTERVAL:
                    _trim_heap()
                    last_trim = now
            self._release(everything=True)
            self._drain()
        except BaseException as err:  # reported by close(); the files are still finalised below
            self.error = err
            if self._on_fatal is not None:
                self._on_fatal(err)
        finally:
            for finish in (self.bag.close, self.views.close if self.views is not None else None):
                if finish is None:
                    continue
                try:
                    finish()
                except BaseException as err:  # noqa: BLE001 - reported by close()
                    self.error = self.error or err
            if self.bag.failed is not None and self.error is None:
                self.error = self.bag.failed
            if self.stream is not None:
                self.stream.close()  # a served web viewer ends with the recording

    def _handle(self, item: tuple) -> None:
        if item[0] == "topic":
            _, topic, msgtype, msg_class, qos, definition = item
            self.bag.add_topic(topic, msgtype, qos, definition=definition)
            self._types[topic] = msg_class
            return
        if item[0] == "own":
            _, topic, data, sent_ns = item
            if topic not in self._types:
                return
            if self._clocks:
                self._stamped(topic, data, self._clocks[-1][1], sent_ns)
            else:  # no /clock usable yet (the publisher's was not a Clock): it waits for one, as a received message
                self._held.append(_Held(topic, data, sent_ns, sent_ns, time.monotonic()))
            return
        topic, data, source_ns, receive_ns = item
        if topic != topics.CLOCK:
            self._held.append(_Held(topic, data, source_ns, receive_ns, time.monotonic()))
            return
        try:
            stamp = self._decode(data, self._clock_type).clock
        except Exception as err:  # noqa: BLE001 - foreign bytes on /clock: recorded, not used as a clock
            self._skip(topic, f"cannot be decoded as a Clock ({err})")
            self._stamped(topic, data, self._clocks[-1][1] if self._clocks else receive_ns, _sent(source_ns, receive_ns))
            return
        sim_ns = self._log_time(stamp.sec * 1_000_000_000 + stamp.nanosec)
        self._clocks.append((source_ns, sim_ns))
        self._stamped(topic, data, sim_ns, _sent(source_ns, receive_ns))
        self._release(published_by=source_ns)
        if self._first_sim_ns is None:
            self._first_sim_ns = sim_ns
        duration = self.options.duration
        if duration is not None and sim_ns - self._first_sim_ns >= duration * 1e9 and self._on_duration_reached:
            self._on_duration_reached()

    def _log_time(self, sim_ns: int) -> int:
        """The log time of a /clock of simulation time ``sim_ns``: plus the run's offset; a clock that goes back
        starts a new run, one clock period (the last spacing, else 1 ms) after the last clock."""
        if self._last_clock is not None and sim_ns < self._last_clock[0]:
            last_sim, last_log, spacing = self._last_clock
            self._offset_ns = last_log + (spacing if spacing > 0 else 1_000_000) - sim_ns
            self.run_offsets_ns.append(self._offset_ns)
            self.bag.set_custom_data("run_offsets_ns", ",".join(str(o) for o in self.run_offsets_ns))
            if self._on_new_run is not None:
                self._on_new_run(f"/clock went back from {last_sim * 1e-9:.6g} s to {sim_ns * 1e-9:.6g} s (fst_sim restarted): "
                                 f"run {len(self.run_offsets_ns)} recorded at its simulation time + {self._offset_ns * 1e-9:.9g} s, "
                                 f"from log time {(sim_ns + self._offset_ns) * 1e-9:.6g} s on")
        log_ns = sim_ns + self._offset_ns
        spacing = log_ns - self._last_clock[1] if self._last_clock is not None else 0
        self._last_clock = (sim_ns, log_ns, spacing)
        return log_ns

    def _release(self, *, published_by: int | None = None, queued_before: float | None = None, everything: bool = False) -> None:
        """Stamp held messages, oldest first: those published by a time (ns), queued before a
        monotonic time (s), or all."""

        def ready(held: _Held) -> bool:
            if everything:
                return True
            if published_by is not None:
                return held.source_ns <= published_by
            return queued_before is not None and held.queued < queued_before

        while self._held and ready(self._held[0]):
            held = self._held.popleft()
            self._stamped(held.topic, held.data, self._sim_time_of(held, at_end=everything), held.sent_ns)

    def _sim_time_of(self, held: _Held, at_end: bool = False) -> int:
        """Simulation time of the first /clock published at or after the message (receive time if none yet).

        fst_sim publishes a step's profiles and then its /clock, so that clock closes the message's
        step. A message newer than every /clock gets the latest clock's time when released by
        timeout (a later time could precede the clocks still to come); at the end of the recording
        (no clock follows) it is put on the clock's grid, one or more steps after the last clock,
        by the last two clocks' spacing.
        """
        if not self._clocks:
            return held.receive_ns
        sources = [s for s, _ in self._clocks]
        i = bisect.bisect_left(sources, held.source_ns)
        if i < len(sources):
            return self._clocks[i][1]
        (s0, t0), (s1, t1) = self._clocks[-2] if len(self._clocks) >= 2 else self._clocks[-1], self._clocks[-1]
        if not at_end or s1 <= s0:
            return t1
        return t1 + max(1, round((held.source_ns - s1) / (s1 - s0))) * (t1 - t0)

    def _stamped(self, topic: str, data: bytes, log_ns: int, receive_ns: int) -> None:
        """A stamped message waits in the reorder heap for :data:`REORDER_WINDOW` s."""
        heapq.heappush(self._ordered, (log_ns, next(self._sequence), time.monotonic(), topic, data, receive_ns))

    def _drain(self, queued_before: float | None = None) -> None:
        """Write the heap's messages in log-time order: those that have waited long enough, or all."""
        while self._ordered and (queued_before is None or self._ordered[0][2] < queued_before):
            log_ns, _, _, topic, data, receive_ns = heapq.heappop(self._ordered)
            self._write(topic, data, log_ns, receive_ns)

    def _write(self, topic: str, data: bytes, log_ns: int, receive_ns: int) -> None:
        log_ns = self.bag.write(topic, data, log_ns, receive_ns)  # the views show the time the bag holds
        if self.views is not None and classify.handles(topic):
            self._show(topic, data, log_ns)

    def _show(self, topic: str, data: bytes, log_ns: int) -> None:
        """Feed one message to the views; one they cannot use is counted and reported, not fatal."""
        msg_class = self._types[topic]
        try:
            msg = self._decode(data, msg_class)
        except Exception as err:  # noqa: BLE001 - decoders raise plain exceptions for undecodable bytes
            self._skip(topic, f"cannot be decoded as {msg_class.__name__} ({err})")
            return
        if isinstance(getattr(msg, "data", None), str):  # a std_msgs/String (layout/sensors: JSON text)
            values, dims = msg.data, []
        elif not hasattr(msg, "data") or not hasattr(msg, "layout"):
            self._skip(topic, f"type {type(msg).__name__} is not a Float64MultiArray")
            return
        else:
            values = np.frombuffer(msg.data, dtype=np.float64) if len(msg.data) else np.zeros(0)
            dims = [(d.label, int(d.size)) for d in msg.layout.dim]
        try:
            self.views.add(topic, log_ns * 1e-9, values, dims)
        except classify.OddMessageError as err:
            self._skip(topic, str(err))

    def _skip(self, topic: str, reason: str) -> None:
        count = self.skipped.get(topic, 0) + 1
        self.skipped[topic] = count
        self.skip_reasons[topic] = reason
        if self._on_skip is not None:
            self._on_skip(topic, reason, count)


def _malloc_trim() -> Callable[[int], int] | None:
    """glibc's ``malloc_trim``, or None where the C library has none (musl, macOS)."""
    try:
        return ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6").malloc_trim
    except (OSError, AttributeError):
        return None


_MALLOC_TRIM = _malloc_trim()


def _trim_heap() -> None:
    """Hand the C library's free memory back to the system: ``malloc_trim(0)`` releases the free pages of every
    arena (glibc >= 2.8), not only the top of the main heap as free() does by itself.

    The views' arrays are made on the writer thread and freed on the Rerun SDK's threads, and glibc keeps what they
    leave in each thread's arena. Trimmed every 30 s the heap stays flat over an hour at 50 Hz (23-28 MiB); what
    still grows is the Rerun SDK's own allocator, which this does not reach (msg_docs/recording.md, "Memory over
    hours").
    """
    if _MALLOC_TRIM is not None:
        _MALLOC_TRIM(0)


def _use_system_arrow_pool() -> None:
    """Make the C library's allocator pyarrow's default memory pool (the arrays the Rerun SDK builds for each send).

    pyarrow's default pool is mimalloc: the recorder's views build their arrays on the writer thread and the SDK's
    own threads free them, and over 5-minute 50 Hz soaks the recorder's RSS kept growing +3.7 and +5.1 MiB/min
    after warm-up with it; with the system pool +0.35 (set here). ``ARROW_DEFAULT_MEMORY_POOL=system`` set before
    pyarrow loads (Arrow's C++ default pool as well) was not measurably better in paired 10-minute runs
    (msg_docs/recording.md, "Memory over hours").
    """
    import pyarrow as pa

    pa.set_memory_pool(pa.system_memory_pool())


def _sent(source_ns: int, receive_ns: int) -> int:
    """The MCAP publish time: the publisher's send time, or the receive time where there is none."""
    return source_ns if source_ns > 0 else receive_ns


def _claim_new_file(path: Path) -> None:
    """Create ``path`` empty, refusing an existing file or directory (it is never overwritten)."""
    if path.is_dir():
        raise IsADirectoryError(f"--rrd {path} is a directory; give a file name such as {path / 'run.rrd'}")
    try:
        with open(path, "xb"):
            pass
    except FileExistsError:
        raise FileExistsError(f"--rrd {path} already exists (not overwritten); choose another name or delete it") from None
    except OSError as err:
        raise OSError(err.errno, f"--rrd {path} cannot be created: {err.strerror}") from None

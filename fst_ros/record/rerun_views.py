"""Rerun views of a run: messages -> entities, used by the live recorder and by fst-replay (rerun_log.py logs them).

Both feed :class:`TrackViews` with ``(topic, simulation time, array)`` triples, so a live
recording and the replay of its bag hold the same entities and frames by construction.

Entities (timeline ``sim_time``, a duration = the data's simulation time):

- ``track/deflection/rail``, ``track/deflection/slab``: profiles along x, ``LineStrips2D``
  (x in m; y = deflection in mm times :data:`DEFLECTION_SCALE`, downward positive, as Rerun's 2D
  y axis points down), thinned to at most :data:`MAX_PROFILE_POINTS` points.
- ``track/force/clip``, ``track/force/bearing``: forces along x, ``LineStrips2D`` (y = kN times
  :data:`FORCE_SCALE`, compression downward).
- ``track/deflection/wheels``: the wheels (``Points2D`` at their own displacement less the rail
  irregularity under them, from ``layout/irregularity``: on a rough rail they sit on the deflected
  rail, as on a smooth one), with the frames.
- ``series/midpoint/rail`` (mm at the rail's midpoint), ``series/midpoint/slab`` (mm, the slab
  sample nearest to it), ``series/contact_force`` (kN, one series per wheel), ``series/carbody``
  (mm, the carbody bounce of each car of a half-car train, from ``vehicle/body_state``): ``Scalars``.
- ``track/{deflection,force}/grid/...`` and ``.../zero`` (static): the labelled value grid (mm,
  kN), x ticks (m) and the zero line, logged with the rail layout.

Profile frames are kept at most every ``frame_interval`` of simulation time (0: all); the series
keep every message.
"""

from __future__ import annotations

import logging
import re
import subprocess
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import rerun as rr

from .classify import (
    OddMessageError,
    is_body_topic,
    is_contact_topic,
    is_irregularity_topic,
    is_monitor_topic,
    is_vehicle_topic,
    layout_kind,
    profile_kind,
)
from .monitor_views import MonitorViews, Shown
from .rerun_log import (
    APPLICATION_ID,
    BODY_ENTITY,
    CONTACT_ENTITY,
    DEFAULT_FRAME_INTERVAL,
    DEFLECTION_SCALE,
    FORCE_SCALE,
    MIDPOINT_ENTITY,
    PROFILE_KINDS,
    blueprint,
    contact_range_kn,
    log_body_styling,
    log_contact_styling,
    log_grids,
    log_profile_styling,
    log_profiles,
    log_series,
    log_static_styling,
    log_wheels,
    profile_strip,
)
from .viewers import end_group, serve_web_viewer, spawn_viewer

_log = logging.getLogger(__name__)

# Topic names -> what they show: classify.py; entities, styling, the blueprint and the log functions:
# rerun_log.py; the viewer processes: viewers.py.


# ---------------------------------------------------------------------------------------------
@dataclass
class Stream:
    """A recording stream and where it goes: ``web_url`` is the page of a served web viewer.

    :meth:`close` ends the served web viewer (a spawned native viewer stays for the user to close).
    """

    rec: rr.RecordingStream
    web_url: str | None = None
    grpc_url: str | None = None
    viewer: subprocess.Popen | None = None
    server: subprocess.Popen | None = None

    def close(self) -> None:
        if self.server is not None:
            end_group(self.server)

    def describe(self) -> str:
        if self.web_url:
            return f"Rerun web viewer: {self.web_url}"
        if self.grpc_url:
            return f"streaming to the Rerun viewer at {self.grpc_url}"
        return ""



def open_stream(
    rrd: str | Path | None,
    spawn: bool = False,
    recording_id: str | None = None,
    *,
    connect: str | None = None,
    serve: bool = False,
    batch_seconds: float | None = None,
) -> Stream:
    """A recording stream to ``rrd`` and/or a viewer, with the live blueprint as default.

    ``batch_seconds``: the SDK batcher's tick (default: rerun's, 0.2 s), the longest a row logged with
    ``rec.log`` waits before it is sent as part of a chunk (:meth:`TrackViews.flush` also sends them).

    ``spawn``: a native viewer started here on a free loopback port; ``connect``: a running viewer
    or ``rerun --serve-grpc`` at this ``rerun+http://HOST:PORT/proxy`` URL; ``serve``: a gRPC
    server and the Rerun web viewer (``rerun --serve-web``), both on free loopback ports
    (``Stream.web_url`` opens it; :meth:`Stream.close` ends it).
    """
    if rrd is None and not (spawn or connect or serve):
        raise ValueError("give an .rrd path, spawn, connect or serve")
    batcher = rr.ChunkBatcherConfig(flush_tick=batch_seconds) if batch_seconds is not None else None
    rec = rr.RecordingStream(APPLICATION_ID, recording_id=recording_id, batcher_config=batcher)
    rec.set_log_time_enabled(False)  # the only timeline is the data's simulation time
    stream = Stream(rec)
    sinks: list = [rr.FileSink(str(rrd))] if rrd is not None else []
    if spawn:
        stream.viewer, stream.grpc_url = spawn_viewer()
        sinks.append(rr.GrpcSink(stream.grpc_url))
    if connect:
        if not connect.startswith(("rerun://", "rerun+http://", "rerun+https://")):
            raise ValueError(f"--connect {connect!r}: expected a URL like rerun+http://127.0.0.1:9876/proxy")
        stream.grpc_url = connect
        sinks.append(rr.GrpcSink(connect))
    if serve:  # rerun's in-process web server binds every interface: a child bound to loopback instead
        stream.server, served_grpc, stream.web_url = serve_web_viewer()
        sinks.append(rr.GrpcSink(served_grpc))
        stream.grpc_url = stream.grpc_url or served_grpc
    rec.set_sinks(*sinks, default_blueprint=blueprint())
    log_static_styling(rec)
    log_profile_styling(rec)
    return stream


# ---------------------------------------------------------------------------------------------
# Messages -> views
# ---------------------------------------------------------------------------------------------
@dataclass
class _Profile:
    x: np.ndarray | None = None
    next_frame_s: float = -np.inf
    last_s: float = -np.inf
    pending: list[tuple[float, np.ndarray]] = field(default_factory=list)
    frame_times: list[float] = field(default_factory=list)  # frames waiting to be sent, and their strips
    frame_strips: list[np.ndarray] = field(default_factory=list)


class TrackViews:
    """Turn simulator messages into the Rerun views (shared by the recorder and fst-replay).

    Call :meth:`add` with a topic, its simulation time (s) and the message's ``data`` array;
    :meth:`flush` sends the buffered series rows, :meth:`close` flushes and ends the stream.
    A message the views cannot use raises :class:`OddMessageError` from :meth:`add` and changes nothing.
    """

    MAX_PENDING = 2000  # profile frames kept while their layout is unknown
    # A full buffer is sent on its own (one chunk of its entity); flush() sends them all. Sizes: a series batch is
    # 20 s of rows at a 50 Hz publish rate, a profile batch 5 s of simulation at the default frame interval
    # (about 1.1 MB of float32 strips of at most MAX_PROFILE_POINTS points).
    SERIES_BATCH = 1024  # rows per send_columns batch
    PROFILE_BATCH = 125  # profile frames (and wheel marker frames) per batch
    CONTACT_SAMPLES = 500  # positive contact forces whose median stands for the static wheel load

    def __init__(self, rec: rr.RecordingStream, frame_interval: float = DEFAULT_FRAME_INTERVAL) -> None:
        if frame_interval < 0:
            raise ValueError(f"frame_interval must be >= 0 (s), got {frame_interval!r}")
        self.rec = rec
        self.frame_interval = float(frame_interval)
        self.profiles = {kind: _Profile() for kind in PROFILE_KINDS}
        self.frames = dict.fromkeys(PROFILE_KINDS, 0)
        self._series: dict[str, tuple[list[float], list[np.ndarray]]] = {}
        self._n_wheels: int | None = None
        self._n_cars: int | None = None
        self._vehicle_rows: int | None = None  # wheels in the last vehicle/state
        self._wheels_per_car: int | None = None  # from vehicle/state and vehicle/body_state
        self._next_wheels_s = -np.inf
        self._wheel_times: list[float] = []
        self._wheel_points: list[np.ndarray] = []
        self._grids = False
        self.on_section_s: tuple[float, float] | None = None  # first and last time a wheel was on the section
        self._contact_sample: list[float] = []  # the first CONTACT_SAMPLES positive contact forces, kN
        self.contact_range: tuple[float, float] | None = None  # the contact panel's y range, once known
        self.carbody = False  # a carbody series is drawn (half cars): the panel for it is shown
        self._irregularity: tuple[np.ndarray, np.ndarray] | None = None  # (x, r) of the rail, from layout/irregularity
        #: Sensors, band levels, force peaks and impacts (monitor_views.py); a panel's first data sends a blueprint.
        self.monitor = MonitorViews(rec, on_new=self._send_blueprint, row=self._row, send=self._send_series)

    def add(self, topic: str, t_s: float, data: Iterable[float], dims: list[tuple[str, int]] | None = None) -> None:
        """Route one message to its view; other topics are ignored.

        ``data`` is the Float64MultiArray's data, ``dims`` its layout as (label, size) pairs (a
        ``std_msgs/String``'s text for ``layout/sensors``).
        Raises :class:`OddMessageError` (nothing logged) for data of the wrong size or shape.
        """
        if isinstance(data, str):
            self.monitor.add_text(topic, data)
            return
        try:
            values = np.asarray(data, dtype=float).reshape(-1)
        except (TypeError, ValueError) as err:
            raise OddMessageError(f"data is not an array of numbers ({err})") from None
        if is_monitor_topic(topic):
            self.monitor.add(topic, t_s, values, dims or [])
        elif (kind := layout_kind(topic)) is not None:
            if values.size == 0 or not np.isfinite(values).all() or np.any(np.diff(values) < 0):
                raise OddMessageError(f"layout of {values.size} x positions, expected a non-empty, finite, increasing array")
            self._set_layout(kind, values)
        elif (kind := profile_kind(topic)) is not None:
            x = self.profiles[kind].x
            if x is not None and x.size != values.size:
                raise OddMessageError(f"{values.size} values, the layout has {x.size} positions")
            self._profile(kind, t_s, values)
        elif is_contact_topic(topic):
            # The next train may be longer or shorter (live `cars`): as many wheels as the last vehicle/state
            # has rows, or a whole number of cars once vehicle/state and vehicle/body_state have told the wheels
            # per car (a set's contact forces come before its vehicle/state); anything else is foreign.
            new_train = self._n_wheels is not None and values.size > 0 and (
                values.size == self._vehicle_rows or bool(self._wheels_per_car) and values.size % self._wheels_per_car == 0)
            if self._n_wheels is not None and values.size != self._n_wheels and not new_train:
                raise OddMessageError(f"{values.size} values, expected one per wheel ({self._n_wheels})")
            if values.size == 0:
                raise OddMessageError("no values (expected one per wheel)")
            if self._n_wheels != values.size:
                self._send_series(CONTACT_ENTITY)  # a batch holds rows of one size
                self._n_wheels = values.size
                log_contact_styling(self.rec, values.size)
            self._row(CONTACT_ENTITY, t_s, values / 1e3)
            if self.contact_range is None:
                self._contact_sample += [v for v in values / 1e3 if v > 0.0]
                if len(self._contact_sample) >= self.CONTACT_SAMPLES:
                    self.contact_range = contact_range_kn(float(np.median(self._contact_sample)))
                    self._send_blueprint()
        elif is_body_topic(topic):
            if len(dims or []) != 2 or dims[0][1] * dims[1][1] != values.size or dims[1][1] == 0:
                shape = " x ".join(str(size) for _, size in dims or []) or "no layout"
                raise OddMessageError(f"{values.size} values with layout {shape}, expected cars x columns")
            cars = dims[0][1]
            if cars and self._vehicle_rows and self._vehicle_rows % cars == 0:
                self._wheels_per_car = self._vehicle_rows // cars
            carbody = values.reshape(cars, dims[1][1])[:, 0] * 1e3
            if np.isfinite(carbody).any():  # a half-car train (NaN for vehicles without a carbody)
                if self._n_cars != carbody.size:
                    self._send_series(BODY_ENTITY)
                    self._n_cars = carbody.size
                    log_body_styling(self.rec, carbody.size)
                if not self.carbody:
                    self.carbody = True
                    self._send_blueprint()
                self._row(BODY_ENTITY, t_s, carbody)
        elif is_vehicle_topic(topic):
            self._wheels(t_s, values, dims or [])
        elif is_irregularity_topic(topic):
            if values.size < 4 or values.size % 2 or not np.isfinite(values).all() or np.any(np.diff(values[0::2]) <= 0):
                raise OddMessageError(f"irregularity of {values.size} values, expected n x 2 (x|r) with increasing, finite x")
            self._irregularity = values[0::2].copy(), values[1::2].copy()

    def flush(self) -> None:
        """Send everything buffered (profile frames, wheel markers, series rows, the monitoring panels' rows)
        and hand the SDK's batcher what it holds (rows logged with ``rec.log``, e.g. the band levels).

        Every call makes a chunk of each entity with rows waiting, and the ``.rrd``'s footer keeps an entry per
        chunk until the file closes: the live recorder calls this every few seconds, not at each message.
        """
        for kind in self.profiles:
            self._send_profile(kind)
        self._send_wheels()
        self.monitor.flush()
        for entity in self._series:
            self._send_series(entity)
        self.rec.flush(timeout_sec=0)  # start the batcher's flush, do not wait for the file

    def _send_profile(self, kind: str) -> None:
        profile = self.profiles[kind]
        log_profiles(self.rec, kind, profile.frame_times, profile.frame_strips)
        profile.frame_times, profile.frame_strips = [], []

    def _send_wheels(self) -> None:
        log_wheels(self.rec, self._wheel_times, self._wheel_points)
        self._wheel_times, self._wheel_points = [], []

    def _send_series(self, entity: str) -> None:
        times, rows = self._series.get(entity, ([], []))
        if times:
            log_series(self.rec, entity, np.asarray(times), np.asarray(rows))
            times.clear()
            rows.clear()

    def close(self) -> None:
        """Log frames still waiting for a layout (against their sample index), flush, send the
        blueprint that opens on the passage (if a wheel was seen on the section), end the stream."""
        for kind, profile in self.profiles.items():
            if profile.pending:
                _log.warning("no x positions (layout topic) for %s profiles: drawn against the sample index", kind)
                self._set_layout(kind, np.arange(profile.pending[0][1].size, dtype=float))
        self.flush()
        if self.contact_range is None and self._contact_sample:  # a short run: what it has
            self.contact_range = contact_range_kn(float(np.median(self._contact_sample)))
        if self.on_section_s is not None or self.contact_range is not None or self.carbody or self.monitor.shown() != Shown():
            self._send_blueprint(self.on_section_s)
        self.rec.flush()
        self.rec.disconnect()

    # -- internals ---------------------------------------------------------------------------
    def _send_blueprint(self, on_section_s: tuple[float, float] | None = None) -> None:
        """The blueprint for what the data has shown so far: sent when the contact range or a carbody
        becomes known (twice at most while live) and once more at the end."""
        self.rec.send_blueprint(blueprint(on_section_s, self.contact_range, self.carbody, self.monitor.shown()),
                                make_active=True, make_default=True)

    def _set_layout(self, kind: str, x: np.ndarray) -> None:
        profile = self.profiles[kind]
        profile.x = x
        if not self._grids and x.size and kind == "rail":
            log_grids(self.rec, float(x.min()), float(x.max()))
            self._grids = True
        pending, profile.pending = profile.pending, []
        for t_s, values in pending:
            if values.size == x.size:
                self._profile(kind, t_s, values)

    def _profile(self, kind: str, t_s: float, values: np.ndarray) -> None:
        profile = self.profiles[kind]
        if profile.x is None:
            if len(profile.pending) < self.MAX_PENDING:
                profile.pending.append((t_s, values))
            return
        if kind in MIDPOINT_ENTITY:
            self._row(MIDPOINT_ENTITY[kind], t_s, _midpoint(kind, profile.x, values) * 1e3)
        if t_s < profile.last_s:  # time went back (a reset): start the frame schedule again
            profile.next_frame_s = -np.inf
        profile.last_s = t_s
        if t_s + 1e-12 < profile.next_frame_s:
            return
        profile.next_frame_s = t_s + self.frame_interval
        scale = DEFLECTION_SCALE * 1e3 if kind in MIDPOINT_ENTITY else FORCE_SCALE * 1e-3
        profile.frame_times.append(t_s)
        profile.frame_strips.append(profile_strip(profile.x, values * scale))
        self.frames[kind] += 1
        if len(profile.frame_times) >= self.PROFILE_BATCH:
            self._send_profile(kind)

    def _wheels(self, t_s: float, values: np.ndarray, dims: list[tuple[str, int]]) -> None:
        """Wheel markers from ``vehicle/state`` rows (columns named by dim[1]'s label: x, ..., z_wheel)."""
        if len(dims) != 2 or dims[0][1] * dims[1][1] != values.size or dims[0][1] == 0:
            shape = " x ".join(str(size) for _, size in dims) or "no layout"
            raise OddMessageError(f"{values.size} values with layout {shape}, expected wheels x columns")
        columns = [c.strip() for c in re.split(r"[|,;]", dims[1][0])]  # "|" (old bags: ",")
        if "x" not in columns or "z_wheel" not in columns:
            raise OddMessageError(f"column label {dims[1][0]!r} names no 'x' and 'z_wheel'")
        table = values.reshape(dims[0][1], dims[1][1])
        self._vehicle_rows = dims[0][1]
        x, z = table[:, columns.index("x")], table[:, columns.index("z_wheel")]
        if self._irregularity is not None:  # on a rough rail: the wheel where it sits on the deflected rail
            z = z - np.interp(x, *self._irregularity, left=0.0, right=0.0)
        profile = self.profiles["rail"]
        if profile.x is None:
            return
        on_track = (x >= profile.x[0]) & (x <= profile.x[-1]) & np.isfinite(z)
        if on_track.any():
            first = t_s if self.on_section_s is None else self.on_section_s[0]
            self.on_section_s = (first, t_s)
        if t_s + 1e-12 < self._next_wheels_s:
            return
        self._next_wheels_s = t_s + self.frame_interval
        self._wheel_times.append(t_s)
        self._wheel_points.append(np.column_stack([x[on_track], z[on_track] * 1e3 * DEFLECTION_SCALE]).astype(np.float32))
        if len(self._wheel_times) >= self.PROFILE_BATCH:
            self._send_wheels()

    def _row(self, entity: str, t_s: float, value: np.ndarray | float) -> None:
        times, rows = self._series.setdefault(entity, ([], []))
        times.append(t_s)
        rows.append(np.asarray(value, dtype=float))
        if len(times) >= self.SERIES_BATCH:
            self._send_series(entity)


def _midpoint(kind: str, x: np.ndarray, values: np.ndarray) -> float:
    """Rail: interpolated at the middle of the profile's x range; slab: the finite sample nearest to it."""
    middle = 0.5 * (x[0] + x[-1])
    finite = np.isfinite(values)
    if not finite.any():
        return float("nan")
    if kind == "rail" and finite.all():
        return float(np.interp(middle, x, values))
    candidates = np.flatnonzero(finite)
    return float(values[candidates[np.argmin(np.abs(x[candidates] - middle))]])

"""Rerun views of the monitoring topics (docs/MONITORING.md): virtual sensors, band levels, force peaks, impacts.

:class:`MonitorViews` is fed by :class:`fst_ros.record.rerun_views.TrackViews` (so the live recorder and
fst-replay draw the same) with the messages :func:`fst_ros.record.classify.is_monitor_topic` names:

- ``monitor/sensors/NAME``: every sample of ``sensors/NAME`` at its own simulation time (a batch's rows
  ``t|value``, SI units of the sensor), ``Scalars``: the sensor's full rate, not one value per set.
- ``monitor/bands/NAME``: the sensor's row of ``sensors/bands`` as a ``BarChart`` at the message's time
  (one bar per band with a level, dB re ISO 1683; the abscissa is the band number ``10 log10(f / 1 Hz)`` of
  the nominal centre from ``layout/band_centres``: 0 = 1 Hz, 10 = 10 Hz, 20 = 100 Hz, evenly spaced bars).
  Rows are named by ``layout/sensors`` (a JSON list of the entries in row order), ``sensor i`` before it.
- ``monitor/peaks/clip``, ``monitor/peaks/bearing``: per set the largest maximum and the smallest minimum over
  the section's clips (bearings) since the previous set (kN); ``monitor/peaks/wheel``: per wheel its largest
  contact force since the previous set (kN; NaN off the section).
- ``monitor/impacts``: each ``wheel/impacts`` record as a point at its own time ``t`` (kN), and
  ``monitor/impact_log`` a ``TextLog`` line per record (train, wheel, force, ratio, x).

The blueprint (:func:`fst_ros.record.rerun_log.blueprint`) shows each of them only once it has data
(:meth:`MonitorViews.shown`).
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import rerun as rr

from .classify import OddMessageError, is_band_centres, is_bands_topic, is_impacts_topic, is_sensor_layout, peak_kind, sensor_name
from .rerun_log import (
    IMPACT_LOG_ENTITY,
    IMPACTS_ENTITY,
    PEAK_ENTITY,
    TIMELINE,
    band_entity,
    log_bands,
    log_impact_styling,
    log_peak_styling,
    log_series,
    sensor_entity,
)

IMPACT_COLUMNS = ("train", "wheel", "peak_force", "x", "ratio", "t")


@dataclass(frozen=True)
class Shown:
    """What the monitoring panels have data for: sensor names with samples, with band levels, peaks, impacts."""

    sensors: tuple[str, ...] = ()
    bands: tuple[str, ...] = ()
    peaks: tuple[str, ...] = ()  # "clip", "bearing", "wheel"
    impacts: bool = False


class MonitorViews:
    """Monitoring messages -> entities.  ``on_new`` is called when a panel gets its first data (a new blueprint);
    ``row(entity, t, values)`` buffers one series row and ``send(entity)`` sends that entity's buffered rows
    (TrackViews' batching: one ``send_columns`` per batch, not per set)."""

    def __init__(self, rec: rr.RecordingStream, on_new: Callable[[], None],
                 row: Callable[[str, float, np.ndarray], None], send: Callable[[str], None]) -> None:
        self.rec = rec
        self._on_new, self._row, self._send = on_new, row, send
        self._sensors: list[str] = []  # with samples, in order of arrival
        self._bands: list[str] = []  # with band levels
        self._peaks: list[str] = []
        self._impacts = False
        self.names: list[str] | None = None  # rows of sensors/bands, from layout/sensors
        self.centres: np.ndarray | None = None  # nominal band centres (Hz), from layout/band_centres
        self._wheels: int | None = None  # series logged for the wheel peaks
        self._styled: set[str] = set()  # clip and bearing peak series named
        self.impact_count = 0
        self._samples: dict[str, list[np.ndarray]] = {}  # sensor -> batches (t, value) not sent yet

    #: Sensor samples buffered before one send_columns (a send per batch message costs ~1 ms on a loaded machine;
    #: each send is a chunk of the .rrd): 16 s of a 2 kHz sensor, 256 kB.
    SAMPLE_BATCH = 32768

    def flush(self) -> None:
        """Send the buffered sensor samples (TrackViews.flush calls it)."""
        for name in self._samples:
            self._send_samples(name)

    def _send_samples(self, name: str) -> None:
        pending = self._samples[name]
        if pending:
            rows = np.concatenate(pending)
            log_series(self.rec, sensor_entity(name), rows[:, 0], rows[:, 1])
            pending.clear()

    def shown(self) -> Shown:
        return Shown(tuple(self._sensors), tuple(self._bands), tuple(self._peaks), self._impacts)

    def add(self, topic: str, t_s: float, values: np.ndarray, dims: list[tuple[str, int]]) -> None:
        """One message of a monitoring topic (``values`` its data as floats, ``dims`` its layout)."""
        if (name := sensor_name(topic)) is not None:
            rows = _table(values, dims, 2, "sample x t|value")
            if len(rows) == 0:
                return
            if name not in self._sensors:
                self._sensors.append(name)
                self._on_new()
            pending = self._samples.setdefault(name, [])
            pending.append(rows.copy())
            if sum(len(r) for r in pending) >= self.SAMPLE_BATCH:
                self._send_samples(name)
        elif is_bands_topic(topic):
            self._add_bands(t_s, values, dims)
        elif is_band_centres(topic):
            table = _table(values, dims, 2, "band x exact|nominal")  # no bands (no sensors): an empty table
            if not np.all(table > 0):
                raise OddMessageError(f"band centres of {values.size} values, expected band x exact|nominal, > 0 Hz")
            self.centres = table[:, 1].copy()
        elif (kind := peak_kind(topic)) is not None:
            self._add_peaks(kind, t_s, values, dims)
        elif is_impacts_topic(topic):
            self._add_impacts(values, dims)

    def add_text(self, topic: str, text: str) -> None:
        """A ``std_msgs/String`` of a monitoring topic: ``layout/sensors`` (the sensor entries, JSON)."""
        if not is_sensor_layout(topic):
            return
        try:
            entries = json.loads(text)
            names = [str(entry["name"]) for entry in entries]
        except (ValueError, TypeError, KeyError) as err:
            raise OddMessageError(f"layout/sensors is not a JSON list of sensor entries with a name ({err})") from None
        self.names = names

    # -- internals ---------------------------------------------------------------------------
    def _add_bands(self, t_s: float, values: np.ndarray, dims: list[tuple[str, int]]) -> None:
        if len(dims) != 2 or dims[0][1] * dims[1][1] != values.size:
            raise OddMessageError(f"{values.size} band levels with layout {_shape(dims)}, expected sensor x band")
        levels = values.reshape(dims[0][1], dims[1][1])
        if self.centres is not None and self.centres.size == levels.shape[1]:
            number = np.round(10.0 * np.log10(self.centres))  # band number of the nominal centre: 0 = 1 Hz
        else:
            number = np.arange(levels.shape[1], dtype=float)  # no (matching) centres yet: the band index
        for i, row in enumerate(levels):
            name = self.names[i] if self.names is not None and i < len(self.names) else f"sensor {i}"
            if name not in self._bands:
                self._bands.append(name)
                self._on_new()
            finite = np.isfinite(row)  # NaN: above the sensor's Nyquist frequency or no energy: no bar
            log_bands(self.rec, band_entity(name), t_s, row[finite], number[finite])

    def _add_peaks(self, kind: str, t_s: float, values: np.ndarray, dims: list[tuple[str, int]]) -> None:
        table = _table(values, dims, 2, f"{kind} x max|min")
        if len(table) == 0:
            raise OddMessageError(f"no {kind} peaks")
        if kind not in self._peaks:
            self._peaks.append(kind)
            self._on_new()
        kn = table / 1e3
        if kind == "wheel":  # one series per wheel; the train's length may change (live `cars`)
            if self._wheels != len(kn):
                self._send(PEAK_ENTITY[kind])  # a batch holds rows of one size
                self._wheels = len(kn)
                log_peak_styling(self.rec, kind, len(kn))
            self._row(PEAK_ENTITY[kind], t_s, kn[:, 0])
            return
        if kind not in self._styled:
            self._styled.add(kind)
            log_peak_styling(self.rec, kind, 2)
        # The largest element: its max, and the smallest min (NaN only if every element is).
        top = np.nanmax(kn[:, 0]) if np.isfinite(kn[:, 0]).any() else np.nan
        bottom = np.nanmin(kn[:, 1]) if np.isfinite(kn[:, 1]).any() else np.nan
        self._row(PEAK_ENTITY[kind], t_s, np.array([top, bottom]))

    def _add_impacts(self, values: np.ndarray, dims: list[tuple[str, int]]) -> None:
        rows = _table(values, dims, len(IMPACT_COLUMNS), "impact x " + "|".join(IMPACT_COLUMNS))
        if len(rows) == 0:
            return
        if not self._impacts:
            self._impacts = True
            log_impact_styling(self.rec)
            self._on_new()
        for row in rows:  # buffered like the other series: a chunk per batch, not per message
            self.impact_count += 1
            self._row(IMPACTS_ENTITY, float(row[5]), np.asarray(row[2] / 1e3))
            self.rec.set_time(TIMELINE, duration=float(row[5]))
            self.rec.log(IMPACT_LOG_ENTITY, rr.TextLog(
                f"train {row[0]:.0f} wheel {row[1]:.0f}: {row[2] / 1e3:.1f} kN = {row[4]:.2f} x static at x = {row[3]:.2f} m"))
        self.rec.reset_time()


def _table(values: np.ndarray, dims: list[tuple[str, int]], columns: int, expected: str) -> np.ndarray:
    """The rows of an n x ``columns`` message, or OddMessageError naming the ``expected`` layout."""
    if len(dims) != 2 or dims[1][1] != columns or dims[0][1] * columns != values.size:
        raise OddMessageError(f"{values.size} values with layout {_shape(dims)}, expected {expected}")
    return values.reshape(dims[0][1], columns)


def _shape(dims: list[tuple[str, int]]) -> str:
    return " x ".join(str(size) for _, size in dims) or "no layout"

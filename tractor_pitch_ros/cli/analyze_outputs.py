"""
What ``tractor-pitch analyze`` writes, row by row as the estimates come: CSV, events, bag.

- :class:`CsvRows`: the estimates' CSV, written in blocks of :data:`BLOCK_ROWS` rows (each
  block one ``%`` format and one write), so memory does not grow with the recording and an
  interrupted run leaves every block it finished, each row whole.
- :class:`EventsTable`: the braking and traction events of
  :mod:`tractor_pitch_ros.core.events` as a CSV beside it (``est.events.csv`` for
  ``est.csv``), one line per event as it closes.
- :class:`EstimatesBag`: ``--bag-out DIR``, the estimates as a rosbag2 (mcap) with the
  ``pitch_estimator`` node's output topics and types, absolute names (``/pitch_estimate``,
  ``/pitch_markers``), written through rosbags' public ``Writer`` API only.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Callable, Optional, Sequence

import numpy as np

from tractor_pitch_ros.core.errors import BagError
from tractor_pitch_ros.core.events import EVENT_COLUMNS, Event

BLOCK_ROWS = 2048
"""Rows formatted and written at once."""

TIME_COLUMNS = ('time_s', 'stamp_ns')
"""The first two CSV columns: seconds since the recording's first message (9 decimals:
nanoseconds), and the absolute stamp in integer nanoseconds."""


def events_path_for(csv_path: Path) -> Path:
    """``est.events.csv`` beside ``est.csv`` (or ``NAME.events.csv`` beside ``NAME``)."""
    stem = csv_path.stem if csv_path.suffix == '.csv' else csv_path.name
    return csv_path.with_name(f'{stem}.events.csv')


def _open(path: Path) -> Any:
    try:
        return path.open('w', encoding='utf-8', newline='')
    except OSError as err:
        raise BagError(f'cannot write {path}: {err.strerror}') from err


class CsvRows:
    """
    The CSV of the estimates: header on the first row, then blocks of rows.

    ``on_block(time_s, table)`` receives every written block as numbers (the plot's
    summary), ``table`` mapping each column to its values.
    """

    def __init__(self, path: Path,
                 on_block: Optional[Callable[[np.ndarray, dict[str, np.ndarray]], None]] = None
                 ) -> None:
        self.path = path
        self.rows = 0
        self.columns: tuple[str, ...] = ()
        self._on_block = on_block
        self._values: list[Any] = []
        self._pending = 0
        self._line = ''
        self._file = _open(path)

    def add(self, row: dict[str, Any]) -> None:
        """Append one row: ``time_s`` and ``stamp_ns`` first, then the estimate's columns."""
        if not self.columns:
            rest = [k for k in row if k not in TIME_COLUMNS]
            self.columns = TIME_COLUMNS + tuple(rest)
            self._line = ','.join(['%.9f', '%d'] + ['%.10g'] * len(rest)) + '\n'
            self._write(','.join(self.columns) + '\n')
        self._values.extend(map(row.__getitem__, self.columns))
        self._pending += 1
        if self._pending >= BLOCK_ROWS:
            self.flush()

    def flush(self) -> None:
        """Write the pending rows."""
        if not self._pending:
            return
        values, n = self._values, self._pending
        text = (self._line * n) % tuple(values)
        self._write(text.replace('nan', ''))
        self._values, self._pending = [], 0
        self.rows += n
        if self._on_block is not None:
            table = np.array(values, dtype=float).reshape(n, len(self.columns))
            self._on_block(table[:, 0], {k: table[:, i] for i, k in enumerate(self.columns)})

    def _write(self, text: str) -> None:
        try:
            self._file.write(text)
        except OSError as err:
            raise BagError(f'cannot write {self.path}: {err.strerror}') from err

    def close(self) -> None:
        """Write what is pending and close the file."""
        try:
            self.flush()
        finally:
            self._file.close()


def _cell(value: Any) -> str:
    if isinstance(value, str):
        return value
    if isinstance(value, int):
        return str(value)
    return '' if math.isnan(value) else f'{value:.10g}'


class EventsTable:
    """The events table: header, then one line per event, flushed as it closes."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.events: list[Event] = []
        self._file = _open(path)
        self._file.write(','.join(EVENT_COLUMNS) + '\n')

    def add(self, event: Event) -> None:
        """Append one event and flush it to the file."""
        self.events.append(event)
        try:
            self._file.write(','.join(map(_cell, event)) + '\n')
            self._file.flush()
        except OSError as err:
            raise BagError(f'cannot write {self.path}: {err.strerror}') from err

    def close(self) -> None:
        """Close the file."""
        self._file.close()


def summary_lines(events: Sequence[Event]) -> list[str]:
    """Summarise the events for people: the counts, then one line per kind."""
    if not events:
        return ['events: none (no braking or traction beyond the detection threshold)']
    lines = [f'events: {len(events)} ({sum(e.kind == "braking" for e in events)} braking, '
             f'{sum(e.kind == "traction" for e in events)} traction)']
    for kind, name in (('braking', 'anti-dive'), ('traction', 'anti-lift')):
        chosen = [e for e in events if e.kind == kind]
        if not chosen:
            continue

        def mean(field: str) -> float:
            values = [getattr(e, field) for e in chosen if math.isfinite(getattr(e, field))]
            return sum(values) / len(values) if values else math.nan
        lines.append(
            f'  {kind}: mean accel {mean("mean_accel_g"):+.2f} g, front share '
            f'{mean("bf_share_mean"):.3f}, alpha {mean("alpha_mean"):.2f}, h_sf for 100 % '
            f'{1e3 * mean("hsf_100_m_mean"):.0f} mm, {name} {mean("anti_dive_pct_mean"):.0f} '
            f'%, pitch peak {mean("pitch_peak_deg"):+.3f} deg, steady '
            f'{mean("pitch_steady_deg"):+.3f} deg (means over {len(chosen)})')
    return lines


class EstimatesBag:
    """
    ``--bag-out``: the estimates as the ``pitch_estimator`` node publishes them, in a bag.

    ``/pitch_estimate`` (``sensor_msgs/msg/JointState``, one per estimate, the node's own
    bytes) and ``/pitch_markers`` (``visualization_msgs/msg/MarkerArray``, every
    ``marker_period_s`` of input time), stamped and timestamped with the input stamp.
    """

    def __init__(self, path: Path, params: Any, node_values: dict[str, Any]) -> None:
        # Imported here: rclpy's message packages are needed only for a bag out.
        from rclpy.serialization import serialize_message
        from rosbags.interfaces import (Qos, QosDurability, QosHistory, QosLiveliness,
                                        QosReliability, QosTime)
        from rosbags.rosbag2 import StoragePlugin, Writer
        from rosbags.typesys import Stores, get_typestore

        from tractor_pitch_ros.bag.writer import METADATA_VERSION, prepare_bag_dir
        from tractor_pitch_ros.node_parameters import ESTIMATOR_NODE_PARAMETERS
        from tractor_pitch_ros.nodes import outputs

        defaults = {name: default for name, default, *_ in ESTIMATOR_NODE_PARAMETERS}
        settings = {**defaults, **{k: v for k, v in node_values.items() if k in defaults}}
        self._frame_id = str(settings['frame_id'])
        self._marker_period_s = float(settings['marker_period_s'])
        self._pitch_scale = float(settings['marker_pitch_scale'])
        self._params = params
        self._numeric = outputs.NumericOutput(self._frame_id)
        self._markers = outputs.markers
        self._time = outputs.Time
        self._serialize = serialize_message
        self._last_marker_s = -math.inf
        self.path = path
        self.count = 0
        infinite = QosTime(9223372036, 854775807)
        qos = Qos(QosHistory.UNKNOWN, 0, QosReliability.RELIABLE, QosDurability.VOLATILE,
                  infinite, infinite, QosLiveliness.AUTOMATIC, infinite, False)
        store = get_typestore(Stores.ROS2_JAZZY)
        prepare_bag_dir(path)
        try:
            self._writer = Writer(path, version=METADATA_VERSION,
                                  storage_plugin=StoragePlugin.MCAP)
            self._writer.open()
        except Exception as err:  # rosbags' WriterError, OSError
            raise BagError(f'cannot create bag {path}: {err}') from err
        add = self._writer.add_connection
        self._estimate_conn = add('/' + outputs.OUTPUT_TOPIC, 'sensor_msgs/msg/JointState',
                                  typestore=store, offered_qos_profiles=[qos])
        self._marker_conn = add('/' + outputs.MARKER_TOPIC,
                                'visualization_msgs/msg/MarkerArray', typestore=store,
                                offered_qos_profiles=[qos])

    def add(self, estimate: Any, stamp_ns: int) -> None:
        """Write the numeric output of one estimate, and markers when they are due."""
        stamp = self._time(sec=stamp_ns // 1_000_000_000, nanosec=stamp_ns % 1_000_000_000)
        write = self._writer.write
        write(self._estimate_conn, stamp_ns, self._numeric(estimate, stamp))
        self.count += 1
        due = estimate.stamp_s - self._last_marker_s
        if due >= self._marker_period_s or due < 0.0:
            self._last_marker_s = estimate.stamp_s
            markers = self._markers(self._params, estimate, stamp, self._frame_id,
                                    self._pitch_scale)
            write(self._marker_conn, stamp_ns, self._serialize(markers))
            self.count += 1

    def close(self) -> None:
        """Finish the bag (summary, metadata.yaml)."""
        self._writer.close()

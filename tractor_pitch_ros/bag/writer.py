"""
Write simulated topics as a rosbag2 bag (rosbags, Jazzy typestore) and the truth CSV.

The bag is what ``ros2 bag record`` of the tractor's sensor topics would leave: metadata
version 9, the mcap storage plugin by default (sqlite3 on request), one connection per input
topic of :mod:`tractor_pitch_ros.bag.contract` with its Jazzy message type and definition hash,
under its absolute name (``/imu``, as the recorder stores names), receive timestamps equal
to the header stamps, and the offered QoS as the Jazzy recorder writes it for a sensor-data
publisher discovered over DDS: best effort, volatile, history ``unknown`` with depth 0 (DDS
discovery does not carry them) and infinite deadline/lifespan/lease
(``sec: 9223372036, nsec: 854775807``).

Messages are serialised by patching a template: every message of one layout (e.g. an IMU
sample, or a JointState with four velocities and no effort) has the same CDR bytes except its
stamp and values, so one template is serialised with rosbags and the stamps and float64
values of all messages are written into copies of it with numpy at the offsets rosbags put
them (found by serialising sentinels). This is exact CDR (the round-trip test decodes every
message with rosbags) and an order of magnitude faster than building each message. The bag
itself is written through rosbags' public API only (``Writer.add_connection``, ``write``).
"""

from __future__ import annotations

import functools
import math
import shutil
import struct
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import numpy as np
from rosbags.interfaces import (Qos, QosDurability, QosHistory, QosLiveliness,
                                QosReliability, QosTime)
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from tractor_pitch_ros.bag.contract import DEFAULT_JOINT_NAMES, INPUT_TOPICS
from tractor_pitch_ros.core.errors import BagError

# The streams are duck-typed (``tractor_pitch_ros.sim.sensors`` defines them): the bag layer
# does not import the simulator.
ImuStream = JointStream = SensorData = SpeedStream = Any

STORAGES = {'mcap': StoragePlugin.MCAP, 'sqlite3': StoragePlugin.SQLITE3}
"""Storage plugins by their ``ros2 bag`` name."""

METADATA_VERSION = 9
"""rosbag2 metadata version written (Jazzy's)."""

FRAME_ID = 'base_link'
"""Frame of the IMU and the radar speed (REP-105 body frame)."""

_INFINITE = QosTime(9223372036, 854775807)
SENSOR_QOS = Qos(QosHistory.UNKNOWN, 0, QosReliability.BEST_EFFORT, QosDurability.VOLATILE,
                 _INFINITE, _INFINITE, QosLiveliness.AUTOMATIC, _INFINITE, False)
"""Offered QoS of a sensor-data publisher as ``ros2 bag record`` (Jazzy) records it."""

_TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
_SEC_SENTINEL = 0x5A3C1E0F
_NSEC_SENTINEL = 0x2B4D6F01


def _sentinel(k: int) -> float:
    """Return a float64 that cannot occur by chance in a template (one per value slot)."""
    return struct.unpack('<d', struct.pack('<Q', 0x7FE1234500000000 + 7919 * (k + 1)))[0]


class _Template:
    """CDR bytes of one message layout with the offsets of its stamp and float64 slots."""

    def __init__(self, msgtype: str, build: Callable[[Any, Sequence[float]], Any],
                 slots: int) -> None:
        stamp = _TYPESTORE.types['builtin_interfaces/msg/Time'](
            sec=_SEC_SENTINEL, nanosec=_NSEC_SENTINEL)
        values = [_sentinel(k) for k in range(slots)]
        raw = bytes(_TYPESTORE.serialize_cdr(build(stamp, values), msgtype))
        self.template = np.frombuffer(raw, dtype=np.uint8)
        self.sec_at = self._find(raw, struct.pack('<I', _SEC_SENTINEL))
        self.nsec_at = self._find(raw, struct.pack('<I', _NSEC_SENTINEL))
        self.slot_at = [self._find(raw, struct.pack('<d', v)) for v in values]

    @staticmethod
    def _find(raw: bytes, pattern: bytes) -> int:
        at = raw.find(pattern)
        if at < 0 or raw.find(pattern, at + 1) >= 0:
            raise BagError('message template: a field offset is ambiguous (internal error)')
        return at

    def render(self, stamp_ns: np.ndarray, values: np.ndarray) -> list[bytes]:
        """One CDR message per row: stamps (N,) in ns and float64 values (N, slots)."""
        n = stamp_ns.size
        buf = np.tile(self.template, (n, 1))
        sec, nsec = np.divmod(stamp_ns.astype(np.int64), 1_000_000_000)
        buf[:, self.sec_at:self.sec_at + 4] = sec.astype('<i4').view(np.uint8).reshape(n, 4)
        buf[:, self.nsec_at:self.nsec_at + 4] = nsec.astype('<u4').view(np.uint8).reshape(n, 4)
        vals = np.ascontiguousarray(values, dtype='<f8')
        for k, at in enumerate(self.slot_at):
            buf[:, at:at + 8] = vals[:, k:k + 1].view(np.uint8).reshape(n, 8)
        size = self.template.size
        raw = buf.tobytes()
        return [raw[i:i + size] for i in range(0, n * size, size)]


def _types(name: str) -> Any:
    return _TYPESTORE.types[name]


def _header(stamp: Any, frame_id: str) -> Any:
    return _types('std_msgs/msg/Header')(stamp=stamp, frame_id=frame_id)


@functools.lru_cache(maxsize=32)
def _joint_template(names: tuple[str, ...], fields: tuple[str, ...]) -> _Template:
    """Template of a JointState carrying ``fields`` (position/velocity/effort) per name."""
    n = len(names)

    def build(stamp: Any, values: Sequence[float]) -> Any:
        arrays = {key: np.zeros(0) for key in ('position', 'velocity', 'effort')}
        for j, key in enumerate(fields):
            arrays[key] = np.array(values[j * n:(j + 1) * n])
        joint_state = _types('sensor_msgs/msg/JointState')
        return joint_state(header=_header(stamp, ''), name=list(names), **arrays)
    return _Template('sensor_msgs/msg/JointState', build, n * len(fields))


def _imu_build(stamp: Any, v: Sequence[float]) -> Any:
    """
    Build an Imu from 19 slots.

    Orientation xyzw (4), its covariance diagonal (3), angular velocity (3), its covariance
    diagonal (3), linear acceleration (3), its covariance diagonal (3).
    """
    def cov(a: float, b: float, c: float) -> np.ndarray:
        return np.array([a, 0.0, 0.0, 0.0, b, 0.0, 0.0, 0.0, c])
    vec, quat = _types('geometry_msgs/msg/Vector3'), _types('geometry_msgs/msg/Quaternion')
    return _types('sensor_msgs/msg/Imu')(
        header=_header(stamp, FRAME_ID), orientation=quat(x=v[0], y=v[1], z=v[2], w=v[3]),
        orientation_covariance=cov(*v[4:7]), angular_velocity=vec(x=v[7], y=v[8], z=v[9]),
        angular_velocity_covariance=cov(*v[10:13]),
        linear_acceleration=vec(x=v[13], y=v[14], z=v[15]),
        linear_acceleration_covariance=cov(*v[16:19]))


def _twist_build(stamp: Any, v: Sequence[float]) -> Any:
    vec = _types('geometry_msgs/msg/Vector3')
    twist = _types('geometry_msgs/msg/Twist')(linear=vec(x=v[0], y=0.0, z=0.0),
                                              angular=vec(x=0.0, y=0.0, z=0.0))
    return _types('geometry_msgs/msg/TwistStamped')(header=_header(stamp, FRAME_ID),
                                                    twist=twist)


def _imu_messages(imu: ImuStream) -> list[bytes]:
    n = imu.stamp_ns.size
    values = np.zeros((n, 19))
    if imu.pitch_rad is None:
        values[:, 4] = -1.0   # REP-145: element 0 = -1 means "no orientation estimate"
    else:
        values[:, 1] = np.sin(0.5 * imu.pitch_rad)
        values[:, 3] = np.cos(0.5 * imu.pitch_rad)
        values[:, 4:7] = imu.pitch_var
    values[:, 7:10] = imu.gyro
    values[:, 10:13] = imu.gyro_var
    values[:, 13:16] = imu.accel
    values[:, 16:19] = imu.accel_var
    return _imu_template().render(imu.stamp_ns, values)


@functools.lru_cache(maxsize=1)
def _imu_template() -> _Template:
    return _Template('sensor_msgs/msg/Imu', _imu_build, 19)


@functools.lru_cache(maxsize=1)
def _twist_template() -> _Template:
    return _Template('geometry_msgs/msg/TwistStamped', _twist_build, 1)


def _joint_messages(stream: JointStream, names: Sequence[str]) -> list[bytes]:
    """Messages of a JointState stream; per-message field presence for merged topics."""
    n = stream.stamp_ns.size
    carried = [(key, getattr(stream, key)) for key in ('position', 'velocity', 'effort')
               if getattr(stream, key) is not None]
    present = {key: getattr(stream, f'{key}_present', None) for key, _ in carried}
    masks = np.stack([np.ones(n, bool) if present[key] is None else present[key]
                      for key, _ in carried], axis=1)
    out: list[bytes] = [b''] * n
    for pattern in {tuple(row) for row in masks.tolist()}:
        rows = np.flatnonzero((masks == np.array(pattern)).all(axis=1))
        fields = tuple(key for (key, _), on in zip(carried, pattern) if on)
        values = np.hstack([arr[rows] for (key, arr), on in zip(carried, pattern) if on])
        rendered = _joint_template(tuple(names), fields).render(stream.stamp_ns[rows], values)
        for i, raw in zip(rows.tolist(), rendered):
            out[i] = raw
    return out


def _speed_messages(stream: SpeedStream) -> list[bytes]:
    return _twist_template().render(stream.stamp_ns, stream.speed_m_s[:, None])


def prepare_bag_dir(path: Path) -> None:
    """Make room for a bag at ``path``: refuse anything but a previous bag there."""
    if not path.exists():
        return
    bag_files = {'.mcap', '.db3', '.yaml'}
    if not path.is_dir() or not (path / 'metadata.yaml').is_file() or any(
            p.is_dir() or p.suffix not in bag_files for p in path.iterdir()):
        raise BagError(f'{path} exists and is not a previous bag; choose another --out '
                       f'directory')
    shutil.rmtree(path)


class BagWriter:
    """
    A new bag folder kept open, to which time slices of the simulated topics are appended.

    ``with BagWriter(path) as bag: bag.write(slice)`` for consecutive slices of one run
    (``SensorData``, e.g. from ``sim.sensors.SensorSlicer``): each slice's messages are
    merged into receive-time order and written, so only one slice is ever held as messages.
    Every stamp of a slice must lie after the previous slice's last one; the bag is then the
    one :func:`write_bag` writes from the slices joined, byte for byte. ``topic_names`` maps
    input roles to topic names (default: the roles as absolute names, ``/imu``, as
    ``ros2 bag record`` stores them); ``custom_data`` goes to the metadata's
    ``custom_data`` map (string values). ``count`` is the number of messages written.
    """

    ROLES = ('wheel_torque', 'brake_torque', 'wheel_slip', 'ground_speed', 'imu')
    """Topic roles in connection order (ties between stamps keep this order)."""

    def __init__(self, path: str | Path, storage: str = 'mcap',
                 joint_names: Sequence[str] = DEFAULT_JOINT_NAMES,
                 topic_names: Mapping[str, str] | None = None,
                 custom_data: Mapping[str, str] | None = None) -> None:
        """Check the storage; nothing is created before ``__enter__``."""
        if storage not in STORAGES:
            raise BagError(f'storage {storage!r} is not supported: choose '
                           f'{", ".join(STORAGES)}')
        self.path, self.storage = Path(path), storage
        self.joint_names = tuple(joint_names)
        self.topic_names = dict(topic_names or {})
        self.custom_data = dict(custom_data or {})
        self.count = 0
        self._last_stamp = -1
        self._writer: Writer | None = None
        self._connections: list[Any] = []

    def __enter__(self) -> 'BagWriter':
        """Create the bag folder (a previous bag there is replaced) and its connections."""
        prepare_bag_dir(self.path)
        try:
            writer = Writer(self.path, version=METADATA_VERSION,
                            storage_plugin=STORAGES[self.storage])
            for key, value in self.custom_data.items():
                writer.set_custom_data(key, value)
            writer.open()
        except Exception as err:  # rosbags raises its own WriterError and OSErrors
            raise BagError(f'cannot create bag {self.path}: {err}') from err
        self._writer = writer
        try:
            self._connections = [
                writer.add_connection(self.topic_names.get(role, f'/{role}'),
                                      INPUT_TOPICS[role].msgtype, typestore=_TYPESTORE,
                                      offered_qos_profiles=[SENSOR_QOS])
                for role in self.ROLES]
        except BaseException:
            writer.close()
            raise
        return self

    def __exit__(self, *exc: object) -> None:
        """Close the bag (its metadata is written then)."""
        if self._writer is not None:
            self._writer.close()
            self._writer = None

    def write(self, data: SensorData) -> int:
        """Append one time slice of every topic; returns its message count."""
        if self._writer is None:
            raise BagError(f'bag {self.path} is not open (use BagWriter in a with statement)')
        streams = [getattr(data, role) for role in self.ROLES]
        raws = [_joint_messages(stream, self.joint_names) for stream in streams[:3]]
        raws += [_speed_messages(streams[3]), _imu_messages(streams[4])]
        cids, stamps, messages = _merged(list(range(len(streams))),
                                         [stream.stamp_ns for stream in streams], raws)
        if stamps and stamps[0] <= self._last_stamp:
            raise BagError(f'bag {self.path}: a slice starts at stamp {stamps[0]} ns, not '
                           f'after the previous slice\'s last stamp {self._last_stamp} ns')
        write, connections = self._writer.write, self._connections
        for cid, stamp, raw in zip(cids, stamps, messages):
            write(connections[cid], stamp, raw)
        if stamps:
            self._last_stamp = stamps[-1]
        self.count += len(messages)
        return len(messages)


def write_bag(path: str | Path, data: SensorData, storage: str = 'mcap',
              joint_names: Sequence[str] = DEFAULT_JOINT_NAMES,
              topic_names: Mapping[str, str] | None = None,
              custom_data: Mapping[str, str] | None = None) -> int:
    """
    Write every topic of ``data`` to a new bag folder ``path``; returns the message count.

    One slice through :class:`BagWriter` (its arguments).
    """
    with BagWriter(path, storage, joint_names, topic_names, custom_data) as bag:
        return bag.write(data)


def _merged(ids: Sequence[int], stamps: Sequence[np.ndarray], raws: Sequence[list[bytes]]
            ) -> tuple[list[int], list[int], list[bytes]]:
    """
    Merge all streams into receive-time order: stream indices, stamps, messages.

    Ties keep the stream order, so a bag is byte-for-byte reproducible.
    """
    cid = np.concatenate([np.full(s.size, i, dtype=np.int64) for i, s in zip(ids, stamps)])
    stamp = np.concatenate(stamps).astype(np.int64)
    order = np.lexsort((cid, stamp))
    flat = [raw for stream in raws for raw in stream]
    return cid[order].tolist(), stamp[order].tolist(), [flat[i] for i in order.tolist()]


def truth_csv_text(columns: Mapping[str, np.ndarray], header: bool = True) -> str:
    """
    Rows of a truth CSV as text (with the header of column names, or without).

    One row per entry of the columns; numbers as ``%.10g``; NaN as an empty cell. Slices of
    a table formatted one by one and joined (header first only) are the table's text.
    """
    keys = list(columns)
    table = np.column_stack([np.asarray(columns[k], dtype=float) for k in keys])
    # One % over the whole table, as Python floats: the formatting itself is what is left.
    line = ','.join(['%.10g'] * len(keys)) + '\n'
    body = (line * len(table)) % tuple(table.ravel().tolist())
    return (','.join(keys) + '\n' if header else '') + body.replace('nan', '')


def write_truth_csv(path: str | Path, columns: Mapping[str, np.ndarray]) -> None:
    """``truth.csv``: a header of column names, one row per step; NaN as an empty cell."""
    path = Path(path)
    try:
        path.write_text(truth_csv_text(columns), encoding='utf-8')
    except OSError as err:
        raise BagError(f'cannot write {path}: {err.strerror}') from err


def read_truth_csv(path: str | Path) -> dict[str, np.ndarray]:
    """
    Read a truth (or analyze) CSV back: columns of floats, empty cells as NaN.

    A column with any other text in it (such as the ``phase`` of a validation truth) is
    kept as an array of strings.
    """
    path = Path(path)
    try:
        lines = path.read_text(encoding='utf-8').splitlines()
    except OSError as err:
        raise BagError(f'cannot read {path}: {err.strerror}') from err
    if not lines:
        raise BagError(f'{path} is empty')
    keys = lines[0].split(',')
    rows = [line.split(',') for line in lines[1:] if line]
    for number, row in enumerate(rows, start=2):
        if len(row) != len(keys):
            raise BagError(f'{path}: line {number} has {len(row)} cells, the header '
                           f'{len(keys)}')
    columns = list(zip(*rows)) if rows else [()] * len(keys)
    return {key: _column(cells) for key, cells in zip(keys, columns)}


def _column(cells: Sequence[str]) -> np.ndarray:
    """Cells of one CSV column as floats (empty: NaN), or as strings if any is text."""
    try:
        return np.array([float(c) if c else math.nan for c in cells], dtype=float)
    except ValueError:
        return np.array(cells, dtype=str)

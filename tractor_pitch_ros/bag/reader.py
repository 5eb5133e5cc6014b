"""
The one place that opens rosbag2 bags (with rosbags) for replay, ``analyze`` and tests.

API (stable; replay and ``tractor-pitch analyze`` build on it)::

    from tractor_pitch_ros.bag.reader import open_bag

    with open_bag('path/to/bag') as bag:        # a bag folder, or a .db3 / .mcap file
        bag.topics                              # {name: TopicInfo}, sorted by name
        bag.start_ns, bag.end_ns, bag.duration_ns, bag.message_count
        bag.unknown_types                       # {topic: msgtype} the typestore cannot decode
        for topic, msgtype, timestamp_ns, rawdata in bag.messages(topics=None):
            msg = bag.deserialize(rawdata, msgtype)   # rosbags dataclass (Jazzy typestore)
        decode = bag.decoder(msgtype)           # the fastest decoding of one type

- ``open_bag(path, strict=False) -> BagReader`` is a context manager; ``BagReader(path)``
  with ``open()``/``close()`` works too.
- Damaged recordings (a recorder killed, the power lost): a storage file rosbags refuses
  (mcap without summary or footer, a chunk cut mid-record, an sqlite3 file cut short) is
  read by the salvage scanners of :mod:`tractor_pitch_ros.bag.salvage` as far as it is
  whole, and a folder without ``metadata.yaml`` from its storage files alone.
  ``bag.damage`` lists what was found (:class:`~tractor_pitch_ros.bag.salvage.Damage`:
  file, problem, byte offset, messages recovered, last stamp), ``bag.damage_report()`` says
  it in one line; with ``strict`` the damage is a
  :class:`~tractor_pitch_ros.core.errors.DamagedBagError`. Undamaged bags go through
  rosbags alone.
- ``TopicInfo``: ``name``, ``msgtype``, ``count`` (messages recorded), ``qos``
  (tuple of :class:`QosOffer`, the publishers' offered profiles as recorded), ``msgdef``
  (the message definition the bag carries, ``''`` if none) and ``known`` (decodable).
- ``messages(topics=None, start_ns=None, stop_ns=None)`` yields
  ``(topic, msgtype, timestamp_ns, rawdata: bytes)`` in receive-timestamp order, every
  message of the bag (or of ``topics``, an iterable of names), ``start_ns <= t < stop_ns``.
  ``rawdata`` is the stored CDR, unchanged.
- ``deserialize(rawdata, msgtype)`` decodes with the ROS 2 Jazzy typestore, to which the
  types whose definitions the bag carries have been added (message definitions, and
  service-event types built from a carried ``.srv`` definition).
- ``decoder(msgtype)`` returns a function of ``rawdata`` for one stream of messages (one
  topic): for the input contract's types (:data:`VIEWS`: JointState, Imu, TwistStamped) a
  parser into named tuples with the message's field names (sequences as tuples), 5-10
  times faster than rosbags; for any other type, or bytes that are not regular
  little-endian CDR, ``deserialize``.
- Every failure is a :class:`~tractor_pitch_ros.core.errors.BagError` with a one-line message
  naming the bag: missing path, folder with neither ``metadata.yaml`` nor a storage file,
  unsupported file, a storage file with no complete message left (empty, garbage, cut in its
  header), a bag without any message, an undecodable message.

Topics whose type the typestore does not know (and whose definition the bag does not carry
in a usable form) are reported once, on open, as one warning of the ``tractor_pitch_ros.bag``
logger naming the topics and their types; their raw messages are still yielded.

Reader pitfall this module works around: for a bag *folder*, rosbags matches the topics of
``metadata.yaml`` to those of the storage file including their QoS, and the talker bags
recorded by ROS 2 Foxy spell "infinite deadline" differently in the two places (``0`` vs
``2147483647 s``), so rosbags yields no message at all. We therefore ask for the storage
files' own connections, which always match, and keep the metadata only for topic
information (counts and offered QoS, normalised so both spellings mean the same).
"""

from __future__ import annotations

import functools
import logging
import struct
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import Any, Callable, Iterable, Iterator, NamedTuple

from rosbags.interfaces import Connection, MessageDefinitionFormat
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_types_from_idl, get_types_from_msg, get_typestore

from tractor_pitch_ros.bag.salvage import Damage, damage_report, refuse, salvage
from tractor_pitch_ros.bag.salvage_sqlite import cut_short as sqlite_cut_short
from tractor_pitch_ros.core.errors import BagError

LOGGER = logging.getLogger('tractor_pitch_ros.bag')

STORAGE_SUFFIXES = {'.mcap': 'mcap', '.db3': 'sqlite3'}
"""Storage files that can be opened on their own, and their rosbag2 storage plugin."""

# QoS durations at or above this many seconds are "infinite" (RMW_DURATION_INFINITE is
# 2**63-1 ns; Foxy wrote 2**31-1 s + 2**32-1 ns); 0 is "unspecified". Both mean "none".
_INFINITE_S = 2**31 - 1


@dataclass(frozen=True)
class QosOffer:
    """
    One QoS profile a recorded publisher offered, ROS-free.

    Policies are lower-case rclpy names (``reliable``, ``transient_local``, ...); durations
    are integer nanoseconds, ``None`` where the recording says "unspecified" or "infinite".
    """

    history: str
    depth: int
    reliability: str
    durability: str
    deadline_ns: int | None
    lifespan_ns: int | None
    liveliness: str
    liveliness_lease_duration_ns: int | None
    avoid_ros_namespace_conventions: bool


@dataclass(frozen=True)
class TopicInfo:
    """A topic of the bag: name, type, recorded message count and offered QoS."""

    name: str
    msgtype: str
    count: int
    qos: tuple[QosOffer, ...]
    msgdef: str
    known: bool

    @property
    def transient_local(self) -> bool:
        """Whether every recorded publisher offered transient-local durability (latched)."""
        return bool(self.qos) and all(q.durability == 'transient_local' for q in self.qos)


def _duration_ns(value: Any) -> int | None:
    sec, nsec = int(value.sec), int(value.nsec)
    if (sec == 0 and nsec == 0) or sec >= _INFINITE_S:
        return None
    return sec * 1_000_000_000 + nsec


def _policy(value: Any) -> str:
    """Lower-case rclpy name of a rosbags QoS enum member (``QosDurability.VOLATILE``)."""
    return str(getattr(value, 'name', value)).lower()


def _qos_offer(qos: Any) -> QosOffer:
    return QosOffer(
        history=_policy(qos.history),
        depth=int(qos.depth),
        reliability=_policy(qos.reliability),
        durability=_policy(qos.durability),
        deadline_ns=_duration_ns(qos.deadline),
        lifespan_ns=_duration_ns(qos.lifespan),
        liveliness=_policy(qos.liveliness),
        liveliness_lease_duration_ns=_duration_ns(qos.liveliness_lease_duration),
        avoid_ros_namespace_conventions=bool(qos.avoid_ros_namespace_conventions),
    )


def _offers(conn: Connection) -> tuple[QosOffer, ...]:
    return tuple(_qos_offer(q) for q in getattr(conn.ext, 'offered_qos_profiles', ()) or ())


def _service_event_types(srvdef: str, msgtype: str) -> dict[str, Any]:
    """
    Types of ``pkg/srv/Name_Event`` from a carried ``.srv`` definition (request --- reply).

    rosbag2 stores a service event topic's definition as the service's text; rosbags
    parses messages only, so the request, the response and the event (REP 2012 layout) are
    built here.
    """
    base = msgtype[:-len('_Event')]
    text = srvdef.split('\n', 1)[1] if srvdef.startswith('MSG:') else srvdef
    request, _, response = text.partition('\n---\n')
    types: dict[str, Any] = {}
    types.update(get_types_from_msg(request, f'{base}_Request'))
    types.update(get_types_from_msg(response, f'{base}_Response'))
    types.update(get_types_from_msg(
        f'service_msgs/ServiceEventInfo info\n{base}_Request[<=1] request\n'
        f'{base}_Response[<=1] response\n', msgtype))
    return _srv_names(types)


def _srv_names(value: Any) -> Any:
    """Undo rosbags' ``pkg/srv/msg/Name`` spelling of names given as ``pkg/srv/Name``."""
    if isinstance(value, str):
        return value.replace('/srv/msg/', '/srv/')
    if isinstance(value, dict):
        return {_srv_names(k): _srv_names(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return type(value)(_srv_names(v) for v in value)
    return value


# -- Fast views of the input contract's message types -------------------------------------
#
# rosbags decodes any type through generated code that builds a dataclass per nested message
# and a numpy array per float sequence: about 20-40 us a message here, more than the whole
# per-message budget of ``analyze``. The contract's three types have a fixed CDR layout, so
# they are parsed here with a few ``struct`` calls into named tuples with the same field
# names (float arrays as tuples of floats). The parsers apply rosbags' own checks (string
# terminators, sequence lengths that fit, trailing bytes); anything they do not accept as
# regular little-endian CDR falls back to rosbags, which decodes it or names the problem.


class Time(NamedTuple):
    """``builtin_interfaces/msg/Time``."""

    sec: int
    nanosec: int


class Header(NamedTuple):
    """``std_msgs/msg/Header``."""

    stamp: Time
    frame_id: str


class Vector3(NamedTuple):
    """``geometry_msgs/msg/Vector3``."""

    x: float
    y: float
    z: float


class Quaternion(NamedTuple):
    """``geometry_msgs/msg/Quaternion``."""

    x: float
    y: float
    z: float
    w: float


class Twist(NamedTuple):
    """``geometry_msgs/msg/Twist``."""

    linear: Vector3
    angular: Vector3


class TwistStamped(NamedTuple):
    """``geometry_msgs/msg/TwistStamped``."""

    header: Header
    twist: Twist


class JointState(NamedTuple):
    """``sensor_msgs/msg/JointState``; the sequences are tuples."""

    header: Header
    name: tuple[str, ...]
    position: tuple[float, ...]
    velocity: tuple[float, ...]
    effort: tuple[float, ...]


class Imu(NamedTuple):
    """``sensor_msgs/msg/Imu``; the covariances are tuples of 9 floats."""

    header: Header
    orientation: Quaternion
    orientation_covariance: tuple[float, ...]
    angular_velocity: Vector3
    angular_velocity_covariance: tuple[float, ...]
    linear_acceleration: Vector3
    linear_acceleration_covariance: tuple[float, ...]


class _Irregular(Exception):
    """Not regular little-endian CDR of the type: let rosbags decode it or say why."""


class _Malformed(_Irregular):
    """Little-endian CDR whose lengths do not fit the bytes: no message of any encoding."""


_new = tuple.__new__  # builds a named tuple at a third of the cost of calling its class
_START = struct.Struct('<BBxxiII')  # encapsulation, sec, nanosec, frame_id length
_UINT32 = struct.Struct('<I')


@functools.lru_cache(maxsize=64)
def _floats(count: int) -> struct.Struct:
    return struct.Struct(f'<{count}d')


def _header(raw: bytes) -> tuple[Header, int]:
    """Parse the header at the start of the payload; return it and the offset after it."""
    if len(raw) < 17:  # encapsulation, stamp, a frame_id of one byte at least
        raise _Malformed(f'{len(raw)} bytes are too short for a header')
    zero, little, sec, nanosec, size = _START.unpack_from(raw)
    end = 16 + size
    if not zero and little == 1 and end > len(raw):
        raise _Malformed(f'frame_id length {size} exceeds the {len(raw)} bytes')
    if zero or little != 1 or size < 1 or end > len(raw) or raw[end - 1] != 0:
        raise _Irregular  # big-endian, not CDR, or a broken string: rosbags' business
    return _new(Header, (_new(Time, (sec, nanosec)), raw[16:end - 1].decode())), end


def _float_sequence(raw: bytes, pos: int) -> tuple[tuple[float, ...], int, int]:
    """
    Parse the float64 sequence whose count is at ``pos`` (4-aligned).

    Return the values, the offset of the first one (after the count when there is none)
    and the end.
    """
    if pos + 4 > len(raw):
        raise _Malformed(f'the message ends at byte {len(raw)} before a sequence count')
    (count,) = _UINT32.unpack_from(raw, pos)
    pos += 4
    if pos + 8 * count > len(raw):
        raise _Malformed(f'sequence of {count} float64 exceeds the {len(raw)} bytes')
    if not count:
        return (), pos, pos
    pos += (4 - pos) & 7  # 8-aligned relative to the payload, which starts at byte 4
    return _floats(count).unpack_from(raw, pos), pos, pos + 8 * count


def _end(raw: bytes, pos: int) -> None:
    if pos + 3 < len(raw):  # rosbags: more than the alignment padding is left over
        raise _Irregular


def _names(raw: bytes, pos: int) -> tuple[tuple[str, ...], int]:
    """Parse the string sequence whose count is at ``pos`` (4-aligned); return it, the end."""
    if pos + 4 > len(raw):
        raise _Malformed(f'the message ends at byte {len(raw)} before the names')
    (count,) = _UINT32.unpack_from(raw, pos)
    pos += 4
    if pos + 5 * count > len(raw):
        raise _Malformed(f'sequence of {count} names exceeds the {len(raw)} bytes')
    names = []
    for _ in range(count):
        pos = (pos + 3) & -4
        if pos + 4 > len(raw):
            raise _Malformed(f'the message ends at byte {len(raw)} inside the names')
        (size,) = _UINT32.unpack_from(raw, pos)
        end = pos + 4 + size
        if end > len(raw):
            raise _Malformed(f'name length {size} exceeds the {len(raw)} bytes')
        if size < 1 or raw[end - 1] != 0:
            raise _Irregular
        names.append(raw[pos + 4:end - 1].decode())
        pos = end
    return tuple(names), pos


# Every parser below reads one message in full, and returns with it the message's *layout*:
# a Struct reading all its numbers from byte 0 (encapsulation, stamp, floats, trailing
# sequence counts), the bytes from offset 12 up to its first float (frame_id, joint names,
# first count and padding) and a function of the Struct's values that checks the trailing
# counts and builds the view. Messages of one topic have the same layout, message after
# message; a parser of one stream (:func:`_stream`) then checks the length and those
# bytes, and reads the rest with one unpack.

_Layout = tuple[int, bytes, struct.Struct, Callable[[tuple], Any]]


def _joint_state(raw: bytes) -> tuple[JointState, _Layout]:
    header, pos = _header(raw)
    names, pos = _names(raw, (pos + 3) & -4)
    position, first, pos = _float_sequence(raw, (pos + 3) & -4)
    velocity, v_start, v_end = _float_sequence(raw, pos)
    effort, e_start, e_end = _float_sequence(raw, v_end)
    _end(raw, e_end)
    counts = (len(position), len(velocity), len(effort))
    n_p, n_v, n_e = counts
    fixed = struct.Struct(f'<BBxxiI{first - 12}x{n_p}dI{v_start - pos - 4}x{n_v}d'
                          f'I{e_start - v_end - 4}x{n_e}d')
    at_v, at_e = 5 + n_p, 6 + n_p + n_v  # indices of the first velocity and effort
    frame_id, new = header.frame_id, _new

    def build(v: tuple) -> JointState | None:
        if v[at_v - 1] != n_v or v[at_e - 1] != n_e:
            return None
        return new(JointState, (new(Header, (new(Time, v[2:4]), frame_id)), names,
                                v[4:at_v - 1], v[at_v:at_e - 1], v[at_e:]))
    message = _new(JointState, (header, names, position, velocity, effort))
    return message, (len(raw), raw[12:first], fixed, build)


def _floats_after_header(raw: bytes, count: int) -> tuple[Header, tuple[float, ...], int]:
    """Parse the header and the ``count`` float64 that follow it (8-aligned), and the end."""
    header, pos = _header(raw)
    pos += (4 - pos) & 7
    if pos + 8 * count > len(raw):
        raise _Malformed(f'{len(raw)} bytes are too short for the {count} float64 of the type')
    values = _floats(count).unpack_from(raw, pos)
    _end(raw, pos + 8 * count)
    return header, values, pos


def _imu(raw: bytes) -> tuple[Imu, _Layout]:
    header, v, first = _floats_after_header(raw, 37)  # quaternion, 9, vector, 9, vector, 9
    frame_id, new = header.frame_id, _new

    def build(v: tuple) -> Imu:
        return new(Imu, (new(Header, (new(Time, v[2:4]), frame_id)), new(Quaternion, v[4:8]),
                         v[8:17], new(Vector3, v[17:20]), v[20:29], new(Vector3, v[29:32]),
                         v[32:41]))
    message = build((0, 1) + tuple(header.stamp) + v)
    return message, (len(raw), raw[12:first], struct.Struct(f'<BBxxiI{first - 12}x37d'), build)


def _twist_stamped(raw: bytes) -> tuple[TwistStamped, _Layout]:
    header, v, first = _floats_after_header(raw, 6)
    frame_id, new = header.frame_id, _new

    def build(v: tuple) -> TwistStamped:
        twist = new(Twist, (new(Vector3, v[4:7]), new(Vector3, v[7:10])))
        return new(TwistStamped, (new(Header, (new(Time, v[2:4]), frame_id)), twist))
    message = build((0, 1) + tuple(header.stamp) + v)
    return message, (len(raw), raw[12:first], struct.Struct(f'<BBxxiI{first - 12}x6d'), build)


_MAX_LAYOUTS = 8
"""Layouts a stream parser keeps (message lengths, and layouts of one length)."""


def _stream(parse: Callable[[bytes], tuple[Any, _Layout]],
            fallback: Callable[[bytes], Any],
            malformed: Callable[[bytes, str], Any] | None = None) -> Callable[[bytes], Any]:
    """
    Return a parser of one stream of messages that reuses the layouts it has seen.

    A topic may alternate between a few layouts (wheel speeds in every other hub torque
    message), so they are kept by message length, a few at most. What ``parse`` does not
    take as regular little-endian CDR goes to ``fallback``; with ``malformed``, bytes whose
    lengths cannot be a message (shorter than a header, a sequence or a string longer than
    the bytes left, in little-endian CDR) go there with the problem instead.
    """
    layouts: dict[int, list[_Layout]] = {}

    def parse_stream(raw: bytes) -> Any:
        for _, head, fixed, build in layouts.get(len(raw), ()):
            if raw.startswith(head, 12):
                values = fixed.unpack_from(raw)
                if values[0] == 0 and values[1] == 1:  # little-endian CDR
                    message = build(values)
                    if message is not None:
                        return message
        try:
            message, layout = parse(raw)
        except _Malformed as err:
            return fallback(raw) if malformed is None else malformed(raw, str(err))
        except Exception:  # _Irregular, struct.error, UnicodeDecodeError
            return fallback(raw)
        if len(layouts) >= _MAX_LAYOUTS:
            layouts.clear()
        same_size = layouts.setdefault(layout[0], [])
        same_size.insert(0, layout)
        del same_size[_MAX_LAYOUTS:]
        return message
    return parse_stream


VIEWS: dict[str, Callable[[bytes], tuple[Any, _Layout]]] = {
    'sensor_msgs/msg/JointState': _joint_state,
    'sensor_msgs/msg/Imu': _imu,
    'geometry_msgs/msg/TwistStamped': _twist_stamped,
}
"""The types :meth:`BagReader.decoder` parses into the named tuples above."""


def stream_decoder(msgtype: str, fallback: Callable[[bytes], Any],
                   malformed: Callable[[bytes, str], Any] | None = None
                   ) -> Callable[[bytes], Any]:
    """
    Return the parser of one stream of ``msgtype`` CDR messages (a type of :data:`VIEWS`).

    The messages become the named tuples above; what the views do not parse as regular
    CDR goes to ``fallback``, or, when its lengths cannot be a message, to ``malformed``
    with the problem (if given). For readers of CDR from elsewhere than a bag (the
    estimator node's raw subscriptions, whose middleware deserialiser prints on bad bytes);
    :meth:`BagReader.decoder` is the same with rosbags behind.
    """
    return _stream(VIEWS[msgtype], fallback, malformed)


class BagReader:
    """An open rosbag2 bag; see the module docstring for the API."""

    def __init__(self, path: str | Path, strict: bool = False) -> None:
        self.path = Path(path)
        self.strict = strict
        self.topics: dict[str, TopicInfo] = {}
        self.unknown_types: dict[str, str] = {}
        self.start_ns = 0
        self.end_ns = 0
        self.message_count = 0
        self.storage = ''
        self.damage: tuple[Damage, ...] = ()
        # Each part: an open reader (rosbags, or the salvage of a damaged file) and the
        # storage file's own connections (see the reader pitfall above).
        self._parts: list[tuple[Any, list[Connection]]] = []
        self._typestore = get_typestore(Stores.ROS2_JAZZY)

    @property
    def duration_ns(self) -> int:
        """Time from the first to the last message, ns (rosbag2's metadata duration)."""
        return self.end_ns - self.start_ns

    def _fail(self, problem: str) -> BagError:
        return BagError(f'bag {self.path}: {problem}')

    def _storage_files(self) -> list[Path]:
        """Return the storage files of the bag: the file itself, or a folder's, in name order."""
        if not self.path.is_dir():
            return [self.path]
        return sorted(p for p in self.path.iterdir() if p.suffix in STORAGE_SUFFIXES)

    def _check_path(self) -> None:
        if not self.path.exists():
            raise self._fail('no such file or directory')
        if self.path.is_dir():
            if not (self.path / 'metadata.yaml').is_file() and not self._storage_files():
                raise self._fail('folder has no metadata.yaml and no .mcap or .db3 storage '
                                 'file')
        elif self.path.suffix not in STORAGE_SUFFIXES:
            raise self._fail(f'not a rosbag2 bag: expected a folder with metadata.yaml or a '
                             f'.mcap/.db3 storage file, got {self.path.suffix or "no suffix"!r}')

    def open(self) -> BagReader:
        """
        Open the bag, read its topics and register the types it carries.

        A bag rosbags cannot open (a recording cut short, a folder without metadata.yaml)
        is read file by file, each damaged file by the salvage scanners
        (:mod:`tractor_pitch_ros.bag.salvage`): :attr:`damage` says what was found, and
        :meth:`damage_report` in one line; with ``strict`` the damage is an error.
        """
        self._check_path()
        try:
            try:
                cut = [f.name for f in self._storage_files()
                       if f.suffix == '.db3' and f.is_file() and sqlite_cut_short(f)]
                if cut:  # SQLite would read the lost tail of a page as zeros
                    raise BagError(f'{", ".join(cut)} shorter than its header says')
                self._parts = [self._rosbags(self.path)]
            except Exception as err:  # rosbags, sqlite (apsw), yaml and struct errors alike
                self._open_files(err)
            self._load()
            if self.damage and self.strict:
                raise refuse(self.path, self.damage, self.message_count, self.start_ns)
        except BaseException:
            self.close()
            raise
        return self

    @staticmethod
    def _rosbags(path: Path) -> tuple[Reader, list[Connection]]:
        reader = Reader(path)
        reader.open()
        storages = getattr(reader.storage, 'storages', None)
        if storages is None:  # a single storage file
            return reader, list(reader.connections)
        return reader, [c for s in storages for c in s.connections]

    def _open_files(self, error: Exception) -> None:
        """Open the storage files one by one, salvaging those rosbags refuses."""
        files = self._storage_files()
        damage = []
        if self.path.is_dir() and not (self.path / 'metadata.yaml').is_file():
            damage.append(Damage(self.path, 'no metadata.yaml (the recorder stopped before '
                                 'writing it): read from the storage files alone'))
        if not files:
            raise self._fail(f'cannot be read and has no .mcap or .db3 storage file to read '
                             f'alone (rosbags: {_first_line(error)})') from error
        for file in files:
            if not (file.suffix == '.db3' and sqlite_cut_short(file)):
                try:
                    self._parts.append(self._rosbags(file))
                    continue
                except Exception as err:
                    error = err
            try:
                part = salvage(file)
            except BagError as err:
                where = '' if file == self.path else f'{file.name}: '
                raise self._fail(f'{where}cannot be read (truncated or corrupt?): '
                                 f'{err}') from err
            self._parts.append((part, part.connections))
            damage.append(part.damage or Damage(
                file, f'unreadable by rosbags ({_first_line(error)}), read record by record'))
        if not damage:  # every file reads: the folder's metadata.yaml is what rosbags refused
            damage.append(Damage(self.path, f'metadata.yaml unusable ({_first_line(error)}): '
                                 f'read from the storage files alone'))
        self.damage = tuple(damage)

    def _load(self) -> None:
        readers = [reader for reader, _ in self._parts]
        first = readers[0]
        storages = getattr(getattr(first, 'storage', None), 'storages', None)
        if storages:
            self.storage = next((name for name, plugin in first.storage.STORAGE_PLUGINS.items()
                                 if isinstance(storages[0], plugin)), '')
        else:
            self.storage = STORAGE_SUFFIXES.get(self._storage_files()[0].suffix, '')
        self.message_count = sum(r.message_count for r in readers)
        if self.message_count <= 0:
            raise self._fail('contains no messages')
        self.start_ns = min(r.start_time for r in readers if r.message_count)
        # rosbags' end is one past the last message
        self.end_ns = max(r.end_time for r in readers if r.message_count) - 1

        by_topic: dict[str, list[Connection]] = {}
        for reader in readers:
            for conn in reader.connections:
                by_topic.setdefault(conn.topic, []).append(conn)
        stored = {c.topic: c for _, conns in self._parts for c in conns}
        for name in sorted(by_topic):
            conns = by_topic[name]
            msgtype = conns[0].msgtype
            offers = tuple(q for c in conns for q in _offers(c))
            if not offers and name in stored:
                offers = _offers(stored[name])
            msgdef = next((c.msgdef for c in conns + [stored.get(name, conns[0])]
                           if c.msgdef.format != MessageDefinitionFormat.NONE), None)
            known = self._register(msgtype, msgdef)
            self.topics[name] = TopicInfo(
                name=name, msgtype=msgtype, count=sum(c.msgcount for c in conns), qos=offers,
                msgdef=msgdef.data if msgdef else '', known=known)
            if not known:
                self.unknown_types[name] = msgtype
        if self.unknown_types:
            LOGGER.warning('%s', self.unknown_report())

    def damage_report(self) -> str:
        """One line on the damage found and the messages recovered, or ``''``."""
        if not self.damage:
            return ''
        return damage_report(self.path, self.damage, self.message_count, self.start_ns)

    def _register(self, msgtype: str, msgdef: Any) -> bool:
        """Make ``msgtype`` decodable from the definition the bag carries; report success."""
        if msgtype in self._typestore.fielddefs:
            return True
        if msgdef is None or not msgdef.data.strip():
            return False
        try:
            if msgdef.format == MessageDefinitionFormat.IDL:
                types = get_types_from_idl(msgdef.data)
            elif '/srv/' in msgtype and msgtype.endswith('_Event'):
                types = _service_event_types(msgdef.data, msgtype)
            else:
                types = get_types_from_msg(msgdef.data, msgtype)
            self._typestore.register(types)
            # Prove the registration: a bogus definition (sqlite3 'hash1') must not pass.
            self._typestore.get_msgdef(msgtype)
        except Exception:  # an unparsable or placeholder definition: the type stays unknown
            LOGGER.debug('cannot register %s from the bag', msgtype, exc_info=True)
            return False
        return msgtype in self._typestore.fielddefs

    def unknown_report(self) -> str:
        """One line naming the topics whose types cannot be decoded, or ``''``."""
        if not self.unknown_types:
            return ''
        items = ', '.join(f'{t} ({m})' for t, m in sorted(self.unknown_types.items()))
        return (f'bag {self.path}: {len(self.unknown_types)} topic(s) of types unknown to the '
                f'Jazzy typestore and not defined in the bag: {items}')

    def close(self) -> None:
        """Close the storage files (idempotent)."""
        parts, self._parts = self._parts, []
        for reader, _ in parts:
            if reader.is_open:
                reader.close()

    def __enter__(self) -> BagReader:
        return self if self._parts else self.open()

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()

    def messages(self, topics: Iterable[str] | None = None, start_ns: int | None = None,
                 stop_ns: int | None = None) -> Iterator[tuple[str, str, int, bytes]]:
        """Yield ``(topic, msgtype, timestamp_ns, rawdata)`` in timestamp order."""
        if not self._parts:
            raise self._fail('is not open')
        wanted = None if topics is None else set(topics)
        for reader, conns in self._parts:
            if wanted is not None:
                conns = [c for c in conns if c.topic in wanted]
                if not conns:
                    continue
            try:
                for conn, timestamp, data in reader.messages(conns, start_ns, stop_ns):
                    yield conn.topic, conn.msgtype, timestamp, bytes(data)
            except Exception as err:
                raise self._fail(f'cannot be read (truncated or corrupt?): {err}') from err

    def decoder(self, msgtype: str) -> Callable[[bytes], Any]:
        """
        Return the fastest decoding of ``msgtype``'s CDR bytes (one message each call).

        The contract's types (:data:`VIEWS`) become named tuples with the message's field
        names; every other type, and whatever the views do not parse as regular CDR, goes
        through :meth:`deserialize` (so its errors are :meth:`deserialize`'s).
        """
        generic = functools.partial(_deserialize_as, self.deserialize, msgtype)
        return stream_decoder(msgtype, generic) if msgtype in VIEWS else generic

    def deserialize(self, rawdata: bytes, msgtype: str) -> Any:
        """Decode one message's CDR bytes into a rosbags dataclass."""
        if msgtype not in self._typestore.fielddefs:
            raise self._fail(f'type {msgtype} is unknown to the Jazzy typestore and not '
                             f'defined in the bag')
        try:
            return self._typestore.deserialize_cdr(rawdata, msgtype)
        except Exception as err:
            raise self._fail(f'a {msgtype} message does not decode: {err}') from err


def _first_line(error: Exception) -> str:
    return str(error).strip().split('\n', 1)[0]


def _deserialize_as(deserialize: Callable[[bytes, str], Any], msgtype: str,
                    rawdata: bytes) -> Any:
    return deserialize(rawdata, msgtype)


def open_bag(path: str | Path, strict: bool = False) -> BagReader:
    """
    Open a rosbag2 bag (folder with metadata.yaml, or a .mcap/.db3 file) for reading.

    A damaged recording is read as far as it is whole (:attr:`BagReader.damage`); with
    ``strict`` it is a :class:`~tractor_pitch_ros.core.errors.DamagedBagError`.
    """
    return BagReader(path, strict).open()

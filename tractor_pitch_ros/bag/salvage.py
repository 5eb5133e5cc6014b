"""
What the salvage scanners share: the damage record, the storage they hand the reader, QoS.

A recording cut short (recorder killed, power lost) has no mcap footer or summary, or an
sqlite3 file whose last pages are missing; rosbags refuses both. The scanners of
:mod:`~tractor_pitch_ros.bag.salvage_mcap` and :mod:`~tractor_pitch_ros.bag.salvage_sqlite`
read such a file from its start, take every complete message before the damage and describe
the damage in a :class:`Damage`. :func:`salvage` picks the scanner by the file's suffix and
wraps its result in a :class:`SalvagedStorage`, which the reader
(:mod:`tractor_pitch_ros.bag.reader`) uses as it uses a rosbags reader: ``connections``,
``message_count``, ``start_time``, ``end_time`` (one past the last message) and
``messages(connections, start, stop)``.

Salvaged messages come in storage order (the order the recorder wrote them, which is its
receive-time order), each chunk of an mcap sorted by log time.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Collection, Iterator, Protocol

from rosbags.interfaces import (
    Connection, ConnectionExtRosbag2, MessageDefinition, MessageDefinitionFormat, Qos,
    QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime)

from tractor_pitch_ros.core.errors import BagError, DamagedBagError


@dataclass(frozen=True)
class Damage:
    """
    Where and how one storage file (or its folder) is damaged, and what was recovered.

    ``offset`` is the byte where the damage starts (the first record or page that is not
    whole), ``None`` for a problem of the folder (no metadata.yaml); ``size`` the file's
    size in bytes; ``recovered`` the complete messages read before the damage and
    ``last_ns`` the receive stamp of the last of them (ns, ``None`` without messages).
    """

    path: Path
    problem: str
    offset: int | None = None
    size: int = 0
    recovered: int = 0
    last_ns: int | None = None

    def describe(self) -> str:
        """One clause: the file, the problem and the byte where the damage starts."""
        where = '' if self.offset is None else f' at byte {self.offset:,} of {self.size:,}'
        return f'{self.path.name}: {self.problem}{where}'


def damage_report(bag: Path, damage: Collection[Damage], message_count: int,
                  start_ns: int) -> str:
    """One line for the user: the bag, every damage found, the messages recovered."""
    text = (f'bag {bag}: damaged recording ({"; ".join(d.describe() for d in damage)}): '
            f'{message_count} complete messages recovered')
    last = max((d.last_ns for d in damage if d.last_ns is not None), default=None)
    if last is not None:
        text += (f', the last of the damaged file {(last - start_ns) / 1e9:.3f} s after the '
                 f'first message (stamp {last} ns)')
    return text


def refuse(bag: Path, damage: Collection[Damage], message_count: int,
           start_ns: int) -> DamagedBagError:
    """Return the error of ``--strict``, which does not tolerate damage."""
    return DamagedBagError(damage_report(bag, damage, message_count, start_ns)
                           + ' (--strict refuses damaged recordings)')


@dataclass
class Topic:
    """A connection a scanner found: channel (mcap) or topics row (sqlite3)."""

    id: int
    name: str
    msgtype: str
    serialization_format: str = 'cdr'
    qos_yaml: str = ''
    msgdef_encoding: str = ''
    msgdef: str = ''
    count: int = 0


class Scan(Protocol):
    """What a scanner provides (see :class:`~.salvage_mcap.McapScan`)."""

    topics: dict[int, Topic]
    count: int
    start_ns: int
    end_ns: int
    damage: Damage | None

    def messages(self) -> Iterator[tuple[int, int, bytes]]:
        """Yield ``(topic id, timestamp_ns, rawdata)`` of every recovered message."""


_FORMATS = {'ros2msg': MessageDefinitionFormat.MSG, 'ros2idl': MessageDefinitionFormat.IDL}


class SalvagedStorage:
    """The recovered part of one damaged storage file, read like a rosbags reader."""

    def __init__(self, scan: Scan) -> None:
        self._scan = scan
        self.damage = scan.damage
        self.message_count = scan.count
        self.start_time = scan.start_ns
        self.end_time = scan.end_ns + 1
        self.is_open = True
        self.connections = [
            Connection(t.id, t.name, t.msgtype, MessageDefinition(
                _FORMATS.get(t.msgdef_encoding, MessageDefinitionFormat.NONE), t.msgdef), '',
                t.count, ConnectionExtRosbag2(t.serialization_format, qos_profiles(t.qos_yaml)),
                self)
            for t in scan.topics.values()]

    def messages(self, connections: Collection[Connection], start: int | None = None,
                 stop: int | None = None) -> Iterator[tuple[Connection, int, bytes]]:
        """Yield ``(connection, timestamp_ns, rawdata)`` of ``connections``, start <= t < stop."""
        by_id = {c.id: c for c in connections}
        low = -1 if start is None else start
        high = 2**64 if stop is None else stop
        for cid, timestamp, data in self._scan.messages():
            conn = by_id.get(cid)
            if conn is not None and low <= timestamp < high:
                yield conn, timestamp, data

    def close(self) -> None:
        """Nothing to release: every pass maps the file anew."""
        self.is_open = False


def salvage(path: Path) -> SalvagedStorage:
    """Recover the complete messages of the damaged storage file ``path`` (.mcap or .db3)."""
    # Imported here: the scanners import this module.
    from tractor_pitch_ros.bag.salvage_mcap import McapScan
    from tractor_pitch_ros.bag.salvage_sqlite import Sqlite3Scan
    if path.stat().st_size == 0:
        raise BagError('empty file (0 bytes)')
    storage = SalvagedStorage(McapScan(path) if path.suffix == '.mcap' else Sqlite3Scan(path))
    if storage.message_count == 0:
        damage = storage.damage
        where = f' (damage at byte {damage.offset:,}: {damage.problem})' if damage else ''
        raise BagError(f'no complete message before the damage{where}')
    return storage


# -- QoS as rosbag2 stores it (a YAML list of profiles) ------------------------------------

def _enum(kind: Any, value: Any) -> Any:
    try:
        return kind(value) if isinstance(value, int) else kind.__members__[str(value).upper()]
    except (KeyError, ValueError):
        return kind.UNKNOWN


def _time(value: Any) -> QosTime:
    value = value if isinstance(value, dict) else {}
    return QosTime(int(value.get('sec', 0)), int(value.get('nsec', 0)))


def qos_profiles(text: str) -> list[Qos]:
    """Parse rosbag2's ``offered_qos_profiles`` YAML; ``[]`` if empty or unreadable."""
    import yaml  # only damaged recordings need it
    try:
        items = yaml.safe_load(text) if text.strip() else []
    except yaml.YAMLError:
        return []
    if not isinstance(items, list):
        return []
    return [Qos(_enum(QosHistory, item.get('history')), int(item.get('depth', 0)),
                _enum(QosReliability, item.get('reliability')),
                _enum(QosDurability, item.get('durability')), _time(item.get('deadline')),
                _time(item.get('lifespan')), _enum(QosLiveliness, item.get('liveliness')),
                _time(item.get('liveliness_lease_duration')),
                bool(item.get('avoid_ros_namespace_conventions', False)))
            for item in items if isinstance(item, dict)]

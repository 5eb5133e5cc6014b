"""
Recover the messages of an sqlite3 rosbag2 file cut short, from its b-tree pages.

An SQLite file is a sequence of pages of one size (https://sqlite.org/fileformat.html);
page 1 starts with the 100-byte database header and holds ``sqlite_master``, the table of
tables. A file cut short lacks its last pages, among them interior pages of the
``messages`` b-tree, so SQLite stops at the first missing one with "database disk image is
malformed" and rosbags refuses the file. :class:`Sqlite3Scan` reads the pages itself:

- the small tables (``topics``, ``message_definitions``) by walking their b-trees from the
  root pages ``sqlite_master`` names, skipping what is missing;
- the messages from *every* table-leaf page of the file whose records have the shape of a
  ``messages`` row (id, topic_id integer, timestamp integer, data blob) and a known
  topic, so that leaves whose interior page is lost are found too. rosbag2 only appends,
  so the rows come in id order (the recorder's receive order); ids seen twice are taken
  once.

Only whole pages are read: the damage starts at the first page the file lacks.
"""

from __future__ import annotations

import mmap
import struct
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Iterator

from tractor_pitch_ros.bag.salvage import Damage, Topic
from tractor_pitch_ros.core.errors import BagError

MAGIC = b'SQLite format 3\x00'
_LEAF, _INTERIOR = 0x0D, 0x05  # table b-tree page types
_U16, _U32 = struct.Struct('>H'), struct.Struct('>I')
_INT = {1: 1, 2: 2, 3: 3, 4: 4, 5: 6, 6: 8}  # serial type -> big-endian integer bytes


def _varint(buf: bytes | memoryview, pos: int) -> tuple[int, int]:
    """Read the SQLite varint at ``pos`` (1-9 bytes, big-endian, 7 bits a byte, the 9th whole)."""
    value = 0
    for i in range(8):
        byte = buf[pos + i]
        value = (value << 7) | (byte & 0x7F)
        if byte < 0x80:
            return value, pos + i + 1
    return (value << 8) | buf[pos + 8], pos + 9


def _record(payload: bytes) -> list[Any]:
    """Decode a record: integers, floats, text, blobs (NULL as None)."""
    header_size, pos = _varint(payload, 0)
    types = []
    while pos < header_size:
        serial, pos = _varint(payload, pos)
        types.append(serial)
    body, values = header_size, []
    for serial in types:
        if serial in _INT:
            size = _INT[serial]
            values.append(int.from_bytes(payload[body:body + size], 'big', signed=True))
        elif serial == 7:
            size = 8
            values.append(struct.unpack_from('>d', payload, body)[0])
        elif serial in (8, 9):
            size = 0
            values.append(serial - 8)
        elif serial >= 12:
            size = (serial - 12) // 2
            chunk = payload[body:body + size]
            values.append(chunk.decode() if serial & 1 else chunk)
        else:
            size = 0
            values.append(None)
        body += size
    if body > len(payload):
        raise ValueError('record beyond its payload')
    return values


class _Pages:
    """The whole pages of a database file (mapped), and the cells of its table b-trees."""

    def __init__(self, buf: mmap.mmap, size: int) -> None:
        if size < 100 or buf[:16] != MAGIC:
            if size < 100 and MAGIC.startswith(buf[:min(size, 16)]):
                raise BagError(f'cut short inside the sqlite3 header ({size} bytes)')
            raise BagError('not an sqlite3 database (no sqlite3 header at byte 0)')
        (page_size,) = _U16.unpack_from(buf, 16)
        self.page_size = 65536 if page_size == 1 else page_size
        self.usable = self.page_size - buf[20]
        self.buf = buf
        self.pages = size // self.page_size
        (header_pages,) = _U32.unpack_from(buf, 28)
        valid = buf[24:28] == buf[92:96]  # the header's page count is up to date
        self.expected_pages = header_pages if valid and header_pages else self.pages
        self.missing: set[int] = set()  # pages a b-tree pointed to that the file lacks

    def page(self, number: int) -> tuple[int, int] | None:
        """Offset of page ``number``'s b-tree header and of the page, None if not whole."""
        if not 1 <= number <= self.pages:
            self.missing.add(number)
            return None
        base = (number - 1) * self.page_size
        return base + (100 if number == 1 else 0), base

    def cells(self, number: int) -> Iterator[tuple[int, bytes]]:
        """``(rowid, payload)`` of a table-leaf page (nothing for other pages)."""
        at = self.page(number)
        if at is None or self.buf[at[0]] != _LEAF:
            return
        head, base = at
        buf = self.buf
        (count,) = _U16.unpack_from(buf, head + 3)
        for k in range(count):
            (cell,) = _U16.unpack_from(buf, head + 8 + 2 * k)
            try:
                size, pos = _varint(buf, base + cell)
                rowid, pos = _varint(buf, pos)
                payload = self._payload(pos, size)
            except (IndexError, struct.error, ValueError):
                continue
            if payload is not None:
                yield rowid, payload

    def _payload(self, pos: int, size: int) -> bytes | None:
        """Return a cell's payload, following its overflow pages; None if one is missing."""
        usable = self.usable
        if size <= usable - 35:
            return self.buf[pos:pos + size]
        low = (usable - 12) * 32 // 255 - 23
        local = low + (size - low) % (usable - 4)
        local = local if local <= usable - 35 else low
        parts, left = [self.buf[pos:pos + local]], size - local
        (page,) = _U32.unpack_from(self.buf, pos + local)
        while left > 0:
            at = self.page(page)
            if at is None:
                return None
            _, base = at
            (page,) = _U32.unpack_from(self.buf, base)
            take = min(left, usable - 4)
            parts.append(self.buf[base + 4:base + 4 + take])
            left -= take
        return b''.join(parts)

    def table(self, root: int) -> Iterator[tuple[int, list[Any]]]:
        """``(rowid, values)`` of a table b-tree from its root, skipping missing pages."""
        stack, seen = [root], set()
        while stack:
            number = stack.pop()
            at = self.page(number)
            if at is None or number in seen:
                continue
            seen.add(number)
            head, base = at
            kind = self.buf[head]
            if kind == _LEAF:
                for rowid, payload in self.cells(number):
                    try:
                        yield rowid, _record(payload)
                    except (IndexError, ValueError, struct.error, UnicodeDecodeError):
                        continue
            elif kind == _INTERIOR:
                (count,) = _U16.unpack_from(self.buf, head + 3)
                (right,) = _U32.unpack_from(self.buf, head + 8)
                children = [_U32.unpack_from(self.buf, base + _U16.unpack_from(
                    self.buf, head + 12 + 2 * k)[0])[0] for k in range(count)]
                stack.extend(reversed(children + [right]))


def cut_short(path: Path) -> bool:
    """
    Return whether an SQLite file is shorter than the page count its header states.

    SQLite reads the missing tail of a last page as zeros without an error, so a file cut
    inside its last page can pass for whole; the header (when its count is up to date) says.
    """
    with path.open('rb') as file:
        header = file.read(100)
    if len(header) < 100 or not header.startswith(MAGIC) or header[24:28] != header[92:96]:
        return False  # not SQLite, or no valid count: SQLite's own checks decide
    (page_size,) = _U16.unpack_from(header, 16)
    (pages,) = _U32.unpack_from(header, 28)
    return path.stat().st_size < pages * (65536 if page_size == 1 else page_size)


def _is_message(values: list[Any], topics: dict[int, Topic]) -> bool:
    return (len(values) == 4 and values[0] is None and isinstance(values[1], int)
            and isinstance(values[2], int) and isinstance(values[3], bytes)
            and values[1] in topics)


class Sqlite3Scan:
    """
    One pass over the pages of a db3 file at construction (topics, counts, times, damage).

    :meth:`messages` reads the message pages again, one at a time.
    """

    def __init__(self, path: Path) -> None:
        self.path = path
        self.topics: dict[int, Topic] = {}
        self.count = 0
        self.start_ns = 2**63 - 1
        self.end_ns = 0
        self.damage: Damage | None = None
        self._leaves: list[int] = []  # message pages, in the order of their first id
        size = path.stat().st_size
        with self._mapped() as pages:
            self._read_topics(pages)
            firsts: list[tuple[int, int]] = []
            last_ns: int | None = None
            for number in range(1, pages.pages + 1):
                rows = self._message_rows(pages, number)
                if rows:
                    firsts.append((rows[0][0], number))
            firsts.sort()
            self._leaves = [number for _, number in firsts]
            for _rowid, topic_id, timestamp, _ in self._rows(pages):
                self.count += 1
                self.topics[topic_id].count += 1
                self.start_ns = min(self.start_ns, timestamp)
                self.end_ns = max(self.end_ns, timestamp)
                last_ns = timestamp  # rows come in id order
            total = pages.expected_pages
            if total > pages.pages or pages.missing or size % pages.page_size:
                problem = (f'cut short, {total - pages.pages} of {total} pages missing'
                           if total > pages.pages else
                           'b-tree pages beyond the end of the file' if pages.missing else
                           'cut short inside a page')
                self.damage = Damage(path, problem, pages.pages * pages.page_size, size,
                                     self.count, last_ns)

    @contextmanager
    def _mapped(self) -> Iterator[_Pages]:
        with self.path.open('rb') as file:
            with mmap.mmap(file.fileno(), 0, access=mmap.ACCESS_READ) as buf:
                yield _Pages(buf, self.path.stat().st_size)

    def _read_topics(self, pages: _Pages) -> None:
        roots = {values[1]: values[3] for _, values in pages.table(1)
                 if len(values) >= 4 and values[0] == 'table'}
        if 'topics' not in roots or 'messages' not in roots:
            raise BagError('no rosbag2 tables (topics, messages) in what is left of the file')
        definitions = {}
        if 'message_definitions' in roots:
            definitions = {v[1]: (v[2], v[3]) for _, v in pages.table(roots['message_definitions'])
                           if len(v) >= 4}
        for rowid, values in pages.table(roots['topics']):
            if len(values) < 4:
                continue
            name, msgtype, serialization = values[1:4]
            qos = values[4] if len(values) > 4 and isinstance(values[4], str) else ''
            encoding, msgdef = definitions.get(msgtype, ('', ''))
            self.topics[rowid] = Topic(rowid, name, msgtype, serialization, qos, encoding,
                                       msgdef)

    def _message_rows(self, pages: _Pages, number: int) -> list[tuple[int, int, int, bytes]]:
        rows = []
        for rowid, payload in pages.cells(number):
            try:
                values = _record(payload)
            except (IndexError, ValueError, struct.error, UnicodeDecodeError):
                continue
            if _is_message(values, self.topics):
                rows.append((rowid, values[1], values[2], values[3]))
        rows.sort()
        return rows

    def _rows(self, pages: _Pages) -> Iterator[tuple[int, int, int, bytes]]:
        last = -1
        for number in self._leaves:
            for row in self._message_rows(pages, number):
                if row[0] > last:
                    last = row[0]
                    yield row

    def messages(self) -> Iterator[tuple[int, int, bytes]]:
        """Yield ``(topic id, timestamp ns, rawdata)`` in id (recording) order."""
        with self._mapped() as pages:
            for _, topic_id, timestamp, data in self._rows(pages):
                yield topic_id, timestamp, bytes(data)

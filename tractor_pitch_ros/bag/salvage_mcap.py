r"""
Recover the complete messages of an mcap file cut short (no footer, no summary, a torn chunk).

An mcap file is the magic ``\x89MCAP0\r\n`` and a sequence of records, each an opcode
(uint8), a content length (uint64) and the content; rosbag2 puts Schema, Channel and
Message records in Chunk records (optionally zstd or lz4 compressed) and ends the file with
a summary and a Footer (https://mcap.dev/spec). rosbags reads the summary first, so a file
without one is refused whole. :class:`McapScan` walks the records from the start instead:
every whole record is taken, the records of a chunk cut short are taken as far as they are
whole (an uncompressed chunk byte by byte, a compressed one as far as its stream decodes),
and the first record that is not whole, or not a valid record, is where the damage starts.
"""

from __future__ import annotations

import mmap
import struct
from binascii import crc32
from pathlib import Path
from typing import Callable, Iterator

from tractor_pitch_ros.bag.salvage import Damage, Topic
from tractor_pitch_ros.core.errors import BagError

MAGIC = b'\x89MCAP0\r\n'

HEADER, FOOTER, SCHEMA, CHANNEL, MESSAGE, CHUNK = 0x01, 0x02, 0x03, 0x04, 0x05, 0x06
DATA_END = 0x0F
_NAMES = {HEADER: 'Header', FOOTER: 'Footer', SCHEMA: 'Schema', CHANNEL: 'Channel',
          MESSAGE: 'Message', CHUNK: 'Chunk', 0x07: 'MessageIndex', 0x08: 'ChunkIndex',
          0x09: 'Attachment', 0x0A: 'AttachmentIndex', 0x0B: 'Statistics', 0x0C: 'Metadata',
          0x0D: 'MetadataIndex', 0x0E: 'SummaryOffset', DATA_END: 'DataEnd'}
_MAX_OPCODE = 0x0F  # opcodes above are reserved or private: a scan that meets one is lost

_RECORD = struct.Struct('<BQ')            # opcode, content length
_MESSAGE = struct.Struct('<HIQQ')         # channel id, sequence, log time, publish time
_CHUNK = struct.Struct('<QQQI')           # start, end, uncompressed size, uncompressed crc
_U16, _U32, _U64 = struct.Struct('<H'), struct.Struct('<I'), struct.Struct('<Q')


class _Damaged(Exception):
    """The scan met damage at ``offset``: ``problem`` says what."""

    def __init__(self, offset: int, problem: str) -> None:
        super().__init__(problem)
        self.offset, self.problem = offset, problem


def _string(buf: bytes | memoryview, pos: int) -> tuple[str, int]:
    (size,) = _U32.unpack_from(buf, pos)
    end = pos + 4 + size
    if end > len(buf):
        raise struct.error('string beyond the record')
    return bytes(buf[pos + 4:end]).decode(), end


def _decompressor(compression: str) -> Callable[[bytes], bytes]:
    """Return a decoder of as much of a (possibly cut) compressed chunk as is whole."""
    if compression == '':
        return bytes
    if compression == 'zstd':
        try:
            from compression import zstd  # Python >= 3.14
        except ImportError:
            from backports import zstd  # what rosbags itself uses before 3.14
        return lambda data: zstd.ZstdDecompressor().decompress(data)
    if compression == 'lz4':
        from lz4.frame import LZ4FrameDecompressor
        return lambda data: LZ4FrameDecompressor().decompress(data)
    raise ValueError(f'unknown chunk compression {compression!r}')


class McapScan:
    """
    One pass over an mcap file at construction (topics, counts, times, damage).

    :meth:`messages` walks the file again for the messages, so memory stays that of one
    chunk whatever the file's length.
    """

    def __init__(self, path: Path) -> None:
        self.path = path
        self.topics: dict[int, Topic] = {}
        self._schemas: dict[int, tuple[str, str, str]] = {}
        self.count = 0
        self.start_ns = 2**63 - 1
        self.end_ns = 0
        self.damage: Damage | None = None
        self._damage_at: tuple[int, str] | None = None  # set by the index pass
        last_ns: int | None = None
        for cid, timestamp, _ in self._walk(index=True):
            self.count += 1
            self.topics[cid].count += 1
            self.start_ns = min(self.start_ns, timestamp)
            self.end_ns = max(self.end_ns, timestamp)
            last_ns = timestamp
        if self._damage_at is not None:
            offset, problem = self._damage_at
            self.damage = Damage(path, problem, offset, path.stat().st_size, self.count,
                                 last_ns)

    def messages(self) -> Iterator[tuple[int, int, bytes]]:
        """Yield ``(channel id, log time ns, rawdata)`` in file order, each chunk by time."""
        return self._walk(index=False)

    # --- the record walk -------------------------------------------------------------------

    def _walk(self, index: bool) -> Iterator[tuple[int, int, bytes]]:
        """Yield the messages; with ``index``, also collect schemas/channels and the damage."""
        with self.path.open('rb') as file:
            size = self.path.stat().st_size
            with mmap.mmap(file.fileno(), 0, access=mmap.ACCESS_READ) as buf:
                if buf[:8] != MAGIC:
                    if size < 8 and MAGIC.startswith(buf[:size]):
                        raise BagError(f'cut short inside the mcap magic ({size} bytes)')
                    raise BagError('not an mcap file (no mcap magic at byte 0)')
                try:
                    yield from self._records(buf, 8, size, index)
                except _Damaged as damage:
                    if index:
                        self._damage_at = (damage.offset, damage.problem)

    def _records(self, buf: bytes | memoryview, pos: int, end: int, index: bool,
                 chunk_at: int | None = None) -> Iterator[tuple[int, int, bytes]]:
        """
        Walk the records in ``buf[pos:end]``: the file's, or a chunk's at ``chunk_at``.

        Raise :class:`_Damaged` at the first record that is not whole or not valid; the
        offsets of a chunk's records count from ``chunk_at`` (the file offset of its records
        when uncompressed).
        """
        def offset(at: int) -> int:
            return at if chunk_at is None else chunk_at + at
        while pos < end:
            if pos + 9 > end:
                raise _Damaged(offset(pos), 'cut short inside a record header')
            op, length = _RECORD.unpack_from(buf, pos)
            start, stop = pos + 9, pos + 9 + length
            name = _NAMES.get(op, f'0x{op:02x}')
            if not 0 < op <= _MAX_OPCODE:
                raise _Damaged(offset(pos), f'no valid record (opcode 0x{op:02x})')
            if op == MESSAGE:
                if stop > end or length < _MESSAGE.size:
                    raise _Damaged(offset(pos), 'cut short inside a Message record')
                cid, _seq, log_time, _pub = _MESSAGE.unpack_from(buf, start)
                if cid not in self.topics:
                    raise _Damaged(offset(pos), f'a Message of unknown channel {cid}')
                # the index pass needs no data: no copy of it
                yield cid, log_time, b'' if index else bytes(buf[start + _MESSAGE.size:stop])
            elif op == CHUNK:
                yield from self._chunk(buf, pos, start, min(stop, end), stop > end, index)
            elif stop > end:
                raise _Damaged(offset(pos), f'cut short inside a {name} record')
            elif op == FOOTER and chunk_at is None:
                if buf[stop:stop + 8] != MAGIC:
                    raise _Damaged(stop, 'cut short inside the closing magic')
                return
            elif index and op in (SCHEMA, CHANNEL):
                try:
                    self._definition(op, buf[start:stop])
                except (struct.error, UnicodeDecodeError, KeyError) as err:
                    raise _Damaged(offset(pos), f'a {name} record that does not parse '
                                   f'({err})') from err
            pos = stop
        if chunk_at is None:
            raise _Damaged(end, 'cut short: no Footer')

    def _chunk(self, buf: bytes | memoryview, pos: int, start: int, stop: int, cut: bool,
               index: bool) -> Iterator[tuple[int, int, bytes]]:
        """
        Walk one Chunk record (``cut``: it ends beyond the file), its messages by log time.

        A whole chunk must decode to its recorded size and CRC; of a cut one, the records
        that are whole in what decodes are taken.
        """
        try:
            _t0, _t1, size, crc = _CHUNK.unpack_from(buf, start)
            compression, at = _string(buf, start + _CHUNK.size)
            (records_size,) = _U64.unpack_from(buf, at)
            decode = _decompressor(compression)
        except (struct.error, UnicodeDecodeError, ValueError) as err:
            raise _Damaged(pos, f'cut short inside a Chunk record header ({err})') from err
        at += 8
        try:
            records = decode(bytes(buf[at:min(at + records_size, stop)]))
        except Exception as err:  # zstd/lz4 errors of a corrupt stream
            raise _Damaged(pos, f'a Chunk that does not decompress ({err})') from err
        if not cut and (len(records) != size or (crc and crc32(records) != crc)):
            raise _Damaged(pos, 'a Chunk whose size or CRC does not check out')
        messages: list[tuple[int, int, bytes]] = []
        inner: _Damaged | None = None
        try:
            messages.extend(self._records(records, 0, len(records), index,
                                          at if compression == '' else 0))
        except _Damaged as damage:
            inner = damage
        messages.sort(key=lambda m: m[1])
        yield from messages
        if cut:
            # uncompressed: the first record not whole; compressed: the chunk itself
            offset = pos if compression else (at + len(records) if inner is None
                                              else inner.offset)
            raise _Damaged(offset, 'cut short inside a Chunk')
        if inner is not None:
            raise _Damaged(pos, f'a damaged Chunk ({inner.problem})')

    def _definition(self, op: int, content: bytes | memoryview) -> None:
        (ident,) = _U16.unpack_from(content, 0)
        if op == SCHEMA:
            name, pos = _string(content, 2)
            encoding, pos = _string(content, pos)
            (size,) = _U32.unpack_from(content, pos)
            data = bytes(content[pos + 4:pos + 4 + size]).decode()
            self._schemas[ident] = (name, encoding, data)
            return
        (schema_id,) = _U16.unpack_from(content, 2)
        topic, pos = _string(content, 4)
        encoding, pos = _string(content, pos)
        (size,) = _U32.unpack_from(content, pos)
        pos, stop, metadata = pos + 4, pos + 4 + size, {}
        while pos < stop:
            key, pos = _string(content, pos)
            metadata[key], pos = _string(content, pos)
        msgtype, msgdef_encoding, msgdef = self._schemas[schema_id]
        if ident not in self.topics:
            self.topics[ident] = Topic(ident, topic, msgtype, encoding,
                                       metadata.get('offered_qos_profiles', ''),
                                       msgdef_encoding, msgdef)

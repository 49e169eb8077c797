"""A bounded, damage-tolerant reader of MCAP records (the file's structure, not ROS messages).

The ``mcap`` library's :class:`~mcap.stream_reader.StreamReader` reads a chunk with
``zstandard.decompress(data, uncompressed_size)`` or ``lz4.frame.decompress(data)``: the
output is sized by the compressed frame's own header (or unbounded for lz4), not by the size
the chunk declares, so a 264 kB zstd chunk can make it allocate gigabytes; and it stops at
the first bad record. :func:`scan_records` replaces it:

- a record (or a chunk's declared uncompressed size) beyond :data:`MAX_RECORD_BYTES` is
  refused, and a record longer than what is left of the file is damage, not an allocation;
- a chunk is decompressed incrementally into at most its declared uncompressed size (one byte
  more is asked only to detect a chunk that decompresses to more than it declares);
- a chunk whose CRC, decompression or framing fails is skipped: when its record length is
  consistent the next record follows it; otherwise (and after any other bad record) the file
  is searched forward for the next chunk whose header is consistent and whose CRC matches
  (:func:`_resync`), so one bad chunk costs its own messages only;
- the summary section is checked against the footer's CRC; a damaged summary is damage, but
  its records are not used.

Every problem is appended, as one line naming the offset, to :attr:`Scan.problems`.
"""

from __future__ import annotations

import io
import struct
import zlib
from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import BinaryIO

from mcap.opcode import Opcode

__all__ = ["MAGIC", "MAX_RECORD_BYTES", "RawChannel", "RawMessage", "RawSchema", "Scan",
           "decompress_chunk", "scan_records"]

MAGIC = b"\x89MCAP0\r\n"
MAX_RECORD_BYTES = 256 << 20
"""Largest record, and largest declared uncompressed chunk, that is read (bytes). The
recorder's chunks are ``chunk_size`` (at most 64 MiB) plus one message."""
_RESYNC_WINDOW = 1 << 20
_KNOWN = frozenset(int(o) for o in Opcode)
_CHUNK_FIXED = 8 + 8 + 8 + 4 + 4 + 8  # start, end, uncompressed size, crc, len(compr), len(data)
COMPRESSIONS = ("", "zstd", "lz4")


class RecordError(Exception):
    """A record's body does not parse (internal to this module)."""


@dataclass
class RawSchema:
    id: int
    name: str
    encoding: str
    data: bytes


@dataclass
class RawChannel:
    id: int
    schema_id: int
    topic: str
    message_encoding: str
    metadata: dict[str, str]


class RawMessage:
    """A Message record: channel id, sequence, log and publish time (ns), payload."""

    __slots__ = ("channel_id", "data", "log_time", "publish_time", "sequence")

    def __init__(self, channel_id: int, sequence: int, log_time: int, publish_time: int,
                 data: bytes) -> None:
        self.channel_id = channel_id
        self.sequence = sequence
        self.log_time = log_time
        self.publish_time = publish_time
        self.data = data


@dataclass
class Scan:
    """What :func:`scan_records` found besides the messages."""

    profile: str | None = None
    """The Header's profile; None if no Header was read."""
    schemas: dict[int, RawSchema] = field(default_factory=dict)
    channels: dict[int, RawChannel] = field(default_factory=dict)
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    """Metadata records by name (the first good one of each name)."""
    summary_channels: dict[int, RawChannel] = field(default_factory=dict)
    summary_schemas: dict[int, RawSchema] = field(default_factory=dict)
    statistics_count: int | None = None
    """Message count of the (CRC-checked) summary's Statistics record."""
    problems: list[str] = field(default_factory=list)
    bad_chunks: int = 0
    truncated: bool = False
    """The file ends inside the data section (no footer)."""
    footer: bool = False


class _Body:
    """A record body: strict little-endian reads that raise RecordError past its end."""

    __slots__ = ("data", "pos")

    def __init__(self, data: bytes) -> None:
        self.data = data
        self.pos = 0

    def read(self, n: int) -> bytes:
        end = self.pos + n
        if n < 0 or end > len(self.data):
            raise RecordError(f"field of {n} bytes at {self.pos} overruns the record "
                              f"({len(self.data)} bytes)")
        out = self.data[self.pos:end]
        self.pos = end
        return out

    def u(self, fmt: str) -> int:
        size = struct.calcsize(fmt)
        (value,) = struct.unpack_from(fmt, self.read(size))
        return int(value)

    def string(self) -> str:
        raw = self.read(self.u("<I"))
        try:
            return raw.decode("utf-8")
        except UnicodeDecodeError:
            raise RecordError("a string is not UTF-8") from None

    def string_map(self) -> dict[str, str]:
        sub = _Body(self.read(self.u("<I")))
        out: dict[str, str] = {}
        while sub.pos < len(sub.data):
            key = sub.string()
            out[key] = sub.string()
        return out


def _schema(b: _Body) -> RawSchema:
    sid = b.u("<H")
    name, encoding = b.string(), b.string()
    return RawSchema(sid, name, encoding, b.read(b.u("<I")))


def _channel(b: _Body) -> RawChannel:
    cid, sid = b.u("<H"), b.u("<H")
    topic, encoding = b.string(), b.string()
    return RawChannel(cid, sid, topic, encoding, b.string_map())


def _message(body: bytes) -> RawMessage:
    if len(body) < 22:
        raise RecordError(f"message record of {len(body)} bytes (at least 22)")
    cid, seq, log, pub = struct.unpack_from("<HIQQ", body)
    return RawMessage(cid, seq, log, pub, body[22:])


@dataclass
class _ChunkHead:
    start: int
    end: int
    size: int
    crc: int
    compression: str
    data_offset: int
    data_length: int


def _chunk_head(body: bytes) -> _ChunkHead:
    """The chunk's fields before its data; RecordError if they do not fit its length."""
    if len(body) < _CHUNK_FIXED:
        raise RecordError("chunk record too short")
    start, end, size, crc, clen = struct.unpack_from("<QQQII", body)
    if clen > 16 or 32 + clen + 8 > len(body):
        raise RecordError(f"chunk compression name of {clen} bytes")
    try:
        compression = body[32:32 + clen].decode("ascii")
    except UnicodeDecodeError:
        raise RecordError("chunk compression name is not ASCII") from None
    (dlen,) = struct.unpack_from("<Q", body, 32 + clen)
    offset = 32 + clen + 8
    if offset + dlen != len(body):
        raise RecordError(f"chunk data of {dlen} bytes does not fit its record "
                          f"({len(body)} bytes)")
    if compression not in COMPRESSIONS:
        raise RecordError(f"chunk compression '{compression}': allowed none, zstd, lz4")
    return _ChunkHead(start, end, size, crc, compression, offset, dlen)


def decompress_chunk(compression: str, data: bytes, size: int) -> bytes:
    """The chunk's records: ``data`` decompressed into at most ``size`` (its declared
    uncompressed size, bytes); RecordError if it is beyond :data:`MAX_RECORD_BYTES`, does
    not decompress, or decompresses to another size."""
    if size > MAX_RECORD_BYTES:
        raise RecordError(f"chunk declares {size} uncompressed bytes, beyond the limit of "
                          f"{MAX_RECORD_BYTES} (refused, not decompressed)")
    if compression == "":
        out = data
    elif compression == "zstd":
        import zstandard

        try:
            reader = zstandard.ZstdDecompressor().stream_reader(io.BytesIO(data),
                                                                read_across_frames=True)
            parts, got = [], 0
            while got <= size:
                piece = reader.read(size + 1 - got)
                if not piece:
                    break
                parts.append(piece)
                got += len(piece)
            out = b"".join(parts)
        except zstandard.ZstdError as exc:
            raise RecordError(f"zstd chunk does not decompress ({exc})") from None
    else:
        import lz4.frame

        try:
            out = lz4.frame.LZ4FrameDecompressor().decompress(data, max_length=size + 1)
        except RuntimeError as exc:  # lz4 raises RuntimeError for a bad frame
            raise RecordError(f"lz4 chunk does not decompress ({exc})") from None
    if len(out) != size:
        more = "more than" if len(out) > size else f"{len(out)} bytes, not"
        raise RecordError(f"{compression or 'uncompressed'} chunk decompresses to {more} "
                          f"its declared {size} bytes")
    return out


def _chunk_records(head: _ChunkHead, body: bytes, check_crc: bool = True) -> bytes:
    data = body[head.data_offset:]
    records = decompress_chunk(head.compression, data, head.size)
    if check_crc and head.crc != 0 and zlib.crc32(records) != head.crc:
        raise RecordError(f"chunk CRC mismatch (declared {head.crc:#010x}, computed "
                          f"{zlib.crc32(records):#010x})")
    return records


def _inner(records: bytes, scan: Scan) -> Iterator[RawMessage]:
    """The records of a CRC-checked chunk (Schema, Channel, Message)."""
    pos, n = 0, len(records)
    while pos < n:
        if pos + 9 > n:
            raise RecordError("a record header overruns the chunk")
        op, length = struct.unpack_from("<BQ", records, pos)
        body = records[pos + 9:pos + 9 + length]
        if len(body) != length:
            raise RecordError("a record overruns the chunk")
        pos += 9 + length
        if op == Opcode.MESSAGE:
            yield _message(body)
        elif op == Opcode.CHANNEL:
            ch = _channel(_Body(body))
            scan.channels.setdefault(ch.id, ch)
        elif op == Opcode.SCHEMA:
            sc = _schema(_Body(body))
            scan.schemas.setdefault(sc.id, sc)


def _read_exact(fh: BinaryIO, n: int) -> bytes:
    return fh.read(n) if n else b""


def scan_records(fh: BinaryIO, size: int, scan: Scan) -> Iterator[RawMessage]:
    """The messages of MCAP file ``fh`` (``size`` bytes) in file order; fills ``scan``.

    The magic must have been checked by the caller. Never raises for damage: each problem
    is one line in ``scan.problems`` and the read goes on where it can (module docstring).
    """
    fh.seek(len(MAGIC))
    pos = len(MAGIC)
    summary = False
    while True:
        if pos >= size:
            scan.truncated = True
            scan.problems.append(f"the file ends at offset {pos}, before its summary "
                                 "(truncated, or the recorder was killed)")
            return
        head = fh.read(9)
        if len(head) < 9:
            scan.truncated = True
            scan.problems.append(f"the file ends inside a record header at offset {pos} "
                                 "(truncated, or the recorder was killed)")
            return
        op, length = struct.unpack("<BQ", head)
        left = size - pos - 9
        bad: str | None = None
        if op not in _KNOWN:
            bad = f"unknown record opcode {op:#04x}"
        elif length > left:
            bad = (f"a record of {length} bytes, but only {left} are left (the file is "
                   "truncated, or the record's length is damaged)")
        elif length > MAX_RECORD_BYTES:
            bad = f"a record of {length} bytes, beyond the limit of {MAX_RECORD_BYTES}"
        if bad is not None:
            scan.problems.append(f"offset {pos}: {bad}")
            nxt = _resync(fh, pos + 1, size)
            if nxt is None:
                scan.truncated = length > left
                if not scan.truncated:
                    scan.problems.append(f"no readable chunk after offset {pos}; the rest of "
                                         "the file is lost")
                return
            scan.problems.append(f"offset {nxt}: the read resumes at the next good chunk")
            fh.seek(nxt)
            pos = nxt
            continue
        body = _read_exact(fh, length)
        start, pos = pos, pos + 9 + length
        if op == Opcode.CHUNK:
            try:
                chead = _chunk_head(body)
            except RecordError as exc:
                scan.bad_chunks += 1
                scan.problems.append(f"offset {start}: chunk skipped: {exc}")
                nxt = _resync(fh, start + 1, size)
                if nxt is None:
                    return
                fh.seek(nxt)
                pos = nxt
                continue
            try:
                records = _chunk_records(chead, body)
                yield from list(_inner(records, scan))
            except RecordError as exc:
                scan.bad_chunks += 1
                scan.problems.append(f"offset {start}: chunk skipped "
                                     f"(log times {chead.start}..{chead.end} ns): {exc}")
            continue
        try:
            if op == Opcode.MESSAGE:
                yield _message(body)
            elif op == Opcode.HEADER:
                if scan.profile is None:
                    scan.profile = _Body(body).string()
            elif op == Opcode.SCHEMA:
                sc = _schema(_Body(body))
                (scan.summary_schemas if summary
                 else scan.schemas).setdefault(sc.id, sc)
            elif op == Opcode.CHANNEL:
                ch = _channel(_Body(body))
                (scan.summary_channels if summary
                 else scan.channels).setdefault(ch.id, ch)
            elif op == Opcode.METADATA:
                b = _Body(body)
                name = b.string()
                scan.metadata.setdefault(name, b.string_map())
            elif op == Opcode.STATISTICS:
                scan.statistics_count = struct.unpack_from("<Q", body)[0] \
                    if len(body) >= 8 else None
            elif op == Opcode.DATA_END:
                summary = True
            elif op == Opcode.FOOTER:
                scan.footer = True
                _check_summary(fh, body, start, scan)
                return
        except (RecordError, struct.error) as exc:
            scan.problems.append(f"offset {start}: {Opcode(op).name.lower()} record "
                                 f"skipped: {exc}")


def _check_summary(fh: BinaryIO, footer: bytes, footer_at: int, scan: Scan) -> None:
    """Check the footer's summary CRC; a mismatch drops the summary's records."""
    if len(footer) < 20:
        scan.problems.append(f"offset {footer_at}: footer record too short")
        return
    summary_start, _offset_start, crc = struct.unpack_from("<QQI", footer)
    if summary_start == 0 or crc == 0:
        return
    if summary_start > footer_at:
        scan.problems.append(f"offset {footer_at}: footer names a summary at "
                             f"{summary_start}, after the footer")
    else:
        fh.seek(summary_start)
        data = fh.read(footer_at - summary_start)
        computed = zlib.crc32(struct.pack("<BQ", Opcode.FOOTER, len(footer))
                              + footer[:16], zlib.crc32(data))
        if computed == crc:
            return
        scan.problems.append("the summary section is damaged (CRC mismatch); the messages "
                             "were read from the data section")
    scan.summary_channels.clear()
    scan.summary_schemas.clear()
    scan.statistics_count = None


def _resync(fh: BinaryIO, start: int, size: int) -> int | None:
    """Offset of the next chunk record at or after ``start`` whose header fits its length and
    whose records match its (non-zero) CRC; None if there is none."""
    pos = start
    while pos < size:
        fh.seek(pos)
        window = fh.read(_RESYNC_WINDOW + 64)
        if not window:
            return None
        i = window.find(b"\x06")
        while 0 <= i < _RESYNC_WINDOW:
            at = pos + i
            head = window[i:i + 9 + _CHUNK_FIXED]
            if len(head) < 9 + _CHUNK_FIXED:
                fh.seek(at)
                head = fh.read(9 + _CHUNK_FIXED)
            if _plausible_chunk(head, size - at):
                fh.seek(at + 9)
                length = struct.unpack_from("<Q", head, 1)[0]
                body = fh.read(length)
                try:
                    chead = _chunk_head(body)
                    if chead.crc != 0:
                        _chunk_records(chead, body)
                        return at
                except RecordError:
                    pass
            i = window.find(b"\x06", i + 1)
        pos += _RESYNC_WINDOW
    return None


def _plausible_chunk(head: bytes, left: int) -> bool:
    if len(head) < 9 + _CHUNK_FIXED:
        return False
    length = struct.unpack_from("<Q", head, 1)[0]
    if length + 9 > left or length > MAX_RECORD_BYTES or length < _CHUNK_FIXED:
        return False
    start, end, usize, _crc, clen = struct.unpack_from("<QQQII", head, 9)
    return start <= end and usize <= MAX_RECORD_BYTES and clen in (0, 3, 4)

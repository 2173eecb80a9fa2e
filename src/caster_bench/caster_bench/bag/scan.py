"""A damage-tolerant MCAP scanner: every record any reader could still read, and what is wrong.

MCAP readers stop at the first problem: a bad magic, a chunk whose CRC fails, a cut-off
end, a record length that points nowhere. This scanner reads a file record by record
from offset 8 whatever the magic says, checks every CRC it can (chunks, data section,
summary), skips a damaged chunk and keeps the others, and after a record it cannot make
sense of searches forward for the next chunk (or schema or channel) record whose fields
and CRC check out. It reports each problem as a :class:`Damage` in :class:`FileHealth`.

Records (MCAP spec, little endian): opcode u8, length u64, content. Chunk content:
start u64, end u64, uncompressed_size u64, uncompressed_crc u32, compression string,
records u64 + bytes. Schema: id u16, name, encoding, data (u32 + bytes). Channel: id u16,
schema_id u16, topic, encoding, metadata map (u32 byte length). Message: channel u16,
sequence u32, log_time u64, publish_time u64, data (the rest).
"""

from __future__ import annotations

import os
import re
import struct
import zlib
from dataclasses import dataclass, field
from typing import Iterator

from mcap.records import Channel, Message, Schema

from caster_sim.user_files import InputFileError, open_regular

MAGIC = b'\x89MCAP0\r\n'
HEADER, FOOTER, SCHEMA, CHANNEL, MESSAGE, CHUNK = 1, 2, 3, 4, 5, 6
METADATA, DATA_END = 0x0C, 0x0F
_MAX_OPCODE = 0x0F
# No recorder writes a record (or a chunk that decompresses to) more than this: a larger
# length is damage, never read into memory.
MAX_RECORD = 1 << 28
_COMPRESSIONS = ('', 'zstd', 'lz4')
_U16, _U32, _U64 = struct.Struct('<H'), struct.Struct('<I'), struct.Struct('<Q')


class _Bad(Exception):
    """A record that does not parse."""


@dataclass
class Damage:
    """One damage found in a file: where and what."""

    offset: int
    what: str

    def __str__(self) -> str:
        return f'at byte {self.offset}: {self.what}'


@dataclass
class FileHealth:
    """What a scan found in one file."""

    path: str
    size: int = 0
    magic_ok: bool = False
    has_summary: bool = False      # a footer that points at a summary, end magic intact
    finished: bool = False         # DataEnd and footer reached
    chunks: int = 0
    chunks_bad: int = 0
    messages: int = 0
    skipped_bytes: int = 0         # bytes of damaged records and of what the search skipped
    orphans: int = 0               # messages whose channel is defined nowhere readable
    damage: list[Damage] = field(default_factory=list)

    @property
    def damaged(self) -> bool:
        """Tell whether the file is damaged."""
        return bool(self.damage)

    @property
    def empty(self) -> bool:
        """Tell whether the file is empty."""
        return self.size == 0

    def summary(self) -> str:
        """Return one line saying what is wrong with the file, if anything."""
        if self.empty:
            return 'empty file'
        if not self.damage:
            return 'ok'
        first = '; '.join(str(d) for d in self.damage[:3])
        more = f' (+{len(self.damage) - 3} more)' if len(self.damage) > 3 else ''
        return first + more


def _string(buf, p: int, end: int) -> tuple[str, int]:
    if p + 4 > end:
        raise _Bad('string length past the record')
    n = _U32.unpack_from(buf, p)[0]
    p += 4
    if p + n > end:
        raise _Bad('string past the record')
    try:
        return bytes(buf[p:p + n]).decode('utf-8'), p + n
    except UnicodeDecodeError:
        raise _Bad('string is not UTF-8') from None


def _schema(buf, p: int, end: int) -> Schema:
    sid = _U16.unpack_from(buf, p)[0]
    name, p = _string(buf, p + 2, end)
    encoding, p = _string(buf, p, end)
    if p + 4 > end:
        raise _Bad('schema data length past the record')
    n = _U32.unpack_from(buf, p)[0]
    if p + 4 + n != end:
        raise _Bad('schema data does not fill the record')
    return Schema(id=sid, name=name, encoding=encoding, data=bytes(buf[p + 4:end]))


def _channel(buf, p: int, end: int) -> Channel:
    if p + 4 > end:
        raise _Bad('channel record too short')
    cid, sid = struct.unpack_from('<HH', buf, p)
    topic, p = _string(buf, p + 4, end)
    encoding, p = _string(buf, p, end)
    if p + 4 > end:
        raise _Bad('channel metadata length past the record')
    n = _U32.unpack_from(buf, p)[0]
    p += 4
    if p + n != end:
        raise _Bad('channel metadata does not fill the record')
    meta = {}
    while p < end:
        k, p = _string(buf, p, end)
        v, p = _string(buf, p, end)
        meta[k] = v
    return Channel(id=cid, topic=topic, message_encoding=encoding, metadata=meta,
                   schema_id=sid)


def _message(buf, p: int, end: int) -> Message:
    if end - p < 22:
        raise _Bad('message record too short')
    cid, seq, log, pub = struct.unpack_from('<HIQQ', buf, p)
    return Message(channel_id=cid, sequence=seq, log_time=log, publish_time=pub,
                   data=bytes(buf[p + 22:end]))


def _decompress(compression: str, data, size: int) -> bytes:
    if compression == 'zstd':
        import zstandard
        return zstandard.ZstdDecompressor().decompress(bytes(data), max_output_size=size)
    if compression == 'lz4':
        import lz4.frame
        return lz4.frame.decompress(bytes(data))
    return bytes(data)


def _chunk_records(buf, p: int, end: int) -> bytes:
    """Return the uncompressed, CRC-checked records of the chunk at buf[p:end]."""
    if end - p < 28 + 4 + 8:
        raise _Bad('chunk record too short')
    size, crc = struct.unpack_from('<QI', buf, p + 16)
    compression, q = _string(buf, p + 28, end)
    if compression not in _COMPRESSIONS:
        raise _Bad(f'unknown chunk compression {compression[:16]!r}')
    if q + 8 > end:
        raise _Bad('chunk records length past the record')
    n = _U64.unpack_from(buf, q)[0]
    if q + 8 + n != end:
        raise _Bad('chunk records do not fill the record')
    if size > MAX_RECORD:
        raise _Bad(f'chunk uncompressed size {size} is not plausible')
    try:
        data = _decompress(compression, buf[q + 8:end], size)
    except Exception as exc:  # noqa: BLE001 - any decoder error means a damaged chunk
        raise _Bad(f'chunk does not decompress ({type(exc).__name__}: {exc})') from None
    if len(data) != size:
        raise _Bad(f'chunk decompresses to {len(data)} bytes instead of {size}')
    if crc and zlib.crc32(data) != crc:
        raise _Bad('chunk CRC mismatch')
    return data


def _inner(data: bytes) -> list:
    """Return the schema, channel and message records of an uncompressed chunk."""
    out = []
    p, end = 0, len(data)
    while p < end:
        if p + 9 > end:
            raise _Bad('chunk ends inside a record header')
        op = data[p]
        n = _U64.unpack_from(data, p + 1)[0]
        a, b = p + 9, p + 9 + n
        if b > end:
            raise _Bad('a record runs past the end of its chunk')
        if op == SCHEMA:
            out.append(_schema(data, a, b))
        elif op == CHANNEL:
            out.append(_channel(data, a, b))
        elif op == MESSAGE:
            out.append(_message(data, a, b))
        p = b
    return out


class _Shrunk(Exception):
    """The file got shorter while it was read (truncated by someone else)."""

    def __init__(self, size: int):
        super().__init__(size)
        self.size = size


class _Source:
    """The file read forward through a window, never mapped.

    A file that shrinks meanwhile is an error (:class:`_Shrunk`), not a SIGBUS.

    :meth:`read` returns the bytes at any offset at or after the window's start (reading
    on from the file as needed); :meth:`release` drops what lies before an offset, and
    the CRC-32 of every byte dropped is kept, so the data-section CRC costs no second
    pass. Memory is one window plus the record being read.
    """

    BLOCK = 1 << 20

    def __init__(self, f, size: int):
        self.f, self.size = f, size
        self.base = 0
        self.buf = bytearray()
        self.crc = 0

    def _fill(self, end: int) -> None:
        have = self.base + len(self.buf)
        if end <= have:
            return
        want = min(self.size, max(end, have + self.BLOCK)) - have
        while want > 0:
            block = self.f.read(want)
            if not block:
                raise _Shrunk(self.base + len(self.buf))
            self.buf += block
            want -= len(block)

    def read(self, p: int, n: int) -> bytes:
        """Return the ``n`` bytes at offset ``p`` (fewer at the end of the file)."""
        n = max(0, min(n, self.size - p))
        self._fill(p + n)
        i = p - self.base
        return bytes(self.buf[i:i + n])

    def byte(self, p: int) -> int:
        """Return the byte at offset ``p``."""
        self._fill(p + 1)
        return self.buf[p - self.base]

    def release(self, p: int, force: bool = False) -> None:
        """Forget the bytes before ``p`` (after adding them to the running CRC)."""
        k = p - self.base
        if k <= 0 or (k < self.BLOCK and not force):
            return
        self._fill(p)
        self.crc = zlib.crc32(memoryview(self.buf)[:k], self.crc)
        del self.buf[:k]
        self.base = p

    def crc_before(self, p: int) -> int:
        """Return the CRC-32 of the bytes before offset ``p``."""
        self.release(p, force=True)
        return self.crc

    def crc_of(self, start: int, end: int) -> int:
        """Return the CRC-32 of the bytes [start, end), read again in blocks if need be."""
        if start >= self.base:
            return zlib.crc32(self.read(start, end - start))
        crc, p = 0, start
        while p < end:
            block = os.pread(self.f.fileno(), min(self.BLOCK, end - p), p)
            if not block:
                raise _Shrunk(p)
            crc = zlib.crc32(block, crc)
            p += len(block)
        return crc

    def window(self, p: int, n: int) -> bytes:
        """Return a copy of up to ``n`` bytes at ``p`` and forget what lies before ``p``."""
        self.release(p)
        return self.read(p, n)


_CANDIDATE = re.compile(bytes([ord('['), CHUNK, SCHEMA, CHANNEL, ord(']')]))


class Scanner:
    """Scan one file: iterate :meth:`records` (Schema, Channel, Message); then :attr:`health`.

    Messages are yielded in file order once their channel is known; those whose channel
    comes later (e.g. only in the summary) are yielded at the end of the file. The file is
    read forward once (plus its summary again, for the summary CRC), in bounded memory;
    the search for the next record after damage is linear in the bytes it skips.
    """

    def __init__(self, path: str):
        self.path = path
        self.health = FileHealth(path)
        self.schemas: dict[int, Schema] = {}
        self.channels: dict[int, Channel] = {}

    def records(self) -> Iterator:
        """Yield the readable records, past damaged parts."""
        h = self.health
        try:
            fd = open_regular(self.path)
        except InputFileError as exc:
            h.damage.append(Damage(0, f'cannot read: {exc}'))
            return
        with os.fdopen(fd, 'rb') as f:
            h.size = os.fstat(f.fileno()).st_size
            if h.size == 0:
                h.damage.append(Damage(0, 'empty file'))
                return
            src = _Source(f, h.size)
            try:
                yield from self._scan(src)
            except _Shrunk as exc:
                self._damage(exc.size, f'the file got shorter while it was read ({h.size} '
                             f'bytes when it was opened, {exc.size} then): read up to there')
            except OSError as exc:
                self._damage(src.base, f'cannot read on: {exc.strerror}')

    def _damage(self, offset: int, what: str) -> None:
        self.health.damage.append(Damage(offset, what))

    def _scan(self, src: _Source) -> Iterator:
        h = self.health
        size = src.size
        h.magic_ok = src.read(0, 8) == MAGIC
        if not h.magic_ok:
            self._damage(0, 'bad magic (not the MCAP start bytes)' if size >= 8
                         else 'file shorter than the MCAP magic')
        pending: list[Message] = []
        p = 8
        data_end_seen = False
        while p < size:
            src.release(p)
            if p + 9 > size:
                self._damage(p, f'truncated: {size - p} bytes of a record header at the end')
                h.skipped_bytes += size - p
                break
            head = src.read(p, 9)
            op = head[0]
            n = _U64.unpack_from(head, 1)[0]
            b = p + 9 + n
            if op == 0 or op > _MAX_OPCODE or b > size or n > MAX_RECORD:
                if b > size and 0 < op <= _MAX_OPCODE and op in (CHUNK, SCHEMA, CHANNEL,
                                                                 MESSAGE):
                    what = (f'a record of {n} bytes would run past the end of the file (cut off, '
                            'or its length is damaged)')
                elif n > MAX_RECORD and op in (CHUNK, SCHEMA, CHANNEL, MESSAGE):
                    what = (f'a record of {n} bytes, more than any recorder writes '
                            f'({MAX_RECORD} bytes): its length is damaged')
                else:
                    what = f'unreadable record (opcode {op}, length {n})'
                q = self._resync(src, p + 1)
                self._damage(p, what + (f'; skipped {q - p} bytes to the next readable '
                                        'record' if q < size else ''))
                h.skipped_bytes += q - p
                p = q
                continue
            try:
                if op == CHUNK:
                    h.chunks += 1
                    rec = src.read(p, 9 + n)
                    try:
                        recs = _inner(_chunk_records(rec, 9, len(rec)))
                    except _Bad as exc:
                        h.chunks_bad += 1
                        h.skipped_bytes += b - p
                        self._damage(p, f'damaged chunk skipped ({exc})')
                        p = b
                        continue
                    for r in recs:
                        yield from self._record(r, pending)
                elif op in (SCHEMA, CHANNEL, MESSAGE):
                    parse = {SCHEMA: _schema, CHANNEL: _channel, MESSAGE: _message}[op]
                    rec = src.read(p, 9 + n)
                    yield from self._record(parse(rec, 9, len(rec)), pending)
                elif op == DATA_END:
                    data_end_seen = True
                    body = src.read(p + 9, min(n, 4))
                    crc = _U32.unpack_from(body, 0)[0] if len(body) >= 4 else 0
                    if crc and src.crc_before(p) != crc:
                        self._damage(p, 'data section CRC mismatch (the damage listed '
                                     'before, or bytes changed outside the chunks)')
                elif op == FOOTER:
                    self._footer(src, p, p + 9, b)
                    p = b
                    break
            except _Bad as exc:
                q = self._resync(src, p + 1)
                self._damage(p, f'unreadable record ({exc}); skipped {q - p} bytes')
                h.skipped_bytes += q - p
                p = q
                continue
            p = b
        h.finished = data_end_seen and h.has_summary
        if not data_end_seen:
            self._damage(size, 'no end of data (the writer did not finish: killed, or the '
                         'file was cut)')
        for m in pending:
            if m.channel_id in self.channels:
                h.messages += 1
                yield m
            else:
                h.orphans += 1
        if h.orphans:
            self._damage(size, f'{h.orphans} messages of channels defined nowhere readable')

    def _record(self, r, pending) -> Iterator:
        if isinstance(r, Message):
            if r.channel_id in self.channels:
                self.health.messages += 1
                yield r
            else:
                pending.append(r)
        elif isinstance(r, Channel):
            if r.id not in self.channels:
                self.channels[r.id] = r
                yield r
        elif isinstance(r, Schema):
            if r.id not in self.schemas:
                self.schemas[r.id] = r
                yield r

    def _footer(self, src: _Source, p: int, a: int, b: int) -> None:
        h = self.health
        if b - a < 20:
            self._damage(p, 'footer too short')
            return
        start, _offsets, crc = struct.unpack_from('<QQI', src.read(a, 20))
        end_magic = src.read(b, 8) == MAGIC
        if not end_magic:
            self._damage(b, 'bad magic at the end of the file')
        if start and crc and (start > a or src.crc_of(start, a + 16) != crc):
            self._damage(start, 'summary CRC mismatch')
        h.has_summary = bool(start) and end_magic

    def _resync(self, src: _Source, p: int) -> int:
        """Offset of the next record that checks out (a chunk, schema or channel).

        Block by block: every byte that could start one is looked at once, with its
        length first, so the search is linear in the bytes it skips.
        """
        size = src.size
        while p < size:
            block = src.window(p, _Source.BLOCK + 9)
            for m in _CANDIDATE.finditer(block, 0, _Source.BLOCK):
                i = m.start()
                if i + 9 > len(block):
                    break
                q = p + i
                n = _U64.unpack_from(block, i + 1)[0]
                if n >= 4 and q + 9 + n <= size and self._plausible(src, q):
                    return q
            p += _Source.BLOCK
        return size

    @staticmethod
    def _plausible(src: _Source, q: int) -> bool:
        """Tell whether a record starts at ``q``: its fields first, its content only then.

        The checks of the fixed fields cost a few bytes, so a file full of bytes that
        look like opcodes is searched in linear time; a chunk's content (decompression,
        CRC) is read only once its header is consistent with its length.
        """
        size = src.size
        if q + 9 > size:
            return False
        head = src.read(q, 9)
        op = head[0]
        n = _U64.unpack_from(head, 1)[0]
        if q + 9 + n > size or n < 4 or n > MAX_RECORD:
            return False
        try:
            if op == CHUNK:
                fixed = src.read(q, 9 + min(n, 28 + 4 + 16))
                if len(fixed) < 9 + 32:
                    return False
                (clen,) = _U32.unpack_from(fixed, 9 + 28)
                if clen > 16 or 9 + 32 + clen + 8 > 9 + n:
                    return False
                tail = src.read(q + 9 + 32 + clen, 8)
                if len(tail) < 8 or 32 + clen + 8 + _U64.unpack_from(tail, 0)[0] != n:
                    return False
                rec = src.read(q, 9 + n)
                _chunk_records(rec, 9, len(rec))
            elif op == SCHEMA:
                rec = src.read(q, 9 + min(n, 1 << 16))
                if len(rec) < 9 + n:
                    return False
                s = _schema(rec, 9, len(rec))
                return bool(s.name) and s.encoding in ('ros2msg', 'ros2idl', 'jsonschema',
                                                       'protobuf', 'flatbuffer', '')
            else:
                rec = src.read(q, 9 + min(n, 1 << 16))
                if len(rec) < 9 + n:
                    return False
                c = _channel(rec, 9, len(rec))
                return c.topic.startswith('/') and bool(c.message_encoding)
        except (_Bad, struct.error):
            return False
        return True

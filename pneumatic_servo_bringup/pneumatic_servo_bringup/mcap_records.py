"""
An MCAP file read front to back within fixed limits: its schemas, channels and messages.

    scan = McapScan(binary_file, size, name)
    for schema, channel, message in scan.messages():
        ...
    scan.problems, scan.closed, scan.truncated

What the bag reader needs from the MCAP format (https://mcap.dev/spec), and nothing it does
not: the data section record by record (Header, Schema, Channel, Message, Chunk, Data End;
every other record is skipped by its length, and an opcode the spec does not define is
reported), each chunk decompressed into memory, and the footer. Any file, however damaged or
crafted, ends in a partial read with its problems named, in time linear in its size and in
memory bounded by ``max_chunk_bytes``:

- a record whose length runs past the end of the file ends the read (a truncated file);
- a chunk is decompressed only when its declared uncompressed size is within the limit, and
  never into more than that size (a zstd or lz4 "bomb" is refused, not expanded);
- a chunk whose records do not add up to its declared size, or whose CRC (when written,
  i.e. not 0) does not match, is skipped whole, and reading goes on with the next record;
- a message on a channel never defined, or a channel on a schema never defined, is skipped;
  a channel whose definition was in a skipped chunk is taken from the summary, when the
  summary's CRC vouches for it (so a damaged chunk costs only its own messages).

The end of the file is checked against itself: a closed file ends in Data End, then the
summary, the Footer and the magic, at the offsets the footer gives; the summary's CRC (when
written) and its Statistics record (message and chunk counts) must agree with what was read.
So a damaged length that made the reader skip a stretch of the file is always reported.
The data section CRC is not checked (rosbag2 and this project's writer leave it 0).
"""

import collections
import struct
import zlib

MAGIC = b'\x89MCAP0\r\n'
#: Default bound of a chunk's size (compressed and uncompressed) and of any record read whole.
MAX_CHUNK_BYTES = 64 * 2 ** 20
#: A compression name longer than this is damage (the spec's names are a few letters).
_MAX_NAME = 64
_HEAD = struct.Struct('<BQ')
_CHUNK_FIXED = struct.Struct('<QQQI')
_U16, _U32, _U64 = struct.Struct('<H'), struct.Struct('<I'), struct.Struct('<Q')
_MESSAGE = struct.Struct('<HIQQ')
_FOOTER = struct.Struct('<BQQQI')  # opcode, length (20), summary start, offset start, CRC
_FOOTER_SIZE = _FOOTER.size
_STATISTICS = struct.Struct('<QHIIII')
OP_HEADER, OP_FOOTER, OP_SCHEMA, OP_CHANNEL, OP_MESSAGE, OP_CHUNK = 1, 2, 3, 4, 5, 6
OP_STATISTICS, OP_DATA_END = 0x0B, 0x0F
_KNOWN = frozenset(range(0x01, 0x10))
_NAMES = {OP_SCHEMA: 'Schema', OP_CHANNEL: 'Channel', OP_MESSAGE: 'Message', OP_CHUNK: 'Chunk',
          OP_HEADER: 'Header', OP_FOOTER: 'Footer', OP_DATA_END: 'Data End'}


class Damaged(ValueError):
    """A record that does not parse; the message says which field."""


Schema = collections.namedtuple('Schema', 'id name encoding data')
Schema.__doc__ = 'An MCAP Schema record.'
Channel = collections.namedtuple('Channel', 'id schema_id topic message_encoding metadata')
Channel.__doc__ = 'An MCAP Channel record (metadata: a dict of str).'
Message = collections.namedtuple('Message', 'channel_id sequence log_time publish_time data')
Message.__doc__ = 'An MCAP Message record.'


class _Cursor:
    """Bounded reads from one record's body."""

    __slots__ = ('buf', 'pos', 'end')

    def __init__(self, buf, pos=0, end=None):
        self.buf, self.pos = buf, pos
        self.end = len(buf) if end is None else end

    def take(self, n, what):
        if n < 0 or self.pos + n > self.end:
            raise Damaged(f'{what} runs past the end of its record')
        start = self.pos
        self.pos += n
        return self.buf[start:self.pos]

    def unpack(self, st, what):
        return st.unpack(self.take(st.size, what))

    def string(self, what):
        (n,) = self.unpack(_U32, what)
        return bytes(self.take(n, what)).decode('utf8', 'replace')

    def blob(self, st, what):
        (n,) = self.unpack(st, what)
        return bytes(self.take(n, what))

    def string_map(self, what):
        (n,) = self.unpack(_U32, what)
        inner = _Cursor(self.buf, self.pos, self.pos + n)
        self.take(n, what)
        out = {}
        while inner.pos < inner.end:
            key = inner.string(what)
            out[key] = inner.string(what)
        return out


def parse_schema(body):
    """Parse a Schema record's body (Damaged when it does not parse)."""
    c = _Cursor(body)
    (sid,) = c.unpack(_U16, 'schema id')
    return Schema(sid, c.string('schema name'), c.string('schema encoding'),
                  c.blob(_U32, 'schema data'))


def parse_channel(body):
    """Parse a Channel record's body (Damaged when it does not parse)."""
    c = _Cursor(body)
    (cid,) = c.unpack(_U16, 'channel id')
    (schema_id,) = c.unpack(_U16, 'channel schema id')
    return Channel(cid, schema_id, c.string('channel topic'), c.string('message encoding'),
                   c.string_map('channel metadata'))


def parse_message(body):
    """Parse a Message record's body (Damaged when it does not parse)."""
    c = _Cursor(body)
    channel_id, sequence, log_time, publish_time = c.unpack(_MESSAGE, 'message header')
    return Message(channel_id, sequence, log_time, publish_time, bytes(body[c.pos:]))


def _decompress(compression, data, size):
    """Decompress into at most `size` + 1 bytes (a longer output is the caller's problem)."""
    if compression == '':
        return data
    if compression == 'zstd':
        try:
            import zstandard
        except ImportError:
            raise Damaged('zstd chunk: install zstandard (python3-zstandard) to read it') \
                from None
        reader = zstandard.ZstdDecompressor().stream_reader(data, read_across_frames=True)
        parts, got = [], 0
        while got <= size:
            part = reader.read(size + 1 - got)
            if not part:
                break
            parts.append(part)
            got += len(part)
        return b''.join(parts)
    if compression == 'lz4':
        try:
            import lz4.frame
        except ImportError:
            raise Damaged('lz4 chunk: install lz4 (python3-lz4) to read it') from None
        return lz4.frame.LZ4FrameDecompressor().decompress(data, max_length=size + 1)
    raise Damaged(f'chunk compression {compression!r} is not supported (only zstd, lz4)')


def _definitions(summary):
    """({id: Schema}, {id: Channel}) of a summary section (what parses of it)."""
    schemas, channels = {}, {}
    c = _Cursor(summary)
    try:
        while c.pos < c.end:
            op, length = c.unpack(_HEAD, 'summary record')
            body = c.take(length, 'summary record')
            if op == OP_SCHEMA:
                schema = parse_schema(body)
                schemas[schema.id] = schema
            elif op == OP_CHANNEL:
                channel = parse_channel(body)
                channels[channel.id] = channel
    except (Damaged, struct.error):
        pass
    return schemas, channels


class McapScan:
    """
    One front-to-back read of an MCAP file (see the module docs).

    Args:
        f: the file, open for binary reading at its start.
        size: its size in bytes.
        name: how problems name it.
        max_chunk_bytes: the memory bound (module docs).
    """

    def __init__(self, f, size, name, max_chunk_bytes=MAX_CHUNK_BYTES):
        self.f, self.size, self.name = f, int(size), str(name)
        self.max_chunk_bytes = int(max_chunk_bytes)
        self.problems = []
        #: True when the file was cut short (or a length ran past its end).
        self.truncated = False
        #: True when the file ends in a consistent Data End, summary, Footer and magic.
        self.closed = False
        self.schemas = {}
        self.channels = {}
        #: Message and chunk records read so far (every topic).
        self.message_count = 0
        self.chunk_count = 0
        self._reported = set()
        self._summary_defs = None  # ({schema id: Schema}, {channel id: Channel}) or None

    def problem(self, text, once=None):
        """Add `text` to the problems (with `once`, only the first of its kind)."""
        if once is not None:
            if once in self._reported:
                return
            self._reported.add(once)
        text = f'{self.name}: {text}'
        if text not in self.problems:
            self.problems.append(text)

    def _footer(self):
        """Return (summary start, footer offset, CRC, summary offset start) or None."""
        size = self.size
        if size < len(MAGIC) * 2 + _FOOTER_SIZE:
            return None
        self.f.seek(size - len(MAGIC) - _FOOTER_SIZE)
        tail = self.f.read(_FOOTER_SIZE + len(MAGIC))
        if len(tail) != _FOOTER_SIZE + len(MAGIC) or tail[_FOOTER_SIZE:] != MAGIC:
            return None
        op, length, summary_start, offset_start, crc = _FOOTER.unpack(tail[:_FOOTER_SIZE])
        if op != OP_FOOTER or length != _FOOTER_SIZE - 9:
            return None
        return summary_start, size - len(MAGIC) - _FOOTER_SIZE, crc, offset_start

    def messages(self):
        """Yield (Schema or None, Channel, Message) in file order; see the module docs."""
        f, size = self.f, self.size
        f.seek(0)
        if f.read(len(MAGIC)) != MAGIC:
            raise Damaged('not an MCAP file (it does not start with the MCAP magic)')
        pos = len(MAGIC)
        data_end = None
        while True:
            head = f.read(_HEAD.size)
            if len(head) < _HEAD.size:
                self.truncated = True
                self.problem(f'truncated: the file ends at byte {size} inside the data '
                             'section (no Data End record: the recorder did not close it)')
                break
            op, length = _HEAD.unpack(head)
            body_at = pos + _HEAD.size
            if length > size - body_at:
                self.truncated = True
                self.problem(f'truncated or damaged: the {_NAMES.get(op, f"0x{op:02x}")} '
                             f'record at byte {pos} claims {length} bytes, only '
                             f'{size - body_at} remain; read up to it')
                break
            pos = body_at + length
            if op == OP_DATA_END:
                data_end = pos
                break
            if op in (OP_CHUNK, OP_SCHEMA, OP_CHANNEL, OP_MESSAGE):
                if length > self.max_chunk_bytes:
                    self.problem(f'{_NAMES[op]} record at byte {body_at - 9} is {length} '
                                 f'bytes, above the limit of {self.max_chunk_bytes}: skipped')
                    f.seek(pos)
                    continue
                body = f.read(length)
                if op == OP_CHUNK:
                    yield from self._chunk(body, body_at - 9)
                else:
                    yield from self._record(op, memoryview(body), f'at byte {body_at - 9}')
            else:
                if op not in _KNOWN:
                    self.problem(f'record with unknown opcode 0x{op:02x} at byte '
                                 f'{body_at - 9} ({length} bytes): skipped')
                elif op == OP_FOOTER:
                    self.problem(f'Footer record at byte {body_at - 9} before the Data End '
                                 'record: the data section is damaged')
                f.seek(pos)
        if data_end is not None:
            self._check_end(data_end)

    def _check_end(self, data_end):
        """Set ``closed`` when the end of the file is consistent (module docs)."""
        footer = self._footer()
        if footer is None:
            self.problem(f'no valid Footer and magic at the end of the file (Data End at '
                         f'byte {data_end - 13}): the summary is missing or damaged')
            return
        summary_start, footer_at, crc, _ = footer
        expected = summary_start if summary_start else footer_at
        if data_end != expected:
            self.problem(f'the data section ends at byte {data_end}, the footer says '
                         f'{expected}: the file is damaged')
            return
        if summary_start:
            n = footer_at - summary_start
            if n > self.max_chunk_bytes:
                self.problem(f'summary of {n} bytes is above the limit: not checked')
                return
            self.f.seek(summary_start)
            summary = self.f.read(n + _FOOTER_SIZE - 4)
            if crc and zlib.crc32(summary) != crc:
                self.problem(f'the summary fails its CRC (stored 0x{crc:08x}, computed '
                             f'0x{zlib.crc32(summary):08x}): the file is damaged')
                return
            if not self._check_statistics(memoryview(summary)[:n]):
                return
        self.closed = True

    def _check_statistics(self, summary):
        c = _Cursor(summary)
        try:
            while c.pos < c.end:
                op, length = c.unpack(_HEAD, 'summary record')
                body = c.take(length, 'summary record')
                if op != OP_STATISTICS:
                    continue
                messages, _, _, _, _, chunks = _STATISTICS.unpack(
                    body[:_STATISTICS.size])
                if (messages, chunks) != (self.message_count, self.chunk_count):
                    self.problem(f'the summary counts {messages} messages in {chunks} chunks, '
                                 f'the file holds {self.message_count} in '
                                 f'{self.chunk_count}: the file is damaged')
                    return False
        except (Damaged, struct.error) as exc:
            self.problem(f'the summary does not parse ({exc}): the file is damaged')
            return False
        return True

    def _chunk(self, body, at):
        where = f'chunk at byte {at}'
        try:
            c = _Cursor(body)
            start, end, size, crc = c.unpack(_CHUNK_FIXED, 'chunk header')
            (name_len,) = c.unpack(_U32, 'chunk compression')
            if name_len > _MAX_NAME:
                raise Damaged(f'compression name of {name_len} bytes')
            compression = bytes(c.take(name_len, 'chunk compression'))
            compression = compression.decode('utf8', 'replace')
            (records_length,) = c.unpack(_U64, 'chunk records length')
            if records_length != c.end - c.pos:
                raise Damaged(f'its records length {records_length} does not match the '
                              f'{c.end - c.pos} bytes of the record')
            if size > self.max_chunk_bytes:
                raise Damaged(f'it declares {size} bytes uncompressed, above the limit of '
                              f'{self.max_chunk_bytes} (not decompressed)')
            data = _decompress(compression, bytes(c.take(records_length, 'chunk records')),
                               size)
            if len(data) != size:
                raise Damaged(f'it holds {"more than " if len(data) > size else ""}'
                              f'{len(data)} bytes, its header declares {size}')
            if crc and zlib.crc32(data) != crc:
                raise Damaged(f'it fails its CRC (stored 0x{crc:08x}, computed '
                              f'0x{zlib.crc32(data):08x})')
        except (Damaged, struct.error) as exc:
            self.problem(f'{where} skipped: {exc}')
            return
        except Exception as exc:  # noqa: B902 - the decompressors' own error classes
            self.problem(f'{where} skipped: its data does not decompress '
                         f'({type(exc).__name__}: {exc})')
            return
        self.chunk_count += 1
        view = memoryview(data)
        c = _Cursor(view)
        while c.pos < c.end:
            try:
                op, length = c.unpack(_HEAD, 'record in the chunk')
                inner = c.take(length, 'record in the chunk')
            except Damaged as exc:
                self.problem(f'{where}: {exc}; the rest of the chunk skipped')
                return
            if op in (OP_SCHEMA, OP_CHANNEL, OP_MESSAGE):
                yield from self._record(op, inner, f'in the {where}')
            else:
                self.problem(f'{where}: record with opcode 0x{op:02x} inside a chunk: skipped')

    def _record(self, op, body, where):
        try:
            if op == OP_MESSAGE:
                message = parse_message(body)
            elif op == OP_SCHEMA:
                schema = parse_schema(body)
            else:
                channel = parse_channel(body)
        except Damaged as exc:
            self.problem(f'{_NAMES[op]} record {where} does not parse ({exc}): skipped')
            return
        if op == OP_SCHEMA:
            self._define(self.schemas, schema, 'schema')
        elif op == OP_CHANNEL:
            if channel.schema_id and channel.schema_id not in self.schemas:
                self.problem(f'channel {channel.id} ({channel.topic!r}) {where} refers to '
                             f'schema {channel.schema_id}, never defined: its messages '
                             'are skipped', once=('schema', channel.id))
                return
            self._define(self.channels, channel, 'channel')
        else:
            self.message_count += 1
            channel = self.channels.get(message.channel_id)
            if channel is None and message.channel_id in self._spare()[1]:
                channel = self._adopt(message.channel_id)
            if channel is None:
                self.problem(f'messages on channel {message.channel_id}, never defined: '
                             'skipped', once=('channel', message.channel_id))
                return
            yield self.schemas.get(channel.schema_id), channel, message

    def _spare(self):
        """
        Schemas and channels of the summary, when its CRC vouches for them; else empty.

        A chunk skipped as damaged may have held the definitions of channels whose messages
        come later; a closed file repeats them in its summary, so those messages are still
        read (the damaged chunk itself is reported).
        """
        if self._summary_defs is None:
            self._summary_defs = ({}, {})
            here = self.f.tell()
            try:
                footer = self._footer()
                if footer is not None and footer[0] and footer[2]:
                    summary_start, footer_at, crc, _ = footer
                    n = footer_at - summary_start
                    if 0 < n <= self.max_chunk_bytes:
                        self.f.seek(summary_start)
                        summary = self.f.read(n + _FOOTER_SIZE - 4)
                        if zlib.crc32(summary) == crc:
                            self._summary_defs = _definitions(memoryview(summary)[:n])
            finally:
                self.f.seek(here)
        return self._summary_defs

    def _adopt(self, cid):
        schemas, channels = self._spare()
        channel = channels[cid]
        if channel.schema_id and channel.schema_id not in self.schemas:
            if channel.schema_id not in schemas:
                return None
            self.schemas[channel.schema_id] = schemas[channel.schema_id]
        self.channels[cid] = channel
        self.problem(f'channel {cid} ({channel.topic!r}) taken from the summary (its '
                     'definition in the data was lost)', once=('adopted', cid))
        return channel

    def _define(self, table, record, kind):
        known = table.get(record.id)
        if known is None:
            table[record.id] = record
        elif known != record:
            self.problem(f'{kind} {record.id} defined twice, differently: the first kept',
                         once=(kind + ' twice', record.id))

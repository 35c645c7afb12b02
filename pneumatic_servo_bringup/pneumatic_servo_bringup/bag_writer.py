"""
A rosbag2 bag writer in pure Python: MCAP storage, metadata version 9, batched writes.

    writer = BagWriter('runs/my_bag')                # creates the directory (must not exist)
    channel = writer.add_connection('/measurement', 'pneumatic_servo_msgs/msg/Measurement',
                                    msgdef=text, rihs01=digest, offered_qos=[qos_profile()])
    writer.write_batch([(channel, cdr_bytes, None), (channel, cdr_bytes, t_ns)])
    writer.flush()                                   # the data so far readable after a crash
    writer.close()                                   # summary, footer, metadata.yaml

Layout (what rosbag2 on Jazzy reads): ``<bag>/<bag>.mcap`` with profile ``ros2``; one
``ros2msg`` (or ``ros2idl``) schema per message type and one ``cdr`` channel per connection,
whose metadata carries the offered QoS profiles as YAML; the messages in uncompressed chunks,
each followed by its message indexes; at close the ``rosbag2`` metadata record, the summary
(schemas, channels, chunk indexes, statistics, summary offsets) and the footer; then
``metadata.yaml`` (``bag_metadata``), replaced atomically. Each schema and channel record goes
into the chunk open when its connection is added, so a file cut after any closed chunk reads
front to back without its summary (``bag_reader`` does that).

A chunk is closed once it holds more than ``chunk_bytes`` (after the message that crossed it),
before a message that would make it span ``chunk_span_ns`` of log time (1 s), and at
``flush()``. Each chunk and the summary carry their CRC32 (``crc``), so that a damaged byte
is found, not read as data; ``fsync`` syncs each flush (in a thread) and the close. With
``crc=False, chunk_span_ns=None`` the file is rosbags 0.11.9's, byte for byte (tested against
its writer; rosbags writes CRC 0 and bounds chunks by size only).

A failed write (disk full, I/O error) cuts the file back to its last whole chunk, closes the
bag with that (summary, footer, metadata.yaml) when the disk lets it, and raises
``BagWriteError`` naming what is kept; the bag is closed from then on. The writer needs
neither ROS nor rosbags; the message definitions and hashes come from the caller
(``typestore.project_typestore`` gives them).
"""

from collections import defaultdict
import copy
from io import BytesIO
from itertools import chain
import os
import pathlib
import struct
import zlib

from pneumatic_servo_bringup import bag_metadata
from pneumatic_servo_bringup.bag_metadata import qos_profile  # noqa: F401 - its API
from pneumatic_servo_bringup.file_sync import BackgroundSync

MCAP_MAGIC = b'\x89MCAP0\r\n'
PROFILE = 'ros2'
#: The MCAP header's library field.
LIBRARY = 'pneumatic_servo_bringup.bag_writer'
#: rosbag2 on Jazzy writes its distribution's name into the metadata.
ROS_DISTRO = 'jazzy'
#: rosbags and rosbag2's MCAP plugin close a chunk above 1 MiB.
DEFAULT_CHUNK_BYTES = 2 ** 20
#: A chunk spans less than 1 s of log time (what a crash can cost at most, with flushes).
DEFAULT_CHUNK_SPAN_NS = 1_000_000_000
_NS = 1_000_000_000
_NEVER = 2 ** 63 - 1  # a chunk's (and the file's) start time before its first message
_IDL_PREFIX = '=' * 80 + '\nIDL: '

#: The stamp of a leading builtin_interfaces/Time in a CDR message: bytes 4..12.
_STAMP = struct.Struct('<iI')
#: MCAP Message record up to its data: opcode, record length, channel id, sequence,
#: log time, publish time (the length counts the 22 bytes after the length field + data).
_MESSAGE_HEAD = struct.Struct('<BQHIQQ')


def _string(text):
    data = text.encode()
    return struct.pack('<I', len(data)) + data


def _record(opcode, body):
    return struct.pack('<BQ', opcode, len(body)) + body


def _map(pairs):
    body = b''.join(_string(key) + _string(value) for key, value in pairs)
    return struct.pack('<I', len(body)) + body


class Channel:
    """One connection of the bag (an MCAP channel): topic, type, offered QoS, message count."""

    __slots__ = ('id', 'topic', 'type_name', 'schema_id', 'serialization_format',
                 'offered_qos', 'rihs01', 'count', '_record')

    def __init__(self, cid, topic, type_name, schema_id, serialization_format, offered_qos,
                 rihs01):
        self.id = cid
        self.topic = topic
        self.type_name = type_name
        self.schema_id = schema_id
        self.serialization_format = serialization_format
        # A copy of its own: a profile shared by two channels would become a YAML alias.
        self.offered_qos = copy.deepcopy(list(offered_qos))
        self.rihs01 = rihs01
        #: Messages written so far.
        self.count = 0
        qos_text = bag_metadata.yaml_text(self.offered_qos).strip()
        self._record = _record(0x04, struct.pack('<HH', cid, schema_id) + _string(topic)
                               + _string(serialization_format)
                               + _map([('offered_qos_profiles', qos_text)]))


class _Chunk:
    """The open chunk: its records so far, time bounds and per-channel message index."""

    __slots__ = ('bio', 'start_ns', 'end_ns', 'index')

    def __init__(self):
        self.bio = BytesIO()
        self.start_ns, self.end_ns = _NEVER, 0
        self.index = defaultdict(list)  # channel id -> [(log time, offset in the chunk)]


class BagWriteError(OSError):
    """Writing the bag failed (disk full, I/O error); the message says what is kept."""


class BagWriter:
    """
    Writes one rosbag2 bag (MCAP, metadata v9); see the module docs for the layout.

    Args:
        bag_dir: the bag directory to create (must not exist); the MCAP file in it is
            named after it.
        chunk_bytes: the chunk boundary: a chunk is closed once it holds more than this many
            bytes, after the message that crossed it.
        chunk_span_ns: the chunk's bound in log time: a message that would make a chunk
            span this much or more starts a new chunk (None: no bound, as rosbags).
        crc: write the chunks' and the summary's CRC32 (False: 0, as rosbags writes).
        fsync: hand each flush and the close to the disk (fsync), the flushes in a thread.
        ros_distro: the metadata's ``ros_distro``.
        library: the MCAP header's library field.
    """

    def __init__(self, bag_dir, *, chunk_bytes=DEFAULT_CHUNK_BYTES,
                 chunk_span_ns=DEFAULT_CHUNK_SPAN_NS, crc=True, fsync=True,
                 ros_distro=ROS_DISTRO, library=LIBRARY):
        self.path = pathlib.Path(bag_dir)
        if self.path.exists() or self.path.is_symlink():
            raise FileExistsError(f'bag directory {self.path} exists already; choose another '
                                  '(a bag is never overwritten)')
        self.path.parent.mkdir(mode=0o755, parents=True, exist_ok=True)
        self.path.mkdir(mode=0o755)  # atomic: FileExistsError when another writer was first
        self.mcap_path = self.path / f'{self.path.name}.mcap'
        self.metadata_path = self.path / 'metadata.yaml'
        self.chunk_bytes = int(chunk_bytes)
        self.chunk_span_ns = _NEVER if chunk_span_ns is None else int(chunk_span_ns)
        self.crc = bool(crc)
        self.ros_distro = ros_distro
        self.channels = []
        self.closed = False
        #: The write error that ended the bag (a BagWriteError), or None.
        self.error = None
        #: Earliest and latest log time written (ns).
        self.start_ns, self.end_ns = _NEVER, 0
        self._schemas = {}  # type name -> (schema id, Schema record)
        self._chunk = _Chunk()
        self._chunk_indexes = []  # Chunk Index record bodies, for the summary
        self._written = []  # (start, end) log time of each chunk in the file
        self._file = open(self.mcap_path, 'xb', buffering=0)
        self._pos = 0  # the file's size: everything up to it was written whole
        self._syncer = None
        self._fsync = bool(fsync)
        self._write(MCAP_MAGIC + _record(0x01, _string(PROFILE) + _string(library)))

    @property
    def message_count(self):
        """Messages written so far."""
        return sum(channel.count for channel in self.channels)

    def _write(self, data):
        """Append `data` whole, or cut the file back to where it was and raise the OSError."""
        view = memoryview(data)
        try:
            while view:
                view = view[self._file.write(view):]
        except OSError:
            try:
                self._file.truncate(self._pos)
                self._file.seek(self._pos)
            except OSError:
                pass
            raise
        self._pos += len(data)

    def _fail(self, exc):
        """Drop the chunk that failed, close the bag as far as the disk lets, raise."""
        if isinstance(exc, BagWriteError):
            raise exc
        for cid, messages in self._chunk.index.items():
            self.channels[cid - 1].count -= len(messages)
        self._chunk = _Chunk()
        self.start_ns = min((s for s, _ in self._written), default=_NEVER)
        self.end_ns = max((e for _, e in self._written), default=0)
        text = (f'writing {self.mcap_path} failed ({exc.strerror or exc}); kept: '
                f'{self.message_count} messages in {len(self._written)} chunks')
        try:
            self._close_file()
            text += ', closed with its summary and metadata.yaml'
        except OSError as again:
            text += (f'; closing it failed too ({again.strerror or again}): readable up to '
                     'its last chunk, without summary or metadata.yaml')
            self._file.close()
            self.closed = True
        self.error = BagWriteError(exc.errno, text)
        raise self.error from exc

    def add_connection(self, topic, type_name, *, msgdef, rihs01, offered_qos=(),
                       serialization_format='cdr'):
        """
        Add a connection (its schema and channel records go into the open chunk).

        ``msgdef``: the type's definition as rosbag2 stores it (``ros2msg`` text with its
        dependencies, or ``ros2idl``); ``rihs01``: its type hash; ``offered_qos``: the
        publishers' profiles (``qos_profile``). Returns the Channel to write with.
        """
        if any(c.topic == topic and c.type_name == type_name for c in self.channels):
            raise ValueError(f'connection {topic} ({type_name}) is in the bag already')
        if type_name not in self._schemas:
            encoding = 'ros2idl' if msgdef.startswith(_IDL_PREFIX) else 'ros2msg'
            sid = len(self._schemas) + 1
            record = _record(0x03, struct.pack('<H', sid) + _string(type_name)
                             + _string(encoding) + _string(msgdef))
            self._schemas[type_name] = (sid, record)
            self._chunk.bio.write(record)
        channel = Channel(len(self.channels) + 1, topic, type_name, self._schemas[type_name][0],
                          serialization_format, offered_qos, rihs01)
        self.channels.append(channel)
        self._chunk.bio.write(channel._record)
        return channel

    def write(self, channel, log_time_ns, data):
        """Write one message (log time = publish time, ns)."""
        self.write_batch(((channel, data, log_time_ns),))

    def write_batch(self, items):
        """
        Write messages in order: a sequence of (Channel, serialised data, log time ns).

        A log time of None is read from the message itself: its CDR starts with a
        builtin_interfaces/Time (a std_msgs/Header's stamp, or rosgraph_msgs/Clock's value).
        One precompiled Struct per message and one write per chunk: the recorder calls this
        from the loop's thread, so its cost is loop time. A write error closes the bag as
        far as it can and raises BagWriteError (``error``).
        """
        n = len(items)
        if not n:
            return
        if self.closed:
            raise ValueError(f'{self.mcap_path}: the bag is closed')
        try:
            self._write_batch(items, n)
        except OSError as exc:
            self._fail(exc)

    def _write_batch(self, items, n):
        unpack = _STAMP.unpack_from
        pack = _MESSAGE_HEAD.pack
        head_size = _MESSAGE_HEAD.size
        limit = self.chunk_bytes
        span = self.chunk_span_ns
        lo, hi = self.start_ns, self.end_ns
        i = 0
        while i < n:
            chunk = self._chunk
            index = chunk.index
            offset = chunk.bio.tell()
            chunk_lo, chunk_hi = chunk.start_ns, chunk.end_ns
            parts = []
            full = False
            while i < n:
                channel, raw, t_ns = items[i]
                if t_ns is None:
                    sec, nanosec = unpack(raw, 4)
                    t_ns = sec * _NS + nanosec
                if chunk_lo != _NEVER and (t_ns - chunk_lo >= span or chunk_hi - t_ns >= span):
                    full = True  # this message starts the next chunk
                    break
                i += 1
                cid = channel.id
                index[cid].append((t_ns, offset))
                parts.append(pack(5, head_size - 9 + len(raw), cid, 0, t_ns, t_ns))
                parts.append(raw)
                offset += head_size + len(raw)
                if t_ns < chunk_lo:
                    chunk_lo = t_ns
                if t_ns > chunk_hi:
                    chunk_hi = t_ns
                channel.count += 1
                if offset > limit:
                    full = True
                    break
            chunk.bio.write(b''.join(parts))
            chunk.start_ns, chunk.end_ns = chunk_lo, chunk_hi
            if chunk_lo != _NEVER:
                lo, hi = min(lo, chunk_lo), max(hi, chunk_hi)
            self.start_ns, self.end_ns = lo, hi
            if full:
                self._close_chunk()

    def close_chunk(self):
        """Write the open chunk and its message indexes to the file; open a new chunk."""
        try:
            self._close_chunk()
        except OSError as exc:
            self._fail(exc)

    def _close_chunk(self):
        chunk = self._chunk
        data = chunk.bio.getvalue()
        chunk_start = self._pos
        crc = zlib.crc32(data) if self.crc else 0
        out = [_record(0x06, struct.pack('<QQQI', chunk.start_ns, chunk.end_ns, len(data), crc)
                       + _string('') + struct.pack('<Q', len(data)) + data)]
        chunk_end = chunk_start + len(out[0])
        offsets = []
        at = chunk_end
        for cid, messages in chunk.index.items():
            offsets.append((cid, at))
            flat = list(chain.from_iterable(messages))
            out.append(struct.pack(f'<BQHI{len(flat)}Q', 0x07, 6 + 8 * len(flat), cid,
                                   8 * len(flat), *flat))
            at += len(out[-1])
        self._write(b''.join(out))
        self._chunk_indexes.append(b''.join(
            [struct.pack('<QQQQI', chunk.start_ns, chunk.end_ns, chunk_start,
                         chunk_end - chunk_start, 10 * len(offsets))]
            + [struct.pack('<HQ', cid, offset) for cid, offset in offsets]
            + [struct.pack('<Q', at - chunk_end), _string(''),
               struct.pack('<QQ', len(data), len(data))]))
        self._written.append((chunk.start_ns, chunk.end_ns))
        self._chunk = _Chunk()

    def flush(self):
        """
        Close the open chunk (when it holds anything); the file up to it is then readable.

        Written with one system call (a SIGKILL right after it loses nothing); with
        ``fsync`` the disk sync follows in a thread (a power cut loses at most the flushes
        not yet synced).
        """
        if self.closed:
            return
        if self._chunk.bio.tell():
            self.close_chunk()
        if self._fsync:
            if self._syncer is None:
                self._syncer = BackgroundSync(self._file.fileno())
            if self._syncer.error is not None:
                self._fail(self._syncer.error)
            self._syncer.request()

    def metadata(self):
        """Return the ``rosbag2_bagfile_information`` of the bag as written so far."""
        return bag_metadata.bagfile_information(
            self.mcap_path.name, self.channels, self.start_ns, self.end_ns, self.ros_distro)

    def close(self):
        """Write the last chunk, the summary and the footer, then metadata.yaml. Idempotent."""
        if self.closed:
            return
        try:
            if self._chunk.bio.tell():
                self._close_chunk()
            self._close_file()
        except OSError as exc:
            self._fail(exc)

    def _close_file(self):
        if self._syncer is not None:
            self._syncer.stop()
            self._syncer = None
        info = self.metadata()
        self._write(self._summary(bag_metadata.yaml_text(info).strip()))
        if self._fsync:
            os.fsync(self._file.fileno())
        self._file.close()
        self.closed = True
        tmp = self.metadata_path.with_suffix('.yaml.tmp')
        with open(tmp, 'w', encoding='utf8') as f:
            f.write(bag_metadata.yaml_text({'rosbag2_bagfile_information': info}))
            if self._fsync:
                f.flush()
                os.fsync(f.fileno())
        tmp.replace(self.metadata_path)

    def _summary(self, metadata_text):
        """Return everything after the last chunk: metadata, Data End, summary, footer."""
        f = BytesIO()
        base = self._pos
        metadata_start = base
        f.write(_record(0x0C, _string('rosbag2')
                        + _map([('serialized_metadata', metadata_text)])))
        metadata_end = base + f.tell()
        f.write(_record(0x0F, struct.pack('<I', 0)))  # data end, no data section CRC
        summary_at = f.tell()
        schema_start = base + summary_at
        for _, record in self._schemas.values():
            f.write(record)
        channel_start = base + f.tell()
        for channel in self.channels:
            f.write(channel._record)
        chunk_index_start = base + f.tell()
        for body in self._chunk_indexes:
            f.write(_record(0x08, body))
        metadata_index_start = base + f.tell()
        f.write(_record(0x0D, struct.pack('<QQ', metadata_start, metadata_end - metadata_start)
                        + _string('rosbag2')))
        statistics_start = base + f.tell()
        counts = sorted((c.id, c.count) for c in self.channels)
        f.write(_record(0x0B, struct.pack(
            '<QHIIIIQQI', self.message_count, len(self._schemas), len(self.channels), 0, 1,
            len(self._chunk_indexes), self.start_ns, self.end_ns, 10 * len(counts))
            + b''.join(struct.pack('<HQ', cid, n) for cid, n in counts)))
        summary_offset_start = base + f.tell()
        groups = [(0x03, schema_start, channel_start), (0x04, channel_start, chunk_index_start),
                  (0x08, chunk_index_start, metadata_index_start)]
        for opcode, start, end in groups:
            if start != end:
                f.write(_record(0x0E, struct.pack('<BQQ', opcode, start, end - start)))
        for opcode, start, end in ((0x0D, metadata_index_start, statistics_start),
                                   (0x0B, statistics_start, summary_offset_start)):
            f.write(_record(0x0E, struct.pack('<BQQ', opcode, start, end - start)))
        f.write(struct.pack('<BQQQ', 0x02, 20, schema_start, summary_offset_start))
        crc = zlib.crc32(f.getbuffer()[summary_at:]) if self.crc else 0
        f.write(struct.pack('<I', crc))
        f.write(MCAP_MAGIC)
        return f.getvalue()

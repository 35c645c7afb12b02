"""
A rosbag2 bag writer in pure Python: MCAP storage, metadata version 9, batched writes.

    writer = BagWriter('runs/my_bag')                # creates the directory (must not exist)
    channel = writer.add_connection('/measurement', 'pneumatic_servo_msgs/msg/Measurement',
                                    msgdef=text, rihs01=digest, offered_qos=[qos_profile()])
    writer.write_batch([(channel, cdr_bytes, None), (channel, cdr_bytes, t_ns)])
    writer.flush()                                   # the data so far readable after a crash
    writer.close()                                   # summary, footer, metadata.yaml

What it writes is what rosbag2 on Jazzy reads and what rosbags 0.11.9 writes, record for record
(tested byte for byte against rosbags' own writer): ``<bag>/<bag>.mcap`` with profile
``ros2``; one ``ros2msg`` (or ``ros2idl``) schema per message type and one ``cdr`` channel per
connection, whose metadata carries the offered QoS profiles as YAML; the messages in chunks
(uncompressed, each closed once it holds more than ``chunk_bytes``, after the message that
crossed the bound, or at ``flush()``), each chunk followed by its message indexes; at close the
``rosbag2`` metadata record, the summary (schemas, channels, chunk indexes, statistics, summary
offsets) and the footer; then ``metadata.yaml`` (version 9, storage ``mcap``, the same text the
MCAP's metadata record holds), replaced atomically.

Each schema and channel record goes into the chunk that is open when its connection is added,
so a file cut anywhere after a closed chunk is readable front to back without its summary
(``bag_reader`` does that). The writer needs neither ROS nor rosbags; the message definitions
and hashes come from the caller (``typestore.project_typestore`` gives them).
"""

from collections import defaultdict
import copy
from io import BytesIO, StringIO
from itertools import chain
import pathlib
import struct

MCAP_MAGIC = b'\x89MCAP0\r\n'
PROFILE = 'ros2'
#: The MCAP header's library field.
LIBRARY = 'pneumatic_servo_bringup.bag_writer'
#: rosbag2 on Jazzy writes its distribution's name into the metadata.
ROS_DISTRO = 'jazzy'
METADATA_VERSION = 9
#: rosbags and rosbag2's MCAP plugin close a chunk above 1 MiB.
DEFAULT_CHUNK_BYTES = 2 ** 20
_NS = 1_000_000_000
_NEVER = 2 ** 63 - 1  # a chunk's (and the file's) start time before its first message
_IDL_PREFIX = '=' * 80 + '\nIDL: '

#: The stamp of a leading builtin_interfaces/Time in a CDR message: bytes 4..12.
_STAMP = struct.Struct('<iI')
#: MCAP Message record up to its data: opcode, record length, channel id, sequence,
#: log time, publish time (the length counts the 22 bytes after the length field + data).
_MESSAGE_HEAD = struct.Struct('<BQHIQQ')

# rmw's QoS policy values by name, as rosbag2 writes them (the index is the rmw enum value).
HISTORY = ('system_default', 'keep_last', 'keep_all', 'unknown')
RELIABILITY = ('system_default', 'reliable', 'best_effort', 'unknown', 'best_available')
DURABILITY = ('system_default', 'transient_local', 'volatile', 'unknown', 'best_available')
LIVELINESS = ('system_default', 'automatic', 'manual_by_node', 'manual_by_topic', 'unknown',
              'best_available')


def _duration(ns):
    if ns is None or ns >= _NEVER or ns < 0:  # "infinite" in rmw: rosbag2 writes 0 as well
        ns = 0
    sec, nsec = divmod(int(ns), _NS)
    return {'sec': sec, 'nsec': nsec}


def qos_profile(history=1, depth=0, reliability=1, durability=2, deadline_ns=0,
                lifespan_ns=0, liveliness=1, liveliness_lease_duration_ns=0,
                avoid_ros_namespace_conventions=False):
    """One offered QoS profile as rosbag2 v9 stores it; policies are rmw's enum values."""
    return {
        'history': HISTORY[int(history)],
        'depth': int(depth),
        'reliability': RELIABILITY[int(reliability)],
        'durability': DURABILITY[int(durability)],
        'deadline': _duration(deadline_ns),
        'lifespan': _duration(lifespan_ns),
        'liveliness': LIVELINESS[int(liveliness)],
        'liveliness_lease_duration': _duration(liveliness_lease_duration_ns),
        'avoid_ros_namespace_conventions': bool(avoid_ros_namespace_conventions),
    }


def _yaml(data):
    """Block-style YAML with sorted keys: ruamel's safe dumper, as rosbags and rosbag2 write."""
    from ruamel.yaml import YAML
    yaml = YAML(typ='safe')
    yaml.default_flow_style = False
    stream = StringIO()
    yaml.dump(data, stream)
    return stream.getvalue()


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
        qos_text = _yaml(self.offered_qos).strip()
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


class BagWriter:
    """
    Writes one rosbag2 bag (MCAP, metadata v9); see the module docs for the layout.

    Args:
        bag_dir: the bag directory to create (must not exist); the MCAP file in it is
            named after it.
        chunk_bytes: the chunk boundary: a chunk is closed once it holds more than this many
            bytes, after the message that crossed it.
        ros_distro: the metadata's ``ros_distro``.
        library: the MCAP header's library field.
    """

    def __init__(self, bag_dir, *, chunk_bytes=DEFAULT_CHUNK_BYTES, ros_distro=ROS_DISTRO,
                 library=LIBRARY):
        self.path = pathlib.Path(bag_dir)
        if self.path.exists():
            raise FileExistsError(f'{self.path} exists already, not overwriting')
        self.path.mkdir(mode=0o755, parents=True)
        self.mcap_path = self.path / f'{self.path.name}.mcap'
        self.metadata_path = self.path / 'metadata.yaml'
        self.chunk_bytes = int(chunk_bytes)
        self.ros_distro = ros_distro
        self.channels = []
        self.closed = False
        #: Earliest and latest log time written (ns).
        self.start_ns, self.end_ns = _NEVER, 0
        self._schemas = {}  # type name -> (schema id, Schema record)
        self._chunk = _Chunk()
        self._chunk_indexes = []  # Chunk Index record bodies, for the summary
        self._file = open(self.mcap_path, 'xb')
        self._file.write(MCAP_MAGIC + _record(0x01, _string(PROFILE) + _string(library)))

    @property
    def message_count(self):
        """Messages written so far."""
        return sum(channel.count for channel in self.channels)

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
        from the loop's thread, so its cost is loop time.
        """
        n = len(items)
        if not n:
            return
        if self.closed:
            raise ValueError(f'{self.mcap_path}: the bag is closed')
        unpack = _STAMP.unpack_from
        pack = _MESSAGE_HEAD.pack
        head_size = _MESSAGE_HEAD.size
        limit = self.chunk_bytes
        lo, hi = self.start_ns, self.end_ns
        i = 0
        while i < n:
            chunk = self._chunk
            index = chunk.index
            offset = chunk.bio.tell()
            chunk_lo, chunk_hi = chunk.start_ns, chunk.end_ns
            parts = []
            while i < n:
                channel, raw, t_ns = items[i]
                i += 1
                if t_ns is None:
                    sec, nanosec = unpack(raw, 4)
                    t_ns = sec * _NS + nanosec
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
                    break
            chunk.bio.write(b''.join(parts))
            chunk.start_ns, chunk.end_ns = chunk_lo, chunk_hi
            lo, hi = min(lo, chunk_lo), max(hi, chunk_hi)
            if offset > limit:
                self.close_chunk()
        self.start_ns, self.end_ns = lo, hi

    def close_chunk(self):
        """Write the open chunk and its message indexes to the file; open a new chunk."""
        chunk = self._chunk
        data = chunk.bio.getvalue()
        f = self._file
        chunk_start = f.tell()
        f.write(_record(0x06, struct.pack('<QQQI', chunk.start_ns, chunk.end_ns, len(data), 0)
                        + _string('') + struct.pack('<Q', len(data)) + data))
        chunk_end = f.tell()
        offsets = []
        for cid, messages in chunk.index.items():
            offsets.append((cid, f.tell()))
            flat = list(chain.from_iterable(messages))
            f.write(struct.pack(f'<BQHI{len(flat)}Q', 0x07, 6 + 8 * len(flat), cid,
                                8 * len(flat), *flat))
        self._chunk_indexes.append(b''.join(
            [struct.pack('<QQQQI', chunk.start_ns, chunk.end_ns, chunk_start,
                         chunk_end - chunk_start, 10 * len(offsets))]
            + [struct.pack('<HQ', cid, offset) for cid, offset in offsets]
            + [struct.pack('<Q', f.tell() - chunk_end), _string(''),
               struct.pack('<QQ', len(data), len(data))]))
        self._chunk = _Chunk()

    def flush(self):
        """Close the open chunk (when it holds anything) and hand the file to the kernel."""
        if self.closed:
            return
        if self._chunk.bio.tell():
            self.close_chunk()
        self._file.flush()

    def metadata(self):
        """Return the ``rosbag2_bagfile_information`` of the bag as written so far."""
        duration = max(0, self.end_ns - self.start_ns)
        count = self.message_count
        name = self.mcap_path.name
        return {
            'version': METADATA_VERSION,
            'storage_identifier': 'mcap',
            'relative_file_paths': [name],
            'duration': {'nanoseconds': duration},
            'starting_time': {'nanoseconds_since_epoch': self.start_ns},
            'message_count': count,
            'topics_with_message_count': [
                {'topic_metadata': {'name': c.topic, 'type': c.type_name,
                                    'serialization_format': c.serialization_format,
                                    'offered_qos_profiles': c.offered_qos,
                                    'type_description_hash': c.rihs01},
                 'message_count': c.count} for c in self.channels],
            'compression_format': '',
            'compression_mode': '',
            'files': [{'path': name, 'starting_time': {'nanoseconds_since_epoch': self.start_ns},
                       'duration': {'nanoseconds': duration}, 'message_count': count}],
            'custom_data': None,
            'ros_distro': self.ros_distro,
        }

    def close(self):
        """Write the last chunk, the summary and the footer, then metadata.yaml. Idempotent."""
        if self.closed:
            return
        if self._chunk.bio.tell():
            self.close_chunk()
        info = self.metadata()
        self._write_summary(_yaml(info).strip())
        self._file.close()
        self.closed = True
        tmp = self.metadata_path.with_suffix('.yaml.tmp')
        tmp.write_text(_yaml({'rosbag2_bagfile_information': info}), 'utf8')
        tmp.replace(self.metadata_path)

    def _write_summary(self, metadata_text):
        f = self._file
        metadata_start = f.tell()
        f.write(_record(0x0C, _string('rosbag2')
                        + _map([('serialized_metadata', metadata_text)])))
        metadata_end = f.tell()
        f.write(_record(0x0F, struct.pack('<I', 0)))  # data end, no CRC
        schema_start = f.tell()
        for _, record in self._schemas.values():
            f.write(record)
        channel_start = f.tell()
        for channel in self.channels:
            f.write(channel._record)
        chunk_index_start = f.tell()
        for body in self._chunk_indexes:
            f.write(_record(0x08, body))
        metadata_index_start = f.tell()
        f.write(_record(0x0D, struct.pack('<QQ', metadata_start, metadata_end - metadata_start)
                        + _string('rosbag2')))
        statistics_start = f.tell()
        counts = sorted((c.id, c.count) for c in self.channels)
        f.write(_record(0x0B, struct.pack(
            '<QHIIIIQQI', self.message_count, len(self._schemas), len(self.channels), 0, 1,
            len(self._chunk_indexes), self.start_ns, self.end_ns, 10 * len(counts))
            + b''.join(struct.pack('<HQ', cid, n) for cid, n in counts)))
        summary_offset_start = f.tell()
        groups = [(0x03, schema_start, channel_start), (0x04, channel_start, chunk_index_start),
                  (0x08, chunk_index_start, metadata_index_start)]
        for opcode, start, end in groups:
            if start != end:
                f.write(_record(0x0E, struct.pack('<BQQ', opcode, start, end - start)))
        for opcode, start, end in ((0x0D, metadata_index_start, statistics_start),
                                   (0x0B, statistics_start, summary_offset_start)):
            f.write(_record(0x0E, struct.pack('<BQQ', opcode, start, end - start)))
        f.write(_record(0x02, struct.pack('<QQI', schema_start, summary_offset_start, 0)))
        f.write(MCAP_MAGIC)

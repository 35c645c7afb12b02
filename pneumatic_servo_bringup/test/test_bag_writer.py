"""
The pure bag writer against rosbags' own writer: the same messages give the same bytes.

rosbags writes every CRC as 0 and bounds chunks by size only; with ``crc=False`` and
``chunk_span_ns=None`` this writer does the same, and its defaults differ from that file in
the CRC fields and the chunk bounds only (tested: the mcap library's CRC-checking reader
accepts them, and they read back to the same messages).
"""

import importlib.metadata
import random

import pytest

pytest.importorskip('rosbags')
pytest.importorskip('mcap')

from pneumatic_servo_bringup.bag_reader import open_bag  # noqa: E402
from pneumatic_servo_bringup.bag_writer import BagWriter, qos_profile  # noqa: E402
from pneumatic_servo_bringup.typestore import has_header, project_typestore  # noqa: E402

#: What rosbags 0.11.9 puts where this writer has its own values (and does not do).
ROSBAGS = {'ros_distro': 'rosbags', 'library': f"rosbags-{importlib.metadata.version('rosbags')}",
           'crc': False, 'chunk_span_ns': None, 'fsync': False}
RELIABLE = {'history': 1, 'depth': 10, 'reliability': 1, 'durability': 2}
LATCHED = {'history': 1, 'depth': 1, 'reliability': 1, 'durability': 1,
           'deadline_ns': 1_500_000_000, 'liveliness': 3,
           'liveliness_lease_duration_ns': 2 ** 63 - 1}
TOPICS = (  # topic, type, QoS; two topics share a type (one schema)
    ('/measurement', 'pneumatic_servo_msgs/msg/Measurement', RELIABLE),
    ('/clock', 'rosgraph_msgs/msg/Clock', LATCHED),
    ('/chatter', 'std_msgs/msg/String', RELIABLE),
    ('/other_chatter', 'std_msgs/msg/String', LATCHED),
)


@pytest.fixture(scope='module')
def store():
    return project_typestore()


def _rosbags_qos(policies):
    """Return the same profile as rosbags' Qos (its enums carry rmw's values)."""
    from rosbags.interfaces import (Qos, QosDurability, QosHistory, QosLiveliness,
                                    QosReliability, QosTime)

    def duration(ns):
        return QosTime(*divmod(ns if 0 <= ns < 2 ** 63 - 1 else 0, 10 ** 9))

    p = {'deadline_ns': 0, 'lifespan_ns': 0, 'liveliness': 1,
         'liveliness_lease_duration_ns': 0, **policies}
    return Qos(QosHistory(p['history']), p['depth'], QosReliability(p['reliability']),
               QosDurability(p['durability']), duration(p['deadline_ns']),
               duration(p['lifespan_ns']), QosLiveliness(p['liveliness']),
               duration(p['liveliness_lease_duration_ns']), False)


def _messages(store, n, seed=0):
    """[(topic index, log time ns, CDR)] in writing order: stamps not sorted, sizes mixed."""
    rng = random.Random(seed)
    types = store.types
    out = []
    for k in range(n):
        which = rng.randrange(len(TOPICS))
        t_ns = k * 10_000_000 + rng.randrange(-3, 4) * 1_000_000 + 20_000_000
        sec, nsec = divmod(t_ns, 10 ** 9)
        stamp = types['builtin_interfaces/msg/Time'](sec=sec, nanosec=nsec)
        _, type_name, _ = TOPICS[which]
        if type_name.endswith('Measurement'):
            header = types['std_msgs/msg/Header'](stamp=stamp, frame_id='')
            msg = types[type_name](header=header, position=rng.random(), sequence=k,
                                   pressure_a=0.0, pressure_b=0.0)
        elif type_name.endswith('Clock'):
            msg = types[type_name](clock=stamp)
        else:
            msg = types[type_name](data='x' * rng.randrange(0, 6000))
        out.append((which, t_ns, store.serialize_cdr(msg, type_name)))
    return out


def _write_rosbags(path, store, messages, flush_at=()):
    from rosbags.rosbag2 import StoragePlugin, Writer
    writer = Writer(path, version=9, storage_plugin=StoragePlugin.MCAP)
    writer.open()
    conns = [writer.add_connection(topic, type_name, typestore=store,
                                   offered_qos_profiles=[_rosbags_qos(qos)])
             for topic, type_name, qos in TOPICS]
    for i, (which, t_ns, raw) in enumerate(messages):
        if i in flush_at:
            writer.storage.close_chunk()  # what BagWriter.flush does (rosbags has no flush)
        writer.write(conns[which], t_ns, raw)
    writer.close()


def _write_ours(path, store, messages, flush_at=(), seed=1, **kwargs):
    """In batches of random sizes; header-stamped types without their log time."""
    writer = BagWriter(path, **kwargs)
    channels = []
    for topic, type_name, qos in TOPICS:
        msgdef, _ = store.generate_msgdef(type_name, ros_version=2)
        channels.append(writer.add_connection(topic, type_name, msgdef=msgdef,
                                              rihs01=store.hash_rihs01(type_name),
                                              offered_qos=[qos_profile(**qos)]))
    stamped = [has_header(store, t) or t == 'rosgraph_msgs/msg/Clock' for _, t, _ in TOPICS]
    rng = random.Random(seed)
    cuts = sorted(set(flush_at) | {0, len(messages)}
                  | {rng.randrange(len(messages) + 1) for _ in range(40)})
    for start, end in zip(cuts, cuts[1:]):
        if start in flush_at:
            writer.flush()
        writer.write_batch([(channels[w], raw, None if stamped[w] else t_ns)
                            for w, t_ns, raw in messages[start:end]])
    writer.close()
    return writer


def _chunk_count(mcap_file):
    from mcap.reader import make_reader
    with open(mcap_file, 'rb') as f:
        return len(make_reader(f).get_summary().chunk_indexes)


@pytest.mark.parametrize('flush_at', [(), (1, 2, 500, 501, 2900)])
def test_the_same_messages_give_the_bytes_rosbags_writes(tmp_path, store, flush_at):
    messages = _messages(store, 3000)
    _write_rosbags(tmp_path / 'rosbags' / 'bag', store, messages, flush_at)
    writer = _write_ours(tmp_path / 'ours' / 'bag', store, messages, flush_at, **ROSBAGS)
    ours = (tmp_path / 'ours' / 'bag' / 'bag.mcap').read_bytes()
    assert ours == (tmp_path / 'rosbags' / 'bag' / 'bag.mcap').read_bytes()
    assert len(ours) > 4 * 2 ** 20  # several chunks closed at the 1 MiB boundary
    assert _chunk_count(tmp_path / 'ours' / 'bag' / 'bag.mcap') >= 4 + len(flush_at)
    assert (tmp_path / 'ours' / 'bag' / 'metadata.yaml').read_text() == (
        tmp_path / 'rosbags' / 'bag' / 'metadata.yaml').read_text()
    assert writer.message_count == 3000


def test_an_empty_bag_is_the_same_too(tmp_path, store):
    _write_rosbags(tmp_path / 'rosbags' / 'bag', store, [])
    _write_ours(tmp_path / 'ours' / 'bag', store, [], **ROSBAGS)
    assert (tmp_path / 'ours' / 'bag' / 'bag.mcap').read_bytes() == (
        tmp_path / 'rosbags' / 'bag' / 'bag.mcap').read_bytes()


def test_defaults_name_jazzy_and_the_metadata_is_otherwise_rosbags(tmp_path, store):
    import yaml
    messages = _messages(store, 200)
    _write_rosbags(tmp_path / 'rosbags', store, messages)
    _write_ours(tmp_path / 'ours', store, messages, chunk_span_ns=None)
    ours = yaml.safe_load((tmp_path / 'ours' / 'metadata.yaml').read_text())
    theirs = yaml.safe_load((tmp_path / 'rosbags' / 'metadata.yaml').read_text())
    ours, theirs = ours['rosbag2_bagfile_information'], theirs['rosbag2_bagfile_information']
    assert ours.pop('ros_distro') == 'jazzy' and theirs.pop('ros_distro') == 'rosbags'
    for info in (ours, theirs):
        info['relative_file_paths'] = info['files'][0]['path'] = 'x.mcap'
    assert ours == theirs
    assert ours['version'] == 9 and ours['message_count'] == 200


def test_qos_profiles_are_named_as_rosbags_names_them():
    from rosbags.interfaces import QosDurability, QosHistory, QosLiveliness, QosReliability
    from rosbags.rosbag2.metadata import dump_qos_v9
    for history in QosHistory:
        for reliability in QosReliability:
            for durability in QosDurability:
                for liveliness in QosLiveliness:
                    policies = {'history': history.value, 'depth': 7,
                                'reliability': reliability.value,
                                'durability': durability.value,
                                'liveliness': liveliness.value,
                                'lifespan_ns': 3 * 10 ** 9 + 5, 'deadline_ns': -1}
                    assert [qos_profile(**policies)] == dump_qos_v9(
                        [_rosbags_qos(policies)])


def test_a_flushed_bag_reads_back_without_its_summary(tmp_path, store):
    messages = _messages(store, 300)
    writer = BagWriter(tmp_path / 'cut', chunk_span_ns=None)  # chunks closed at flush only
    msgdef, _ = store.generate_msgdef('std_msgs/msg/String', ros_version=2)
    channel = writer.add_connection('/chatter', 'std_msgs/msg/String', msgdef=msgdef,
                                    rihs01=store.hash_rihs01('std_msgs/msg/String'))
    strings = [(t, raw) for w, t, raw in messages if TOPICS[w][1] == 'std_msgs/msg/String']
    writer.write_batch([(channel, raw, t) for t, raw in strings[:40]])
    writer.flush()
    writer.write_batch([(channel, raw, t) for t, raw in strings[40:]])  # not flushed
    bag = open_bag(tmp_path / 'cut')
    assert not bag.closed
    assert [(m.log_time_ns, bytes(m.data)) for m in bag.messages()] == strings[:40]
    writer.close()
    assert open_bag(tmp_path / 'cut').closed
    with pytest.raises(FileExistsError, match='exists already'):
        BagWriter(tmp_path / 'cut')


def test_defaults_write_crcs_and_one_second_chunks_the_mcap_reader_checks(tmp_path, store):
    from mcap.reader import make_reader
    from mcap.stream_reader import StreamReader
    import zlib
    messages = _messages(store, 3000)  # 30 s of log time
    _write_ours(tmp_path / 'plain', store, messages, **ROSBAGS)
    _write_ours(tmp_path / 'crc', store, messages, ros_distro='rosbags',
                library=ROSBAGS['library'])
    with open(tmp_path / 'crc' / 'crc.mcap', 'rb') as f:
        summary = make_reader(f).get_summary()
        chunks = summary.chunk_indexes
        assert len(chunks) >= 30
        assert all(c.message_end_time - c.message_start_time < 10 ** 9 for c in chunks)
        f.seek(0)
        assert list(StreamReader(f, validate_crcs=True).records)  # raises on a bad CRC
        f.seek(0)
        records = list(StreamReader(f, emit_chunks=True).records)
    crcs = [r.uncompressed_crc for r in records if type(r).__name__ == 'Chunk']
    assert len(crcs) == len(chunks) and all(crcs)
    assert [zlib.crc32(r.data) for r in records if type(r).__name__ == 'Chunk'] == crcs
    footer = records[-1]
    assert type(footer).__name__ == 'Footer' and footer.summary_crc != 0

    def read(name):
        return [(m.topic, m.log_time_ns, bytes(m.data))
                for m in open_bag(tmp_path / name).messages(decode=False)]
    assert read('crc') == read('plain') and len(read('crc')) == 3000
    assert not open_bag(tmp_path / 'crc').problems

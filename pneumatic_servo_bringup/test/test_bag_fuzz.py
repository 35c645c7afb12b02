"""
Fuzz the bag tools: truncations, bit flips, overwritten bytes and crafted records.

A small bag of the loop (0.6 s of 10 ms steps, a gain change, chunks of 0.1 s) is written
with the project's writer; each mutated copy goes through what ``analyze`` and ``replay``
read (``analyze.RunData`` + ``summarize``, and the raw pass of the player). The oracle: no
exception but BagError, each file done within a bound of wall time, and never fooled: a
mutated bag either reports a problem (or is refused with a BagError) or gives exactly the
original's figures (counts, RMSE, gains, parameter changes, duration). The counts of each
outcome are printed (``pytest -s``) and asserted to be what a fuzz of this size must give.
"""

import os
import random
import struct
import time
import zlib

import pytest

pytest.importorskip('rosbags')

from pneumatic_servo_bringup import analyze  # noqa: E402
from pneumatic_servo_bringup.bag_reader import BagError, open_bag  # noqa: E402
from pneumatic_servo_bringup.bag_writer import BagWriter, qos_profile  # noqa: E402
from pneumatic_servo_bringup.typestore import has_header, project_typestore  # noqa: E402

STEPS = 60
PER_FILE_S = 5.0  # wall-time bound of one mutated file (busy machine); typically ~10 ms
LOOP = {
    '/measurement': 'pneumatic_servo_msgs/msg/Measurement',
    '/reference': 'pneumatic_servo_msgs/msg/Reference',
    '/controller_state': 'pneumatic_servo_msgs/msg/ControllerState',
    '/tracking_error': 'pneumatic_servo_msgs/msg/TrackingError',
    '/parameter_events': 'rcl_interfaces/msg/ParameterEvent',
    '/clock': 'rosgraph_msgs/msg/Clock',
}


@pytest.fixture(scope='module')
def store():
    return project_typestore()


def build(store, type_name, **values):
    """A message of `type_name` with zero/empty fields but `values` (rosbags classes)."""
    import numpy as np
    from rosbags.typesys.store import Nodetype
    fields = store.fielddefs[type_name][1]
    zero = {'string': '', 'bool': False, 'float32': 0.0, 'float64': 0.0}
    out = {}
    for name, (kind, detail) in fields:
        if name in values:
            out[name] = values[name]
        elif kind == Nodetype.NAME:
            out[name] = build(store, detail)
        elif kind == Nodetype.BASE:
            out[name] = zero.get(detail[0], 0)
        elif kind == Nodetype.ARRAY:
            out[name] = np.zeros(detail[1], dtype=np.float64)
        else:
            (inner_kind, inner), _ = detail
            base = inner[0] if inner_kind == Nodetype.BASE else 'string'
            out[name] = [] if base == 'string' else np.array([], dtype={
                'bool': np.bool_, 'byte': np.uint8, 'octet': np.uint8, 'char': np.uint8,
                'float32': np.float32, 'float64': np.float64}.get(base, base))
    return store.types[type_name](**out)


def loop_messages(store):
    """[(topic, CDR)] of STEPS lockstep steps, gains changed at step 30."""
    import math
    out = []

    def header(k):
        sec, nsec = divmod(k * 10_000_000, 10 ** 9)
        return build(store, 'std_msgs/msg/Header',
                     stamp=build(store, 'builtin_interfaces/msg/Time', sec=sec, nanosec=nsec))

    def add(topic, msg):
        out.append((topic, store.serialize_cdr(msg, LOOP[topic])))

    for k in range(STEPS):
        t = k * 0.01
        y_m = 0.225 + 0.1 * math.sin(t)
        y = y_m + 0.001 * math.cos(3 * t)
        add('/clock', build(store, LOOP['/clock'], clock=header(k).stamp))
        add('/measurement', build(store, LOOP['/measurement'], header=header(k), position=y,
                                  sequence=k))
        add('/reference', build(store, LOOP['/reference'], header=header(k), position=y_m,
                                time=t, signal='sine'))
        rev = 1 if k < 30 else 2
        add('/controller_state', build(store, LOOP['/controller_state'], header=header(k),
                                       gains_hash=f'h{rev}', gains_revision=rev, z1=y - y_m))
        add('/tracking_error', build(store, LOOP['/tracking_error'], header=header(k),
                                     error=y - y_m, time=t, rmse=0.001))
        if k == 30:
            value = build(store, 'rcl_interfaces/msg/ParameterValue', type=3, double_value=30.0)
            param = build(store, 'rcl_interfaces/msg/Parameter', name='gains.c1', value=value)
            add('/parameter_events', build(store, LOOP['/parameter_events'],
                                           stamp=header(k).stamp, node='/absmc_controller',
                                           changed_parameters=[param]))
    return out


def write_bag(store, path, messages, topics=LOOP, chunk_span_ns=100_000_000):
    writer = BagWriter(path, chunk_span_ns=chunk_span_ns, fsync=False)
    channels = {}
    for topic, type_name in topics.items():
        msgdef, _ = store.generate_msgdef(type_name, ros_version=2)
        channels[topic] = writer.add_connection(topic, type_name, msgdef=msgdef,
                                                rihs01=store.hash_rihs01(type_name),
                                                offered_qos=[qos_profile()])
    timed = {t: has_header(store, n) or n.endswith('/Clock') for t, n in topics.items()}
    t_ns = 0
    items = []
    for topic, raw in messages:
        if topic == '/clock':
            t_ns = struct.unpack_from('<iI', raw, 4)
            t_ns = t_ns[0] * 10 ** 9 + t_ns[1]
        items.append((channels[topic], raw, None if timed[topic] else t_ns))
    for i in range(0, len(items), 97):  # batches, as the recorder drains
        writer.write_batch(items[i:i + 97])
    writer.close()
    return path


def figures(path):
    """The analysis of a bag: ('error', text) or (problems, figures)."""
    try:
        run = analyze.RunData(path)
    except BagError as exc:
        return 'error', str(exc)
    s = analyze.summarize(run, window=(0.2, 0.6))
    fig = (s['messages'], tuple(sorted((t, i['count']) for t, i in s['topics'].items())),
           s['rmse_mm'], s['online_rmse_mm'], s['duration_s'],
           tuple((g['gains_hash'], g['revision'], round(g['t_s'], 6)) for g in s['gains']),
           repr(s['parameter_changes']))
    return s['problems'], fig


def raw_pass(path):
    """What the player reads (no decoding); BagError allowed."""
    try:
        bag = open_bag(path)
        return sum(1 for _ in bag.messages(decode=False))
    except BagError:
        return None


@pytest.fixture(scope='module')
def original(store, tmp_path_factory):
    path = write_bag(store, tmp_path_factory.mktemp('fuzz') / 'orig', loop_messages(store))
    problems, fig = figures(path)
    assert problems == [], problems
    assert figures(path / 'orig.mcap') == ([], fig)  # the bare file reads the same
    assert fig[0] == 5 * STEPS + 1 and fig[2] is not None and len(fig[5]) == 2
    data = (path / 'orig.mcap').read_bytes()
    return path, data, fig


def _mutants(data, rng):
    n = len(data)
    # truncations: every chunk boundary region and spread positions
    cuts = sorted({rng.randrange(8, n) for _ in range(40)} | {n - k for k in range(1, 40, 3)})
    for cut in cuts:
        yield 'truncation', data[:cut]
    for _ in range(250):
        pos, bit = rng.randrange(n), rng.randrange(8)
        mutated = bytearray(data)
        mutated[pos] ^= 1 << bit
        yield 'bit flip', bytes(mutated)
    for _ in range(40):
        pos, size = rng.randrange(n), rng.randrange(1, 17)
        mutated = bytearray(data)
        mutated[pos:pos + size] = bytes(rng.randrange(256) for _ in range(size))
        yield 'overwrite', bytes(mutated[:n])


def test_mutated_bags_never_crash_hang_or_fool(original, tmp_path, capsys):
    path, data, fig = original
    rng = random.Random(16)
    counts = {}
    target = tmp_path / 'mutant.mcap'  # a bare file: its metadata is inside
    start = time.monotonic()
    for kind, mutated in _mutants(data, rng):
        target.write_bytes(mutated)
        t0 = time.monotonic()
        problems, got = figures(target)
        raw_pass(target)
        assert time.monotonic() - t0 < PER_FILE_S, kind
        if problems == 'error':
            outcome = 'refused'
        elif problems:
            outcome = 'problem reported'
        else:
            assert got == fig, f'{kind}: a mutated bag gave other figures with no problem'
            outcome = 'same figures'
        counts[(kind, outcome)] = counts.get((kind, outcome), 0) + 1
    total = sum(counts.values())
    with capsys.disabled():
        print(f'\nbag fuzz: {total} mutated bags in {time.monotonic() - start:.1f} s:')
        for key in sorted(counts):
            print(f'  {key[0]:<11} {key[1]:<17} {counts[key]:>4}')
    assert total >= 340
    flips = {o: n for (k, o), n in counts.items() if k == 'bit flip'}
    assert flips.get('problem reported', 0) > 150  # most bytes are CRC-covered chunk data
    assert counts.get(('truncation', 'same figures'), 0) == 0  # a cut is always reported


def _record(op, body):
    return struct.pack('<BQ', op, len(body)) + body


def _string(text):
    raw = text.encode() if isinstance(text, str) else text
    return struct.pack('<I', len(raw)) + raw


def _chunk(records, compression='', payload=None, size=None, crc=None):
    payload = records if payload is None else payload
    size = len(records) if size is None else size
    crc = zlib.crc32(records) if crc is None else crc
    return _record(6, struct.pack('<QQQI', 0, 0, size, crc) + _string(compression)
                   + struct.pack('<Q', len(payload)) + payload)


def _file(*records):
    magic = b'\x89MCAP0\r\n'
    return magic + _record(1, _string('ros2') + _string('x')) + b''.join(records)


def _schema(sid, name, text, encoding='ros2msg'):
    return _record(3, struct.pack('<H', sid) + _string(name) + _string(encoding)
                   + _string(text))


def _channel(cid, sid, topic):
    return _record(4, struct.pack('<HH', cid, sid) + _string(topic) + _string('cdr')
                   + struct.pack('<I', 0))


def _message(cid, t_ns, data):
    return _record(5, struct.pack('<HIQQ', cid, 0, t_ns, t_ns) + data)


def _zstd_bomb(n):
    import zstandard
    c = zstandard.ZstdCompressor().compressobj()
    block = bytes(2 ** 20)
    return b''.join([c.compress(block) for _ in range(n)] + [c.flush()])


def _lz4_bomb(n):
    import lz4.frame
    c = lz4.frame.LZ4FrameCompressor()
    block = bytes(2 ** 20)
    return c.begin() + b''.join(c.compress(block) for _ in range(n)) + c.flush()


def crafted(store):
    """{name: (mcap bytes, text a problem or the BagError must contain)}."""
    string_def, _ = store.generate_msgdef('std_msgs/msg/String', ros_version=2)
    hello = store.serialize_cdr(store.types['std_msgs/msg/String'](data='hi'),
                                'std_msgs/msg/String')
    ok = _schema(1, 'std_msgs/msg/String', string_def) + _channel(1, 1, '/chatter')
    good = _chunk(ok + _message(1, 5, hello))
    return {
        'zstd chunk declaring 2 GB': (_file(good, _chunk(b'', 'zstd', _zstd_bomb(4),
                                                         size=2 ** 31)),
                                      'above the limit'),
        'zstd chunk expanding past its size': (_file(good, _chunk(b'x' * 100, 'zstd',
                                                                  _zstd_bomb(200),
                                                                  crc=0)),
                                               'more than 101 bytes'),
        'lz4 chunk expanding past its size': (_file(good, _chunk(b'x' * 100, 'lz4',
                                                                 _lz4_bomb(100), crc=0)),
                                              'more than 101 bytes'),
        'unknown compression': (_file(good, _chunk(b'', 'brotli', b'abc', size=3)),
                                "compression 'brotli'"),
        'record longer than the file': (_file(good, struct.pack('<BQ', 6, 2 ** 62)),
                                        'claims'),
        'chunk CRC wrong': (_file(_chunk(ok + _message(1, 5, hello), crc=1)),
                            'fails its CRC'),
        'unknown opcode': (_file(good, _record(0x42, b'zz')), 'unknown opcode 0x42'),
        'message on an undefined channel': (_file(good, _chunk(_message(9, 7, hello))),
                                            'channel 9, never defined'),
        'channel on an undefined schema': (_file(_chunk(_channel(2, 7, '/x')
                                                        + _message(2, 1, hello))),
                                           'schema 7, never defined'),
        'channel redefined': (_file(good, _chunk(_channel(1, 1, '/other'))),
                              'defined twice'),
        'schema of garbage': (_file(_chunk(_schema(1, 'pneumatic_servo_msgs/msg/Measurement',
                                                   'float64 [[[ x') + _channel(1, 1,
                                                                               '/measurement')
                                           + _message(1, 1, hello))),
                              'schema not parseable'),
        'string lengths past the record': (_file(_chunk(_record(3, struct.pack('<H', 1)
                                                                + struct.pack('<I', 999)))),
                                           'does not parse'),
        'not MCAP': (b'PK\x03\x04secret content of another file', 'not an MCAP file'),
        'empty file': (b'', 'not an MCAP file'),
        'header only': (_file(), 'truncated'),
    }


def test_crafted_records_end_in_a_named_problem(store, tmp_path):
    for name, (data, expected) in crafted(store).items():
        path = tmp_path / (name.replace(' ', '_') + '.mcap')
        path.write_bytes(data)
        t0 = time.monotonic()
        try:
            run = analyze.RunData(path)
            text = '\n'.join(analyze.summarize(run)['problems'])
        except BagError as exc:
            text = str(exc)
        assert time.monotonic() - t0 < PER_FILE_S, name
        assert expected in text, f'{name}: {text}'
        assert str(path.name) in text, name  # names the file


def test_a_schema_named_after_a_module_imports_nothing(store, tmp_path):
    import sys
    sys.modules.pop('this', None)
    hello = store.serialize_cdr(store.types['std_msgs/msg/String'](data='hi'),
                                'std_msgs/msg/String')
    data = _file(_chunk(_schema(1, 'this/msg/Zen', 'string data') + _channel(1, 1, '/zen')
                        + _message(1, 1, hello)))
    (tmp_path / 'zen.mcap').write_bytes(data)
    got = list(open_bag(tmp_path / 'zen.mcap').messages())
    assert got[0].msg.data == 'hi'  # decoded from the stored schema
    assert 'this' not in sys.modules


def test_wrong_loop_types_and_escapes_are_named(store, tmp_path):
    hello = store.serialize_cdr(store.types['std_msgs/msg/String'](data='hi'),
                                'std_msgs/msg/String')
    evil = '/\x1b[2J\x1b]0;owned\x07measurement'
    path = write_bag(store, tmp_path / 'wrong', [('/measurement', hello), (evil, hello)],
                     topics={'/measurement': 'std_msgs/msg/String',
                             evil: 'std_msgs/msg/String'})
    summary = analyze.summarize(analyze.RunData(path))
    text = analyze.format_summary(summary)
    assert 'topic /measurement has type std_msgs/msg/String, not ' \
        'pneumatic_servo_msgs/msg/Measurement: not analysed' in text
    assert '\x1b' not in text and '\x07' not in text and '\\x1b[2J' in text
    assert analyze.main([str(path)]) == 1


def test_hostile_files_and_directories_are_refused(store, original, tmp_path):
    path, data, _ = original
    fifo = tmp_path / 'fifo.mcap'
    os.mkfifo(fifo)
    (tmp_path / 'dir.mcap').mkdir()
    loop = tmp_path / 'loop.mcap'
    os.symlink(loop, loop)
    for bad, expected in ((fifo, 'is a FIFO'), (tmp_path / 'dir.mcap', 'not a bag'),
                          (loop, 'symbolic link loop')):
        with pytest.raises(BagError, match=expected):
            open_bag(bad)
    # a bag directory holding only such entries
    holder = tmp_path / 'holder'
    holder.mkdir()
    os.mkfifo(holder / 'holder.mcap')
    with pytest.raises(BagError, match='is a FIFO'):
        open_bag(holder)
    (holder / 'holder.mcap').unlink()
    (holder / 'holder.mcap').mkdir()
    with pytest.raises(BagError, match='is a directory'):
        open_bag(holder)


def test_metadata_is_bounded_and_confined(store, original, tmp_path):
    import shutil
    path, data, fig = original
    # huge metadata.yaml: not read, the data file is
    big = tmp_path / 'big'
    shutil.copytree(path, big)
    os.rename(big / 'orig.mcap', big / 'big.mcap')
    with open(big / 'metadata.yaml', 'w') as f:
        f.write('rosbag2_bagfile_information:\n  x: [' + '1, ' * 3_000_000 + '1]\n')
    t0 = time.monotonic()
    problems, got = figures(big)
    assert time.monotonic() - t0 < PER_FILE_S
    assert any('above the limit' in p for p in problems) and got == fig
    # relative_file_paths outside the bag: not followed
    secret = tmp_path / 'secret.txt'
    secret.write_text('top secret')
    other = tmp_path / 'other'
    other.mkdir()
    (other / 'metadata.yaml').write_text(
        'rosbag2_bagfile_information:\n  storage_identifier: mcap\n'
        f'  relative_file_paths: [../secret.txt, {secret}, ../orig/orig.mcap]\n')
    with pytest.raises(BagError) as err:
        open_bag(other)
    assert 'top secret' not in str(err.value)
    bag_problems = []
    try:
        open_bag(other)
    except BagError:
        from pneumatic_servo_bringup.bag_reader import _mcap_files
        with pytest.raises(BagError):
            _mcap_files(other, bag_problems)
    assert sum('not a file inside the bag directory' in p for p in bag_problems) == 3
    # metadata.yaml that is a FIFO: not opened (no hang), the data file is read
    fifo_meta = tmp_path / 'fifometa'
    shutil.copytree(path, fifo_meta)
    (fifo_meta / 'metadata.yaml').unlink()
    os.mkfifo(fifo_meta / 'metadata.yaml')
    problems, got = figures(fifo_meta)
    assert any('is a FIFO' in p for p in problems) and got == fig


def test_a_damaged_first_chunk_costs_only_its_own_messages(original, tmp_path):
    path, data, _ = original
    mutated = bytearray(data)
    mutated[500] ^= 0x10  # inside the first chunk, which defines every channel
    (tmp_path / 'flip.mcap').write_bytes(bytes(mutated))
    bag = open_bag(tmp_path / 'flip.mcap')
    got = [m.log_time_ns for m in bag.messages(decode=False)]
    assert len(got) == 5 * STEPS + 1 - 50  # the first 0.1 s (10 steps of 5 topics) lost
    assert any('fails its CRC' in p for p in bag.problems)
    assert any('taken from the summary' in p for p in bag.problems)
    assert not bag.closed  # the summary's counts disagree with what was read

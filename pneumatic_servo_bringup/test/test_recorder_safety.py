"""Recording you can trust: write errors, crash loss in sim time, the clock, run ids."""

import errno
import os
import signal
import subprocess
import sys

import pytest

pytest.importorskip('rosbags')

from pneumatic_servo_bringup.bag_reader import open_bag  # noqa: E402
from pneumatic_servo_bringup.bag_writer import BagWriteError, BagWriter  # noqa: E402
from pneumatic_servo_bringup.run_dirs import check_run_id, new_run_dir  # noqa: E402
from pneumatic_servo_bringup.typestore import project_typestore  # noqa: E402


def _failing_after(limit, times=None):
    """
    A BagWriter._write that fails with ENOSPC once `limit` bytes would be in the file.

    ``times``: how many writes fail (None: every write from the first failure on).
    """
    original = BagWriter._write
    state = {'failures': 0}

    def write(self, data):
        full = self._pos + len(data) > limit or (times is None and state['failures'])
        if full and (times is None or state['failures'] < times):
            state['failures'] += 1
            self._file.write(bytes(data[:len(data) // 2]))  # a torn write, as a full disk
            try:
                raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
            except OSError:
                self._file.truncate(self._pos)
                self._file.seek(self._pos)
                raise
        return original(self, data)

    return write


def _strings(store, writer, n, t0=0):
    msgdef, _ = store.generate_msgdef('std_msgs/msg/String', ros_version=2)
    channel = writer.add_connection('/chatter', 'std_msgs/msg/String', msgdef=msgdef,
                                    rihs01=store.hash_rihs01('std_msgs/msg/String'))
    raw = store.serialize_cdr(store.types['std_msgs/msg/String'](data='x' * 1000),
                              'std_msgs/msg/String')
    return [(channel, raw, t0 + k * 10_000_000) for k in range(n)]


@pytest.mark.parametrize('times', [1, None])
def test_a_write_error_keeps_every_chunk_before_it(tmp_path, monkeypatch, times):
    store = project_typestore()
    monkeypatch.setattr(BagWriter, '_write', _failing_after(60_000, times))
    writer = BagWriter(tmp_path / 'full', fsync=False)
    items = _strings(store, writer, 300)  # 3 s: chunks of 1 s, ~100 kB each
    writer.write_batch(items[:40])
    writer.flush()  # 40 messages, ~41 kB
    with pytest.raises(BagWriteError) as err:
        writer.write_batch(items[40:])
        writer.flush()
    assert writer.closed and writer.error is err.value
    assert 'kept: 40 messages in 1 chunks' in str(err.value)
    bag = open_bag(tmp_path / 'full')
    got = [m.log_time_ns for m in bag.messages()]
    assert got == [t for _, _, t in items[:40]]
    if times == 1:  # the disk had room again for the summary and metadata.yaml
        assert 'closed with its summary and metadata.yaml' in str(err.value)
        assert bag.closed and not bag.problems
        assert bag.metadata['message_count'] == 40
    else:
        assert 'without summary or metadata.yaml' in str(err.value)
        assert not bag.closed and not (tmp_path / 'full' / 'metadata.yaml').exists()
    with pytest.raises(ValueError, match='closed'):
        writer.write_batch(items[:1])
    writer.close()  # idempotent, no second error


def test_composed_run_stops_on_a_write_error_and_keeps_the_bag(tmp_path, monkeypatch):
    pytest.importorskip('rclpy')
    pytest.importorskip('pneumatic_servo_msgs.msg')
    from pneumatic_servo_bringup.config import experiment_parameters
    from pneumatic_servo_bringup.experiment import run_composed
    from pneumatic_servo_control.ros.testing import unique_domain_id
    from rclpy.node import Node
    monkeypatch.setattr(BagWriter, '_write', _failing_after(600_000, 1))
    destroyed = []
    real_destroy = Node.destroy_node

    def destroy(self):
        destroyed.append(self.get_name())
        real_destroy(self)
    monkeypatch.setattr(Node, 'destroy_node', destroy)
    with pytest.raises(BagWriteError) as err:
        run_composed(experiment_parameters('sine', duration=20.0), domain_id=unique_domain_id(),
                     bag_dir=tmp_path / 'bag')
    assert sorted(destroyed) == ['absmc_controller', 'bag_recorder', 'plant_simulator',
                                 'reference_generator', 'rmse_evaluator']
    bag = open_bag(tmp_path / 'bag')
    assert bag.closed, bag.problems  # closed with what was written before the error
    stamps = [m.msg.sequence for m in bag.messages(topics=['/measurement'])]
    assert stamps == list(range(len(stamps))) and len(stamps) >= 100
    assert f'kept: {bag.metadata["message_count"]} messages' in str(err.value)


_KILLED_AT_STEP = '''
import os, signal, sys
from pneumatic_servo_bringup.config import experiment_parameters
from pneumatic_servo_bringup.experiment import run_composed_recorded
def kill(nodes):
    print(nodes['plant_simulator'].k, flush=True)
    os.kill(os.getpid(), signal.SIGKILL)
run_composed_recorded(experiment_parameters('sine', duration=60.0), sys.argv[1],
                      domain_id=int(sys.argv[2]), hooks=[(int(sys.argv[3]), kill)])
'''


@pytest.mark.parametrize('kill_at', [1234, 2550])
def test_a_killed_lockstep_run_loses_at_most_one_second_of_sim_time(tmp_path, kill_at):
    pytest.importorskip('rclpy')
    pytest.importorskip('pneumatic_servo_msgs.msg')
    from pneumatic_servo_control.ros.testing import unique_domain_id
    bag = tmp_path / 'killed'
    proc = subprocess.run([sys.executable, '-c', _KILLED_AT_STEP, str(bag),
                           str(unique_domain_id()), str(kill_at)], capture_output=True,
                          text=True, timeout=300)
    assert proc.returncode == -signal.SIGKILL, proc.stderr
    k = int(proc.stdout.split()[-1])  # the plant's step when it was killed
    reader = open_bag(bag)
    sequences = [m.msg.sequence for m in reader.messages(topics=['/measurement'])]
    assert sequences == list(range(len(sequences)))
    lost_s = (k - sequences[-1]) * 0.01
    assert 0 < lost_s <= 1.0, (k, sequences[-1])
    assert not reader.closed and 'NOT CLOSED' in reader.status()
    print(f'killed at step {k}: the bag ends at step {sequences[-1]}, {lost_s:.2f} s lost')


def test_recorder_stamps_with_wall_time_until_a_clock_publisher_exists(tmp_path):
    pytest.importorskip('rclpy')
    import time

    from rosgraph_msgs.msg import Clock

    from pneumatic_servo_bringup.recorder import BagRecorder
    from pneumatic_servo_control.ros.testing import RosHarness
    with RosHarness() as ros:
        recorder = ros.add(BagRecorder(tmp_path / 'bag', topics=['/parameter_events'],
                                       context=ros.context, ready_topic=None))
        other = ros.node('talker')
        assert recorder.auto_sim_time
        wall_before = time.time_ns()
        other.declare_parameter('x', 1.0)  # a parameter event
        assert ros.spin_until(lambda: recorder.counts.get('/parameter_events', 0) >= 1, 10.0)
        clock_pub = other.create_publisher(Clock, '/clock', 10)
        assert ros.spin_until(lambda: not recorder.auto_sim_time, 10.0)
        assert recorder.get_parameter('use_sim_time').value is True
        clock_pub.publish(Clock())
        recorder.close()
    times = [m.log_time_ns for m in open_bag(tmp_path / 'bag').messages()]
    assert times and abs(times[0] - wall_before) < 60 * 10 ** 9  # wall time, not 0


def test_run_ids_are_plain_names_and_never_reused(tmp_path):
    for bad in ('../x', '/tmp/x', 'a/b', '..', '.', '', '-rf', 'x' * 101, 'a\nb'):
        with pytest.raises(ValueError, match='not a plain name'):
            check_run_id(bad)
    assert new_run_dir(tmp_path / 'runs', 'r1') == tmp_path / 'runs' / 'r1'
    with pytest.raises(FileExistsError, match='exists already: choose another --run-id'):
        new_run_dir(tmp_path / 'runs', 'r1')


def test_experiment_refuses_a_reused_or_escaping_run_id(tmp_path, capsys):
    from pneumatic_servo_bringup import experiment
    (tmp_path / 'runs' / 'old').mkdir(parents=True)
    (tmp_path / 'runs' / 'old' / 'summary.json').write_text('{"keep": true}')
    for run_id, text in (('old', 'exists already'), ('../x', 'not a plain name')):
        with pytest.raises(SystemExit) as exit_:
            experiment.main(['--runs-dir', str(tmp_path / 'runs'), '--run-id', run_id,
                             '--signals', 'sine', '--duration', '1'])
        assert exit_.value.code == 2 and text in capsys.readouterr().err
    assert (tmp_path / 'runs' / 'old' / 'summary.json').read_text() == '{"keep": true}'
    assert not (tmp_path / 'x').exists()


def test_record_refuses_an_existing_output(tmp_path):
    pytest.importorskip('rclpy')
    (tmp_path / 'bag').mkdir()
    proc = subprocess.run([sys.executable, '-m', 'pneumatic_servo_bringup.recorder', '-o',
                           str(tmp_path / 'bag')], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2
    assert 'exists already' in proc.stderr and 'Traceback' not in proc.stderr


def test_record_on_a_full_disk_keeps_what_fit_and_exits_1(tmp_path):
    """A file-size limit (EFBIG) stands for a full disk: a real OS error on the real CLI."""
    pytest.importorskip('rclpy')
    import resource
    import time

    from std_msgs.msg import String

    from pneumatic_servo_control.ros.testing import RosHarness, unique_domain_id

    def limit():
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (300_000, 300_000))

    domain_id = unique_domain_id()
    bag = tmp_path / 'full'
    proc = subprocess.Popen([sys.executable, '-m', 'pneumatic_servo_bringup.recorder', '-o',
                             str(bag), '--topics', '/chatter', '--ros-args',
                             '--disable-rosout-logs'],
                            env=dict(os.environ, ROS_DOMAIN_ID=str(domain_id)),
                            preexec_fn=limit, stderr=subprocess.PIPE, text=True)
    try:
        with RosHarness(domain_id=domain_id) as ros:
            pub = ros.node('talker').create_publisher(String, '/chatter', 10)
            deadline = time.monotonic() + 60.0
            while proc.poll() is None and time.monotonic() < deadline:
                pub.publish(String(data='x' * 2000))
                ros.spin_until(lambda: False, timeout=0.002)
        _, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 1, err
    assert 'record: error:' in err and 'File too large' in err and 'Traceback' not in err
    reader = open_bag(bag)
    got = list(reader.messages(decode=False))
    assert reader.closed and not reader.problems and len(got) > 0
    assert reader.metadata['message_count'] == len(got)
    assert (bag / 'full.mcap').stat().st_size <= 300_000

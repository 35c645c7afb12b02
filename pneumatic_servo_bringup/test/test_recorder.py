"""The bag recorder: layout Jazzy expects, readers, stamps, and crash safety."""

import os
import signal
import subprocess
import sys
import time

import pytest

pytest.importorskip('rclpy')
pytest.importorskip('pneumatic_servo_msgs.msg')
pytest.importorskip('rosbags')
pytest.importorskip('mcap')

from pneumatic_servo_bringup.bag_reader import open_bag  # noqa: E402
from pneumatic_servo_bringup.config import experiment_parameters  # noqa: E402
from pneumatic_servo_bringup.experiment import run_composed_recorded  # noqa: E402
from pneumatic_servo_control.ros.testing import unique_domain_id  # noqa: E402

LOOP_TOPICS = ('/measurement', '/reference', '/valve_command', '/controller_state',
               '/tracking_error', '/plant_state', '/clock')


@pytest.fixture(scope='module')
def recorded(tmp_path_factory):
    """A 6 s sine run recorded composed, with one gain change at step 300 (t = 3 s)."""
    bag = tmp_path_factory.mktemp('rec') / 'run'

    def change_gain(nodes):
        from rclpy.parameter import Parameter
        result = nodes['absmc_controller'].set_parameters([Parameter('gains.c1', value=30.0)])
        assert result[0].successful, result[0].reason

    params = experiment_parameters('sine', duration=6.0)
    result, recorder = run_composed_recorded(params, bag, domain_id=unique_domain_id(),
                                             hooks=[(300, change_gain)])
    return bag, result, recorder


def test_bag_directory_and_metadata_v9(recorded):
    import yaml
    bag, result, _ = recorded
    assert sorted(p.name for p in bag.iterdir()) == ['metadata.yaml', 'run.mcap']
    info = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert info['version'] == 9
    assert info['storage_identifier'] == 'mcap'
    assert info['relative_file_paths'] == ['run.mcap']
    topics = {t['topic_metadata']['name']: t for t in info['topics_with_message_count']}
    assert set(LOOP_TOPICS) | {'/parameter_events'} == set(topics)
    for name in LOOP_TOPICS:
        meta = topics[name]['topic_metadata']
        assert meta['serialization_format'] == 'cdr'
        assert isinstance(meta['offered_qos_profiles'], list) and meta['offered_qos_profiles']
        assert meta['offered_qos_profiles'][0]['reliability'] == 'reliable'
        assert meta['type_description_hash'].startswith('RIHS01_')
        assert topics[name]['message_count'] == result['steps']


QOS_KEYS = {'history', 'depth', 'reliability', 'durability', 'deadline', 'lifespan',
            'liveliness', 'liveliness_lease_duration', 'avoid_ros_namespace_conventions'}


def _check_rosbag2_fields(info, mcap_name):
    """The fields rosbag2 (Jazzy, metadata v9) decodes, with the types it expects."""
    assert info['version'] == 9
    assert info['storage_identifier'] == 'mcap'
    assert info['ros_distro'] == 'jazzy'
    assert info['relative_file_paths'] == [mcap_name]
    assert isinstance(info['duration']['nanoseconds'], int)
    assert isinstance(info['starting_time']['nanoseconds_since_epoch'], int)
    assert info['compression_format'] == '' and info['compression_mode'] == ''
    assert info['custom_data'] is None or isinstance(info['custom_data'], dict)
    topics = info['topics_with_message_count']
    assert info['message_count'] == sum(t['message_count'] for t in topics) > 0
    for topic in topics:
        meta = topic['topic_metadata']
        assert set(meta) == {'name', 'type', 'serialization_format', 'offered_qos_profiles',
                             'type_description_hash'}
        assert meta['type'].count('/msg/') == 1
        for qos in meta['offered_qos_profiles']:  # v9: a list of maps of strings
            assert set(qos) == QOS_KEYS
            assert qos['history'] in ('keep_last', 'keep_all', 'system_default', 'unknown')
            assert qos['reliability'] in ('reliable', 'best_effort', 'system_default',
                                          'unknown')
            assert set(qos['deadline']) == {'sec', 'nsec'}
    (only_file,) = info['files']
    assert only_file['path'] == mcap_name
    assert only_file['message_count'] == info['message_count']
    assert only_file['starting_time'] == info['starting_time']
    assert only_file['duration'] == info['duration']


def test_metadata_has_what_ros2_bag_info_reads(recorded):
    """metadata.yaml and the MCAP's rosbag2 metadata record: ros2_conventions.md 3.1."""
    import yaml
    from mcap.reader import make_reader
    bag, _, _ = recorded
    text = (bag / 'metadata.yaml').read_text()
    info = yaml.safe_load(text)['rosbag2_bagfile_information']
    _check_rosbag2_fields(info, 'run.mcap')
    with open(bag / 'run.mcap', 'rb') as f:
        records = list(make_reader(f).iter_metadata())
    (record,) = [r for r in records if r.name == 'rosbag2']
    embedded = yaml.safe_load(record.metadata['serialized_metadata'])
    assert embedded == info


def test_mcap_reader_sees_ros2_profile_schemas_and_qos(recorded):
    from mcap.reader import make_reader
    bag, result, _ = recorded
    with open(bag / 'run.mcap', 'rb') as f:
        reader = make_reader(f)
        assert reader.get_header().profile == 'ros2'
        summary = reader.get_summary()
        schemas = {s.name: s for s in summary.schemas.values()}
        state = schemas['pneumatic_servo_msgs/msg/ControllerState']
        assert state.encoding == 'ros2msg'
        text = state.data.decode()
        assert 'float64[3] tau_hat' in text
        assert '=' * 80 + '\nMSG: std_msgs/Header' in text
        assert 'MSG: builtin_interfaces/Time' in text
        for channel in summary.channels.values():
            assert channel.message_encoding == 'cdr'
            assert 'offered_qos_profiles' in channel.metadata
        counts = summary.statistics.channel_message_counts
        by_topic = {summary.channels[c].topic: n for c, n in counts.items()}
        assert by_topic['/measurement'] == result['steps']
        n = sum(1 for _ in reader.iter_messages(topics=['/valve_command']))
        assert n == result['steps']


def test_rosbags_reads_and_decodes_and_stamps_are_header_stamps(recorded):
    from rosbags.highlevel import AnyReader
    bag, result, _ = recorded
    with AnyReader([bag]) as reader:
        assert reader.message_count == sum(c.msgcount for c in reader.connections)
        conns = [c for c in reader.connections if c.topic in ('/measurement', '/clock')]
        seen = {'/measurement': 0, '/clock': 0}
        for conn, t_ns, raw in reader.messages(connections=conns):
            msg = reader.deserialize(raw, conn.msgtype)
            stamp = msg.header.stamp if conn.topic == '/measurement' else msg.clock
            # log time = the sample's sim-time stamp (header), /clock = its own value
            assert t_ns == stamp.sec * 1_000_000_000 + stamp.nanosec
            if conn.topic == '/measurement':
                assert t_ns == msg.sequence * 10_000_000
            seen[conn.topic] += 1
        assert seen == {'/measurement': result['steps'], '/clock': result['steps']}


def test_raw_bytes_are_rclpy_cdr(recorded):
    from pneumatic_servo_msgs.msg import Measurement
    from rclpy.serialization import deserialize_message
    bag, _, _ = recorded
    m = next(open_bag(bag).messages(topics=['/measurement']))
    assert m.data[:4] == b'\x00\x01\x00\x00'
    assert deserialize_message(m.data, Measurement).position == m.msg.position


def test_parameter_event_of_the_gain_change_is_recorded(recorded):
    bag, _, recorder = recorded
    events = [m.msg for m in open_bag(bag).messages(topics=['/parameter_events'])]
    changed = [p for e in events if e.node.endswith('absmc_controller')
               for p in e.changed_parameters]
    assert [(p.name, p.value.double_value) for p in changed] == [('gains.c1', 30.0)]
    assert recorder.flushes >= 1 or recorder.closed


def _loop_params(duration=0.0):
    """Parameters of a loop that runs until stopped, waiting for a recorder process too."""
    params = experiment_parameters('sine', duration=3600.0)
    plant = params['plant_simulator']['ros__parameters']
    plant['duration'] = duration
    plant.setdefault('lockstep', {})['expected_subscribers'] = 4
    plant['lockstep']['start_timeout'] = 20.0
    return params


class _Recorder:
    """The recorder main() in a subprocess; its log lines collected by a thread."""

    def __init__(self, bag, domain_id, flush_period=0.5):
        import threading
        env = dict(os.environ, ROS_DOMAIN_ID=str(domain_id))
        self.proc = subprocess.Popen(
            [sys.executable, '-m', 'pneumatic_servo_bringup.recorder', '-o', str(bag),
             '--flush-period', str(flush_period)], env=env, stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT, text=True)
        self.lines = []
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self):
        for line in self.proc.stdout:
            self.lines.append(line)

    def matched(self):
        return any('topics matched' in line for line in self.lines)

    def output(self):
        self._reader.join(timeout=5)
        return ''.join(self.lines)


def _run_loop_until(params, domain_id, stop, probe, recorder):
    """Run the composed loop (no recorder here) until stop(plant, elapsed) is true."""
    import rclpy
    from rclpy.context import Context

    from pneumatic_servo_bringup.graph import SIMULATED
    from pneumatic_servo_bringup.graph_runner import make_nodes
    from pneumatic_servo_control.ros.runner import make_executor, share_sim_time
    context = Context()
    rclpy.init(context=context, domain_id=domain_id,
               args=['--ros-args', '--disable-rosout-logs'])
    nodes = {}
    try:
        nodes = make_nodes(SIMULATED.nodes, params, context)
        share_sim_time(nodes.values())
        executor = make_executor(context)
        plant = nodes['plant_simulator']
        # The plant starts when the graph lists 4 measurement subscribers, which can be
        # before the recorder process's readers are matched (the first samples are then
        # lost to it): hold the plant back until DDS has matched them.
        publishers = [plant._meas_pub, plant._truth_pub, plant._clock_pub,
                      nodes['absmc_controller']._state_pub, nodes['rmse_evaluator']._pub]
        deadline = time.monotonic() + 20.0
        while time.monotonic() < deadline and (
                plant._meas_pub.get_subscription_count() < 4 or not recorder.matched()
                or not all(p.get_subscription_count() for p in publishers)):
            time.sleep(0.01)
        for node in nodes.values():
            executor.add_node(node)
        start = time.monotonic()
        while not stop(plant, time.monotonic() - start):
            executor.spin_once(timeout_sec=0.01)
            probe(plant)
        return plant
    finally:
        for node in nodes.values():
            node.destroy_node()
        rclpy.try_shutdown(context=context)


def test_sigkill_keeps_data_up_to_the_last_flush(tmp_path):
    from pneumatic_servo_bringup import analyze
    domain_id = unique_domain_id()
    bag = tmp_path / 'killed'
    recorder = _Recorder(bag, domain_id)
    proc = recorder.proc
    history = []  # (wall time, plant step)
    killed = {}

    def stop(plant, elapsed):
        # Run until the loop has gone 2.5 s of wall time past its start, then kill.
        if plant.wall_start is None or time.monotonic() - plant.wall_start < 2.5:
            return elapsed > 40.0
        if not killed:
            proc.send_signal(signal.SIGKILL)
            proc.wait(timeout=10)
            killed['wall'] = time.monotonic()
            killed['k'] = plant.k
        return True

    def probe(plant):
        history.append((time.monotonic(), plant.k))

    try:
        _run_loop_until(_loop_params(), domain_id, stop, probe, recorder)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert killed, 'the loop did not start (recorder process not discovered?)'
    assert proc.returncode == -signal.SIGKILL
    assert not (bag / 'metadata.yaml').exists()
    # the promise: at most 1 s of data before the kill is lost
    k_one_second_before = max(k for t, k in history if t <= killed['wall'] - 1.0)
    reader = open_bag(bag)
    assert not reader.closed and 'NOT CLOSED' in reader.status()
    sequences = [m.msg.sequence for m in reader.messages(topics=['/measurement'])]
    assert sequences, reader.problems
    assert max(sequences) >= k_one_second_before
    assert sequences == sorted(sequences)
    # the analysis tool reads it and says the bag was not closed
    # from t = 0: how far the run got before the kill depends on the machine's speed
    summary = analyze.summarize(analyze.RunData(bag), window=(0.0, 20.0))
    assert summary['closed'] is False
    assert 'NOT CLOSED' in summary['status']
    assert summary['messages'] > 0 and summary['rmse_mm'] is not None


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM])
def test_sigint_and_sigterm_close_the_bag(tmp_path, sig):
    domain_id = unique_domain_id()
    bag = tmp_path / 'stopped'
    recorder = _Recorder(bag, domain_id)
    proc = recorder.proc
    try:
        plant = _run_loop_until(_loop_params(duration=2.0), domain_id,
                                lambda plant, elapsed: plant.done or elapsed > 40.0,
                                lambda plant: None, recorder)
        assert plant.done
        time.sleep(0.3)  # the recorder process takes the last messages
        proc.send_signal(sig)
        proc.wait(timeout=20)
        out = recorder.output()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0, out
    assert 'bag closed: ' in out
    assert (bag / 'metadata.yaml').exists()
    reader = open_bag(bag)
    assert reader.closed
    counts = {}
    for m in reader.messages(decode=False):
        counts[m.topic] = counts.get(m.topic, 0) + 1
    sequences = [m.msg.sequence for m in reader.messages(topics=['/measurement'])]
    assert sorted(set(range(200)) - set(sequences)) == []
    assert not reader.problems


def test_topic_of_unknown_type_is_discovered_and_recorded(tmp_path):
    from std_msgs.msg import String

    from pneumatic_servo_bringup.recorder import BagRecorder
    from pneumatic_servo_control.ros.testing import RosHarness
    bag = tmp_path / 'chatter'
    with RosHarness() as ros:
        talker = ros.node('talker')
        pub = talker.create_publisher(String, 'chatter', 10)
        recorder = ros.add(BagRecorder(bag, topics=['chatter'], context=ros.context))
        assert ros.spin_until(lambda: pub.get_subscription_count() > 0, timeout=10.0)
        for i in range(5):
            pub.publish(String(data=f'hello {i}'))
        assert ros.spin_until(lambda: recorder.counts.get('/chatter') == 5, timeout=10.0)
        recorder.close()
    got = [(m.type, m.msg.data) for m in open_bag(bag).messages()]
    assert got == [('std_msgs/msg/String', f'hello {i}') for i in range(5)]
    assert open_bag(bag).closed


def _bag_contents(bag):
    """Per topic: [(log time, CDR bytes)] in recording order; and metadata per topic."""
    import yaml
    messages = {}
    for m in open_bag(bag).messages(decode=False):
        messages.setdefault(m.topic, []).append((m.log_time_ns, bytes(m.data)))
    info = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    meta = {t['topic_metadata']['name']: (t['topic_metadata'], t['message_count'])
            for t in info['topics_with_message_count']}
    return messages, meta


def test_in_process_tap_writes_the_same_bag_as_subscriptions(tmp_path):
    """Composed mode records through publisher taps; the bag equals the DDS-recorded one."""
    params = experiment_parameters('sine', duration=6.0)
    result_tap, rec_tap = run_composed_recorded(params, tmp_path / 'tap',
                                                domain_id=unique_domain_id(), tap=True)
    result_dds, rec_dds = run_composed_recorded(params, tmp_path / 'dds',
                                                domain_id=unique_domain_id(), tap=False)
    assert result_tap['steps'] == result_dds['steps'] == 600
    # the tap did replace the subscriptions of the loop topics, and only those
    assert set(rec_tap._subs) == {'/parameter_events'}
    assert set(LOOP_TOPICS) <= set(rec_dds._subs)
    # and it is gone after close: the publishers are rclpy's own again
    assert rec_tap._taps == []
    messages_tap, meta_tap = _bag_contents(tmp_path / 'tap')
    messages_dds, meta_dds = _bag_contents(tmp_path / 'dds')
    for topic in LOOP_TOPICS:
        assert len(messages_tap[topic]) == 600, topic
        # same stamps and the same bytes (the run is deterministic)
        assert messages_tap[topic] == messages_dds[topic], topic
        assert meta_tap[topic] == meta_dds[topic], topic
    assert set(meta_tap) == set(meta_dds)


def test_processes_mode_records_every_message_of_every_run(tmp_path):
    """Five processes, the recorder one of them: the plant's start gate loses nothing."""
    import yaml

    from pneumatic_servo_bringup.experiment import run_signal
    for i in range(3):
        run_dir = tmp_path / f'run{i}'
        result = run_signal('sine', mode='processes', duration=6.0, run_dir=run_dir,
                            domain_id=unique_domain_id(), record=True)
        params = yaml.safe_load((run_dir / 'params.yaml').read_text())
        assert params['plant_simulator']['ros__parameters']['lockstep'][
            'wait_for_recorder'] is True
        # every node of the control side joins the loop once its output is matched
        assert {name: params[name]['ros__parameters']['start']['subscribers'] for name in
                ('reference_generator', 'absmc_controller', 'rmse_evaluator')} == {
            'reference_generator': 3, 'absmc_controller': 2, 'rmse_evaluator': 1}
        assert result['steps'] == 600 and result['missed_answers'] == 0
        assert result['exit_codes'] == dict.fromkeys(result['exit_codes'], 0)
        bag = open_bag(result['bag'])
        assert bag.closed and not bag.problems
        # One message per step and topic: the bag holds what was published, so a healthy run
        # may neither re-send a sample (missed_answers, checked above) nor latch a fault
        # (the controller's watchdog then publishes one more command, stamped as its last).
        faults = [m.msg.header.stamp for m in bag.messages(topics=['/valve_command'])
                  if m.msg.fault]
        assert not faults, (i, (run_dir / 'absmc_controller.log').read_text())
        counts = {topic: n for topic, (_, n) in bag.topics().items()}
        missing = {t: sorted(set(range(600)) - {m.log_time_ns // 10**7
                                                for m in bag.messages(topics=[t])})
                   for t in LOOP_TOPICS if counts.get(t) != 600}
        assert {t: counts.get(t) for t in LOOP_TOPICS} == dict.fromkeys(LOOP_TOPICS, 600), (
            i, {t: (m[:3], m[-3:]) for t, m in missing.items()})
        sequences = [m.msg.sequence for m in bag.messages(topics=['/measurement'])]
        assert sequences == list(range(600))
        assert bag.metadata['ros_distro'] == 'jazzy'


_COMPOSED_CHILD = '''
import sys, time
from pneumatic_servo_bringup.config import experiment_parameters
from pneumatic_servo_bringup.experiment import run_composed_recorded
params = experiment_parameters('sine', duration=3600.0)
def report(nodes):
    print(time.monotonic(), nodes['plant_simulator'].k, flush=True)
hooks = [(k, report) for k in range(0, 1_000_000, 50)]
run_composed_recorded(params, sys.argv[1], domain_id=int(sys.argv[2]), hooks=hooks)
'''


def test_sigkill_of_a_composed_tapped_run_keeps_data_up_to_the_last_flush(tmp_path):
    """The tap's buffer is written at each flush: a killed process loses at most ~0.5 s."""
    bag = tmp_path / 'composed_killed'
    proc = subprocess.Popen([sys.executable, '-c', _COMPOSED_CHILD, str(bag),
                             str(unique_domain_id())], stdout=subprocess.PIPE,
                            stderr=subprocess.DEVNULL, text=True)
    history = []  # (wall time, plant step) as the child reported them
    try:
        for line in proc.stdout:
            t, k = line.split()
            history.append((float(t), int(k)))
            if time.monotonic() - history[0][0] > 2.5:
                break
        proc.send_signal(signal.SIGKILL)
        killed = time.monotonic()
        proc.wait(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert history, 'the composed run did not start'
    assert proc.returncode == -signal.SIGKILL
    assert not (bag / 'metadata.yaml').exists()
    k_one_second_before = max(k for t, k in history if t <= killed - 1.0)
    reader = open_bag(bag)
    assert not reader.closed
    sequences = [m.msg.sequence for m in reader.messages(topics=['/measurement'])]
    assert sequences and max(sequences) >= k_one_second_before > 0
    assert sequences == list(range(len(sequences)))
    counts = reader.topics()
    assert {t for t in counts} >= set(LOOP_TOPICS)

"""The composed rig graph (``pneumatic_servo_bringup.rig``) on the HIL emulator, in real time.

``rig_driver``, reference generator, ABSMC controller and evaluator on one events executor in
one process, as ``run_rig`` runs them on the rig. Pass/fail is behaviour (tracking, no
faults, the valve centred at the end, after an exception and after SIGTERM) with generous
liveness bounds; the timing figures are measured by bench/bench_rt.py.
"""

import os
import signal
import subprocess
import sys
import time
import uuid

import pytest

pytest.importorskip('serial')

from pneumatic_servo_bringup.rig import rig_parameters, run_rig  # noqa: E402
from pneumatic_servo_control.ros.testing import unique_domain_id  # noqa: E402
from pneumatic_servo_sim.hil_emulator import HilEmulator, make_board, start_process  # noqa: E402

RUN_S = 4.0
CENTRE = 5.0


def _namespace():
    """A namespace of its own: another graph on this host may have drawn the same domain id."""
    return '/rig_' + uuid.uuid4().hex[:12]


def test_composed_rig_tracks_in_real_time_on_the_emulated_rig(tmp_path):
    link = tmp_path / 'rig_tty'
    emulator = start_process(link, '--seed', 5)  # the board: a process of its own
    nodes = {}
    try:
        # A generous I/O timeout: a loaded two-core machine.
        params = rig_parameters(signal_name='sine', duration=RUN_S, window_start=1.5,
                                driver={'serial.port': str(link), 'serial.timeout': 0.05})
        started = time.monotonic()
        result = run_rig(params, namespace=_namespace(), domain_id=unique_domain_id(),
                         timeout=RUN_S + 30.0, on_started=nodes.update)
        wall = time.monotonic() - started
    finally:
        emulator.terminate()
        emulator.wait(timeout=10.0)
    stats = result['stats']
    assert not stats['fault_reason'] and not result['controller_fault'], {
        key: value for key, value in stats.items() if 'refused' in key
        or key in ('samples', 'overruns', 'commands', 'command_timeouts', 'fault_reason')}
    assert not result['stopped_by_signal']
    assert stats['samples'] == round(RUN_S / 0.01)
    assert wall < 3 * RUN_S + 20.0  # liveness only
    assert stats['latency_samples'] > 0.9 * stats['samples']  # the controller answered them
    assert result['controller_steps'] > 0.9 * stats['samples']
    assert result['window_samples'] > 200
    # Liveness bound: it fails a loop that does not control (the sine's amplitude is 167 mm,
    # RMSE 118 mm). Not a performance figure (bench_rt measures that): a host stall in real
    # time costs a transient, up to 19.8 mm RMSE seen on an idle 2-core VM.
    assert result['rmse_mm'] < 50.0, result
    assert nodes['rig_driver'].valve_volts == pytest.approx(CENTRE)  # centred at the end


def _board():
    # The board's own watchdog (it cannot be off while the driver is active) set far longer
    # than these tests: only the driver can have centred the valve.
    return make_board(seed=3)


def _commanded(board):
    return any(abs(volts - CENTRE) > 1e-6 for _, volts in board.history)


def test_an_exception_in_the_composed_graph_centres_the_valve():
    board = _board()
    with HilEmulator(board) as emulator:
        params = rig_parameters(signal_name='sine', duration=0.0, driver={
            'serial.port': emulator.port, 'serial.timeout': 0.1,
            'serial.board_watchdog': 10.0})

        def fail(nodes):
            raise RuntimeError('injected failure in the graph')

        with pytest.raises(RuntimeError, match='injected failure'):
            run_rig(params, namespace=_namespace(), domain_id=unique_domain_id(),
                    hooks=[(150, fail)], timeout=60.0)
        assert _commanded(board)  # the loop was running: the valve had left its centre
        assert board.valve_volts == pytest.approx(CENTRE)
        assert board.history[-1][1] == pytest.approx(CENTRE)
        assert board.watchdog_trips == 0


def test_sigterm_stops_the_composed_rig_with_the_valve_centred(tmp_path):
    board = _board()
    output = tmp_path / 'run.json'
    with HilEmulator(board) as emulator:
        proc = subprocess.Popen(
            [sys.executable, '-m', 'pneumatic_servo_bringup.rig', '--port', emulator.port,
             '--duration', '0', '--namespace', _namespace(),
             '--driver-param', 'serial.timeout=0.1', '--driver-param',
             'serial.board_watchdog=10', '--output', str(output)],
            env=dict(os.environ, ROS_DOMAIN_ID=str(unique_domain_id())),
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        try:
            deadline = time.monotonic() + 60.0
            # Running closed loop: the valve has been commanded away from its centre, for a
            # while (well past the start-up).
            while time.monotonic() < deadline and proc.poll() is None:
                if _commanded(board) and board.frames > 200:
                    break
                time.sleep(0.05)
            assert proc.poll() is None, proc.communicate()
            assert _commanded(board)
            proc.send_signal(signal.SIGTERM)
            out, err = proc.communicate(timeout=30.0)
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
        assert proc.returncode == 0, (out, err)
        assert 'stopped by a signal' in out, out
        assert board.valve_volts == pytest.approx(CENTRE)
        assert board.history[-1][1] == pytest.approx(CENTRE)
        assert board.watchdog_trips == 0
    assert output.exists()


def test_run_rig_records_the_run_on_the_wall_clock(tmp_path):
    """``run_rig --record``: the bag is closed, holds every sample, on one wall-time line."""
    from pneumatic_servo_bringup import analyze
    from pneumatic_servo_bringup.bag_reader import open_bag
    board = _board()
    bag_dir = tmp_path / 'rig_bag'
    with HilEmulator(board) as emulator:
        params = rig_parameters(signal_name='sine', duration=2.0, window_start=0.5, driver={
            'serial.port': emulator.port, 'serial.timeout': 0.1,
            'serial.board_watchdog': 10.0})
        ns = _namespace()
        changed = {}

        def change_gain(nodes):  # a live gain change at sample 100, as a user's
            from rclpy.parameter import Parameter
            nodes['absmc_controller'].set_parameters([Parameter('gains.c1', value=50.0)])
            changed['k'] = nodes['rig_driver'].k

        result = run_rig(params, namespace=ns, domain_id=unique_domain_id(),
                         timeout=60.0, bag_dir=bag_dir, hooks=[(100, change_gain)])
    samples = result['stats']['samples']
    bag = open_bag(bag_dir)
    assert bag.closed and not bag.problems, bag.problems
    counts = {topic: n for topic, (_, n) in bag.topics().items()}
    assert counts.get(f'{ns}/measurement') == samples, counts
    measured = sorted(m.log_time_ns for m in bag.messages(topics=[f'{ns}/measurement'],
                                                         decode=False))
    events = [m.log_time_ns for m in bag.messages(topics=['/parameter_events'],
                                                  decode=False)]
    # One timeline: the gain change (stamped by the recorder's wall clock) sits among the
    # samples (stamped by the driver) at about sample 100, not at t = 0 (57 years before
    # them, as sim time without a /clock would put it).
    assert len(events) == 1 and measured[0] < events[0] < measured[-1]
    assert (events[0] - measured[0]) / 1e9 == pytest.approx(changed['k'] * 0.01, abs=0.5)
    assert (measured[-1] - measured[0]) / 1e9 == pytest.approx((samples - 1) * 0.01, abs=0.5)
    summary = analyze.summarize(analyze.RunData(bag_dir), window=(0.5, 2.0))
    assert summary['duration_s'] < 60.0

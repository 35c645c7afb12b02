"""Cost of serving the loop to the Foxglove app (``--foxglove``), lockstep and real time.

One JSON line per figure:
- foxglove_overhead_pct: slow-down of the composed lockstep real-time factor (sine, 20 s)
  with the Foxglove server and one connected client subscribed to every channel and reading
  all it is sent (``foxglove_probe``, its own process, as the app is): the median over the
  iterations of 100 * (1 - RTF watched / RTF without server), both runs of the same
  iteration; every iteration runs each variant once, in an order rotated from one
  iteration to the next, in this process (``runs``: each iteration's figure). Target 10;
  The server runs as ``--foxglove`` does: in lockstep each channel thinned to 30 messages
  per second of wall time (``foxglove_live``);
- foxglove_overhead_pct_every_message: the same with every message sent (no thinning);
- foxglove_overhead_pct_no_client: the server up but no client (the taps' and the SDK's
  cost when nobody watches);
- foxglove_overhead_pct_cpu: the first figure from the CPU time of the loop's thread per
  step instead of the wall time (median of 100 * (CPU watched / CPU without - 1) per
  iteration): the loop's own extra work (taps, the messages built for the app, handing them
  to the SDK), which the other load on a shared machine disturbs less; the SDK's threads
  and the client are not in it;
- foxglove_client_msgs_per_s: message frames the client received per second of wall time
  in the watched runs (median);
- lockstep_rtf_foxglove_watched / lockstep_rtf_no_foxglove: the real-time factors behind the
  first line (medians);
- rt_latency_p50_ms / rt_latency_p99_ms _foxglove / _no_foxglove: the real-time loop on the
  HIL emulator (``run_rig``, composed, normal scheduling, sine, ``RT_SECONDS`` per run):
  sample requested to command written, the driver's own figures (``bench_rt`` says how),
  with the server and a subscribed client vs without, runs interleaved; medians.

The watched run waits at step 1 until the client has subscribed; that wait is taken off
the run's wall time (the plant's watchdog forgives a stall, so no step is lost to it).
"""

import json
import os
import statistics
import subprocess
import sys
import tempfile
import threading
import time
import uuid

from pneumatic_servo_bringup.config import experiment_parameters
from pneumatic_servo_bringup.experiment import run_composed
from pneumatic_servo_control.ros.testing import unique_domain_id

RT_SECONDS = 20.0
_DRIVER_SETTINGS = {'serial.timeout': 0.02, 'io.max_consecutive_errors': 10}


def emit(name, value, unit, target=None, runs=None):
    line = {'name': name, 'value': round(value, 2), 'unit': unit, 'target': target}
    if runs is not None:
        line['runs'] = [round(v, 2) for v in runs]
    print(json.dumps(line), flush=True)


def _free_port():
    import socket
    with socket.socket() as probe:
        probe.bind(('127.0.0.1', 0))
        return probe.getsockname()[1]


class Watcher:
    """A hook that starts the client process and waits until it has subscribed."""

    def __init__(self, port):
        self.port = port
        self.proc = None
        self.waited = 0.0
        self.messages = 0

    def __call__(self, nodes):
        start = time.perf_counter()
        self.proc = subprocess.Popen(
            [sys.executable, '-m', 'pneumatic_servo_bringup.foxglove_probe', str(self.port)],
            stdout=subprocess.PIPE, text=True)
        line = self.proc.stdout.readline()
        if not line.startswith('subscribed'):
            raise RuntimeError(f'the client did not subscribe: {line!r}')
        self.waited = time.perf_counter() - start

    def start_in_thread(self, nodes):
        self.thread = threading.Thread(target=self, args=(nodes,), daemon=True)
        self.thread.start()

    def finish(self):
        if getattr(self, 'thread', None) is not None:
            self.thread.join(30)
        out, _ = self.proc.communicate(timeout=30)
        self.messages = int(out.split()[-1])


def lockstep(variant, cpu):
    """Return (RTF, client messages per wall second or None) of one 20 s sine run."""
    params = experiment_parameters('sine')
    watcher = None
    kwargs = {}
    if variant != 'off':
        port = _free_port()
        kwargs['foxglove'] = {'port': port}
        if variant == 'every':
            kwargs['foxglove']['lockstep_rate_hz'] = 0
        if variant in ('watched', 'every'):
            watcher = Watcher(port)
            kwargs['hooks'] = [(1, watcher)]
    result = run_composed(params, domain_id=unique_domain_id(), **kwargs)
    cpu.append(result['thread_cpu_s'] / result['steps'])
    wall = result['wall_s']
    if watcher is None:
        return result['sim_time_s'] / wall, None
    watcher.finish()
    wall -= watcher.waited
    return result['sim_time_s'] / wall, watcher.messages / wall


def realtime(watched):
    """Return the driver's stats of one composed rig run on the HIL emulator."""
    from pneumatic_servo_bringup.rig import rig_parameters, run_rig
    from pneumatic_servo_sim.hil_emulator import start_process
    with tempfile.TemporaryDirectory() as tmp:
        link = os.path.join(tmp, 'rig_tty')
        emulator = start_process(link, '--seed', 0)
        try:
            params = rig_parameters(signal_name='sine', duration=RT_SECONDS, driver=dict(
                _DRIVER_SETTINGS, **{'serial.port': link}))
            kwargs = {}
            watcher = None
            if watched:
                port = _free_port()
                kwargs['foxglove'] = {'port': port}
                watcher = Watcher(port)
                # Not waited for: the driver samples on its own thread from the start.
                kwargs['on_started'] = watcher.start_in_thread
            result = run_rig(params, namespace='/hw_' + uuid.uuid4().hex[:12],
                             domain_id=unique_domain_id(), timeout=RT_SECONDS + 60.0,
                             **kwargs)
            if watcher is not None:
                watcher.finish()
        finally:
            emulator.terminate()
            emulator.wait(timeout=10.0)
    return result['stats']


def _median(values):
    return statistics.median(values) if values else float('nan')


def main():
    runs = int(sys.argv[1]) if len(sys.argv) > 1 else 5
    rt_runs = int(sys.argv[2]) if len(sys.argv) > 2 else 2
    lockstep('watched', [])  # warm-up: imports, compiled kernels, DDS start-up
    names = ['off', 'served', 'watched', 'every']
    rtf = {name: [] for name in names}
    rates = {name: [] for name in names}
    cpu = {name: [] for name in names}
    for i in range(runs):
        for name in names[i % len(names):] + names[:i % len(names)]:
            value, rate = lockstep(name, cpu[name])
            rtf[name].append(value)
            if rate is not None:
                rates[name].append(rate)
    off = rtf['off']

    def overhead(name):
        return [100 * (1 - v / o) for v, o in zip(rtf[name], off)]
    for name, key, target in (('foxglove_overhead_pct', 'watched', 10),
                              ('foxglove_overhead_pct_every_message', 'every', None),
                              ('foxglove_overhead_pct_no_client', 'served', None)):
        emit(name, _median(overhead(key)), '%', target, overhead(key))
    cpu_overhead = [100 * (w / o - 1) for w, o in zip(cpu['watched'], cpu['off'])]
    emit('foxglove_overhead_pct_cpu', _median(cpu_overhead), '%', None, cpu_overhead)
    emit('foxglove_client_msgs_per_s', _median(rates['watched']), 'msg/s', None,
         rates['watched'])
    emit('foxglove_client_msgs_per_s_every_message', _median(rates['every']), 'msg/s', None,
         rates['every'])
    emit('lockstep_rtf_foxglove_watched', _median(rtf['watched']), 'x', None, rtf['watched'])
    emit('lockstep_rtf_no_foxglove', _median(off), 'x', None, off)
    stats = {True: [], False: []}
    for i in range(rt_runs):
        for watched_run in ((True, False) if i % 2 == 0 else (False, True)):
            stats[watched_run].append(realtime(watched_run))
    for watched_run, suffix in ((True, 'foxglove'), (False, 'no_foxglove')):
        for key, target in (('latency_p50_ms', None), ('latency_p99_ms', '<= 2')):
            values = [s[key] for s in stats[watched_run]]
            emit(f'rt_{key}_{suffix}', _median(values), 'ms', target, values)


if __name__ == '__main__':
    main()

"""
Analyse recorded runs: summary, RMSE recomputed from the bag, plots, comparison table.

    analyze BAG [BAG ...] [--window 5 20] [--plots DIR] [--json FILE]

For each bag: duration, topics and message counts, how the bag was closed, the gains in
force and when they changed (``controller_state.gains_hash``/``gains_revision`` and the
controller's ``/parameter_events``), and the RMSE over the window recomputed from the
recorded reference and measurement with ``pneumatic_servo_control.core.metrics.rmse``, next
to the evaluator's online figure (the last ``tracking_error.rmse``). With several bags a
comparison table follows. A bag that is damaged is read as far as it goes; every problem is
printed with the file it is in, and the exit status is 1 when there was any.
"""

import argparse
import json
import math
import pathlib
import sys

import numpy as np

from pneumatic_servo_bringup.bag_reader import BagError, open_bag

DEFAULT_WINDOW = (5.0, 20.0)
_NS = 1e9
CONTROLLER_NODE = 'absmc_controller'


def bag_label(path):
    """
    Short name of a bag for tables and plot files: its folder, or the run folder holding it.

    The runner records each signal to ``runs/<run-id>/<signal>/bag``, so 'bag' alone would
    name every bag the same.
    """
    path = pathlib.Path(path)
    name = path.name.replace('.mcap', '')
    if name == 'bag' and path.parent.name:
        name = path.parent.name
    return name


def _base(topic):
    return topic.rsplit('/', 1)[-1]


def _stamp_ns(msg):
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


def _param_value(value):
    """rcl_interfaces/ParameterValue -> Python value (by its type tag)."""
    return {1: value.bool_value, 2: value.integer_value, 3: value.double_value,
            4: value.string_value}.get(value.type, None)


class RunData:
    """Everything the analysis uses from one bag, as numpy arrays and lists."""

    def __init__(self, path):
        self.path = str(path)
        self.bag = open_bag(path)
        self.counts = {}
        self.types = {}
        self.first_ns = None
        self.last_ns = None
        meas, ref, valve, state, truth = {}, {}, [], [], []
        self.tracking_last = None
        self.param_changes = []
        for m in self.bag.messages():
            self.counts[m.topic] = self.counts.get(m.topic, 0) + 1
            self.types[m.topic] = m.type
            t = m.log_time_ns
            self.first_ns = t if self.first_ns is None else min(self.first_ns, t)
            self.last_ns = t if self.last_ns is None else max(self.last_ns, t)
            msg = m.msg
            if msg is None:
                continue
            base = _base(m.topic)
            if base == 'measurement':
                meas.setdefault(_stamp_ns(msg), msg.position)  # a re-sent sample: the first
            elif base == 'reference':
                ref.setdefault(_stamp_ns(msg), (msg.time, msg.position))
            elif base == 'valve_command':
                valve.append((_stamp_ns(msg), msg.voltage, msg.saturated))
            elif base == 'controller_state':
                state.append((_stamp_ns(msg), msg))
            elif base == 'tracking_error':
                self.tracking_last = msg
            elif base == 'plant_state':
                truth.append((_stamp_ns(msg), msg.position, msg.velocity, msg.acceleration))
            elif base == 'parameter_events':
                self._parameter_event(t, msg)
        stamps = sorted(set(meas) & set(ref))
        self.stamps_ns = np.array(stamps, dtype=np.int64)
        self.t = np.array([ref[s][0] for s in stamps], dtype=np.float64)
        self.y_m = np.array([ref[s][1] for s in stamps], dtype=np.float64)
        self.y = np.array([meas[s] for s in stamps], dtype=np.float64)
        self.has_measurement = bool(meas)
        self.has_reference = bool(ref)
        t0 = min(ref) if ref else (stamps[0] if stamps else 0)
        self.t0_ns = t0
        valve.sort(key=lambda r: r[0])
        self.valve_t = np.array([(r[0] - t0) / _NS for r in valve])
        self.valve_v = np.array([r[1] for r in valve])
        self.valve_saturated = int(sum(r[2] for r in valve))
        truth.sort(key=lambda r: r[0])
        self.truth_t = np.array([(r[0] - t0) / _NS for r in truth])
        self.truth = np.array([r[1:] for r in truth]).reshape(-1, 3)
        state.sort(key=lambda r: r[0])
        self.state = state
        self.state_t = np.array([(s - t0) / _NS for s, _ in state])
        self.gains = self._gains_history(state, t0)

    def _parameter_event(self, t_ns, msg):
        if _base(msg.node) != CONTROLLER_NODE:
            return
        changed = {p.name: _param_value(p.value)
                   for p in list(msg.new_parameters) + list(msg.changed_parameters)
                   if p.name.startswith('gains.')}
        if changed:
            self.param_changes.append({'log_time_s': t_ns / _NS, 'node': msg.node,
                                       'parameters': changed})

    @staticmethod
    def _gains_history(state, t0):
        """[(t s, gains_hash, revision)] at the first step and at each change of the hash."""
        out = []
        for stamp, msg in state:
            if not out or msg.gains_hash != out[-1]['gains_hash']:
                out.append({'t_s': (stamp - t0) / _NS, 'gains_hash': msg.gains_hash,
                            'revision': int(msg.gains_revision)})
        return out

    @property
    def problems(self):
        """Return what could not be read or computed (each names the file)."""
        return self.bag.problems


def recompute_rmse(run, window=DEFAULT_WINDOW):
    """RMSE (m) of y - y_m over [window) recomputed from the bag (eq. 31, metrics.rmse)."""
    from pneumatic_servo_control.core.metrics import rmse
    return rmse(run.y - run.y_m, run.t, window[0], window[1])


def summarize(run, window=DEFAULT_WINDOW):
    """Summary dict of one run; a figure that cannot be computed is None with a problem."""
    duration = None
    if run.first_ns is not None:
        duration = (run.last_ns - run.first_ns) / _NS
    out = {'bag': run.path, 'status': run.bag.status(), 'closed': run.bag.closed,
           'duration_s': duration, 'messages': sum(run.counts.values()),
           'topics': {t: {'type': run.types[t], 'count': n}
                      for t, n in sorted(run.counts.items())},
           'window_s': list(window), 'rmse_mm': None, 'online_rmse_mm': None,
           'rmse_difference_m': None, 'max_abs_error_mm': None,
           'gains': run.gains, 'parameter_changes': run.param_changes,
           'valve_saturated_steps': run.valve_saturated}
    problems = []
    for needed in ('measurement', 'reference'):
        if not any(_base(t) == needed for t in run.counts):
            problems.append(f'{run.path}: missing topic /{needed}: the RMSE cannot be '
                            'recomputed')
    if run.stamps_ns.size:
        try:
            value = recompute_rmse(run, window)
            out['rmse_mm'] = 1e3 * value
            e = run.y - run.y_m
            from pneumatic_servo_control.core.metrics import window_mask
            inside = window_mask(run.t, window[0], window[1])
            out['max_abs_error_mm'] = 1e3 * float(np.max(np.abs(e[inside])))
        except ValueError as exc:
            problems.append(f'{run.path}: {exc}')
    if run.tracking_last is not None:
        online = float(run.tracking_last.rmse)
        out['online_rmse_mm'] = 1e3 * online
        out['online_window_s'] = [run.tracking_last.window_start, run.tracking_last.window_end]
        if out['rmse_mm'] is not None and not math.isnan(online):
            out['rmse_difference_m'] = abs(out['rmse_mm'] / 1e3 - online)
    elif not any(_base(t) == 'tracking_error' for t in run.counts):
        problems.append(f'{run.path}: missing topic /tracking_error: no online RMSE to '
                        'compare with')
    out['problems'] = list(run.problems) + problems
    return out


def plot(run, out_dir):
    """Write <name>_tracking.png and <name>_controller.png into out_dir; return their paths."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    out_dir = pathlib.Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    name = bag_label(run.path)
    paths = []

    fig, axes = plt.subplots(3, 1, figsize=(10, 9), sharex=True)
    axes[0].plot(run.t, 1e3 * run.y_m, label='reference y_m')
    axes[0].plot(run.t, 1e3 * run.y, '--', label='measured y')
    if run.truth.size:
        axes[0].plot(run.truth_t, 1e3 * run.truth[:, 0], ':', label='true x1')
    axes[0].set_ylabel('position, mm')
    axes[0].legend(loc='upper right')
    axes[1].plot(run.t, 1e3 * (run.y - run.y_m))
    axes[1].set_ylabel('error y - y_m, mm')
    axes[2].plot(run.valve_t, run.valve_v)
    axes[2].set_ylabel('valve voltage, V')
    axes[2].set_xlabel('time, s')
    fig.suptitle(name)
    fig.tight_layout()
    paths.append(out_dir / f'{name}_tracking.png')
    fig.savefig(paths[-1], dpi=80)
    plt.close(fig)

    if run.state:
        msgs = [m for _, m in run.state]
        t = run.state_t

        def series(field):
            return np.array([getattr(m, field) for m in msgs], dtype=float)

        fig, axes = plt.subplots(6, 1, figsize=(10, 16), sharex=True)
        # Each backstepping error on its own axis: their scales differ by orders of magnitude.
        axes[0].plot(t, series('z1'))
        axes[0].set_ylabel('z1, m')
        axes[1].plot(t, series('z2'))
        axes[1].set_ylabel('z2, m/s')
        axes[2].plot(t, series('z3'), label='z3')
        axes[2].plot(t, series('s'), label='s', alpha=0.6)
        axes[2].set_ylabel('m/s^2')
        axes[2].legend(loc='upper right')
        axes[3].plot(t, series('velocity_estimate'), label='velocity estimate')
        if run.truth.size:
            axes[3].plot(run.truth_t, run.truth[:, 1], ':', label='true velocity')
        axes[3].set_ylabel('m/s')
        axes[3].legend(loc='upper right')
        tau = np.array([list(m.tau_hat) for m in msgs], dtype=float)
        for i in range(tau.shape[1]):
            axes[4].plot(t, tau[:, i], label=f'tau{i + 1} estimate')
        axes[4].plot(t, series('b_hat'), label='b estimate')
        axes[4].set_yscale('symlog', linthresh=1e-3)
        axes[4].legend(loc='upper right')
        axes[5].plot(t, series('u_unsaturated'), label='u unsaturated')
        axes[5].plot(t, series('u_applied'), '--', label='u applied')
        axes[5].set_ylabel('V (relative to 5 V)')
        axes[5].set_xlabel('time, s')
        axes[5].legend(loc='upper right')
        fig.suptitle(f'{name}: controller internal signals and estimates')
        fig.tight_layout()
        paths.append(out_dir / f'{name}_controller.png')
        fig.savefig(paths[-1], dpi=80)
        plt.close(fig)
    return [str(p) for p in paths]


def _fmt(value, spec='.4f'):
    return '-' if value is None else format(value, spec)


def format_summary(summary):
    """Human-readable text of one summary."""
    lines = [f"bag {summary['bag']}: {summary['status']}",
             f"  duration {_fmt(summary['duration_s'], '.2f')} s, "
             f"{summary['messages']} messages"]
    for topic, info in summary['topics'].items():
        lines.append(f"    {topic:<22} {info['count']:>7}  {info['type']}")
    w = summary['window_s']
    lines.append(f"  RMSE over [{w[0]:g}, {w[1]:g}) s: {_fmt(summary['rmse_mm'])} mm recomputed, "
                 f"{_fmt(summary['online_rmse_mm'])} mm online (evaluator); difference "
                 f"{_fmt(summary['rmse_difference_m'], '.3g')} m; max |e| "
                 f"{_fmt(summary['max_abs_error_mm'], '.3f')} mm")
    for g in summary['gains']:
        lines.append(f"  gains {g['gains_hash']} (revision {g['revision']}) from "
                     f"t = {g['t_s']:.2f} s")
    for change in summary['parameter_changes']:
        values = ', '.join(f'{k}={v:g}' if isinstance(v, float) else f'{k}={v}'
                           for k, v in sorted(change['parameters'].items()))
        lines.append(f"  parameter event at {change['log_time_s']:.2f} s: {values}")
    for problem in summary['problems']:
        lines.append(f'  PROBLEM: {problem}')
    return '\n'.join(lines)


def comparison_table(summaries):
    """Text table: one row per bag."""
    head = (f"{'bag':<28} {'status':<10} {'dur s':>7} {'msgs':>7} {'RMSE mm':>9} "
            f"{'online mm':>9} {'max|e| mm':>9} {'gain sets':>9}")
    rows = [head, '-' * len(head)]
    for s in summaries:
        name = bag_label(s['bag'])[-28:]
        status = 'closed' if s.get('closed') else ('ERROR' if 'error' in s else 'NOT CLOSED')
        rows.append(f"{name:<28} {status:<10} {_fmt(s.get('duration_s'), '.2f'):>7} "
                    f"{s.get('messages', 0):>7} {_fmt(s.get('rmse_mm')):>9} "
                    f"{_fmt(s.get('online_rmse_mm')):>9} "
                    f"{_fmt(s.get('max_abs_error_mm'), '.3f'):>9} "
                    f"{len(s.get('gains', [])):>9}")
    return '\n'.join(rows)


def analyze(paths, window=DEFAULT_WINDOW, plot_dir=None):
    """Summaries of the bags (an unreadable one gives {'bag', 'error', 'problems'})."""
    summaries = []
    for path in paths:
        try:
            run = RunData(path)
        except BagError as exc:
            summaries.append({'bag': str(path), 'error': str(exc), 'problems': [str(exc)]})
            continue
        summary = summarize(run, window)
        if plot_dir is not None and run.stamps_ns.size:
            summary['plots'] = plot(run, plot_dir)
        summaries.append(summary)
    return summaries


def main(argv=None):
    """Command line entry point (installed as `analyze`)."""
    parser = argparse.ArgumentParser(description=__doc__.strip().split('\n\n')[0])
    parser.add_argument('bags', nargs='+', metavar='BAG', help='bag directory or .mcap file')
    parser.add_argument('--window', nargs=2, type=float, default=DEFAULT_WINDOW,
                        metavar=('START', 'END'), help='RMSE window [START, END) s')
    parser.add_argument('--plots', metavar='DIR', default=None, help='write PNG plots here')
    parser.add_argument('--json', metavar='FILE', default=None, help='write summaries here')
    args = parser.parse_args(argv)
    summaries = analyze(args.bags, tuple(args.window), args.plots)
    failed = False
    for s in summaries:
        if 'error' in s:
            print(f"bag {s['bag']}: ERROR {s['error']}", file=sys.stderr)
        else:
            print(format_summary(s))
            for p in s.get('plots', []):
                print(f'  plot {p}')
        failed = failed or bool(s['problems'])
    if len(summaries) > 1:
        print()
        print(comparison_table(summaries))
    if args.json:
        with open(args.json, 'w') as f:
            json.dump(summaries, f, indent=2, default=float)
    return 1 if failed else 0


if __name__ == '__main__':
    sys.exit(main())

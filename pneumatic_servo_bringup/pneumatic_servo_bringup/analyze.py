"""
Analyse recorded runs: summary, RMSE recomputed from the bag, plots, comparison table.

    analyze BAG [BAG ...] [--window 5 20] [--plots DIR] [--json FILE] [--csv DIR]

For each bag (named ``<run-id>/<signal>`` for the runner's bags): duration, topics and
message counts, how the bag was closed, the gains in force and when they changed
(``controller_state.gains_hash``/``gains_revision`` and the controller's
``/parameter_events``), and the RMSE over the window recomputed from the
recorded reference and measurement with ``pneumatic_servo_control.core.metrics.rmse`` (the
header gives the samples the window actually held), next to the evaluator's online figure
(the last ``tracking_error.rmse``). With several bags a comparison table follows, and with
``--plots`` an overlay of the runs. ``--csv``/``--parquet`` export the loop topics
(``bag_export``). A bag that is damaged is read as far as it goes; a loop topic of another
type than the project's is named and left out; every problem is printed with the file it
is in (names from a bag escaped), and the exit status is 1 when there was any, an unclosed
bag included.
"""

import argparse
import json
import math
import pathlib
import re
import sys

import numpy as np

from pneumatic_servo_bringup.bag_export import LOOP_TYPES
from pneumatic_servo_bringup.bag_reader import BagError, open_bag, printable

DEFAULT_WINDOW = (5.0, 20.0)
_NS = 1e9
CONTROLLER_NODE = 'absmc_controller'


def bag_label(path):
    """
    Short name of a bag for tables and plots: ``<run-id>/<signal>`` for a runner's bag.

    The runner records each signal to ``runs/<run-id>/<signal>/bag``, so neither 'bag' nor
    the signal alone tells runs apart; any other bag is named by its folder (or file).
    """
    path = pathlib.Path(path)
    name = path.name.replace('.mcap', '')
    if name == 'bag' and path.parent.name:
        name = path.parent.name
        if path.parent.parent.name:
            name = f'{path.parent.parent.name}/{name}'
    return printable(name)


def file_label(path):
    """Return ``bag_label`` as a file name (``/`` and anything unusual as ``_``)."""
    return re.sub(r'[^A-Za-z0-9._-]', '_', bag_label(path))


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
        self._problems = []
        rejected = set()
        for m in self.bag.messages():
            self.counts[m.topic] = self.counts.get(m.topic, 0) + 1
            self.types[m.topic] = m.type
            t = m.log_time_ns
            self.first_ns = t if self.first_ns is None else min(self.first_ns, t)
            self.last_ns = t if self.last_ns is None else max(self.last_ns, t)
            msg = m.msg
            base = _base(m.topic)
            if msg is None or base not in LOOP_TYPES or m.topic in rejected:
                continue
            if m.type != LOOP_TYPES[base]:
                rejected.add(m.topic)
                self._problems.append(
                    f'{printable(self.path)}: topic {printable(m.topic)} has type '
                    f'{printable(m.type)}, not {LOOP_TYPES[base]}: not analysed')
                continue
            try:
                if base == 'measurement':
                    meas.setdefault(_stamp_ns(msg), float(msg.position))  # a re-sent: first
                elif base == 'reference':
                    ref.setdefault(_stamp_ns(msg), (float(msg.time), float(msg.position)))
                elif base == 'valve_command':
                    valve.append((_stamp_ns(msg), float(msg.voltage), bool(msg.saturated)))
                elif base == 'controller_state':
                    str(msg.gains_hash), int(msg.gains_revision), float(msg.z1)
                    state.append((_stamp_ns(msg), msg))
                elif base == 'tracking_error':
                    self.tracking_last = msg
                    float(msg.rmse)
                elif base == 'plant_state':
                    truth.append((_stamp_ns(msg), float(msg.position), float(msg.velocity),
                                  float(msg.acceleration)))
                else:
                    self._parameter_event(t, msg)
            except (AttributeError, TypeError, ValueError, OverflowError) as exc:
                rejected.add(m.topic)
                self._problems.append(
                    f'{printable(self.path)}: topic {printable(m.topic)}: its messages do not '
                    f'have the fields of {LOOP_TYPES[base]} ({printable(exc)}): not analysed')
                if base == 'tracking_error':
                    self.tracking_last = None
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
        for change in self.param_changes:  # on the run's time axis, as the gains are
            change['t_s'] = (change.pop('log_time_ns') - t0) / _NS

    def _parameter_event(self, t_ns, msg):
        if _base(msg.node) != CONTROLLER_NODE:
            return
        changed = {p.name: _param_value(p.value)
                   for p in list(msg.new_parameters) + list(msg.changed_parameters)
                   if p.name.startswith('gains.')}
        if changed:
            self.param_changes.append({'log_time_s': t_ns / _NS, 'log_time_ns': t_ns,
                                       'node': msg.node,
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
        problems = list(self.bag.problems) + self._problems
        if not self.bag.closed:
            problems.append(f'{printable(self.path)}: {self.bag.status()}')
        return problems


def recompute_rmse(run, window=DEFAULT_WINDOW):
    """RMSE (m) of y - y_m over [window) recomputed from the bag (eq. 31, metrics.rmse)."""
    from pneumatic_servo_control.core.metrics import rmse
    return rmse(run.y - run.y_m, run.t, window[0], window[1])


def summarize(run, window=DEFAULT_WINDOW):
    """Summary dict of one run; a figure that cannot be computed is None with a problem."""
    duration = None
    if run.first_ns is not None:
        duration = (run.last_ns - run.first_ns) / _NS
    out = {'bag': run.path, 'label': bag_label(run.path), 'status': run.bag.status(),
           'closed': run.bag.closed,
           'duration_s': duration, 'messages': sum(run.counts.values()),
           'topics': {t: {'type': run.types[t], 'count': n}
                      for t, n in sorted(run.counts.items())},
           'window_s': list(window), 'window_used_s': None, 'window_samples': 0,
           'rmse_mm': None, 'online_rmse_mm': None,
           'rmse_difference_m': None, 'max_abs_error_mm': None,
           'gains': run.gains, 'parameter_changes': run.param_changes,
           'valve_saturated_steps': run.valve_saturated}
    problems = []
    for needed in ('measurement', 'reference'):
        if not any(_base(t) == needed for t in run.counts):
            problems.append(f'{printable(run.path)}: missing topic /{needed}: the RMSE cannot '
                            'be recomputed')
    if run.stamps_ns.size:
        from pneumatic_servo_control.core.metrics import window_mask
        inside = window_mask(run.t, window[0], window[1])
        if inside.any():
            used = run.t[inside]
            out['window_used_s'] = [float(used[0]), float(used[-1])]
            out['window_samples'] = int(inside.sum())
        try:
            value = recompute_rmse(run, window)
            out['rmse_mm'] = 1e3 * value
            e = run.y - run.y_m
            out['max_abs_error_mm'] = 1e3 * float(np.max(np.abs(e[inside])))
            if not math.isfinite(value):
                problems.append(f'{printable(run.path)}: the recomputed RMSE is {value} (the '
                                'bag holds non-finite positions)')
        except ValueError as exc:
            problems.append(f'{printable(run.path)}: {exc}')
    if run.tracking_last is not None:
        online = float(run.tracking_last.rmse)
        out['online_rmse_mm'] = 1e3 * online
        out['online_window_s'] = [run.tracking_last.window_start, run.tracking_last.window_end]
        if out['rmse_mm'] is not None and not math.isnan(online):
            out['rmse_difference_m'] = abs(out['rmse_mm'] / 1e3 - online)
    elif not any(_base(t) == 'tracking_error' for t in run.counts):
        problems.append(f'{printable(run.path)}: missing topic /tracking_error: no online '
                        'RMSE to compare with')
    out['problems'] = list(run.problems) + problems
    return out


def plot(run, out_dir):
    """Write <name>_tracking.png and <name>_controller.png into out_dir (``analyze_plots``)."""
    from pneumatic_servo_bringup.analyze_plots import plot_run
    return plot_run(run, out_dir, file_label(run.path))


def _fmt(value, spec='.4f'):
    return '-' if value is None else format(value, spec)


def format_summary(summary):
    """Human-readable text of one summary."""
    lines = [f"bag {printable(summary['bag'])} ({summary['label']}): {summary['status']}",
             f"  duration {_fmt(summary['duration_s'], '.2f')} s, "
             f"{summary['messages']} messages"]
    for topic, info in summary['topics'].items():
        lines.append(f"    {printable(topic):<22} {info['count']:>7}  "
                     f"{printable(info['type'])}")
    w, used = summary['window_s'], summary.get('window_used_s')
    if used is None:
        span = f'[{w[0]:g}, {w[1]:g}) s (no samples in it)'
    elif used[0] - w[0] > 0.02 or w[1] - used[1] > 0.02:
        span = (f'samples {used[0]:.2f}..{used[1]:.2f} s ({summary["window_samples"]}, of the '
                f'window [{w[0]:g}, {w[1]:g}) s asked for)')
    else:
        span = f'[{w[0]:g}, {w[1]:g}) s ({summary["window_samples"]} samples)'
    lines.append(f"  RMSE over {span}: {_fmt(summary['rmse_mm'])} mm recomputed, "
                 f"{_fmt(summary['online_rmse_mm'])} mm online (evaluator); difference "
                 f"{_fmt(summary['rmse_difference_m'], '.3g')} m; max |e| "
                 f"{_fmt(summary['max_abs_error_mm'], '.3f')} mm")
    for g in summary['gains']:
        lines.append(f"  gains {printable(g['gains_hash'])} (revision {g['revision']}) from "
                     f"t = {g['t_s']:.2f} s")
    for change in summary['parameter_changes']:
        values = ', '.join(f'{printable(k)}={v:g}' if isinstance(v, float)
                           else f'{printable(k)}={printable(v)}'
                           for k, v in sorted(change['parameters'].items()))
        lines.append(f"  parameter event at t = {change['t_s']:.2f} s: {values}")
    for problem in summary['problems']:
        lines.append(f'  PROBLEM: {printable(problem)}')
    return '\n'.join(lines)


def comparison_table(summaries):
    """Text table: one row per bag."""
    head = (f"{'run':<28} {'status':<10} {'dur s':>7} {'msgs':>7} {'RMSE mm':>9} "
            f"{'online mm':>9} {'max|e| mm':>9} {'gain sets':>9}")
    rows = [head, '-' * len(head)]
    for s in summaries:
        name = s.get('label', bag_label(s['bag']))[-28:]
        status = 'closed' if s.get('closed') else ('ERROR' if 'error' in s else 'NOT CLOSED')
        if status == 'closed' and s.get('problems'):
            status = 'PROBLEMS'
        rows.append(f"{name:<28} {status:<10} {_fmt(s.get('duration_s'), '.2f'):>7} "
                    f"{s.get('messages', 0):>7} {_fmt(s.get('rmse_mm')):>9} "
                    f"{_fmt(s.get('online_rmse_mm')):>9} "
                    f"{_fmt(s.get('max_abs_error_mm'), '.3f'):>9} "
                    f"{len(s.get('gains', [])):>9}")
    return '\n'.join(rows)


def analyze(paths, window=DEFAULT_WINDOW, plot_dir=None):
    """Summaries of the bags (an unreadable one gives {'bag', 'error', 'problems'})."""
    summaries, runs = [], []
    for path in paths:
        try:
            run = RunData(path)
        except BagError as exc:
            summaries.append({'bag': str(path), 'label': bag_label(path), 'error': str(exc),
                              'problems': [str(exc)]})
            continue
        summary = summarize(run, window)
        if plot_dir is not None and run.stamps_ns.size:
            summary['plots'] = plot(run, plot_dir)
            runs.append((run, summary))
        summaries.append(summary)
    if plot_dir is not None and len(runs) > 1:
        from pneumatic_servo_bringup.analyze_plots import plot_overlay
        overlay = plot_overlay([r for r, _ in runs], [s['label'] for _, s in runs], plot_dir)
        for _, summary in runs:
            summary['plots'].append(overlay)
    return summaries


def main(argv=None):
    """
    Command line entry point (installed as `analyze`).

    Exit status: 0 when every bag was read whole and analysed, 1 when any problem was
    reported (damaged or unclosed bag, missing topic, ...), 2 for a bad command line.
    """
    parser = argparse.ArgumentParser(description=__doc__.strip().split('\n\n')[0])
    parser.add_argument('bags', nargs='+', metavar='BAG', help='bag directory or .mcap file')
    parser.add_argument('--window', nargs=2, type=float, default=DEFAULT_WINDOW,
                        metavar=('START', 'END'), help='RMSE window [START, END) s')
    parser.add_argument('--plots', metavar='DIR', default=None,
                        help='write PNG plots here (several bags: also one overlay)')
    parser.add_argument('--json', metavar='FILE', default=None, help='write summaries here')
    parser.add_argument('--csv', metavar='DIR', default=None,
                        help='export the loop topics, one CSV file per bag and topic')
    parser.add_argument('--parquet', metavar='DIR', default=None,
                        help='export the loop topics as Parquet (needs pyarrow)')
    args = parser.parse_args(argv)
    from pneumatic_servo_bringup.typestore import MissingDependency, require_rosbags
    try:
        require_rosbags()
    except MissingDependency as exc:
        parser.error(str(exc))
    if args.parquet:
        from pneumatic_servo_bringup.bag_export import parquet_available
        if not parquet_available():
            parser.error('--parquet needs pyarrow: install it (pip install pyarrow, or apt '
                         'install python3-pyarrow)')
    summaries = analyze(args.bags, tuple(args.window), args.plots)
    failed = False
    for s in summaries:
        if 'error' in s:
            print(f"bag {printable(s['bag'])}: ERROR {printable(s['error'])}",
                  file=sys.stderr)
        else:
            print(format_summary(s))
            for p in s.get('plots', []):
                print(f'  plot {printable(p)}')
        failed = failed or bool(s['problems'])
    for kind, out_dir in (('csv', args.csv), ('parquet', args.parquet)):
        if out_dir:
            from pneumatic_servo_bringup.bag_export import export
            for s in summaries:
                if 'error' not in s:
                    for path in export(s['bag'], out_dir, kind, file_label(s['bag'])):
                        print(f'  {kind} {printable(path)}')
    if len(summaries) > 1:
        print()
        print(comparison_table(summaries))
    if args.json:
        with open(args.json, 'w') as f:
            json.dump(summaries, f, indent=2, default=float)
    return 1 if failed else 0


if __name__ == '__main__':
    sys.exit(main())

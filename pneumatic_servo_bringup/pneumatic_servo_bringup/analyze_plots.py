"""
The analysis plots: one run's tracking and controller signals, several runs overlaid.

Used by ``analyze --plots DIR``; matplotlib with the Agg backend (no display needed).
"""

import pathlib

import numpy as np


def _pyplot():
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    return plt


def plot_run(run, out_dir, name):
    """Write <name>_tracking.png and <name>_controller.png into out_dir; return their paths."""
    plt = _pyplot()
    out_dir = pathlib.Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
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


def plot_overlay(runs, labels, out_dir):
    """Write overlay_tracking.png: every run's reference, measurement and error on shared axes."""
    plt = _pyplot()
    out_dir = pathlib.Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    fig, axes = plt.subplots(2, 1, figsize=(10, 7), sharex=True)
    for run, label in zip(runs, labels):
        if not run.t.size:
            continue
        line, = axes[0].plot(run.t, 1e3 * run.y, label=f'{label}: measured y')
        axes[0].plot(run.t, 1e3 * run.y_m, ':', color=line.get_color(), alpha=0.7)
        axes[1].plot(run.t, 1e3 * (run.y - run.y_m), color=line.get_color(), label=label)
    axes[0].set_ylabel('position, mm (dotted: reference)')
    axes[0].legend(loc='upper right', fontsize='small')
    axes[1].set_ylabel('error y - y_m, mm')
    axes[1].set_xlabel('time, s')
    axes[1].legend(loc='upper right', fontsize='small')
    fig.suptitle(f'{len(runs)} runs overlaid')
    fig.tight_layout()
    path = out_dir / 'overlay_tracking.png'
    fig.savefig(path, dpi=80)
    plt.close(fig)
    return str(path)

"""
Many control loops stepped as rows of one compiled call: the batch runner's control side.

:class:`ControlRows` takes N :class:`~.loop.ControlLoop` objects (each a controller built as
the node builds it, no watchdog) and steps them together with :func:`.kernels.step_rows`,
which runs, row by row, what :meth:`ControlLoop.step` runs: the measurement check of the
fault supervisor, the estimator, then the law, each through the same compiled functions the
Python objects call. A run here is therefore the run of the offline loop or of the ROS
graph, bit for bit, without a Python call per row and step. A loop whose estimator or law
has no kernel layout (:func:`supported`) cannot be a row; the caller steps it in Python.
"""

import math

import numpy as np
import pneumatic_servo_control.core.kernels as kn

from .law import step_error
from .loop import RunRecord
from .supervisor import measurement_fault, MEASUREMENT_HIGH, MEASUREMENT_LOW


def supported(loop):
    """Tell whether ``loop`` can be a row: kernel layouts, no watchdog, not yet started."""
    controller = loop.controller
    return (hasattr(controller.estimator, 'kernel_parameters')
            and hasattr(controller.law, 'packed') and not loop.started
            and loop.supervisor.watchdog_periods <= 0 and not loop.supervisor.reason)


class ControlRows:
    """
    N control loops as rows; each row's reference samples and length given up front.

    Args:
        loops: N :class:`~.loop.ControlLoop` (all :func:`supported`, one period).
        samples: per row, its ReferenceSample at each step (at least ``steps[i]`` of them).
        steps: per row, its number of steps.

    The loops' controllers are reset to their reference's start, as the first
    :meth:`ControlLoop.step` resets them; from then on the rows' arrays hold their state.
    """

    def __init__(self, loops, samples, steps):
        self.loops = list(loops)
        n, k_max = len(self.loops), max(steps)
        self.period = self.loops[0].period
        self.centre = self.loops[0].centre
        self.steps = np.asarray(steps, dtype=np.int64)
        self.refs = np.full((n, k_max, 4), math.nan)
        for i, (loop, row) in enumerate(zip(self.loops, samples)):
            if not supported(loop) or loop.period != self.period or loop.centre != self.centre:
                raise ValueError(f'loop {i} cannot be a row (kernel layouts, one period and '
                                 'valve centre, no watchdog, not started)')
            self.refs[i, :steps[i]] = [(r.position, r.velocity, r.acceleration, r.jerk)
                                       for r in row[:steps[i]]]
            loop.controller.reset(row[0].position)
            loop.started = True
        controllers = [loop.controller for loop in self.loops]
        self.ep = np.array([c.estimator.kernel_parameters(self.period) for c in controllers])
        self.es = np.array([c.estimator.kernel_state for c in controllers])
        self.lp = np.array([c.law.packed() for c in controllers])
        self.ls = np.array([c.law.kernel_state for c in controllers])
        self.uses_pressures = [c.uses_pressures for c in controllers]
        self.u_previous = np.zeros(n)
        self.status = np.zeros(n, dtype=np.int64)
        self.fault_step = np.full(n, -1, dtype=np.int64)
        self.fault_data = np.full((n, kn.N_FAULT_DATA), math.nan)
        self.record = np.full((n, k_max, kn.N_RECORD), math.nan)
        self.measured = np.full((n, k_max), math.nan)

    def step(self, k, ys, pas, pbs, commands):
        """
        Run step k of every row; ``commands[i]`` receives what row i's valve gets.

        ``ys[i]``: row i's measurement, m; ``pas``, ``pbs``: its chamber pressures, Pa (NaN
        for a law without them).
        """
        self.measured[:, k] = ys
        kn.step_rows(k, self.steps, self.period, self.centre, MEASUREMENT_LOW,
                     MEASUREMENT_HIGH, ys, pas, pbs, self.refs, self.ep, self.es, self.lp,
                     self.ls, self.u_previous, self.status, self.fault_step, self.fault_data,
                     self.record, commands)

    def run_record(self, i, times):
        """Return row i's :class:`~.loop.RunRecord` (``times``: t_k of its steps)."""
        m = int(self.steps[i])
        rec, out = RunRecord(m), self.record[i, :m]
        rec.t[:] = times[:m]
        rec.reference[:] = self.refs[i, :m, 0]
        rec.measured[:] = self.measured[i, :m]
        rec.u[:] = out[:, kn.R_U]
        rec.command[:] = out[:, kn.R_COMMAND]
        rec.u_unsat[:] = out[:, kn.O_UUNSAT]
        rec.saturated[:] = out[:, kn.O_SAT] > 0.5
        rec.s[:] = out[:, kn.O_S]
        rec.x_hat[:] = out[:, kn.R_X:kn.R_X + 3]
        rec.b_hat[:] = out[:, kn.O_BHAT]
        rec.tau_hat[:] = out[:, kn.O_TAU:kn.O_TAU + 3]
        if self.status[i] != kn.OK:
            k = int(self.fault_step[i])
            rec.fault = f't = {rec.t[k]:.2f} s: {self.fault_reason(i)}'
        return rec

    def fault_reason(self, i):
        """Return the reason row i's fault latched, as the loop's supervisor words it."""
        status = int(self.status[i])
        if status == kn.BAD_MEASUREMENT:
            return measurement_fault(float(self.measured[i, self.fault_step[i]]))
        d = self.fault_data[i].tolist()
        pressures = (d[7], d[8]) if self.uses_pressures[i] else None
        law = self.loops[i].controller.law
        return 'control step failed: ' + step_error(
            law.name, status, tuple(d[0:3]), tuple(d[3:7]), self.period, pressures, d[9],
            tuple(d[10:13]), d[13])

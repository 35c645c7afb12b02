"""
The control loop, written once: one period's step order, the per-run record, a closed loop.

Every front end runs one control period the same way, through :meth:`ControlLoop.step`::

    first step only: controller.reset(r_k.position)       (the estimator at rest there)
    supervisor.check_measurement(y_k)                     (non-finite / out of stroke: latch)
    unless a fault is latched:
        after a fault reset: controller.reset(y_k)
        out = controller.step(y_k, r_k, dt, p_k)          (estimator, then the law)
        a failing step (ValueError) latches a fault
    u = out.u, or 0 (the valve centre) with a fault
    on the wire: voltage = centre + u; the valve gets voltage - centre

The controller node sends ``voltage`` in its ValveCommand and the plant side subtracts the
centre again; the offline loop and the batch runner hand the plant the same
``voltage - centre``, so all three agree bit for bit. Sample times come from integer
nanoseconds, as the nodes compute them from message stamps: t_k = (k * dt_ns) / 1e9, never
accumulated (:func:`sample_time`).

:func:`run_closed_loop` drives one plant object (duck-typed: ``reset``, ``measure``,
``step``, ``true_sample``, and ``measure_pressures`` for a law that reads them) through
this loop; the valve centre is an argument, since the plant's volts are the plant side's.
Pure numpy; nothing here imports ROS or the plant package.
"""

import dataclasses
import math
from typing import NamedTuple

import numpy as np

from .metrics import window_figures
from .supervisor import FaultSupervisor


def sample_time(k, dt_ns):
    """t_k = (k * dt_ns) / 1e9 s, from the integer period in nanoseconds."""
    return (k * dt_ns) / 1e9


def period_ns(dt):
    """Return the control period ``dt`` (s) in integer nanoseconds."""
    return int(round(dt * 1e9))


class LoopStep(NamedTuple):
    """
    What one control period produced.

    ``u`` is the law's applied command (0 with a fault), V from the valve centre;
    ``voltage`` = centre + u is what goes on the wire and ``command`` = voltage - centre what
    the valve gets. ``output`` is the controller's :class:`~.controller.ControlOutput`
    (None when no step ran); ``fault`` the latched reason ('' = none).
    """

    u: float
    voltage: float
    command: float
    saturated: bool
    output: object
    fault: str


class ControlLoop:
    """
    One controller, its fault supervisor, and the valve centre of the wire.

    Args:
        controller: an :class:`~.controller.OutputFeedbackController`.
        period: control period dt, s (the estimator's and the adaptation's step).
        centre: the valve voltage of u = 0, V (``ValveCommand.CENTRE``).
        supervisor: a :class:`~.supervisor.FaultSupervisor` (default: no watchdog).

    """

    def __init__(self, controller, period, centre, supervisor=None):
        self.controller = controller
        self.period = float(period)
        self.centre = float(centre)
        self.supervisor = supervisor if supervisor is not None else FaultSupervisor()
        self.started = False
        self.steps = 0

    @property
    def uses_pressures(self):
        """Return True when the controller needs the chamber pressures at every step."""
        return self.controller.uses_pressures

    def step(self, y, ref, pressures=None, now=None):
        """
        Run one control period for the measurement ``y`` (m) and the reference ``ref``.

        ``pressures`` (p_A, p_B in Pa) reach a law that uses them; ``now`` (s, the caller's
        steady clock) arms the supervisor's watchdog at the first step.
        """
        controller, supervisor = self.controller, self.supervisor
        if not self.started:
            controller.reset(ref.position)
            self.started = True
        supervisor.check_measurement(y)
        out = None
        if not supervisor.reason:
            if supervisor.take_restart():
                controller.reset(y)
            try:
                out = controller.step(y, ref, self.period, pressures)
            except ValueError as exc:  # the law refuses a non-finite command
                supervisor.latch(f'control step failed: {exc}')
                out = None
        u = 0.0 if out is None else float(out.u)
        voltage = self.centre + u
        if now is not None:
            supervisor.arm(now)
        self.steps += 1
        return LoopStep(u, voltage, voltage - self.centre,
                        out is not None and bool(out.saturated), out, supervisor.reason)


class RunRecord:
    """
    The per-step record of one run; arrays of one row per step k (NaN where no step ran).

    Attributes:
        t: t_k, s. reference: y_m(t_k), m. measured: y_k, m.
        u: the law's applied command, V from centre. command: what the valve got (the
        wire's rounding of u). u_unsat: law output before saturation, V.
        saturated: saturation flags. s: sliding variable, m/s^2.
        x_hat: state estimates, shape (K, 3). b_hat: V s^3/m. tau_hat: shape (K, 3).
        fault: the first fault of the run, with its time ('' = none).

    """

    def __init__(self, steps):
        self.t = np.full(steps, math.nan)
        self.reference = np.full(steps, math.nan)
        self.measured = np.full(steps, math.nan)
        self.u = np.zeros(steps)
        self.command = np.zeros(steps)
        self.u_unsat = np.full(steps, math.nan)
        self.saturated = np.zeros(steps, dtype=bool)
        self.s = np.full(steps, math.nan)
        self.x_hat = np.full((steps, 3), math.nan)
        self.b_hat = np.full(steps, math.nan)
        self.tau_hat = np.full((steps, 3), math.nan)
        self.fault = ''

    def add(self, k, t, y, ref, step):
        """Record step ``k`` at time ``t`` (s): the measurement, the reference, a LoopStep."""
        self.t[k] = t
        self.reference[k] = ref.position
        self.measured[k] = y
        self.u[k] = step.u
        self.command[k] = step.command
        out = step.output
        if out is not None:
            self.u_unsat[k] = out.u_unsat
            self.saturated[k] = out.saturated
            self.s[k] = out.s
            self.x_hat[k] = out.x_hat
            self.b_hat[k] = out.b_hat
            self.tau_hat[k] = out.tau_hat
        elif step.fault and not self.fault:
            self.fault = f't = {t:.2f} s: {step.fault}'

    @property
    def error(self):
        """Tracking error measured - reference, m."""
        return self.measured - self.reference

    def figures(self, t_window):
        """:class:`~.metrics.WindowFigures` over ``t_window`` = (t_start, t_end), s."""
        return window_figures(self.t, self.error, self.command, self.saturated, *t_window)


@dataclasses.dataclass(frozen=True)
class ClosedLoopResult:
    """
    Record of a closed-loop run; arrays have one row per control step k.

    Attributes:
        t: t_k = k dt, s, shape (K,).
        reference: y_m(t_k), m, shape (K,).
        measured: y_k as measured, m, shape (K,).
        true_position: true x1 at t_k, m, shape (K,).
        error: measured - reference, m, shape (K,).
        u: applied command, V from centre, shape (K,) (0 while a fault is latched).
        u_unsat: law output before saturation, V, shape (K,).
        saturated: saturation flags, shape (K,).
        s: sliding variable, m/s^2, shape (K,).
        x_hat: state estimates, shape (K, 3).
        true_state: true (x1, x2, x3), shape (K, 3).
        b_hat: estimate of b used at step k, V s^3/m, shape (K,).
        tau_hat: estimates of tau1..3 used at step k, shape (K, 3).
        rmse_m: RMSE of ``error`` over ``t_window`` (eq. 31, half-open window), m; NaN
            when the run ends before the window starts.
        t_window: (t_start, t_end) of the RMSE window, s.
        estimator: name of the estimator used.
        gains_fingerprint: fingerprint of the gains at the end of the run.
        fault: the fault that latched, with its time ('' = none); the valve was at its
            centre from then on, and the NaN rows of the law's signals are those steps.

    """

    t: np.ndarray
    reference: np.ndarray
    measured: np.ndarray
    true_position: np.ndarray
    error: np.ndarray
    u: np.ndarray
    u_unsat: np.ndarray
    saturated: np.ndarray
    s: np.ndarray
    x_hat: np.ndarray
    true_state: np.ndarray
    b_hat: np.ndarray
    tau_hat: np.ndarray
    rmse_m: float
    t_window: tuple
    estimator: str
    gains_fingerprint: str
    fault: str = ''

    @property
    def rmse_mm(self):
        """RMSE over the window in mm, as the paper reports it."""
        return 1e3 * self.rmse_m


def run_closed_loop(controller, plant, reference, duration, dt, centre, t_window=(5.0, 20.0),
                    initial_position=None, check_feasible=True):
    """
    Run ``controller`` on ``plant`` tracking ``reference`` for ``duration`` seconds.

    Per step k: y_k = plant.measure(), p_k = plant.measure_pressures() (only for a law that
    uses them), r_k = reference.evaluate(t_k), :meth:`ControlLoop.step`, then
    plant.step(command, dt). Before the loop the plant is reset to the initial position
    (the reference position at t = 0 unless given); the loop resets the controller to the
    reference position at t = 0. The controller is deliberately not reset from a
    measurement, so that the only random draws of a run are the K measurements: the ROS
    graph, which cannot measure before its first step, then makes exactly the same draws.

    Args:
        controller: an OutputFeedbackController.
        plant: a plant object (its own seeded sensor makes the noise).
        reference: a ReferenceSignal.
        duration: run length, s; K = round(duration / dt) steps.
        dt: control period, s.
        centre: the valve voltage of u = 0, V (the plant side's).
        t_window: RMSE window [t_start, t_end), s.
        initial_position: plant start, m (default: the reference position at t = 0).
        check_feasible: refuse (InfeasibleReferenceError) a reference that leaves the
            usable stroke within ``duration``.

    Returns:
        A :class:`ClosedLoopResult`.

    """
    if not dt > 0.0 or not duration > 0.0:
        raise ValueError(f'duration = {duration!r} s and dt = {dt!r} s must be > 0')
    if check_feasible:
        reference.check_feasible(duration)
    loop = ControlLoop(controller, dt, centre)
    if loop.uses_pressures and not hasattr(plant, 'measure_pressures'):
        raise ValueError(f'controller {controller.name!r} needs chamber pressures, which the '
                         f'{getattr(plant, "name", type(plant).__name__)!r} plant does not '
                         'measure')
    steps = int(round(duration / dt))
    start = reference.evaluate(0.0).position
    plant.reset(start if initial_position is None else float(initial_position))
    record = RunRecord(steps)
    true_state = np.empty((steps, 3))
    dt_ns = period_ns(dt)
    uses_pressures = loop.uses_pressures
    for k in range(steps):
        t_k = sample_time(k, dt_ns)
        sample = plant.true_sample()
        y_k = plant.measure()
        p_k = plant.measure_pressures() if uses_pressures else None
        r_k = reference.evaluate(t_k)
        step = loop.step(y_k, r_k, p_k)
        record.add(k, t_k, y_k, r_k, step)
        true_state[k] = (sample.position, sample.velocity, sample.acceleration)
        plant.step(step.command, dt)
    return ClosedLoopResult(
        t=record.t, reference=record.reference, measured=record.measured,
        true_position=true_state[:, 0].copy(), error=record.error, u=record.u,
        u_unsat=record.u_unsat, saturated=record.saturated, s=record.s, x_hat=record.x_hat,
        true_state=true_state, b_hat=record.b_hat, tau_hat=record.tau_hat,
        rmse_m=record.figures(t_window).rmse, t_window=tuple(t_window),
        estimator=getattr(controller.estimator, 'name', type(controller.estimator).__name__),
        gains_fingerprint=controller.gains_fingerprint, fault=record.fault)

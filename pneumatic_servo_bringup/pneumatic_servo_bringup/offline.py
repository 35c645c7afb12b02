"""Closed loop without ROS: the same controller and plant objects the nodes wrap.

Step order (the lockstep ROS graph follows the same one, so both agree bit for bit): for
k = 0 .. K-1, with t_k computed from integer nanoseconds as the nodes do from message stamps,
t_k = (k * dt_ns) / 1e9 (never accumulated)::

    y_k = plant.measure()
    p_k = plant.measure_pressures()     # only for a law that uses them (ref. [14])
    r_k = reference.evaluate(t_k)
    out = controller.step(y_k, r_k, dt, p_k)
    e_k = y_k - r_k.position
    plant.step((5 + out.u) - 5, dt)     # through the valve command's volts, as in the graph

Before the loop, the plant is reset to the initial position (the reference position at
t = 0 unless given) and the controller to the reference position at t = 0. The controller
is deliberately not reset from a measurement, so that the only random draws of a run are
the K measurements: the ROS graph, which cannot measure before its first step, then makes
exactly the same draws.
"""

import dataclasses

import numpy as np
from pneumatic_servo_control.core.metrics import rmse, RunningRmse
from pneumatic_servo_sim.core.valve import COMMAND_CENTRE as CENTRE

# The graph sends the command as CENTRE + u (ValveCommand.CENTRE, the same 5 V as the
# simulated valve's centre: a test checks) and the plant side subtracts it again; the
# offline loop rounds the command the same way, so that both agree bit for bit.


@dataclasses.dataclass(frozen=True)
class ClosedLoopResult:
    """Record of a closed-loop run; arrays have one row per control step k.

    Attributes:
        t: t_k = k dt, s, shape (K,).
        reference: y_m(t_k), m, shape (K,).
        measured: y_k as measured, m, shape (K,).
        true_position: true x1 at t_k, m, shape (K,).
        error: measured - reference, m, shape (K,).
        u: applied command, V from centre, shape (K,).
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

    @property
    def rmse_mm(self):
        """RMSE over the window in mm, as the paper reports it."""
        return 1e3 * self.rmse_m


def run_closed_loop(controller, plant, reference, duration, dt=0.01, t_window=(5.0, 20.0),
                    initial_position=None, check_feasible=True):
    """Run ``controller`` on ``plant`` tracking ``reference`` for ``duration`` seconds.

    Args:
        controller: an OutputFeedbackController.
        plant: a pneumatic_servo_sim Plant (its own seeded sensor makes the noise).
        reference: a ReferenceSignal.
        duration: run length, s; K = round(duration / dt) steps.
        dt: control period, s.
        t_window: RMSE window [t_start, t_end), s.
        initial_position: plant start, m (default: the reference position at t = 0). The
            controller is always reset to the reference position at t = 0.
        check_feasible: refuse (InfeasibleReferenceError) a reference that leaves the
            usable stroke within ``duration``.

    Returns:
        A :class:`ClosedLoopResult`.

    """
    if not dt > 0.0 or not duration > 0.0:
        raise ValueError(f'duration = {duration!r} s and dt = {dt!r} s must be > 0')
    if check_feasible:
        reference.check_feasible(duration)
    steps = int(round(duration / dt))
    start = reference.evaluate(0.0).position
    plant.reset(start if initial_position is None else float(initial_position))
    controller.reset(start)

    t = np.empty(steps)
    ref = np.empty(steps)
    measured = np.empty(steps)
    true_state = np.empty((steps, 3))
    u = np.empty(steps)
    u_unsat = np.empty(steps)
    saturated = np.zeros(steps, dtype=bool)
    s = np.empty(steps)
    x_hat = np.empty((steps, 3))
    b_hat = np.empty(steps)
    tau_hat = np.empty((steps, 3))
    dt_ns = int(round(dt * 1e9))
    uses_pressures = controller.uses_pressures
    if uses_pressures and not hasattr(plant, 'measure_pressures'):
        raise ValueError(f'controller {controller.name!r} needs chamber pressures, which the '
                         f'{getattr(plant, "name", type(plant).__name__)!r} plant does not '
                         'measure')
    for k in range(steps):
        t_k = (k * dt_ns) / 1e9
        sample = plant.true_sample()
        y_k = plant.measure()
        p_k = plant.measure_pressures() if uses_pressures else None
        r_k = reference.evaluate(t_k)
        out = controller.step(y_k, r_k, dt, p_k)
        t[k] = t_k
        ref[k] = r_k.position
        measured[k] = y_k
        true_state[k] = (sample.position, sample.velocity, sample.acceleration)
        u[k] = out.u
        u_unsat[k] = out.u_unsat
        saturated[k] = out.saturated
        s[k] = out.s
        x_hat[k] = out.x_hat
        b_hat[k] = out.b_hat
        tau_hat[k] = out.tau_hat
        plant.step((CENTRE + out.u) - CENTRE, dt)
    error = measured - ref
    window = RunningRmse(*t_window)
    if any(window.in_window(t_k) for t_k in t.tolist()):
        rmse_m = rmse(error, t, t_window[0], t_window[1])
    else:
        rmse_m = float('nan')
    return ClosedLoopResult(
        t=t, reference=ref, measured=measured, true_position=true_state[:, 0].copy(),
        error=error, u=u, u_unsat=u_unsat, saturated=saturated, s=s, x_hat=x_hat,
        true_state=true_state, b_hat=b_hat, tau_hat=tau_hat,
        rmse_m=rmse_m, t_window=tuple(t_window),
        estimator=getattr(controller.estimator, 'name', type(controller.estimator).__name__),
        gains_fingerprint=controller.gains_fingerprint)

"""
Output-feedback control: an estimator plus a law, the one object every front end drives.

The ROS controller node, the offline loop and the batch runner all step it through
:class:`~.loop.ControlLoop`, in the same order, so they agree bit for bit.
"""

import dataclasses

import numpy as np


@dataclasses.dataclass(frozen=True)
class ControlOutput:
    """
    Result of one control step (SI; voltages relative to the 5 V valve centre).

    Attributes:
        u: applied (saturated) command, V.
        u_unsat: law output before saturation (eq. 16), V.
        saturated: True when ``u_unsat`` was outside [u_min, u_max].
        z1, z2, z3: backstepping errors (eq. 3), m, m/s, m/s^2.
        s: sliding variable (eq. 14), m/s^2.
        x_hat: state estimate [x1, x2, x3] the law used, shape (3,).
        tau_hat: estimates of tau1..3 used for ``u`` (before this step's update), shape (3,).
        b_hat: estimate of b used for ``u``, V s^3/m.
        gains_fingerprint: :meth:`AbsmcGains.fingerprint` of the gains in force.

    """

    u: float
    u_unsat: float
    saturated: bool
    z1: float
    z2: float
    z3: float
    s: float
    x_hat: np.ndarray
    tau_hat: np.ndarray
    b_hat: float
    gains_fingerprint: str


class OutputFeedbackController:
    """
    A control law (:class:`AbsmcLaw` or a baseline) fed by a :class:`StateEstimator`.

    Per step: ``x_hat = estimator.update(y, u_prev, dt)``, where ``u_prev`` is the command
    applied over the interval that just ended (0 after a reset); then
    ``law.step(x_hat, ref, dt)``; the applied command is remembered for the next step.
    """

    def __init__(self, law, estimator):
        self.law = law
        self.estimator = estimator
        #: True when the law needs the measured chamber pressures at every step.
        self.uses_pressures = law.uses_pressures
        self._u_previous = 0.0
        self._fingerprint = law.gains.fingerprint()
        self._fingerprint_of = law.gains

    def reset(self, position):
        """Start a run at ``position`` (m): estimator at rest there, estimates initial."""
        self.estimator.reset(position)
        self.law.reset_estimates()
        self._u_previous = 0.0

    def set_gains(self, gains):
        """Apply new gains through the law's ``set_gains`` (raises GainError)."""
        self.law.set_gains(gains)

    @property
    def gains_fingerprint(self):
        """Fingerprint of the gains in force."""
        if self._fingerprint_of is not self.law.gains:
            self._fingerprint = self.law.gains.fingerprint()
            self._fingerprint_of = self.law.gains
        return self._fingerprint

    @property
    def name(self):
        """Return the controller type: 'absmc' or the baseline's name."""
        return self.law.name

    def step(self, y_measured, ref, dt, pressures=None):
        """
        Run one control period for the measurement ``y_measured`` (m) and ``ref``.

        ``pressures`` (p_A, p_B in Pa) is passed to a law that uses them (ref. [14]).
        """
        x_hat = self.estimator.update(y_measured, self._u_previous, dt)
        out = self.law.step(x_hat, ref, dt, pressures if self.uses_pressures else None)
        self._u_previous = out.u
        return ControlOutput(u=out.u, u_unsat=out.u_unsat, saturated=out.saturated,
                             z1=out.z1, z2=out.z2, z3=out.z3, s=out.s, x_hat=x_hat,
                             tau_hat=out.tau_hat, b_hat=out.b_hat,
                             gains_fingerprint=self.gains_fingerprint)

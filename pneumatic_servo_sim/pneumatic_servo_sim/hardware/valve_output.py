"""
The one way to the rig's valve: every write is clipped to the valve limits under one lock.

Whoever moves the valve (a controller command, the calibration routine, the fault policy
centring it, the shutdown) goes through a :class:`ValveOutput`, so a limit on what reaches
the valve is written once, here. Commands come relative to the interface's nominal centre
(``ValveCommand.CENTRE``, 5 V) and are applied about the rig's measured null
(``valve.centre``): ``centre + (voltage - nominal_centre)``.

The lock is reentrant and shared with the fault supervisor, which centres the valve and
changes its latch in one step; the sampling thread and the thread receiving commands both
hold it while they touch the valve.
"""

import threading

from .backend import BackendError


class ValveOutput:
    """
    Valve writes through one backend, clipped to ``[u_min, u_max]``.

    Args:
        backend: an opened :class:`~pneumatic_servo_sim.hardware.backend.Backend`.
        centre: valve voltage of the rig's closed centre, V (the backend's ``safe``).
        u_min, u_max: lowest and highest valve voltage ever written, V.
        nominal_centre: the centre commands are given relative to, V.

    Attributes:
        volts: the voltage last applied, V.
        closed: True once :meth:`close` ran (no command is applied after it).
        lock: the reentrant lock every valve write holds.

    """

    def __init__(self, backend, centre, u_min, u_max, nominal_centre=5.0):
        if not u_min < centre < u_max:
            raise ValueError(f'valve limits need u_min < centre < u_max, got {u_min:g} < '
                             f'{centre:g} < {u_max:g} V')
        self.backend = backend
        self.centre = centre
        self.u_min, self.u_max = u_min, u_max
        self.nominal_centre = nominal_centre
        self.volts = centre
        self.closed = False
        self.lock = threading.RLock()

    def write(self, volts):
        """Apply ``volts`` (absolute), clipped to the limits; BackendError when it fails."""
        volts = min(max(volts, self.u_min), self.u_max)
        with self.lock:
            self.volts = self.backend.write_valve_volts(volts)

    def command(self, voltage):
        """Apply a command given relative to the nominal centre, V."""
        self.write(self.centre + (voltage - self.nominal_centre))

    def centre_valve(self):
        """Put the valve at its centre (acknowledged by the device); BackendError if not."""
        with self.lock:
            self.volts = self.backend.safe()

    def close(self):
        """Centre the valve and release the device; return the centring's error or None."""
        with self.lock:
            self.closed = True
            error = None
            try:
                self.volts = self.backend.safe()
            except BackendError as exc:
                error = exc
            self.backend.close()
        return error

"""
The small interface every rig I/O backend implements (the factory is ``factory.py``).

A backend moves volts, not metres: it reads the potentiometer voltage and writes the valve
voltage (absolute, 0-10 V for the MPYE). Calibration (volts <-> metres) and limits are the
driver's business (``calibration.py``, ``valve_output.py``, ``supervisor.py``), so a
backend stays a few dozen lines of I/O that can be tested against a fake device.

Thread safety: the driver reads from its sampling thread and writes from the thread that
receives the commands; an implementation serialises its own device access.
"""

import abc


class BackendError(RuntimeError):
    """An I/O operation failed (device missing, timeout, bad reply)."""


class Backend(abc.ABC):
    """
    Potentiometer input and valve output of the rig.

    Args:
        centre: valve voltage that closes the valve (the MPYE's 5 V centre, or the rig's
            measured null), V; :meth:`safe` writes it.

    """

    name = 'backend'
    #: False when write_valve_volts returns before the device confirmed the write (its
    #: failure then comes from take_write_error).
    write_confirmed = True
    #: Unconfirmed writes the device has acknowledged so far (counted by backends whose
    #: write_confirmed is False; the driver resets its write-failure count on progress).
    writes_acknowledged = 0

    def __init__(self, centre=5.0):
        self.centre = float(centre)

    @abc.abstractmethod
    def open(self):  # noqa: A003 (a device is opened, as a file is)
        """Open the device (and check it is the one expected); raise BackendError if not."""

    @abc.abstractmethod
    def read_position_volts(self):
        """Sample the potentiometer; return its voltage, V."""

    @abc.abstractmethod
    def write_valve_volts(self, volts):
        """Apply ``volts`` (absolute) to the valve; return the voltage actually applied, V."""

    def take_write_error(self):
        """Return a failed unconfirmed write found since the last call (BackendError or None)."""
        return None

    def safe(self):
        """Put the valve at its centre (closed): the safe state of a closed-centre valve."""
        return self.write_valve_volts(self.centre)

    @abc.abstractmethod
    def close(self):
        """Release the device (after :meth:`safe`, by the caller's choice)."""

    def describe(self):
        """One line naming the device, for logs and diagnostics."""
        return self.name

"""The small interface every rig I/O backend implements, and the backend factory.

A backend moves volts, not metres: it reads the potentiometer voltage and writes the valve
voltage (absolute, 0-10 V for the MPYE). Calibration (volts <-> metres) and limits are the
driver's business (``calibration.py``, ``hardware_node.py``), so a backend stays a few dozen
lines of I/O that can be tested against a fake device.

Thread safety: the driver reads from its sampling thread and writes from the thread that
receives the commands; an implementation serialises its own device access.
"""

import abc


class BackendError(RuntimeError):
    """An I/O operation failed (device missing, timeout, bad reply)."""


class Backend(abc.ABC):
    """Potentiometer input and valve output of the rig.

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
    def open(self):
        """Open the device (and check it is the one expected); raise BackendError if not."""

    @abc.abstractmethod
    def read_position_volts(self):
        """Sample the potentiometer; return its voltage, V."""

    @abc.abstractmethod
    def write_valve_volts(self, volts):
        """Apply ``volts`` (absolute) to the valve; return the voltage actually applied, V."""

    def take_write_error(self):
        """A failure of an unconfirmed write found since the last call (BackendError or None)."""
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


BACKENDS = ('iio', 'serial', 'nidaqmx')


def make_backend(values):
    """Build (not open) the backend named by ``values['backend']`` from driver parameters."""
    kind = values['backend']
    centre = values['valve.centre']
    if kind == 'iio':
        from .iio import IioBackend
        return IioBackend(
            root=values['iio.root'], adc_device=values['iio.adc_device'],
            adc_channel=values['iio.adc_channel'], dac_device=values['iio.dac_device'],
            dac_channel=values['iio.dac_channel'], adc_gain=values['iio.adc_gain'],
            dac_gain=values['iio.dac_gain'], centre=centre)
    if kind == 'serial':
        from .serial_backend import SerialBackend
        return SerialBackend(
            port=values['serial.port'], baudrate=values['serial.baudrate'],
            timeout=values['serial.timeout'], board_watchdog=values['serial.board_watchdog'],
            centre=centre,
            # The command path does not wait for the board's acknowledgement (collected
            # before the next request; docs/serial_protocol.md, "Timing on the driver side").
            pipelined_writes=True)
    if kind == 'nidaqmx':
        from .daqmx import DaqmxBackend
        return DaqmxBackend(
            ai_channel=values['daqmx.ai_channel'], ao_channel=values['daqmx.ao_channel'],
            terminal_config=values['daqmx.terminal_config'], ai_min=values['daqmx.ai_min'],
            ai_max=values['daqmx.ai_max'], ao_min=values['valve.u_min'],
            ao_max=values['valve.u_max'], timeout=values['daqmx.timeout'], centre=centre)
    raise ValueError(f'backend {kind!r} is unknown; valid backends: ' + ', '.join(BACKENDS))

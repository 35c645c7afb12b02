"""
NI-DAQmx backend: the potentiometer on an analogue input, the valve on an analogue output.

Optional: it needs NI's ``nidaqmx`` Python package (``pip install nidaqmx``) and the NI-DAQmx
driver behind it, and neither is a dependency of this project; without them, opening the
backend fails with a BackendError that says what to install. Everything else of the driver
works without them.

Two tasks, both software-timed (on demand, no sample clock): one analogue-input voltage
channel (``daqmx.ai_channel``, e.g. ``Dev1/ai0``, range ``[daqmx.ai_min, daqmx.ai_max]``,
terminal configuration ``daqmx.terminal_config``) read one sample at a time, and one
analogue-output voltage channel (``daqmx.ao_channel``) written one value at a time, its
range set to the valve limits ``[valve.u_min, valve.u_max]`` so that the device itself
refuses anything outside them. The driver's sampling thread does the timing, as for the
other backends. API used (nidaqmx 1.x, checked against 1.7.0): ``nidaqmx.Task``,
``ai_channels.add_ai_voltage_chan``, ``ao_channels.add_ao_voltage_chan``, ``Task.start``,
``Task.read(timeout=)``, ``Task.write(value, timeout=)``, ``Task.close``,
``nidaqmx.constants.TerminalConfiguration`` and ``nidaqmx.errors.Error``.
"""

import threading

from pneumatic_servo_control.schema.driver import TERMINAL_CONFIGURATIONS

from .backend import Backend, BackendError

_MISSING = ("backend 'nidaqmx' needs NI's nidaqmx Python package (pip install nidaqmx) and "
            'the NI-DAQmx driver (ni.com/downloads); neither is installed with this project')


class DaqmxBackend(Backend):
    """
    Potentiometer and valve on an NI-DAQmx device.

    Args:
        ai_channel: physical channel of the potentiometer, e.g. ``Dev1/ai0``.
        ao_channel: physical channel of the valve, e.g. ``Dev1/ao0``.
        terminal_config: one of :data:`TERMINAL_CONFIGURATIONS`.
        ai_min, ai_max: input range, V.
        ao_min, ao_max: output range (the valve limits), V.
        timeout: longest wait of one read or write, s.
        centre: valve voltage that closes the valve, V.
        module: the ``nidaqmx`` module (tests pass a stand-in); None imports it at open().

    """

    name = 'nidaqmx'

    def __init__(self, ai_channel='Dev1/ai0', ao_channel='Dev1/ao0', terminal_config='RSE',
                 ai_min=0.0, ai_max=10.0, ao_min=0.0, ao_max=10.0, timeout=0.005,
                 centre=5.0, module=None):
        super().__init__(centre)
        if terminal_config not in TERMINAL_CONFIGURATIONS:
            raise BackendError(f'terminal configuration {terminal_config!r} is not one of '
                               + ', '.join(TERMINAL_CONFIGURATIONS))
        self.ai_channel, self.ao_channel = ai_channel, ao_channel
        self.terminal_config = terminal_config
        self.ai_range = (float(ai_min), float(ai_max))
        self.ao_range = (float(ao_min), float(ao_max))
        self.timeout = float(timeout)
        self._module = module
        self._error = Exception  # nidaqmx.errors.Error once the module is loaded
        self._ai = self._ao = None
        self._lock = threading.Lock()

    def open(self):  # noqa: A003
        daqmx = self._module
        if daqmx is None:
            try:
                import nidaqmx as daqmx
                import nidaqmx.constants  # noqa: F401  (submodules the backend uses)
                import nidaqmx.errors  # noqa: F401
            except ImportError as exc:
                raise BackendError(f'{_MISSING} ({exc})') from exc
            self._module = daqmx
        self._error = daqmx.errors.Error
        terminal = getattr(daqmx.constants.TerminalConfiguration, self.terminal_config)
        try:
            self._ai = daqmx.Task()
            self._ai.ai_channels.add_ai_voltage_chan(
                self.ai_channel, terminal_config=terminal, min_val=self.ai_range[0],
                max_val=self.ai_range[1])
            self._ao = daqmx.Task()
            self._ao.ao_channels.add_ao_voltage_chan(
                self.ao_channel, min_val=self.ao_range[0], max_val=self.ao_range[1])
            self._ai.start()
            self._ao.start()
        except self._error as exc:
            self.close()
            if type(exc).__name__ == 'DaqNotFoundError':
                raise BackendError(f'{_MISSING}: {exc}') from exc
            raise BackendError(f'NI-DAQmx refused the channels {self.ai_channel} / '
                               f'{self.ao_channel}: {exc}') from exc

    def read_position_volts(self):
        with self._lock:
            if self._ai is None:
                raise BackendError('NI-DAQmx input task is not open')
            try:
                return float(self._ai.read(timeout=self.timeout))
            except self._error as exc:
                raise BackendError(f'NI-DAQmx read of {self.ai_channel} failed: {exc}') from exc

    def write_valve_volts(self, volts):
        volts = float(volts)
        with self._lock:
            if self._ao is None:
                raise BackendError('NI-DAQmx output task is not open')
            try:
                self._ao.write(volts, timeout=self.timeout)
            except self._error as exc:
                raise BackendError(f'NI-DAQmx write of {volts:g} V to {self.ao_channel} '
                                   f'failed: {exc}') from exc
        return volts

    def close(self):
        with self._lock:
            for task in (self._ai, self._ao):
                if task is not None:
                    try:
                        task.close()
                    except self._error:
                        pass
            self._ai = self._ao = None

    def describe(self):
        return (f'nidaqmx: potentiometer {self.ai_channel} ({self.terminal_config}, '
                f'{self.ai_range[0]:g}..{self.ai_range[1]:g} V), valve {self.ao_channel}')

"""
The backend factory: the one place that maps the driver's parameters to a backend.

The backends' base class (:mod:`.backend`) knows none of them; this module knows all three
and reads the driver's ROS parameter names (``pneumatic_servo_control.schema.driver``). The
NI-DAQmx backend imports NI's package only when it is opened, so importing this needs none.
"""

from pneumatic_servo_control.schema.driver import BACKENDS

from .daqmx import DaqmxBackend
from .iio import IioBackend
from .serial_backend import SerialBackend


def make_backend(values):
    """Build (not open) the backend named by ``values['backend']`` from driver parameters."""
    kind = values['backend']
    centre = values['valve.centre']
    if kind == 'iio':
        return IioBackend(
            root=values['iio.root'], adc_device=values['iio.adc_device'],
            adc_channel=values['iio.adc_channel'], dac_device=values['iio.dac_device'],
            dac_channel=values['iio.dac_channel'], adc_gain=values['iio.adc_gain'],
            dac_gain=values['iio.dac_gain'], centre=centre)
    if kind == 'serial':
        return SerialBackend(
            port=values['serial.port'], baudrate=values['serial.baudrate'],
            timeout=values['serial.timeout'], board_watchdog=values['serial.board_watchdog'],
            centre=centre,
            # The command path does not wait for the board's acknowledgement (collected
            # before the next request; docs/serial_protocol.md, "Timing on the driver side").
            pipelined_writes=True)
    if kind == 'nidaqmx':
        return DaqmxBackend(
            ai_channel=values['daqmx.ai_channel'], ao_channel=values['daqmx.ao_channel'],
            terminal_config=values['daqmx.terminal_config'], ai_min=values['daqmx.ai_min'],
            ai_max=values['daqmx.ai_max'], ao_min=values['valve.u_min'],
            ao_max=values['valve.u_max'], timeout=values['daqmx.timeout'], centre=centre)
    raise ValueError(f'backend {kind!r} is unknown; valid backends: ' + ', '.join(BACKENDS))

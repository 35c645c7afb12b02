"""
Whole-set checks of the rig driver's parameters: every range again, and the device settings.

ROS checks each parameter against its descriptor when it is set, but the driver's
parameter set is also built without ROS (tests, tools) and is validated as a whole before
any of it is applied, so :func:`range_problems` re-checks every value against its spec
(type, finiteness, range, choices) and :func:`device_problems` the conditions between the
device settings that no single range can express. One message per problem, naming the
values; ``driver_loop.validate_driver_parameters`` adds the checks of the loop itself.
"""

from pneumatic_servo_control.schema.driver import DRIVER_PARAMETERS
from pneumatic_servo_control.schema.spec import check_value

#: Device settings that must not be empty, per backend.
DEVICE_NAMES = {
    'iio': ('iio.root', 'iio.adc_device', 'iio.dac_device'),
    'serial': ('serial.port',),
    'nidaqmx': ('daqmx.ai_channel', 'daqmx.ao_channel'),
}


def range_problems(values):
    """Problems of single values of a complete driver parameter set (empty = none)."""
    return [problem for problem in (check_value(spec, values[spec.name])
                                    for spec in DRIVER_PARAMETERS) if problem]


def device_problems(values):
    """Problems between the backend, valve and calibration settings (empty = none)."""
    problems = []
    for name in DEVICE_NAMES.get(values['backend'], ()):
        if not str(values[name]).strip():
            problems.append(f'{name} = {values[name]!r} is empty (backend '
                            f"{values['backend']!r} needs it)")
    watchdog, period = values['serial.board_watchdog'], values['period']
    if watchdog != 0.0 and not watchdog > 2.0 * period:
        problems.append(f'serial.board_watchdog = {watchdog:g} s must be 0 (off) or longer '
                        f'than two periods (2 x {period:g} s), or the board centres the valve '
                        'whenever one sample is late')
    centre, drive = values['valve.centre'], values['calibration.drive']
    lo, hi = values['valve.u_min'], values['valve.u_max']
    if not (lo <= centre - drive and centre + drive <= hi):
        problems.append(f'calibration.drive = {drive:g} V from the centre {centre:g} V leaves '
                        f'the valve limits [{lo:g}, {hi:g}] V')
    still, phase = values['calibration.still_time'], values['calibration.phase_timeout']
    if not still < phase:
        problems.append(f'calibration.still_time = {still:g} s must be shorter than '
                        f'calibration.phase_timeout = {phase:g} s, or no phase can end')
    return problems

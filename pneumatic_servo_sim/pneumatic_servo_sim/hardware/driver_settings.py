"""
The rig driver's parameters as a whole: the checks of a proposed set, and what is live.

:func:`validate_driver_parameters` is the whole-set validation (every parameter change is
checked as a complete set, ``ros/parameters.py``); :func:`live_settings` the settings that
may change while the driver runs; :func:`make_envelope` the command envelope of the
``safety.*`` parameters (``envelope.py``). Pure Python, no ROS.
"""

from .calibration import PositionCalibration
from .envelope import CommandEnvelope
from .parameter_checks import device_problems, range_problems


def validate_driver_parameters(values):
    """Check a complete proposed set; return one message per problem (empty = ok)."""
    problems = range_problems(values)  # every value again: type, finite, range, choices
    if problems:
        return problems
    problems = device_problems(values)
    lo, centre, hi = values['valve.u_min'], values['valve.centre'], values['valve.u_max']
    if not lo < centre < hi:
        problems.append(f'valve limits need u_min < centre < u_max, got {lo:g} < {centre:g} '
                        f'< {hi:g} V')
    if not values['calibration.scale'] > 0.0:
        problems.append(f"calibration.scale = {values['calibration.scale']!r} m/V must be > 0 "
                        '(the sign goes in calibration.direction)')
    if values['calibration.direction'] not in (1, -1):
        problems.append(f"calibration.direction = {values['calibration.direction']!r} must be "
                        '+1 or -1')
    if not values['limits.position_min'] < values['limits.position_max']:
        problems.append('soft limits need position_min < position_max, got '
                        f"{values['limits.position_min']:g} >= "
                        f"{values['limits.position_max']:g} m")
    if not values['command_timeout'] > values['period']:
        problems.append(f"command_timeout {values['command_timeout']:g} s must exceed the "
                        f"period {values['period']:g} s")
    if not values['daqmx.ai_min'] < values['daqmx.ai_max']:
        problems.append('daqmx input range needs ai_min < ai_max, got '
                        f"{values['daqmx.ai_min']:g} >= {values['daqmx.ai_max']:g} V")
    problems += _envelope_problems(values)
    return problems


def live_settings(values):
    """Return the settings that may change while running: (calibration, soft limits)."""
    calibration = PositionCalibration(offset=values['calibration.offset'],
                                      scale=values['calibration.scale'],
                                      direction=values['calibration.direction'])
    return calibration, (values['limits.position_min'], values['limits.position_max'])


def _envelope_problems(values):
    """Check the ``safety.*`` envelope against the soft limits and the calibration drive."""
    problems = []
    s_lo, s_hi = values['safety.position_min'], values['safety.position_max']
    lo, hi = values['limits.position_min'], values['limits.position_max']
    if not s_lo < s_hi:
        problems.append(f'safety envelope needs position_min < position_max, got {s_lo:g} >= '
                        f'{s_hi:g} m')
    if lo < s_lo or hi > s_hi:
        problems.append(f'soft limits [{lo:g}, {hi:g}] m must lie within the safety envelope '
                        f'[{s_lo:g}, {s_hi:g}] m')
    u_lo, u_hi = values['safety.u_min'], values['safety.u_max']
    if not u_lo < 0.0 < u_hi:
        problems.append(f'safety envelope needs u_min < 0 < u_max, got [{u_lo:g}, {u_hi:g}] V')
    drive = values['calibration.drive']
    if not drive <= min(-u_lo, u_hi):
        problems.append(f'calibration.drive {drive:g} V must lie within the safety envelope '
                        f'[{u_lo:g}, {u_hi:g}] V')
    return problems


def make_envelope(values, nominal_centre=5.0):
    """Return the :class:`~.envelope.CommandEnvelope` of the ``safety.*`` parameters."""
    return CommandEnvelope(values['safety.u_min'], values['safety.u_max'],
                           int(round(values['safety.max_command_age'] * 1e9)),
                           nominal_centre=nominal_centre)

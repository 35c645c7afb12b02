"""Parameters of the reference generator (paper eqs. 28-30), all read-only."""

import math

from pneumatic_servo_control.core.references import (MID_STROKE, MULTI_SINE_AMPLITUDE,
                                                     S_CURVE_AMPLITUDE, S_CURVE_OMEGA,
                                                     SINE_AMPLITUDE, SINE_OMEGA)
from pneumatic_servo_control.schema.spec import read_only
from pneumatic_servo_control.schema.start import start_gate_parameters

SIGNALS = ('sine', 's_curve', 'multi_sine')


#: One source of truth for the reference generator's parameters (all structural: read-only).
REFERENCE_PARAMETERS = (
    read_only('signal', 'string', 'sine', '', "Reference signal: paper eq. 28 'sine', eq. 29 "
              "'s_curve', eq. 30 'multi_sine'", choices=SIGNALS),
    read_only('duration', 'double', 20.0, 's', 'Run length the reference must stay inside the '
              'usable stroke for (checked at start-up; an infeasible reference is refused)',
              0.0, 3600.0),
    read_only('sine.amplitude', 'double', SINE_AMPLITUDE, 'm', 'A1 of eq. 28', 0.0, 0.225),
    read_only('sine.omega', 'double', SINE_OMEGA, 'rad/s', 'omega1 of eq. 28', 0.0, 100.0),
    read_only('sine.centre', 'double', MID_STROKE, 'm', 'Centre of the sine', 0.0, 0.45),
    read_only('s_curve.amplitude', 'double', S_CURVE_AMPLITUDE, 'm/s^2',
              "A2 of eq. 29 (the paper's undefined A is read as A2)", 0.0, 1.0),
    read_only('s_curve.omega', 'double', S_CURVE_OMEGA, 'rad/s', 'omega2 of eq. 29', 0.0, 100.0),
    read_only('s_curve.variant', 'string', 'rise_return', '', "'rise_return': rise one period, "
              "return the next (runs for ever); 'paper': the literal ramp (leaves the stroke "
              'after about 11.6 s)', choices=('rise_return', 'paper')),
    read_only('s_curve.start', 'double', math.nan, 'm', 'Position at t = 0; NaN = the '
              "variant's default (rise_return: centred on mid-stroke; paper: 0.03 m)"),
    read_only('multi_sine.amplitude', 'double', MULTI_SINE_AMPLITUDE, 'm', 'A3 of eq. 30 '
              '(default A1/5; the printed 0.167475 m spans 1.12 m and is refused)', 0.0, 0.2),
    read_only('multi_sine.centre', 'double', MID_STROKE, 'm', 'Centre of the multi-sine',
              0.0, 0.45),
    *start_gate_parameters('reference', 'the controller and the evaluator'),
)

"""Reference generator node: publishes y_m and its first three derivatives.

It is driven by the measurement stream, not by a timer: for every measurement stamped t_k it
publishes the reference for t_k with the same stamp. That is what lockstep sim time needs
(timers on sim time skip missed periods), and on the real rig it aligns the reference with
the sampling instants. Reference time is measured from the first measurement's stamp.

Topics (relative, so they can be namespaced and remapped):
    subscribes ``measurement`` (pneumatic_servo_msgs/Measurement)
    publishes  ``reference`` (pneumatic_servo_msgs/Reference)
"""

import math

from pneumatic_servo_msgs.msg import Measurement, Reference
from rclpy.node import Node

from pneumatic_servo_control.core.parameters import structural
from pneumatic_servo_control.core.references import (make_reference, MID_STROKE,
                                                     MULTI_SINE_AMPLITUDE, S_CURVE_AMPLITUDE,
                                                     S_CURVE_OMEGA, SINE_AMPLITUDE,
                                                     SINE_OMEGA)
from pneumatic_servo_control.fast_cdr import get_codec
from pneumatic_servo_control.ros_parameters import DeclaredParameters
from pneumatic_servo_control.ros_util import loop_qos, run_node

SIGNALS = ('sine', 's_curve', 'multi_sine')


#: One source of truth for the reference generator's parameters (all structural: read-only).
REFERENCE_PARAMETERS = (
    structural('signal', 'string', 'sine', '', "Reference signal: paper eq. 28 'sine', eq. 29 "
          "'s_curve', eq. 30 'multi_sine'", choices=SIGNALS),
    structural('duration', 'double', 20.0, 's', 'Run length the reference must stay inside the '
          'usable stroke for (checked at start-up; an infeasible reference is refused)',
          0.0, 3600.0),
    structural('sine.amplitude', 'double', SINE_AMPLITUDE, 'm', 'A1 of eq. 28', 0.0, 0.225),
    structural('sine.omega', 'double', SINE_OMEGA, 'rad/s', 'omega1 of eq. 28', 0.0, 100.0),
    structural('sine.centre', 'double', MID_STROKE, 'm', 'Centre of the sine', 0.0, 0.45),
    structural('s_curve.amplitude', 'double', S_CURVE_AMPLITUDE, 'm/s^2',
          "A2 of eq. 29 (the paper's undefined A is read as A2)", 0.0, 1.0),
    structural('s_curve.omega', 'double', S_CURVE_OMEGA, 'rad/s', 'omega2 of eq. 29', 0.0, 100.0),
    structural('s_curve.variant', 'string', 'rise_return', '', "'rise_return': rise one period, "
          "return the next (runs for ever); 'paper': the literal ramp (leaves the stroke "
          'after about 11.6 s)', choices=('rise_return', 'paper')),
    structural('s_curve.start', 'double', math.nan, 'm', 'Position at t = 0; NaN = the '
          "variant's default (rise_return: centred on mid-stroke; paper: 0.03 m)"),
    structural('multi_sine.amplitude', 'double', MULTI_SINE_AMPLITUDE, 'm', 'A3 of eq. 30 '
          '(default A1/5; the printed 0.167475 m spans 1.12 m and is refused)', 0.0, 0.2),
    structural('multi_sine.centre', 'double', MID_STROKE, 'm', 'Centre of the multi-sine',
          0.0, 0.45),
)


def reference_from_values(values):
    """Build the core reference signal described by a parameter set."""
    name = values['signal']
    if name == 'sine':
        return make_reference(name, amplitude=values['sine.amplitude'],
                              omega=values['sine.omega'], centre=values['sine.centre'])
    if name == 's_curve':
        start = values['s_curve.start']
        return make_reference(name, amplitude=values['s_curve.amplitude'],
                              omega=values['s_curve.omega'], variant=values['s_curve.variant'],
                              start=None if math.isnan(start) else start)
    return make_reference(name, amplitude=values['multi_sine.amplitude'],
                          centre=values['multi_sine.centre'])


class ReferenceGenerator(Node):
    """Publishes the reference for each measurement's stamp."""

    def __init__(self, **kwargs):
        super().__init__('reference_generator', **kwargs)
        self._params = DeclaredParameters(self, REFERENCE_PARAMETERS)
        values = self._params.values
        self.signal = reference_from_values(values)
        # Refuse, never clip: raises InfeasibleReferenceError naming the time and the bound.
        self.signal.check_feasible(values['duration'])
        self._t0_ns = None
        # Raw (serialized) messages on the loop topics: see fast_cdr for why.
        self._meas_codec = get_codec(Measurement)
        self._ref_codec = get_codec(Reference)
        self._pub = self.create_publisher(Reference, 'reference', loop_qos())
        self.create_subscription(Measurement, 'measurement', self._on_measurement, loop_qos(),
                                 raw=True)
        self.get_logger().info(f'reference {self.signal.description}, checked feasible for '
                               f"{values['duration']:g} s")

    def _on_measurement(self, raw):
        stamp_ns = self._meas_codec.decode(raw).stamp_ns
        if self._t0_ns is None:
            self._t0_ns = stamp_ns
        t = (stamp_ns - self._t0_ns) / 1e9
        ref = self.signal.evaluate(t)
        self._pub.publish(self._ref_codec.encode(
            stamp_ns, position=float(ref.position), velocity=float(ref.velocity),
            acceleration=float(ref.acceleration), jerk=float(ref.jerk), time=t,
            signal=self.signal.name))


def main(args=None):
    """Run the reference generator as its own process."""
    run_node(ReferenceGenerator, args)


if __name__ == '__main__':
    main()

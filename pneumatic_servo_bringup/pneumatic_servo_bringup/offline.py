"""
Closed loop without ROS: the same controller and plant objects the nodes wrap.

The loop is the control core's (:func:`pneumatic_servo_control.core.loop.run_closed_loop`:
its step order, fault policy and record are those of the controller node); this module only
supplies the simulated valve's centre, so that the command reaches the plant through the
same volts as in the graph, ``(5 + u) - 5``, and both agree bit for bit.
"""

from pneumatic_servo_control.core import loop
from pneumatic_servo_control.core.loop import ClosedLoopResult
from pneumatic_servo_sim.core.valve import COMMAND_CENTRE

__all__ = ['ClosedLoopResult', 'run_closed_loop']


def run_closed_loop(controller, plant, reference, duration, dt=0.01, t_window=(5.0, 20.0),
                    initial_position=None, check_feasible=True):
    """
    Run ``controller`` on ``plant`` tracking ``reference`` for ``duration`` seconds.

    :func:`pneumatic_servo_control.core.loop.run_closed_loop` with the simulated valve's
    centre (``COMMAND_CENTRE``, the 5 V of ``ValveCommand.CENTRE``; a test checks they
    agree). Returns a :class:`ClosedLoopResult`.
    """
    return loop.run_closed_loop(controller, plant, reference, duration, dt, COMMAND_CENTRE,
                                t_window=t_window, initial_position=initial_position,
                                check_feasible=check_feasible)

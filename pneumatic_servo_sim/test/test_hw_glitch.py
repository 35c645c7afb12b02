"""A latched fault always ends with the valve centred: the 150 ms link glitch at 9 V.

The board emulator's watchdog is 0.5 s; the link is lost both ways for 150 ms while the
stand-in commands 9 V. The reads fail, a fault latches, its centring fails (the link is
still down) and is retried, with no read in between (an answered read would feed the
board's watchdog with the valve open), until the board acknowledges it once the link is
back. Without the retries the valve stayed at 9 V for as long as anyone watched, the
driver's reads keeping the board's watchdog fed. ``bench/bench_glitch.py`` repeats this
20 times and reports the worst time to centre.
"""

import pytest

pytest.importorskip('rclpy')
pytest.importorskip('pneumatic_servo_msgs')
pytest.importorskip('serial')

from pneumatic_servo_control.ros.testing import RosHarness  # noqa: E402
from pneumatic_servo_sim.hil_emulator import make_board  # noqa: E402

from .rig_harness import GLITCH_PARAMS, glitch_once, recover, SerialRig  # noqa: E402

REPETITIONS = 3
WATCHDOG = GLITCH_PARAMS['serial.board_watchdog']


def test_a_link_glitch_at_9_v_ends_with_the_valve_centred_every_time():
    with RosHarness() as ros:
        rig = SerialRig(ros, make_board(seed=4, initial_position=0.1), **GLITCH_PARAMS)
        try:
            for repetition in range(REPETITIONS):
                took, reason = glitch_once(rig)
                assert reason, f'repetition {repetition}: no fault latched'
                assert took is not None and took <= WATCHDOG, (repetition, took, reason)
                assert rig.board.valve_volts == 5.0
                assert recover(rig), repetition
        finally:
            rig.close()


def test_a_board_that_never_acknowledges_is_left_to_its_watchdog():
    # Replies lost for good (the board hears and obeys, so only silence lets its watchdog
    # run out): once the retries are over the driver sends nothing at all.
    with RosHarness() as ros:
        rig = SerialRig(ros, make_board(seed=4, initial_position=0.1),
                        **dict(GLITCH_PARAMS, **{'safety.centre_retry_time': 0.1}))
        try:
            reply = rig.board._reply

            def refuse_centring(line, now):
                if line.startswith(b'C'):
                    return b'garbage\n'  # the board does not acknowledge C (nor obey it)
                return reply(line, now)
            rig.command(7.0, seconds=0.1)
            rig.board._reply = refuse_centring
            rig.board.silent = False
            rig.driver.latch_fault('test: centre and fail')
            assert rig.ros.spin_until(lambda: rig.loop.supervisor.silent, timeout=5.0)
            frames = rig.board.frames
            assert rig.ros.spin_until(lambda: rig.board.valve_volts == 5.0, timeout=5.0)
            assert rig.board.watchdog_trips >= 1 and rig.board.frames == frames
        finally:
            rig.close()

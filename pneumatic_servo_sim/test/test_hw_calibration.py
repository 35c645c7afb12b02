"""Calibration: the volts <-> metres mapping, and the routine on the emulated rig.

The routine runs against the board emulator on simulated time (the plant integrated in
10 ms steps between samples, as the driver samples), so it is exact and fast; the driver's
``~/calibrate`` service in real time is tested in test_hw_driver_serial.py.
"""

import pytest

from pneumatic_servo_sim.hardware import serial_protocol as proto
from pneumatic_servo_sim.hardware.calibration import (CalibrationError, CalibrationRoutine,
                                                      PositionCalibration)
from pneumatic_servo_sim.hil_emulator import BoardEmulator
from pneumatic_servo_sim.plant_factory import make_plant


def test_mapping_round_trip_and_direction():
    cal = PositionCalibration(offset=0.5, scale=0.05, direction=-1)
    assert cal.to_metres(0.5) == 0.0
    assert cal.to_metres(0.3) == pytest.approx(0.01)  # falling voltage: towards B
    for y in (0.0, 0.1, 0.45):
        assert cal.to_metres(cal.to_volts(y)) == pytest.approx(y)


@pytest.mark.parametrize('kwargs', [{'scale': 0.0}, {'scale': -0.045}, {'direction': 0},
                                    {'offset': float('nan')}])
def test_mapping_refuses_nonsense(kwargs):
    with pytest.raises(ValueError):
        PositionCalibration(**kwargs)


class _SimTime:
    def __init__(self):
        self.t = 0.0

    def __call__(self):
        return self.t


def _run_routine(board, clock, routine, max_time=30.0, period=0.01):
    board.handle(proto.encode(proto.HELLO, proto.PROTOCOL_VERSION, 0, 5_000_000))
    valves = []
    while not routine.done and clock.t < max_time:
        clock.t += period
        reply = proto.decode(board.handle(proto.encode(proto.READ, 1)))
        volts = proto.uv_to_volts(reply.fields[1])
        valve = routine.step(clock.t, volts)
        board.handle(proto.encode(proto.WRITE, 2, proto.volts_to_uv(valve)))
        valves.append(valve)
    return valves


@pytest.mark.parametrize('offset, gain, direction', [(0.0, 10.0 / 0.45, 1), (0.7, 18.0, 1),
                                                     (9.6, 19.0, -1)])
def test_routine_finds_the_potentiometer_range_on_the_emulated_rig(offset, gain, direction):
    clock = _SimTime()
    plant = make_plant({'model': 'nonlinear', 'seed': 4, 'initial_position': 0.3,
                        'rig.io_delay': 0.0})  # wall-clock board: no modelled delay
    board = BoardEmulator(plant, pot_offset=offset, pot_gain=gain, pot_direction=direction,
                          clock=clock)
    routine = CalibrationRoutine(centre=5.0, stroke=0.45, drive=0.8)
    valves = _run_routine(board, clock, routine)
    assert routine.done, f'not done after {clock.t:.1f} s, phase {routine.phase}'
    result = routine.result
    # One 12-bit LSB of the emulated sensor is 0.11 mm, i.e. gain * 0.11e-3 V.
    lsb_volts = gain * 0.45 / 4096
    assert result.volts_a_end == pytest.approx(offset, abs=2 * lsb_volts)
    assert result.volts_b_end == pytest.approx(offset + direction * gain * 0.45, abs=2 * lsb_volts)
    cal = result.calibration
    assert cal.direction == direction
    assert cal.scale == pytest.approx(1.0 / gain, rel=2e-3)
    assert cal.to_metres(board.position_volts()) == pytest.approx(0.45, abs=1e-3)
    assert valves[-1] == 5.0 and set(valves) == {4.2, 5.8, 5.0}  # slow drive, then centre


def test_routine_fails_when_the_carriage_does_not_move():
    routine = CalibrationRoutine(centre=5.0, still_time=0.2, min_phase_time=0.2)
    t = 0.0
    with pytest.raises(CalibrationError, match='moved only'):
        while True:
            t += 0.01
            routine.step(t, 3.2)  # a stuck carriage (or a disconnected potentiometer)


def test_routine_times_out_when_the_carriage_never_rests():
    routine = CalibrationRoutine(centre=5.0, phase_timeout=1.0)
    t = 0.0
    with pytest.raises(CalibrationError, match='did not come to rest'):
        while True:
            t += 0.01
            routine.step(t, t)  # a voltage that never stops rising

"""Whole-set validation of the driver's parameters: every range again, and the device settings."""

import pytest

from pneumatic_servo_control.schema.driver import DRIVER_PARAMETERS
from pneumatic_servo_control.schema.spec import defaults
from pneumatic_servo_sim.hardware.driver_loop import validate_driver_parameters
from pneumatic_servo_sim.hardware.iio import IioBackend
from pneumatic_servo_sim.hardware.serial_backend import SerialBackend

DEFAULTS = defaults(DRIVER_PARAMETERS)


def test_the_defaults_are_valid():
    assert validate_driver_parameters(dict(DEFAULTS)) == []


@pytest.mark.parametrize('changes, reason', [
    ({'iio.dac_gain': -1.0}, 'iio.dac_gain = -1.0 is below the minimum 0.001'),
    ({'iio.dac_gain': 0.0}, 'iio.dac_gain = 0.0 is below the minimum'),
    ({'iio.adc_gain': -4.0}, 'iio.adc_gain = -4.0 is below the minimum'),
    ({'iio.dac_gain': float('inf')}, 'iio.dac_gain = inf must be finite'),
    ({'serial.timeout': 0.0}, 'serial.timeout = 0.0 s is below the minimum'),
    ({'serial.board_watchdog': float('nan')}, 'serial.board_watchdog = nan must be finite'),
    ({'serial.board_watchdog': -0.1}, 'serial.board_watchdog = -0.1 s is below the minimum'),
    ({'serial.baudrate': 0}, 'serial.baudrate = 0 bit/s is below the minimum'),
    ({'daqmx.timeout': 5.0}, 'daqmx.timeout = 5.0 s is above the maximum'),
    ({'daqmx.ai_min': -20.0}, 'daqmx.ai_min = -20.0 V is below the minimum'),
    ({'period': 0.0}, 'period = 0.0 s is below the minimum'),
    ({'period': '0.01'}, "period = '0.01' must be of type double"),
    ({'backend': 'usb'}, "backend = 'usb' is not one of"),
    ({'daqmx.terminal_config': 'AC'}, "daqmx.terminal_config = 'AC' is not one of"),
    ({'serial.board_watchdog': 0.015}, 'must be 0 (off) or longer than two periods'),
    ({'calibration.drive': 4.0, 'valve.u_min': 3.0}, 'calibration.drive = 4 V from the centre'),
    ({'calibration.still_time': 10.0, 'calibration.phase_timeout': 5.0},
     'must be shorter than calibration.phase_timeout'),
    ({'serial.port': ' '}, "serial.port = ' ' is empty (backend 'serial' needs it)"),
    ({'backend': 'iio', 'iio.root': ''}, "iio.root = '' is empty"),
])
def test_a_set_out_of_range_is_refused_with_the_reason(changes, reason):
    problems = validate_driver_parameters(dict(DEFAULTS, **changes))
    assert any(reason in problem for problem in problems), problems


def test_the_board_watchdog_may_be_off_as_far_as_the_ranges_go():
    # Whether the driver may run with it off is the driver's rule, not a range's.
    assert validate_driver_parameters(dict(DEFAULTS, **{'serial.board_watchdog': 0.0})) == []


@pytest.mark.parametrize('gains', [{'dac_gain': -1.0}, {'dac_gain': 0.0}, {'adc_gain': -2.0},
                                   {'dac_gain': float('nan')}])
def test_the_iio_backend_refuses_a_gain_that_is_not_positive(gains):
    with pytest.raises(ValueError, match='must be positive and finite'):
        IioBackend(**gains)


@pytest.mark.parametrize('settings, reason', [
    ({'timeout': 0.0}, 'timeout = 0.0 s must be positive'),
    ({'timeout': float('nan')}, 'timeout = nan s'),
    ({'handshake_timeout': -1.0}, 'handshake_timeout = -1.0 s'),
    ({'board_watchdog': float('inf')}, 'board_watchdog = inf s'),
    ({'centre': 12.0}, 'centre = 12.0 V is outside'),
])
def test_the_serial_backend_refuses_settings_out_of_range(settings, reason):
    with pytest.raises(ValueError, match=reason.replace('(', r'\(')):
        SerialBackend('/dev/null', **settings)

"""Linux IIO backend against a fake sysfs tree: codes round-trip through the scales."""

import os

import pytest

from pneumatic_servo_sim.hardware.backend import BackendError
from pneumatic_servo_sim.hardware.iio import (IioBackend, read_fake_raw, set_fake_raw,
                                              write_fake_tree)


@pytest.fixture
def tree(tmp_path):
    # A 16-bit ADC of 2.5 V behind a 4:1 divider, a 12-bit DAC of 2.5 V before a x4 amplifier.
    adc, dac = write_fake_tree(str(tmp_path), adc_channel=2, dac_channel=1,
                               adc_scale_mv=2500.0 / 65536, dac_scale_mv=2500.0 / 4096)
    backend = IioBackend(root=str(tmp_path), adc_channel=2, dac_channel=1, adc_gain=4.0,
                         dac_gain=4.0)
    backend.open()
    yield backend, adc, dac
    backend.close()


def test_adc_code_to_volts(tree):
    backend, adc, _ = tree
    set_fake_raw(adc, 32768)  # half scale: 1.25 V at the ADC, 5 V at the potentiometer
    assert backend.read_position_volts() == pytest.approx(5.0)
    set_fake_raw(adc, 6554)
    assert backend.read_position_volts() == pytest.approx(6554 * 2.5 / 65536 * 4.0)


def test_dac_volts_to_code_and_back(tree):
    backend, _, dac = tree
    applied = backend.write_valve_volts(7.0)
    code = read_fake_raw(dac)
    assert code == round(7.0 / 4.0 / (2.5 / 4096))
    assert applied == pytest.approx(code * 2.5 / 4096 * 4.0) and abs(applied - 7.0) < 0.003
    backend.write_valve_volts(0.1)  # a shorter number must not leave stale digits behind
    assert read_fake_raw(dac) == round(0.1 / 4.0 / (2.5 / 4096))
    backend.safe()
    assert read_fake_raw(dac) == 2048


def test_shared_scale_and_offset(tmp_path):
    root = str(tmp_path)
    adc, _ = write_fake_tree(root)
    device = os.path.dirname(adc)
    os.rename(os.path.join(device, 'in_voltage0_scale'), os.path.join(device, 'in_voltage_scale'))
    with open(os.path.join(device, 'in_voltage0_offset'), 'w') as f:
        f.write('-100\n')
    backend = IioBackend(root=root)
    backend.open()
    try:
        set_fake_raw(adc, 2148)
        assert backend.read_position_volts() == pytest.approx(2048 * 10.0 / 4096)
    finally:
        backend.close()


def test_missing_device_and_garbage_are_backend_errors(tmp_path):
    with pytest.raises(BackendError, match='in_voltage0_raw'):
        IioBackend(root=str(tmp_path)).open()
    adc, _ = write_fake_tree(str(tmp_path))
    backend = IioBackend(root=str(tmp_path))
    backend.open()
    try:
        with open(adc, 'w') as f:
            f.write('not a number\n')
        with pytest.raises(BackendError, match='ADC read'):
            backend.read_position_volts()
    finally:
        backend.close()

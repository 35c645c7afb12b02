"""
Linux IIO backend: potentiometer on an ADC channel, valve on a DAC channel, via sysfs.

The kernel's IIO ABI (Documentation/ABI/testing/sysfs-bus-iio) gives, per channel N of a
device directory ``<root>/<device>/``:

- ``in_voltageN_raw``: the ADC code; ``in_voltageN_scale`` (or the shared
  ``in_voltage_scale``): millivolts per code; ``in_voltageN_offset`` (optional): added to
  the code before scaling. Voltage [mV] = (raw + offset) * scale.
- ``out_voltageN_raw``: the DAC code written; ``out_voltageN_scale`` (or
  ``out_voltage_scale``): millivolts per code.

Scales and offsets are read once at :meth:`IioBackend.open` (they are static for the
converters this rig uses). The raw attributes are kept open and read or written at offset 0
each sample, which is what sysfs expects and costs two system calls.

Signal conditioning between the converters and the rig is two gains: ``adc_gain`` (sensor
volts per ADC-input volt, e.g. 4 for a 10 V potentiometer behind a 4:1 divider into a
2.5 V ADC) and ``dac_gain`` (valve volts per DAC-output volt, the gain of the amplifier in
front of the valve).

:func:`write_fake_tree` builds a directory with the same files, so that the driver can be
tested without the hardware: a test writes ``in_voltageN_raw`` to play the potentiometer
and reads ``out_voltageN_raw`` to see the valve.
"""

import os
import threading

from .backend import Backend, BackendError


def _read_number(path):
    with open(path) as f:
        return float(f.read().strip())


def _channel_attribute(device_dir, direction, channel, attribute, required=True):
    """Path of ``<dir>_voltage<N>_<attr>``, falling back to the shared ``<dir>_voltage_<attr>``."""
    for name in (f'{direction}_voltage{channel}_{attribute}', f'{direction}_voltage_{attribute}'):
        path = os.path.join(device_dir, name)
        if os.path.exists(path):
            return path
    if required:
        raise BackendError(f'{device_dir}: no {direction}_voltage{channel}_{attribute} '
                           f'(nor {direction}_voltage_{attribute})')
    return None


class IioBackend(Backend):
    """ADC + DAC through the IIO sysfs interface (see the module docstring)."""

    name = 'iio'

    def __init__(self, root='/sys/bus/iio/devices', adc_device='iio:device0', adc_channel=0,
                 dac_device='iio:device1', dac_channel=0, adc_gain=1.0, dac_gain=1.0,
                 centre=5.0):
        super().__init__(centre)
        for name, gain in (('adc_gain', adc_gain), ('dac_gain', dac_gain)):
            if not 0.0 < gain < float('inf'):  # a negative dac_gain maps every voltage to 0
                raise ValueError(f'{name} = {gain!r} must be positive and finite')
        self.root = root
        self.adc_dir = os.path.join(root, adc_device)
        self.dac_dir = os.path.join(root, dac_device)
        self.adc_channel = int(adc_channel)
        self.dac_channel = int(dac_channel)
        self.adc_gain = float(adc_gain)
        self.dac_gain = float(dac_gain)
        self._adc_fd = None
        self._dac_fd = None
        self._lock = threading.Lock()
        self.adc_scale_mv = self.adc_offset = self.dac_scale_mv = None

    def open(self):  # noqa: A003
        try:
            raw_in = _channel_attribute(self.adc_dir, 'in', self.adc_channel, 'raw')
            self.adc_scale_mv = _read_number(
                _channel_attribute(self.adc_dir, 'in', self.adc_channel, 'scale'))
            offset = _channel_attribute(self.adc_dir, 'in', self.adc_channel, 'offset',
                                        required=False)
            self.adc_offset = _read_number(offset) if offset else 0.0
            raw_out = _channel_attribute(self.dac_dir, 'out', self.dac_channel, 'raw')
            self.dac_scale_mv = _read_number(
                _channel_attribute(self.dac_dir, 'out', self.dac_channel, 'scale'))
            if self.adc_scale_mv <= 0.0 or self.dac_scale_mv <= 0.0:
                raise BackendError(f'IIO scales must be > 0 mV per code (ADC '
                                   f'{self.adc_scale_mv}, DAC {self.dac_scale_mv})')
            self._adc_fd = os.open(raw_in, os.O_RDONLY)
            self._dac_fd = os.open(raw_out, os.O_WRONLY)
        except OSError as exc:
            self.close()
            raise BackendError(f'IIO: {exc}') from exc

    def read_position_volts(self):
        try:
            with self._lock:
                text = os.pread(self._adc_fd, 32, 0)
            raw = int(text)
        except (OSError, TypeError, ValueError) as exc:
            raise BackendError(f'IIO ADC read failed: {exc!r}') from exc
        return (raw + self.adc_offset) * self.adc_scale_mv * 1e-3 * self.adc_gain

    def volts_to_code(self, volts):
        """DAC code for a valve voltage (rounded to the nearest code, never negative)."""
        return max(0, round(volts / self.dac_gain * 1e3 / self.dac_scale_mv))

    def write_valve_volts(self, volts):
        code = self.volts_to_code(volts)
        data = b'%d\n' % code
        try:
            with self._lock:
                os.pwrite(self._dac_fd, data, 0)
                try:  # a regular file (the fake tree) keeps no stale digits; sysfs ignores it
                    os.ftruncate(self._dac_fd, len(data))
                except OSError:
                    pass
        except (OSError, TypeError) as exc:
            raise BackendError(f'IIO DAC write failed: {exc!r}') from exc
        return code * self.dac_scale_mv * 1e-3 * self.dac_gain

    def close(self):
        with self._lock:
            for fd in (self._adc_fd, self._dac_fd):
                if fd is not None:
                    try:
                        os.close(fd)
                    except OSError:
                        pass
            self._adc_fd = self._dac_fd = None

    def describe(self):
        return (f'iio: ADC {self.adc_dir} channel {self.adc_channel}, DAC {self.dac_dir} '
                f'channel {self.dac_channel}')


# Fixed width, so that an in-place rewrite never leaves a shorter, half-written number for a
# concurrent reader (the driver keeps the file open, so it cannot be replaced atomically).
_FAKE_RAW = '%11d\n'


def set_fake_raw(path, code):
    """Write an ADC code into a fake tree's ``in_voltageN_raw`` in place."""
    fd = os.open(path, os.O_WRONLY)
    try:
        os.pwrite(fd, (_FAKE_RAW % int(code)).encode(), 0)
    finally:
        os.close(fd)


def read_fake_raw(path):
    """Read the code the driver last wrote to a fake tree's ``out_voltageN_raw``."""
    with open(path) as f:
        return int(f.read())


def write_fake_tree(root, adc_device='iio:device0', adc_channel=0, dac_device='iio:device1',
                    dac_channel=0, adc_scale_mv=10000.0 / 4096, dac_scale_mv=10000.0 / 4096,
                    adc_raw=2048, dac_raw=2048):
    """
    Create an IIO-like sysfs tree under ``root``; return (adc raw path, dac raw path).

    Defaults: a 12-bit ADC and a 12-bit DAC, both spanning 0-10 V with no conditioning.
    """
    adc_dir = os.path.join(root, adc_device)
    dac_dir = os.path.join(root, dac_device)
    os.makedirs(adc_dir, exist_ok=True)
    os.makedirs(dac_dir, exist_ok=True)
    files = {
        os.path.join(adc_dir, 'name'): 'fake-adc',
        os.path.join(adc_dir, f'in_voltage{adc_channel}_raw'): _FAKE_RAW % adc_raw,
        os.path.join(adc_dir, f'in_voltage{adc_channel}_scale'): repr(adc_scale_mv),
        os.path.join(dac_dir, 'name'): 'fake-dac',
        os.path.join(dac_dir, f'out_voltage{dac_channel}_raw'): str(dac_raw),
        os.path.join(dac_dir, f'out_voltage{dac_channel}_scale'): repr(dac_scale_mv),
    }
    for path, text in files.items():
        with open(path, 'w') as f:
            f.write(text if text.endswith('\n') else text + '\n')
    return (os.path.join(adc_dir, f'in_voltage{adc_channel}_raw'),
            os.path.join(dac_dir, f'out_voltage{dac_channel}_raw'))

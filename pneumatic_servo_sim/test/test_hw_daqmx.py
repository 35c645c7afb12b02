"""The NI-DAQmx backend, without NI hardware or NI's driver.

NI's ``nidaqmx`` package needs the NI-DAQmx driver and a device, which this machine does
not have, so the backend is tested against a stand-in module with the same names and
call signatures (checked against nidaqmx 1.7.0): ``Task``, its ``ai_channels`` /
``ao_channels`` collections, ``start``/``read``/``write``/``close``, the
``TerminalConfiguration`` constants and the ``errors`` classes. The stand-in behaves as the
driver documents: an on-demand read returns one float, a write outside the channel's range
is refused with a DaqError. What is tested is the backend's and the driver's side: channel
set-up, conversion, error mapping, and the faults.
"""

import enum
import sys
import types

import pytest

from pneumatic_servo_control.schema.driver import DRIVER_PARAMETERS
from pneumatic_servo_control.schema.spec import defaults
from pneumatic_servo_sim.hardware.backend import BackendError
from pneumatic_servo_sim.hardware.factory import make_backend
from pneumatic_servo_sim.hardware.daqmx import DaqmxBackend


class _Error(Exception):
    pass


class _DaqError(_Error):
    pass


class DaqNotFoundError(_Error):  # the real class's name is what the backend recognises
    pass


class _Channels:
    def __init__(self, task, kind):
        self.task, self.kind = task, kind

    def add_ai_voltage_chan(self, physical_channel, name_to_assign_to_channel='',
                            terminal_config=None, min_val=-5.0, max_val=5.0, **_):
        assert self.kind == 'ai'
        self.task.device.check_channel(physical_channel)
        self.task.channel = dict(name=physical_channel, terminal=terminal_config,
                                 range=(min_val, max_val))

    def add_ao_voltage_chan(self, physical_channel, name_to_assign_to_channel='',
                            min_val=-10.0, max_val=10.0, **_):
        assert self.kind == 'ao'
        self.task.device.check_channel(physical_channel)
        self.task.channel = dict(name=physical_channel, range=(min_val, max_val))


class _Task:
    def __init__(self, device):
        if device.missing_driver:
            raise DaqNotFoundError('Could not find an installation of NI-DAQmx.')
        self.device = device
        self.ai_channels, self.ao_channels = _Channels(self, 'ai'), _Channels(self, 'ao')
        self.channel = None
        self.started = self.closed = False
        device.tasks.append(self)

    def start(self):
        self.started = True

    def read(self, timeout=10.0):
        if self.device.fail_reads:
            raise _DaqError('Onboard device memory overflow.')
        return self.device.ai_volts

    def write(self, data, auto_start=True, timeout=10.0):
        lo, hi = self.channel['range']
        if self.device.fail_writes or not lo <= data <= hi:
            raise _DaqError(f'Requested value {data} is not supported for this device.')
        self.device.ao_volts = data
        return 1

    def close(self):
        self.closed = True


class StandInDevice:
    """One device's state and fault switches, and the module object that reaches it."""

    def __init__(self):
        self.ai_volts = 4.5
        self.ao_volts = None
        self.tasks = []
        self.missing_driver = self.fail_reads = self.fail_writes = False
        self.module = types.ModuleType('nidaqmx')
        self.module.Task = lambda new_task_name='': _Task(self)
        self.module.constants = types.ModuleType('nidaqmx.constants')
        self.module.constants.TerminalConfiguration = enum.Enum(
            'TerminalConfiguration', {'RSE': 10083, 'NRSE': 10078, 'DIFF': 10106,
                                      'PSEUDO_DIFF': 12529, 'DEFAULT': -1})
        self.module.errors = types.ModuleType('nidaqmx.errors')
        self.module.errors.Error = _Error
        self.module.errors.DaqError = _DaqError
        self.module.errors.DaqNotFoundError = DaqNotFoundError

    @staticmethod
    def check_channel(name):
        if not name.startswith('Dev1/'):
            raise _DaqError(f'Device identifier is invalid: {name}')

    def install(self, monkeypatch):
        """Make ``import nidaqmx`` find this stand-in."""
        for name, module in (('nidaqmx', self.module),
                             ('nidaqmx.constants', self.module.constants),
                             ('nidaqmx.errors', self.module.errors)):
            monkeypatch.setitem(sys.modules, name, module)


@pytest.fixture
def device():
    return StandInDevice()


def _backend(device, **kwargs):
    backend = DaqmxBackend(module=device.module, ao_min=1.0, ao_max=9.0, **kwargs)
    backend.open()
    return backend


def test_channels_are_set_up_with_their_ranges_and_terminal_configuration(device):
    backend = _backend(device, ai_channel='Dev1/ai3', terminal_config='DIFF')
    ai, ao = device.tasks
    assert ai.channel == dict(name='Dev1/ai3', range=(0.0, 10.0),
                              terminal=device.module.constants.TerminalConfiguration.DIFF)
    assert ao.channel == dict(name='Dev1/ao0', range=(1.0, 9.0))  # the valve limits
    assert ai.started and ao.started
    assert 'Dev1/ai3 (DIFF' in backend.describe()


def test_reads_and_writes_go_to_the_device(device):
    backend = _backend(device)
    device.ai_volts = 3.25
    assert backend.read_position_volts() == 3.25
    assert backend.write_valve_volts(6.5) == 6.5 and device.ao_volts == 6.5
    assert backend.safe() == 5.0 and device.ao_volts == 5.0


def test_device_errors_become_backend_errors_that_name_the_channel(device):
    backend = _backend(device)
    with pytest.raises(BackendError, match=r'write of 9.5 V to Dev1/ao0 failed: .*not supported'):
        backend.write_valve_volts(9.5)  # outside the channel's range: the device refuses
    device.fail_reads = True
    with pytest.raises(BackendError, match='read of Dev1/ai0 failed: Onboard'):
        backend.read_position_volts()


def test_close_closes_both_tasks_and_later_use_is_refused(device):
    backend = _backend(device)
    backend.close()
    assert all(task.closed for task in device.tasks)
    with pytest.raises(BackendError, match='not open'):
        backend.read_position_volts()


def test_a_refused_channel_is_reported_and_nothing_stays_open(device):
    backend = DaqmxBackend(module=device.module, ao_channel='Dev7/ao0')
    with pytest.raises(BackendError, match='refused the channels Dev1/ai0 / Dev7/ao0'):
        backend.open()
    assert all(task.closed for task in device.tasks)


def test_missing_driver_says_what_to_install(device):
    device.missing_driver = True
    with pytest.raises(BackendError, match='pip install nidaqmx.*NI-DAQmx driver'):
        DaqmxBackend(module=device.module).open()


def test_missing_package_says_what_to_install(monkeypatch):
    monkeypatch.setitem(sys.modules, 'nidaqmx', None)  # import nidaqmx now fails
    with pytest.raises(BackendError, match=r'pip install nidaqmx'):
        DaqmxBackend().open()


def test_unknown_terminal_configuration_is_refused():
    with pytest.raises(BackendError, match="'SINGLE' is not one of RSE, NRSE, DIFF"):
        DaqmxBackend(terminal_config='SINGLE')


def test_the_factory_builds_it_from_driver_parameters(device, monkeypatch):
    device.install(monkeypatch)
    values = dict(defaults(DRIVER_PARAMETERS), **{
        'backend': 'nidaqmx', 'daqmx.ai_channel': 'Dev1/ai2', 'valve.u_min': 2.0,
        'valve.u_max': 8.0})
    backend = make_backend(values)
    backend.open()  # imports the stand-in as nidaqmx
    assert device.tasks[0].channel['name'] == 'Dev1/ai2'
    assert device.tasks[1].channel['range'] == (2.0, 8.0)
    backend.close()


# -- the driver node on the backend ---------------------------------------------------------

@pytest.fixture
def ros():
    pytest.importorskip('rclpy')
    pytest.importorskip('pneumatic_servo_msgs')
    from pneumatic_servo_control.ros.testing import RosHarness
    with RosHarness() as harness:
        yield harness


def _rig(ros, device, monkeypatch, **params):
    from .rig_harness import DriverRig
    device.install(monkeypatch)
    overrides = {'backend': 'nidaqmx', 'command_timeout': 0.1, 'calibration.scale': 0.05}
    overrides.update(params)
    return DriverRig(ros, overrides)


def test_driver_samples_the_potentiometer_and_applies_commands(ros, device, monkeypatch):
    device.ai_volts = 4.0
    rig = _rig(ros, device, monkeypatch)
    assert ros.spin_until(lambda: rig.driver.k > 3)
    assert rig.driver.position == pytest.approx(0.05 * 4.0)
    rig.command(5.6, 0.2)
    assert device.ao_volts == pytest.approx(5.6)
    rig.close()
    assert device.ao_volts == 5.0 and all(task.closed for task in device.tasks)


def test_driver_latches_a_fault_when_the_output_refuses_writes(ros, device, monkeypatch):
    rig = _rig(ros, device, monkeypatch)
    rig.command(5.4, 0.2)
    device.fail_writes = True
    rig.command(5.6, 1.0, until=lambda: rig.driver.fault_reason)
    assert 'writing the valve' in rig.driver.fault_reason
    assert 'centring the valve failed' in rig.driver.fault_reason


def test_driver_refuses_an_empty_input_range(ros, device, monkeypatch):
    with pytest.raises(ValueError, match='ai_min < ai_max'):
        _rig(ros, device, monkeypatch, **{'daqmx.ai_min': 5.0, 'daqmx.ai_max': 5.0})

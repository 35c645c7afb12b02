"""A rig driver node on a backend, and a stand-in for the controller on its topics.

    with RosHarness() as ros:
        rig = IioRig(ros, str(tmp_path))         # or SerialRig(ros, board), DriverRig(ros, {...})
        rig.command(5.4)                         # 10 ms commands for 0.2 s (configured and
                                                 # activated through its lifecycle services)
        assert rig.driver.fault_reason == ''

The driver runs in a namespace of its own (another graph on this host may have drawn the
same domain id); the stand-in subscribes to ``measurement`` and ``diagnostics`` and
publishes ``valve_command``, each command answering the latest measurement. Import it
after ``pytest.importorskip('rclpy')``: it needs ROS.
"""

import os
import subprocess
import sys
import time
import uuid

from diagnostic_msgs.msg import DiagnosticArray
from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState, GetState
from pneumatic_servo_msgs.action import Calibrate
from pneumatic_servo_msgs.msg import Measurement, ValveCommand
from rclpy.action import ActionClient
from rclpy.parameter import Parameter
from std_srvs.srv import Trigger

from pneumatic_servo_control.ros.qos import loop_qos
from pneumatic_servo_sim.hardware.iio import read_fake_raw, set_fake_raw, write_fake_tree
from pneumatic_servo_sim.hardware_node import RigDriver


TRANSITIONS = {'configure': Transition.TRANSITION_CONFIGURE,
               'activate': Transition.TRANSITION_ACTIVATE,
               'deactivate': Transition.TRANSITION_DEACTIVATE,
               'cleanup': Transition.TRANSITION_CLEANUP,
               'shutdown': Transition.TRANSITION_UNCONFIGURED_SHUTDOWN}


#: The state each transition ends in (lifecycle_msgs/State ids).
TARGET_STATES = {'configure': 2, 'activate': 3, 'deactivate': 2, 'cleanup': 1, 'shutdown': 4}


def change_state(ros, node, driver, label, timeout=20.0):
    """
    Ask ``driver`` (a name relative to ``node``'s namespace) for a lifecycle transition.

    A service found by ``wait_for_service`` may not have matched the reply's path yet (DDS
    discovers the request and the reply topics apart; a loaded machine widens the gap), and
    the reply is then lost. So an unanswered request is followed by ``get_state``: when the
    driver is in the transition's target state, the transition happened.
    """
    client = node.create_client(ChangeState, f'{driver}/change_state')
    assert client.wait_for_service(timeout_sec=timeout), f'no {driver}/change_state'
    request = ChangeState.Request(transition=Transition(id=TRANSITIONS[label]))
    try:
        return ros.wait(client.call_async(request), timeout=timeout / 2).success
    except TimeoutError:
        state = node.create_client(GetState, f'{driver}/get_state')
        assert state.wait_for_service(timeout_sec=timeout), f'no {driver}/get_state'
        current = ros.wait(state.call_async(GetState.Request()), timeout=timeout).current_state
        return current.id == TARGET_STATES[label]


class Commander:
    """A stand-in controller for a driver in another process: commands answer its samples."""

    def __init__(self, ros, ns):
        self.ros = ros
        self.node = ros.node('controller_stand_in', namespace=ns)
        self.meas = []
        self.node.create_subscription(Measurement, 'measurement', self.meas.append, loop_qos())
        self.pub = self.node.create_publisher(ValveCommand, 'valve_command', loop_qos())

    def activate(self):
        """Configure and activate the driver through its lifecycle services."""
        return (change_state(self.ros, self.node, 'rig_driver', 'configure')
                and change_state(self.ros, self.node, 'rig_driver', 'activate'))

    def publish(self, voltage):
        """Publish ``voltage`` stamped as the answer to the latest sample (if any yet)."""
        cmd = ValveCommand(voltage=voltage, u=voltage - ValveCommand.CENTRE)
        if self.meas:
            cmd.header.stamp = self.meas[-1].header.stamp
        self.pub.publish(cmd)


def namespace():
    """Return a fresh namespace for one rig."""
    return '/hw_' + uuid.uuid4().hex[:12]


class DriverRig:
    """A :class:`RigDriver` with ``params`` on ``ros``, and the controller's stand-in.

    Attributes:
        driver: the node. ns: its namespace. node: the stand-in node.
        meas, diag: the Measurement and DiagnosticArray messages received so far.
        pub: the stand-in's valve_command publisher.

    """

    #: Wall time given to the device after the last command, s (0: the write is synchronous).
    settle = 0.0

    #: The stand-in's commands answer the latest measurement it has received, which on a
    #: loaded machine can be tens of milliseconds behind the driver's: a generous maximum
    #: command age, unless a test sets its own.
    max_command_age = 0.5

    def __init__(self, ros, params, activate=True):
        params = {'safety.max_command_age': self.max_command_age, **params}
        self.ros = ros
        self.ns = namespace()
        self.driver = ros.add(RigDriver(
            context=ros.context, namespace=self.ns,
            parameter_overrides=[Parameter(k, value=v) for k, v in params.items()]))
        self.node = ros.node('controller_stand_in', namespace=self.ns)
        self.meas, self.diag = [], []
        self.node.create_subscription(Measurement, 'measurement', self.meas.append, loop_qos())
        # /diagnostics is absolute: one driver per harness (its own domain) keeps it ours.
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self.diag.append, 10)
        self.pub = self.node.create_publisher(ValveCommand, 'valve_command', loop_qos())
        self._calibrate = ActionClient(self.node, Calibrate, 'rig_driver/calibrate')
        if activate:
            assert self.transition('configure'), 'configure failed'
            assert self.transition('activate'), 'activate failed'
            assert ros.spin_until(lambda: self.pub.get_subscription_count() >= 1 and self.meas)

    def transition(self, label):
        """Ask for a lifecycle transition through ~/change_state (as ``ros2 lifecycle set``)."""
        return change_state(self.ros, self.node, 'rig_driver', label)

    def state(self):
        """The driver's lifecycle state label, through ~/get_state."""
        client = self.node.create_client(GetState, 'rig_driver/get_state')
        assert client.wait_for_service(timeout_sec=5.0)
        return self.ros.wait(client.call_async(GetState.Request())).current_state.label

    def calibrate(self, cancel_when=None, timeout=30.0):
        """
        Send a ~/calibrate goal; return (accepted, feedback list, result, status).

        ``cancel_when(feedback list)``: cancel the goal once it returns True.
        """
        assert self._calibrate.wait_for_server(timeout_sec=5.0)
        feedback = []
        handle = self.ros.wait(self._calibrate.send_goal_async(
            Calibrate.Goal(), feedback_callback=lambda m: feedback.append(m.feedback)))
        if not handle.accepted:
            return False, feedback, None, None
        result = handle.get_result_async()
        if cancel_when is not None:
            assert self.ros.spin_until(lambda: cancel_when(feedback) or result.done(),
                                       timeout=timeout)
            if not result.done():
                self.ros.wait(handle.cancel_goal_async())
        assert self.ros.spin_until(result.done, timeout=timeout)
        return True, feedback, result.result().result, result.result().status

    @property
    def loop(self):
        """The driver's ROS-free DriverLoop, with its supervisor, timing and valve."""
        return self.driver.loop

    def command(self, voltage, seconds=0.2, until=None, stamp=None):
        """
        Publish ``voltage`` every 10 ms for ``seconds``, or until ``until()`` is true.

        Each is stamped as the answer to the latest measurement (``stamp``: this one).
        """
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline and not (until and until()):
            cmd = ValveCommand(voltage=voltage, u=voltage - ValveCommand.CENTRE)
            cmd.header.stamp = self.meas[-1].header.stamp if stamp is None else stamp
            self.pub.publish(cmd)
            self.ros.spin_for(0.01)
        if self.settle:
            time.sleep(self.settle)

    def call(self, service):
        """Call the driver's Trigger service ``service`` (reset_fault, calibrate)."""
        client = self.node.create_client(Trigger, f'rig_driver/{service}')
        assert client.wait_for_service(timeout_sec=5.0)
        return self.ros.wait(client.call_async(Trigger.Request()))

    def close(self):
        """Stop the driver (the valve centred, the device released)."""
        self.driver.close()


class IioRig(DriverRig):
    """The driver on the IIO backend against a fake sysfs tree under ``root``.

    Both converters are 12-bit over 0-10 V (:data:`LSB`), so code 2048 is the 5 V centre.
    """

    LSB = 10.0 / 4096
    CENTRE_CODE = 2048

    def __init__(self, ros, root, **params):
        self.adc, self.dac = write_fake_tree(root)
        # A command timeout of 25 periods: the harness publishes from the test's thread, and
        # a loaded machine stalled it past 5 periods between a command and the check of it.
        overrides = {'backend': 'iio', 'iio.root': root, 'command_timeout': 0.25,
                     'valve.u_min': 3.0, 'valve.u_max': 7.0, 'diagnostics.period': 0.1}
        overrides.update(params)
        super().__init__(ros, overrides)

    @classmethod
    def code(cls, volts):
        """Return the converter code of ``volts``."""
        return round(volts / cls.LSB)

    def valve_code(self):
        """Return the code the driver last wrote to the DAC."""
        return read_fake_raw(self.dac)

    def set_potentiometer(self, code):
        """Make the ADC read ``code`` from now on."""
        set_fake_raw(self.adc, code)


class SerialRig(DriverRig):
    """The driver on the serial backend, the board emulator (a thread here) on a pty.

    The driver does not wait for the board's acknowledgement of a command, so
    :meth:`command` gives the board's thread a moment to have applied the last one.
    """

    settle = 0.02

    def __init__(self, ros, board, activate=True, **params):
        from pneumatic_servo_sim.hil_emulator import HilEmulator
        self.board = board
        self.emulator = HilEmulator(board)
        port = self.emulator.start()
        # Generous I/O timeout: the emulator shares this process (and a loaded machine).
        overrides = {'backend': 'serial', 'serial.port': port, 'serial.timeout': 0.1,
                     'serial.board_watchdog': 0.5, 'command_timeout': 0.1}
        overrides.update(params)
        try:
            super().__init__(ros, overrides, activate=activate)
        except BaseException:
            self.emulator.stop()
            raise

    def close(self):
        super().close()
        self.emulator.stop()


def start_driver_process(ros, ns, params):
    """``rig_driver`` as a process of its own in ``ns`` on ``ros``'s domain (stderr piped)."""
    args = [arg for name, value in params.items() for arg in ('-p', f'{name}:={value}')]
    return subprocess.Popen(
        [sys.executable, '-m', 'pneumatic_servo_sim.hardware_node', '--ros-args',
         '-r', f'__ns:={ns}', *args],
        env=dict(os.environ, ROS_DOMAIN_ID=str(ros.domain_id)),
        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)


def glitch_once(rig, volts=9.0, glitch=0.15, before=0.1, after=1.0):
    """
    Command ``volts`` every 10 ms, lose the link both ways for ``glitch`` s, command on.

    The link comes back after ``glitch`` s and once the driver has latched its fault (at
    most 2 s): a loaded machine can starve the driver's thread for most of the glitch, and
    a glitch shorter than ``io.max_consecutive_errors`` failed frames tests nothing (two
    lost frames were not enough beside two CPU hogs: no fault latched).

    Returns (seconds from the glitch's start to the valve's centring, or None when it was
    not centred, and the driver's fault reason). The board's valve history says when.
    """
    board = rig.board
    start = time.monotonic()
    t0 = None
    t_up = None
    while t_up is None or time.monotonic() < t_up + after:
        now = time.monotonic()
        if t0 is None and now >= start + before:
            board.link_down, t0 = True, time.monotonic()
        elif (t0 is not None and board.link_down and now >= t0 + glitch
              and (rig.driver.fault_reason or now >= t0 + 2.0)):
            board.link_down, t_up = False, now
        cmd = ValveCommand(voltage=volts, u=volts - ValveCommand.CENTRE)
        cmd.header.stamp = rig.meas[-1].header.stamp
        rig.pub.publish(cmd)
        rig.ros.spin_for(0.01)
    board.link_down = False
    board.advance()
    centred = [t for t, v in list(board.history) if t >= t0 and v == board.centre]
    return (centred[0] - t0 if centred else None), rig.driver.fault_reason


def recover(rig, timeout=10.0):
    """Deactivate, reset the fault (again once sampling resumed), activate; True when done."""
    assert rig.transition('deactivate')
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if rig.call('reset_fault').success:
            break
        rig.ros.spin_for(0.05)
    else:
        return False
    if not rig.transition('activate'):
        return False
    n = len(rig.meas)
    return rig.ros.spin_until(lambda: len(rig.meas) > n + 2, timeout=timeout)


#: The glitch test's driver settings: board watchdog 0.5 s; 9 V within the envelope (a
#: test's choice, the default is +-2 V) and soft limits at the end stops, so that only the
#: glitch latches the fault; a 30 ms serial timeout (3 failed reads latch in about 0.1 s).
GLITCH_PARAMS = {'serial.board_watchdog': 0.5, 'serial.timeout': 0.03, 'safety.u_max': 4.0,
                 'safety.position_min': -1.0, 'safety.position_max': 1.0,
                 'limits.position_min': -1.0, 'limits.position_max': 1.0,
                 'command_timeout': 0.2}

"""
Watch and tune a composed run from the Foxglove app: a Foxglove WebSocket server in the process.

    with ComposedGraph(graph.SIMULATED, params) as run:
        live = attach(run, port=8765)          # before the run spins
        run.spin()                             # destroying the run stops the server

Built on Foxglove's Python SDK (``foxglove-sdk``, pip; optional). What the server offers:

- **Channels**: every loop and analysis topic the run's nodes publish (``graph.LOOP_TOPIC_TYPES``),
  under its resolved name, ``cdr`` encoding, the type's ``ros2msg`` definition as its schema
  (what rosbag2 stores in an MCAP file). Messages come from the same in-process taps the
  recorder uses (``publisher_tap``): nothing extra travels over DDS, and the loop's thread
  only hands the CDR bytes to the SDK (about 0.2 us without a subscribed client), which
  queues them per client and sends them from its own threads. A client that reads too
  slowly loses the oldest data messages (``backlog`` per client), never the loop's time.
  Each message's log time is its header stamp: sim time in lockstep, the wall clock in real
  time. In real time every message goes out. In lockstep, where sim time runs 40-60 times
  faster than anyone can watch, each channel is thinned to at most ``lockstep_rate_hz``
  messages per second of wall time (default 30: a smooth plot; 0: every message), which
  keeps the server's and the client's work, on the cores the loop shares, bounded whatever
  the real-time factor; the bag (``--record``) keeps every message.
- **Time**: the server's time, broadcast 20 times a second: the newest stamp seen on sim
  time (lockstep), the wall clock otherwise.
- **Parameters**: the tuned nodes' parameters (the controller's, and the rig driver's on the
  rig) under foxglove_bridge's names (``/absmc_controller.gains.c1``: ``foxglove_params``).
  They are read through the nodes' own ``list_parameters``/``get_parameters`` services and
  set through ``set_parameters_atomically``, so the node's validation (Theorem 1 included),
  atomicity, bumpless transfer and refusals apply unchanged; a refusal reaches the app as a
  status message with the node's reason, and the values it gets back are those in force.
  Changes made elsewhere (``ros2 param set``) reach subscribed clients from
  ``/parameter_events``.
- **Services**: ``~/reset_fault`` and ``~/reset_estimates`` (std_srvs/Trigger) of the tuned
  nodes that have them, called through the ROS services.

Threads: the SDK calls the listener from its own threads; a call to a node's service from
there is answered by the run's executor, waited for at most ``SERVICE_TIMEOUT_S``. Anything
sent to clients outside the data path (parameter updates, status messages, time) goes
through one worker thread, so that the executor's thread never waits on the server.
"""

import collections
import struct
import threading
import time

from pneumatic_servo_bringup import foxglove_params, publisher_tap
from pneumatic_servo_bringup.foxglove_cli import DEFAULT_HOST, DEFAULT_PORT
from pneumatic_servo_bringup.graph import CONTROLLER, LOOP_TOPIC_TYPES, RIG_DRIVER
from rcl_interfaces.msg import ParameterEvent, ParameterType as RosType
from rcl_interfaces.srv import GetParameters, ListParameters, SetParametersAtomically
from rclpy.node import Node
from rclpy.qos import qos_profile_parameter_events
from rclpy.serialization import serialize_message
from std_srvs.srv import Trigger

#: The SDK release this is written and tested against (tools/requirements-extra.txt).
FOXGLOVE_SDK = 'foxglove-sdk==0.30.3'
#: Nodes whose parameters and reset services are offered, when the run has them.
TUNED = (CONTROLLER.name, RIG_DRIVER.name)
RESET_SERVICES = ('reset_fault', 'reset_estimates')
#: Topics the nodes publish only when someone listens (``get_subscription_count``).
BUILT_FOR_LISTENERS = ('controller_state', 'tracking_error', 'plant_state')
#: s: longest wait for a node's service answering a client's request.
SERVICE_TIMEOUT_S = 2.0
#: On sim time, most messages per channel per second of wall time (see the module).
LOCKSTEP_RATE_HZ = 30.0
#: s: longest wait for the server to stop when the run ends.
STOP_TIMEOUT_S = 1.0
#: s between two broadcasts of the server's time.
TIME_PERIOD_S = 0.05
_STAMP = struct.Struct('<iI')  # std_msgs/Header's stamp, right after the 4-byte CDR header
_TRIGGER_REQUEST = ''
_TRIGGER_RESPONSE = 'bool success\nstring message\n'


def import_foxglove():
    """Return the ``foxglove`` module; RuntimeError in one line saying how to install it."""
    try:
        import foxglove
        import foxglove.websocket  # noqa: F401 - the server's API
    except ImportError:
        raise RuntimeError(f'--foxglove needs the Python module foxglove: install it (pip '
                           f'install {FOXGLOVE_SDK})') from None
    return foxglove


def attach(run, port=DEFAULT_PORT, host=DEFAULT_HOST, backlog=1024,
           lockstep_rate_hz=LOCKSTEP_RATE_HZ):
    """Start a server for a composed run (``graph_runner.ComposedGraph``); return its node."""
    live = FoxgloveLive(run.context, list(run.nodes.values()), sim_time=run.graph.sim_time,
                        port=port, host=host, backlog=backlog, namespace=run.namespace,
                        lockstep_rate_hz=lockstep_rate_hz)
    print(f'Foxglove: ws://{host}:{live.port} (Foxglove app: Open connection, Foxglove '
          'WebSocket, this URL; layouts in pneumatic_servo_bringup/config/)', flush=True)
    return run.add(live)


class FoxgloveLive(Node):
    """
    The Foxglove WebSocket server of one composed run, as a node of the run (see the module).

    Args:
        context: the run's rclpy context.
        nodes: the run's nodes (tapped; the tuned ones among them offered for tuning).
        sim_time: the run is on sim time (server time: the newest stamp), else wall time.
        port: TCP port (0: any free one; ``port`` then tells which).
        host: address to bind (default: localhost only).
        backlog: messages queued per client before the oldest data message is dropped.
        lockstep_rate_hz: on sim time, most messages per channel per second of wall time
            (0: all).
    """

    def __init__(self, context, nodes, *, sim_time, port=DEFAULT_PORT, host=DEFAULT_HOST,
                 backlog=1024, namespace=None, lockstep_rate_hz=LOCKSTEP_RATE_HZ):
        fox = import_foxglove()
        super().__init__('foxglove_live', context=context, namespace=namespace,
                         start_parameter_services=False, enable_rosout=False)
        self._fox = fox
        self._sim_time = sim_time
        self._min_gap_ns = int(1e9 / lockstep_rate_hz) if sim_time and lockstep_rate_hz else 0
        self._latest_ns = [0]  # newest header stamp seen (sim time)
        self._outbox = collections.deque()  # (method name, args) for the worker thread
        self._lock = threading.Lock()  # one client request at a time
        self._types = {}  # foxglove name -> ROS parameter type, as last read
        self._subscribed = set()  # parameter names clients want updates of
        self._fox_context = fox.Context()
        self._channels = {}
        self._taps = []
        self._tap(nodes)
        self._tuned = {}  # node fqn -> {'list', 'get', 'set': clients}
        services = []
        for node in nodes:
            if node.get_name() in TUNED:
                services += self._offer(node)
        self.create_subscription(ParameterEvent, '/parameter_events', self._on_parameter_event,
                                 qos_profile_parameter_events)
        ws = fox.websocket
        try:
            self.server = fox.start_server(
                name='pneumatic_servo', host=host, port=int(port), context=self._fox_context,
                capabilities=[ws.Capability.Time, ws.Capability.Parameters,
                              ws.Capability.Services],
                server_listener=_Listener(self), supported_encodings=['cdr'],
                services=services, message_backlog_size=int(backlog))
        except Exception as exc:  # noqa: B902 - the SDK's error for a port in use, ...
            self._untap()
            super().destroy_node()
            raise RuntimeError(f'--foxglove: cannot serve on {host}:{port}: {exc}') from None
        self.port = self.server.port
        self._stop = threading.Event()
        self._worker = threading.Thread(target=self._work, name='foxglove_live', daemon=True)
        self._worker.start()
        self.get_logger().info(f'Foxglove WebSocket server on ws://{host}:{self.port}: '
                               f'{len(self._channels)} topics, {len(self._tuned)} tuned nodes')

    # -- data ---------------------------------------------------------------------------------
    def _tap(self, nodes):
        from pneumatic_servo_bringup.typestore import project_typestore
        store = project_typestore()
        fox = self._fox
        for node in nodes:
            for pub in list(node.publishers):
                topic = pub.topic_name
                type_name = LOOP_TOPIC_TYPES.get(topic.rsplit('/', 1)[-1])
                if type_name is None or topic in self._channels:
                    continue
                schema = fox.Schema(name=type_name, encoding='ros2msg',
                                    data=store.generate_msgdef(type_name, ros_version=2)[0]
                                    .encode())
                channel = fox.Channel(topic, schema=schema, message_encoding='cdr',
                                      context=self._fox_context)
                self._channels[topic] = channel
                sink = _Sink(channel.base, self._latest_ns, self._min_gap_ns)
                # The nodes build these only for a listener: asked for only while a client
                # is subscribed and the channel's next message is due. The others are
                # published anyway (and must not look like one more subscriber to the
                # plant's start gate).
                wanted = sink.wanted if topic.rsplit('/', 1)[-1] in BUILT_FOR_LISTENERS \
                    else _never
                self._taps.append((pub, publisher_tap.install(pub, sink, topic,
                                                              wanted=wanted)))

    @property
    def topics(self):
        """Return the topics offered as channels."""
        return sorted(self._channels)

    def now_ns(self):
        """Return the server's time, ns: the newest stamp on sim time, else the wall clock."""
        return self._latest_ns[0] if self._sim_time else time.time_ns()

    # -- parameters and services --------------------------------------------------------------
    def _offer(self, node):
        """Make the clients of a tuned node's services; return its reset services for the SDK."""
        fqn = node.get_fully_qualified_name()
        self._tuned[fqn] = {
            'list': self.create_client(ListParameters, f'{fqn}/list_parameters'),
            'get': self.create_client(GetParameters, f'{fqn}/get_parameters'),
            'set': self.create_client(SetParametersAtomically,
                                      f'{fqn}/set_parameters_atomically'),
        }
        fox = self._fox
        own = {node.resolve_service_name(srv.srv_name) for srv in node.services}
        offered = []
        for short in RESET_SERVICES:
            name = f'{fqn}/{short}'
            if name not in own:
                continue
            client = self.create_client(Trigger, name)

            def schema(suffix, text):
                return fox.MessageSchema(encoding='cdr', schema=fox.Schema(
                    name=f'std_srvs/srv/Trigger_{suffix}', encoding='ros2msg',
                    data=text.encode()))
            offered.append(fox.Service(
                name, handler=self._trigger_handler(client),
                schema=fox.ServiceSchema('std_srvs/srv/Trigger',
                                         request=schema('Request', _TRIGGER_REQUEST),
                                         response=schema('Response', _TRIGGER_RESPONSE))))
        return offered

    def _trigger_handler(self, client):
        def handle(request):  # the payload of an empty request is not read
            return serialize_message(self._call(client, Trigger.Request()))
        return handle

    def _call(self, client, request):
        """Call a node's service from an SDK thread; wait for the executor's answer."""
        done = threading.Event()
        future = client.call_async(request)
        future.add_done_callback(lambda _: done.set())
        if not done.wait(SERVICE_TIMEOUT_S):
            client.remove_pending_request(future)
            raise TimeoutError(f'{client.srv_name} did not answer within '
                               f'{SERVICE_TIMEOUT_S:g} s (is the run still going?)')
        return future.result()

    def get_parameters(self, names=()):
        """Return the ``foxglove.Parameter`` of these names (all of the tuned nodes' if empty)."""
        wanted = {}
        for fox_name in names:
            try:
                fqn, name = foxglove_params.split_name(fox_name)
            except ValueError:
                continue
            if fqn in self._tuned:
                wanted.setdefault(fqn, []).append(name)
        if not names:
            for fqn, clients in self._tuned.items():
                listed = self._call(clients['list'], ListParameters.Request())
                wanted[fqn] = sorted(listed.result.names)
        out = []
        for fqn, short in wanted.items():
            request = GetParameters.Request(names=short)
            values = self._call(self._tuned[fqn]['get'], request).values
            for name, value in zip(short, values):
                fox_name = foxglove_params.full_name(fqn, name)
                self._types[fox_name] = value.type
                out.append(foxglove_params.to_foxglove(self._fox, fox_name, value))
        return out

    def set_parameters(self, parameters):
        """
        Set parameters through each node's ``set_parameters_atomically``; return them as now.

        One atomic set per node. A refused set (the node's reason, or a value of the wrong
        type) is sent to the clients as a warning status; the values returned are those in
        force afterwards either way.
        """
        by_node, names = {}, []
        for param in parameters:
            names.append(param.name)
            try:
                fqn, _ = foxglove_params.split_name(param.name)
                if fqn not in self._tuned:
                    raise ValueError(f'{param.name}: {fqn} is not a node offered for tuning')
                if param.name not in self._types:
                    self.get_parameters([param.name])
                kind = self._types.get(param.name)
                if kind in (None, RosType.PARAMETER_NOT_SET):
                    raise ValueError(f'{param.name}: no such parameter')
                msg = foxglove_params.from_foxglove(param.name, param.get_value(), kind)
            except ValueError as exc:
                self.status(f'refused: {exc}')
                continue
            by_node.setdefault(fqn, []).append(msg)
        for fqn, msgs in by_node.items():
            request = SetParametersAtomically.Request(parameters=msgs)
            result = self._call(self._tuned[fqn]['set'], request).result
            if not result.successful:
                changed = ', '.join(m.name for m in msgs)
                self.status(f'{fqn} refused {changed}: {result.reason}')
        return self.get_parameters(names) if names else []

    def status(self, message, level='Warning'):
        """Send a status message to every client (from the worker thread)."""
        self._outbox.append(('publish_status', (message, getattr(
            self._fox.StatusLevel, level))))

    def _on_parameter_event(self, event):  # the executor's thread: only queue
        prefix = event.node
        if prefix not in self._tuned:
            return
        changed = [(foxglove_params.full_name(prefix, p.name), p.value)
                   for p in list(event.new_parameters) + list(event.changed_parameters)]
        wanted = [foxglove_params.to_foxglove(self._fox, name, value)
                  for name, value in changed if name in self._subscribed]
        if wanted:
            self._outbox.append(('publish_parameter_values', (wanted,)))

    # -- the worker thread ---------------------------------------------------------------------
    def _work(self):
        while not self._stop.wait(TIME_PERIOD_S):
            try:
                now = self.now_ns()
                if now:  # on sim time: once the first message has come
                    self.server.broadcast_time(now)
                while self._outbox:
                    method, args = self._outbox.popleft()
                    getattr(self.server, method)(*args)
            except Exception as exc:  # noqa: B902 - a client's trouble never ends the run
                self.get_logger().warning(f'Foxglove server: {exc}', throttle_duration_sec=5.0)

    def _untap(self):
        for pub, tap in self._taps:
            publisher_tap.remove(pub, tap)
        self._taps = []

    def close(self):
        """Untap the publishers, stop the server and its thread (idempotent)."""
        self._untap()
        if not self._stop.is_set():
            self._stop.set()
            self._worker.join(1.0)
            for channel in self._channels.values():
                channel.close()
            # The SDK's stop waits for each client's close handshake, which a client that
            # does not read (a full TCP window) never completes: at most STOP_TIMEOUT_S here,
            # the rest in a daemon thread.
            stopping = threading.Thread(target=self.server.stop, name='foxglove_stop',
                                        daemon=True)
            stopping.start()
            stopping.join(STOP_TIMEOUT_S)

    def destroy_node(self):
        """Stop the server first (its threads call this node's clients)."""
        self.close()
        return super().destroy_node()


def _never():
    return False


class _Sink:
    """
    A tap's append: hand a message's CDR to its channel, logged at its header stamp.

    With ``min_gap_ns``, a message that comes less than that (steady clock) after the last
    one sent is not sent. ``wanted()``: a client is subscribed and the next message is due.
    """

    __slots__ = ('_log', '_has_sinks', '_latest', '_gap', '_due')

    def __init__(self, base, latest, min_gap_ns=0):
        self._log = base.log
        self._has_sinks = base.has_sinks
        self._latest = latest
        self._gap = min_gap_ns
        self._due = 0

    def wanted(self):
        return self._has_sinks() and (not self._gap or time.monotonic_ns() >= self._due)

    def __call__(self, item):
        try:
            cdr = item[1]
            sec, nanosec = _STAMP.unpack_from(cdr, 4)
            stamp = sec * 1_000_000_000 + nanosec
            self._latest[0] = stamp
            if self._gap:
                now = time.monotonic_ns()
                if now < self._due:
                    return
                self._due = now + self._gap
            self._log(cdr, stamp)
        except Exception:  # noqa: B902 - never the loop's failure
            pass


def _ignore(*_args, **_kwargs):
    return None


class _Listener:
    """The SDK's server listener: the Parameters capability, handled by the node."""

    def __init__(self, live):
        self._live = live

    def __getattr__(self, name):  # the SDK's other callbacks (subscribe, ...): nothing to do
        if name.startswith('on_'):
            return _ignore
        raise AttributeError(name)

    def on_get_parameters(self, client, param_names, request_id=None):
        with self._live._lock:
            try:
                return self._live.get_parameters(list(param_names))
            except Exception as exc:  # noqa: B902 - said to the app, not raised into the SDK
                self._live.status(f'parameters not read: {exc}')
                return []

    def on_set_parameters(self, client, parameters, request_id=None):
        with self._live._lock:
            try:
                return self._live.set_parameters(list(parameters))
            except Exception as exc:  # noqa: B902
                self._live.status(f'parameters not set: {exc}')
                return []

    def on_parameters_subscribe(self, param_names):
        self._live._subscribed.update(param_names)

    def on_parameters_unsubscribe(self, param_names):
        self._live._subscribed.difference_update(param_names)

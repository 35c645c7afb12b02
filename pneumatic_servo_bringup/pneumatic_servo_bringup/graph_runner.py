"""
The composed-graph runner: a graph's nodes on one executor in this process, start to end.

    with ComposedGraph(graph.SIMULATED, params, domain_id=7) as run:
        recorder = run.add(make_recorder(run.context, bag_dir))     # optional extra nodes
        if not run.spin(hooks=[(300, change_gain)], timeout=600.0):
            raise RuntimeError('not done')
        run.spin_while(lambda: evaluator.samples < run.plant.k, 5.0)

One rclpy context of its own (so that several runs can follow one another, or run beside
other graphs, in one process); the graph's nodes built in start order with their parameters
from a node-keyed tree, as a component container would hold them; one executor (rclpy's
events executor by default); on a plant side that publishes ``/clock``, one /clock
subscription shared by all the nodes (``ros.runner.share_sim_time``); spinning until the
plant side's run is done; then, on every way out, the nodes destroyed (extra nodes first, then
the graph's, plant side first) and the context shut down. Managed (lifecycle) nodes, the rig
driver, are configured and activated when the run starts (``bring_up``), as ``ros2 lifecycle
set NODE configure`` and ``activate`` would; a refused transition ends the run with its
reason before anything spins. With ``handle_signals`` SIGINT and SIGTERM end the spin within
a quarter second (nodes with threads of their own are told at once, ``request_stop``); the
nodes are then destroyed before the context goes, so that no callback fails on a closed
context.

The experiment runner (simulator, lockstep) and the rig runner (rig driver, real time) are
thin wrappers of this: what differs (a recorder, result figures, scheduling, the valve) is
theirs.
"""

import pathlib
import signal
import time

from pneumatic_servo_control.ros.raw_subscription import log_dropped
from pneumatic_servo_control.ros.runner import make_executor, share_sim_time
from pneumatic_servo_control.schema import tree
import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.context import Context
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.task import Future

#: s of wall time between the spin's checks (a signal, the timeout, progress).
SLICE_S = 0.25


def params_file_args(params_files):
    """Return the ROS arguments that hand parameter files to rcl (a later file wins)."""
    args = []
    for path in params_files or ():
        args += ['--params-file', str(path)]
    return ['--ros-args'] + args if args else []


def file_parameters(params_files, node_names, namespace=None, domain_id=None):
    """
    Return what parameter files give each node, resolved by rcl itself (node-keyed).

    rcl matches a file's keys to a node (``node:``, ``/node:``, ``/**:``, ``/ns/node:``,
    wildcards, ``ros2 param dump`` output) when the node is created: each node is created
    once, without services, in a private context with the files as its arguments, and its
    overrides read. Raises FileNotFoundError naming a file that does not exist.
    """
    for path in params_files or ():
        if not pathlib.Path(path).is_file():
            raise FileNotFoundError(f'parameter file {path} does not exist')
    if not params_files:
        return {}
    context = Context()
    kwargs = {} if domain_id is None else {'domain_id': int(domain_id)}
    rclpy.init(context=context, args=['--ros-args', '--disable-rosout-logs'], **kwargs)
    out = {}
    try:
        for name in node_names:
            node = Node(name, namespace=namespace, context=context,
                        cli_args=params_file_args(params_files), use_global_arguments=False,
                        start_parameter_services=False, enable_rosout=False)
            try:
                values = {key: p.value for key, p in node._parameter_overrides.items()}
            finally:
                node.destroy_node()
            if values:
                out[name] = {'ros__parameters': tree.nest(values)}
    except RuntimeError as exc:  # rclpy's RCLError: a file rcl cannot parse
        first = str(exc).strip().splitlines()[0]
        raise ValueError(f'parameter files {", ".join(map(str, params_files))}: {first}') \
            from None
    finally:
        rclpy.try_shutdown(context=context)
    return out


def node_overrides(params, node_name, given=None):
    """
    Return the rclpy `Parameter` overrides of one node from a node-keyed tree.

    ``given``: what the node's parameter files give it (``file_parameters``); a value the
    files already give is left to rcl, which hands it to the node from the files.
    """
    from_files = tree.node_parameters(given or {}, node_name)
    return [Parameter(name, value=value)
            for name, value in tree.node_parameters(params, node_name).items()
            if not (name in from_files and from_files[name] == value)]


def bring_up(nodes):
    """Configure, then activate, each managed (lifecycle) node; RuntimeError with the reason."""
    from lifecycle_msgs.msg import State
    from rclpy.lifecycle import LifecycleNode
    for node in nodes:
        if not isinstance(node, LifecycleNode):
            continue
        for transition, wanted in (('configure', State.PRIMARY_STATE_INACTIVE),
                                   ('activate', State.PRIMARY_STATE_ACTIVE)):
            getattr(node, f'trigger_{transition}')()
            if node._state_machine.current_state[0] != wanted:
                reason = getattr(node, 'refusal', '') or 'refused'
                raise RuntimeError(f'{node.get_name()}: {transition} failed: {reason}')


def make_nodes(graph_nodes, params, context, namespace=None, into=None, params_files=(),
               given=None):
    """
    Build the nodes (``graph.GraphNode``) in order; return {name: node}.

    ``into``: the dict to fill, so that a caller can destroy the nodes already built when a
    constructor raises. ``params_files`` go to every node's rcl arguments (``--params-file``,
    as ``ros2 run`` gives them); ``params`` overrides what they give except where ``given``
    (``file_parameters`` of the same files) holds the same value.
    """
    nodes = {} if into is None else into
    extra = {} if namespace is None else {'namespace': namespace}
    cli_args = params_file_args(params_files)
    if cli_args:
        extra.update(cli_args=cli_args)
    for spec in graph_nodes:
        nodes[spec.name] = spec.load_class()(
            context=context, parameter_overrides=node_overrides(params, spec.name, given),
            **extra)
    return nodes


class ComposedGraph:
    """
    One run of a graph (``graph.Graph``) composed in this process; a context manager.

    Args:
        graph: which nodes, in start order (the plant side last), and whether on sim time.
        params: node-keyed parameter tree of the run.
        domain_id: ROS_DOMAIN_ID of the run's context (None: the environment's).
        namespace: namespace of every node (None: the root).
        executor_kind: 'events' (default) or 'single' (``ros.runner.make_executor``).
        share_clock: on sim time, one /clock subscription for all the nodes.
        params_files: parameter files handed to every node's rcl arguments; ``params`` wins
            over them except where ``given`` (their ``file_parameters``; resolved here when
            None) holds the same value.
        handle_signals: SIGINT/SIGTERM end the run cleanly (main thread only); the previous
            handlers are restored at exit.
    """

    def __init__(self, graph, params, *, domain_id=None, namespace=None, executor_kind='events',
                 share_clock=True, handle_signals=False, params_files=(), given=None):
        self.graph = graph
        self.params = params
        self.params_files = tuple(params_files or ())
        self.given = given
        self.domain_id = domain_id
        self.namespace = namespace
        self.executor_kind = executor_kind
        self.share_clock = share_clock
        self.handle_signals = handle_signals
        self.context = None
        self.executor = None
        self.nodes = {}  # the graph's nodes by name, in start order
        self.extras = []  # nodes added to the run (a recorder)
        #: True once SIGINT or SIGTERM stopped the run (``handle_signals``).
        self.stopped_by_signal = False
        self._previous_handlers = {}

    @property
    def plant(self):
        """Return the plant side's node (its ``k``, ``done`` and ``done_future`` drive the run)."""
        return self.nodes[self.graph.plant_node.name]

    def __enter__(self):
        if self.params_files and self.given is None:
            self.given = file_parameters(self.params_files, self.graph.names(),
                                         self.namespace, self.domain_id)
        self.context = Context()
        init_kwargs = {'context': self.context,
                       'args': ['--ros-args', '--disable-rosout-logs']}
        if self.domain_id is not None:
            init_kwargs['domain_id'] = int(self.domain_id)
        rclpy.init(**init_kwargs)
        try:
            if self.handle_signals:
                for signum in (signal.SIGINT, signal.SIGTERM):
                    self._previous_handlers[signum] = signal.signal(signum, self._stop)
            make_nodes(self.graph.nodes, self.params, self.context, self.namespace,
                       into=self.nodes, params_files=self.params_files, given=self.given)
        except BaseException:
            self.__exit__(None, None, None)
            raise
        return self

    def _stop(self, signum, _frame):
        self.stopped_by_signal = True
        # Nodes with threads of their own (the rig driver's sampling thread) stop at once;
        # the spin ends within one slice, and the context goes only when the nodes are
        # destroyed, so that no callback still running fails on a closed context.
        for node in list(self.nodes.values()) + self.extras:
            request_stop = getattr(node, 'request_stop', None)
            if request_stop is not None:
                request_stop()
        if self.executor is None:  # not spinning yet: nothing else will notice the flag
            rclpy.try_shutdown(context=self.context)

    def add(self, node):
        """Add a node of this context to the run (before it starts spinning); return it."""
        self.extras.append(node)
        return node

    def start(self):
        """
        Share sim time, bring managed nodes up and put every node on the executor (once).

        Returns the executor.
        """
        if self.executor is None:
            everything = list(self.nodes.values()) + self.extras
            if self.share_clock and self.graph.sim_time:
                share_sim_time(everything)
            bring_up(everything)
            self.executor = make_executor(self.context, kind=self.executor_kind)
            for node in everything:
                self.executor.add_node(node)
        return self.executor

    def spin(self, hooks=(), timeout=None, on_progress=None):
        """
        Spin until the plant side's run is done, a signal stops it, or `timeout` (s).

        ``hooks``: [(k, fn(nodes))], each called once from the spinning thread as soon as the
        plant side has reached step (sample) k. ``on_progress(k)``: called with the plant
        side's step about every quarter second. Returns whether the run is done.
        """
        executor = self.start()
        plant, context = self.plant, self.context
        deadline = None if timeout is None else time.monotonic() + timeout
        pending = sorted(hooks, key=lambda hook: hook[0])

        def going():
            return not plant.done and context.ok() and not self.stopped_by_signal and (
                deadline is None or time.monotonic() < deadline)

        # The events executor's own timeout is not kept while callbacks keep coming (a
        # lockstep run): each slice ends on a future that a steady timer (every quarter
        # second) or the end of the run completes.
        wake = {'future': Future()}

        def end_slice(*_):
            if not wake['future'].done():
                wake['future'].set_result(True)

        plant.done_future.add_done_callback(end_slice)
        timer = plant.create_timer(SLICE_S, end_slice,
                                   clock=Clock(clock_type=ClockType.STEADY_TIME))
        try:
            while going():
                if pending:  # step by step, to call each hook at its step
                    executor.spin_once(timeout_sec=0.01)
                    while pending and plant.k >= pending[0][0]:
                        pending.pop(0)[1](self.nodes)
                else:  # in slices: the executor runs many callbacks per call
                    wake['future'] = Future()
                    executor.spin_until_future_complete(wake['future'], timeout_sec=SLICE_S)
                if on_progress is not None:
                    on_progress(plant.k)
        except Exception as exc:  # noqa: B902
            # After SIGINT/SIGTERM shut the context down, a callback already queued may still
            # run and fail to publish on the closed context: that is the stop, not an error.
            if not (self.stopped_by_signal and (isinstance(exc, ExternalShutdownException)
                                                or not context.ok())):
                raise
        finally:
            plant.destroy_timer(timer)
        return plant.done

    def spin_while(self, condition, seconds):
        """Spin while ``condition()`` holds, at most `seconds` of wall time (the last messages)."""
        executor = self.start()
        deadline = time.monotonic() + seconds
        while self.context.ok() and not self.stopped_by_signal and condition() \
                and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.01)

    def __exit__(self, exc_type, exc, tb):
        try:
            for node in reversed(self.extras):
                node.destroy_node()
            for node in reversed(list(self.nodes.values())):
                log_dropped(node)
                node.destroy_node()
        finally:
            rclpy.try_shutdown(context=self.context)
            for signum, handler in self._previous_handlers.items():
                signal.signal(signum, handler)
            self._previous_handlers = {}
        return False

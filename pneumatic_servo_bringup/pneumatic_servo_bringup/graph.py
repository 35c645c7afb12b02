"""
The closed loop's graph, described once: its nodes, their classes and executables, sim time.

    plant side --measurement--> reference_generator, absmc_controller, rmse_evaluator
    reference_generator --reference--> absmc_controller, rmse_evaluator
    absmc_controller --valve_command--> plant side

The control side (reference generator, controller, evaluator) is the same on every plant; the
plant side is the simulator (lockstep sim time: it owns ``/clock`` and the control side
follows it) or the rig driver (real time: every node on the wall clock). Each node has one
name, which is also its key in the node-keyed parameter files; it runs either composed in one
process (its class, built by ``graph_runner``) or as the installed executable (``ros2 run
<package> <executable>``, the experiment's processes mode and the launch file).

Used by the experiment runner, the rig runner, the launch file and the tests. Plain data with
no imports of ROS or of the nodes, so that ``ros2 launch`` can read it; ``load_class`` imports
a node's module when it is built.
"""

import importlib
from typing import NamedTuple


#: The loop's topics and their types (relative names resolve in a node's namespace): what
#: the recorder records by default and what the bag tools analyse.
LOOP_TOPIC_TYPES = {
    'measurement': 'pneumatic_servo_msgs/msg/Measurement',
    'reference': 'pneumatic_servo_msgs/msg/Reference',
    'valve_command': 'pneumatic_servo_msgs/msg/ValveCommand',
    'controller_state': 'pneumatic_servo_msgs/msg/ControllerState',
    'tracking_error': 'pneumatic_servo_msgs/msg/TrackingError',
    'plant_state': 'pneumatic_servo_msgs/msg/PlantState',
}


class GraphNode(NamedTuple):
    """One node of the graph."""

    #: Node name, and its key in the node-keyed parameter files.
    name: str
    #: ROS package of its executable.
    package: str
    #: The installed console script (``ros2 run package executable``).
    executable: str
    #: ``module:Class`` of the node class, for composing it in one process.
    node_class: str
    #: True when it takes its time from ``/clock`` on a plant side that publishes one.
    follows_clock: bool
    #: Module of the console script when it is not the node's module (the recorder's
    #: command line lives beside it; ``python -m`` of the node's module still runs it).
    script_module: str = ''

    @property
    def module(self):
        """Return the Python module of the node (``python -m`` runs it as the executable does)."""
        return self.node_class.partition(':')[0]

    def load_class(self):
        """Import and return the node class."""
        module, _, name = self.node_class.partition(':')
        return getattr(importlib.import_module(module), name)


class Graph(NamedTuple):
    """The loop on one plant side: its nodes in start order, the plant side last."""

    #: Which plant side: 'simulator' or 'rig'.
    plant: str
    #: The nodes in start order; the plant side last, so that it finds the others subscribed
    #: (and, on the rig, because the driver's sampling thread starts in its constructor).
    nodes: tuple
    #: True when the plant side publishes ``/clock`` (lockstep sim time).
    sim_time: bool

    @property
    def plant_node(self):
        """Return the plant side's node."""
        return self.nodes[-1]

    def names(self):
        """Return the node names in start order."""
        return [node.name for node in self.nodes]

    def uses_sim_time(self, node):
        """Return the node's ``use_sim_time`` on this plant side."""
        return self.sim_time and node.follows_clock


REFERENCE = GraphNode('reference_generator', 'pneumatic_servo_control', 'reference_generator',
                      'pneumatic_servo_control.reference_node:ReferenceGenerator', True)
CONTROLLER = GraphNode('absmc_controller', 'pneumatic_servo_control', 'absmc_controller',
                       'pneumatic_servo_control.controller_node:AbsmcControllerNode', True)
EVALUATOR = GraphNode('rmse_evaluator', 'pneumatic_servo_control', 'rmse_evaluator',
                      'pneumatic_servo_control.evaluator_node:RmseEvaluator', True)
SIMULATOR = GraphNode('plant_simulator', 'pneumatic_servo_sim', 'plant_simulator',
                      'pneumatic_servo_sim.plant_node:PlantSimulator', False)
RIG_DRIVER = GraphNode('rig_driver', 'pneumatic_servo_sim', 'rig_driver',
                       'pneumatic_servo_sim.hardware_node:RigDriver', False)
#: The bag recorder: not part of the loop; the experiment runner adds it to record a run.
RECORDER = GraphNode('bag_recorder', 'pneumatic_servo_bringup', 'record',
                     'pneumatic_servo_bringup.recorder:BagRecorder', True,
                     'pneumatic_servo_bringup.record_cli')

#: The nodes that are the same on every plant side, in start order.
CONTROL_SIDE = (REFERENCE, CONTROLLER, EVALUATOR)
SIMULATED = Graph('simulator', CONTROL_SIDE + (SIMULATOR,), sim_time=True)
RIG = Graph('rig', CONTROL_SIDE + (RIG_DRIVER,), sim_time=False)
#: The graph of each plant side, by the launch file's ``plant`` argument.
GRAPHS = {graph.plant: graph for graph in (SIMULATED, RIG)}

#: The loop's readers of each control-side node's output, by node name: what the node's start
#: gate (``start.subscribers``, ``ros.start_gate``) waits to have matched before it subscribes
#: to its inputs when the nodes run as separate processes.
OUTPUT_READERS = {
    REFERENCE.name: ('reference', (CONTROLLER.name, EVALUATOR.name)),
    CONTROLLER.name: ('valve_command', ('plant side',)),
    EVALUATOR.name: ('tracking_error', ()),
}


def start_gate_counts(recording=False):
    """
    Return ``{node name: start.subscribers}`` of a graph whose nodes are separate processes.

    A recorder records every output: one more reader of each with ``recording``.
    """
    return {name: len(readers) + bool(recording)
            for name, (_, readers) in OUTPUT_READERS.items()}

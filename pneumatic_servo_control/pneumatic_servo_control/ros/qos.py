"""QoS profiles and well-known topics of the closed loop."""

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy


def loop_qos(depth=1000):
    """
    Return the loop topics' QoS: reliable, keep last `depth` (lockstep must lose nothing).

    The depth is also the writer's history that a lost sample is re-sent from. With 50
    (0.5 s of sim time, about 30 ms of wall time at 15 times real time) a recorder process
    on this loaded 2-core machine lost runs of 7 samples mid-run in about 1 run of 9; with
    1000 (about 0.7 s of wall time) none in 18 runs. (That the writer's history is the cause
    is inferred, from where the losses were.)
    """
    return QoSProfile(depth=depth, reliability=ReliabilityPolicy.RELIABLE,
                      history=HistoryPolicy.KEEP_LAST)


#: Relative topic on which a bag recorder announces (std_msgs/Bool, latched) that it has
#: matched every publisher of the topics it records; a lockstep plant can wait for it.
#: Plumbing between runner and nodes: hidden (a leading underscore), so ``ros2 topic list``
#: shows it only with ``--include-hidden-topics``.
READY_TOPIC = '_recorder_ready'


def ready_qos():
    """Return the ready topic's QoS: reliable, transient local, so a late joiner gets it."""
    return QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                      history=HistoryPolicy.KEEP_LAST,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)


#: Node-private topic on which a node process reports its publishers' matched subscribers
#: (hidden, as READY_TOPIC).
MATCH_REPORT_TOPIC = '~/_publishers_matched'

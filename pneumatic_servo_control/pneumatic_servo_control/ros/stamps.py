"""Stamps and names: builtin_interfaces/Time <-> integer nanoseconds, fully qualified names."""

from builtin_interfaces.msg import Time


def stamp_to_ns(stamp):
    """Convert a builtin_interfaces/Time to integer nanoseconds."""
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def ns_to_stamp(ns, out=None):
    """Integer nanoseconds -> builtin_interfaces/Time (filled in place when `out` is given)."""
    out = out if out is not None else Time()
    out.sec, out.nanosec = divmod(int(ns), 1_000_000_000)
    return out


def fq_node_name(namespace, name):
    """'/ns' + 'node' -> '/ns/node' (the root namespace gives '/node')."""
    return namespace.rstrip('/') + '/' + name

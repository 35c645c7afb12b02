"""
Node-keyed parameter trees, as ROS parameter files hold them.

A tree maps a node name to ``{'ros__parameters': {...}}`` with nested mappings for dotted
names (``gains: {c1: 60.0}`` for ``gains.c1``). These helpers load, merge, flatten and nest
such trees; the runners and the config generator use them and nothing else.
"""

import copy

import yaml


def nest(flat):
    """``{'gains.c1': 1.0}`` -> ``{'gains': {'c1': 1.0}}``."""
    tree = {}
    for name, value in flat.items():
        node = tree
        *parents, leaf = name.split('.')
        for part in parents:
            node = node.setdefault(part, {})
        node[leaf] = value
    return tree


def flatten(tree, prefix=''):
    """``{'gains': {'c1': 1.0}}`` -> ``{'gains.c1': 1.0}`` (the inverse of :func:`nest`)."""
    out = {}
    for key, value in tree.items():
        name = f'{prefix}.{key}' if prefix else str(key)
        if isinstance(value, dict):
            out.update(flatten(value, name))
        else:
            out[name] = value
    return out


def merge(base, extra):
    """Deep-merge the tree ``extra`` into a copy of ``base`` (``extra`` wins)."""
    out = copy.deepcopy(base)
    for key, value in (extra or {}).items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = merge(out[key], value)
        else:
            out[key] = copy.deepcopy(value)
    return out


def load(path):
    """Read a node-keyed parameter file; raise ValueError naming the file when it is not one."""
    with open(path) as f:
        loaded = yaml.safe_load(f) or {}
    if not isinstance(loaded, dict):
        raise ValueError(f'{path}: expected a node-keyed mapping of ros__parameters')
    return loaded


def node_parameters(tree, node_name):
    """Return the flat parameters of one node in a tree (``{}`` when the node has none)."""
    return flatten(tree.get(node_name, {}).get('ros__parameters', {}))

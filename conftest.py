"""Test set-up for the whole workspace: ``pytest`` from the root and ``colcon test`` per package.

Tests import the installed packages (``make build``; tools/ros_env.sh puts the overlay on the
path). Where a package is not installed, its source root is put on the path instead, so that
the pure cores are testable from a plain checkout. With ``--import-mode=importlib`` pytest
registers the folder above a ``test/`` folder as a placeholder module of the package's name
when it imports a test module; the real packages are therefore imported here first, and a
placeholder already made is dropped so that the next import finds the real package.

The workspace-level tests (``test/``: the graph, across packages) need the built and sourced
workspace: without it they are skipped, each with the reason, instead of failing to import.
"""

import importlib
import importlib.util
import os
import sys

import pytest

ROOT = os.path.dirname(os.path.abspath(__file__))
PACKAGES = ('pneumatic_servo_control', 'pneumatic_servo_sim', 'pneumatic_servo_bringup')
WORKSPACE_TESTS = os.path.join(ROOT, 'test')


def _use_source_roots():
    for package in PACKAGES:
        module = sys.modules.get(package)
        if module is not None and getattr(module, '__file__', None) is None:
            del sys.modules[package]  # a placeholder, not the package
        spec = importlib.util.find_spec(package)
        if spec is None or spec.origin is None:  # not installed: take its source root
            source_root = os.path.join(ROOT, package)
            if source_root not in sys.path:
                sys.path.insert(0, source_root)
        importlib.import_module(package)


def _hide_uninstalled_interface():
    # From the root, `python -m pytest` puts the checkout on the path, where the interface's
    # source folder imports as a namespace package without its generated modules: hide it,
    # so that tests needing the built interface skip (importorskip) instead of failing.
    spec = importlib.util.find_spec('pneumatic_servo_msgs')
    if spec is not None and spec.origin is None:
        sys.modules['pneumatic_servo_msgs'] = None


_use_source_roots()
_hide_uninstalled_interface()


def _workspace_built():
    try:
        import pneumatic_servo_msgs.msg  # noqa: F401
        import rclpy  # noqa: F401
    except ImportError:
        return False
    return True


def pytest_collection_modifyitems(config, items):
    """Skip the workspace-level tests cleanly when the workspace is not built."""
    if _workspace_built():
        return
    skip = pytest.mark.skip(reason='ROS workspace not built/sourced (run make test)')
    for item in items:
        if os.path.commonpath([str(item.path), WORKSPACE_TESTS]) == WORKSPACE_TESTS:
            item.add_marker(skip)

"""Workspace-level tests run against the built and sourced workspace (make test)."""

import pytest


def pytest_collection_modifyitems(config, items):
    """Skip the graph tests cleanly when the workspace is not built."""
    try:
        import pneumatic_servo_msgs.msg  # noqa: F401
        import rclpy  # noqa: F401
    except ImportError:
        skip = pytest.mark.skip(reason='ROS workspace not built/sourced (run make test)')
        for item in items:
            item.add_marker(skip)

"""Hardware side of the plant: I/O backends (Linux IIO, serial I/O board), calibration.

Everything here is free of ROS; the driver node (``hardware_node.py``) is the thin ROS
wrapper around a :class:`~pneumatic_servo_sim.hardware.backend.Backend`.
"""

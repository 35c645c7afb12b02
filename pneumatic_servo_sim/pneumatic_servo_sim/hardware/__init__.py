"""
Hardware side of the plant: the rig's I/O and the rig driver's work, free of ROS.

I/O backends (Linux IIO, serial I/O board, NI-DAQmx) and calibration; the driver's
sampler, fault supervisor, valve output, timing statistics and per-sample loop.

Everything here is free of ROS; the driver node (``hardware_node.py``) is the thin ROS
wrapper around a :class:`~pneumatic_servo_sim.hardware.driver_loop.DriverLoop` on a
:class:`~pneumatic_servo_sim.hardware.backend.Backend`.
"""

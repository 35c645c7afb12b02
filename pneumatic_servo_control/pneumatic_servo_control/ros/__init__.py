"""
The project's shared ROS toolkit: what every node and runner of the four packages uses.

- :mod:`.parameters`: declaring a schema's parameters with descriptors and whole-set checks;
- :mod:`.cdr`: the raw CDR codec of the flat loop messages;
- :mod:`.raw_subscription`: raw subscriptions that drop, count and log what does not decode;
- :mod:`.qos`: the loop's QoS profiles and well-known topics;
- :mod:`.stamps`: stamps as integer nanoseconds, fully qualified node names;
- :mod:`.runner`: the executor choice, shared sim time, spinning and a node process's main();
- :mod:`.testing`: a private context on its own domain for tests;
- :mod:`.loop_driver`: a test stand-in for the plant and reference generator of one
  controller node.

Nothing here knows the control law or the plant.
"""

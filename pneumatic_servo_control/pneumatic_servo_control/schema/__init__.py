"""
The parameter schemas of every node, as data, and the spec type they are made of.

- :mod:`.spec`: :class:`~.spec.ParamSpec` and its two constructors, ``live`` and ``read_only``;
- :mod:`.tree`: node-keyed parameter trees (load a file, merge, flatten, nest);
- one module per node: :mod:`.reference`, :mod:`.evaluator`, :mod:`.plant` and
  :mod:`.simulator` (the plant simulator), :mod:`.driver` (the rig driver), :mod:`.controller`
  (with its presets, data files under ``presets/`` read by :mod:`.presets`).

No module here imports ROS. The plant side's schemas (plant, simulator, driver) import nothing
of the controller, so a rig-driver install needs only this package's ``ros`` and ``schema``.
"""

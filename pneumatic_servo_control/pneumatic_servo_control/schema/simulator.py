"""Timing parameters of the plant simulator node (the plant's own are in :mod:`.plant`)."""

from pneumatic_servo_control.schema.spec import read_only

MODES = ('lockstep', 'realtime')


#: Timing parameters of the simulator node (the plant's own are in plant_factory).
SIMULATOR_PARAMETERS = (
    read_only('mode', 'string', 'lockstep', '', "'lockstep': sim time, owns /clock, waits for "
              "each command; 'realtime': paced by the steady clock", choices=MODES),
    read_only('period', 'double', 0.01, 's', 'Sampling period (the paper samples at 10 ms)',
              1e-4, 1.0),
    read_only('duration', 'double', 20.0, 's', 'Run length; 0 runs until stopped', 0.0, 1e6),
    read_only('exit_when_done', 'bool', True, '', 'Stop the process when the run is over'),
    read_only('lockstep.expected_subscribers', 'integer', 3, '', 'Subscribers of measurement to '
              'wait for before step 0 (reference generator, controller, evaluator)', 0, 100),
    read_only('lockstep.wait_for_recorder', 'bool', False, '', 'Before step 0, also wait '
              "until a bag recorder announces on '_recorder_ready' that it has matched every "
              'publisher it records, and until every subscriber the graph lists for this '
              "node's topics is matched (so a recorder in another process misses nothing)"),
    read_only('lockstep.start_timeout', 'double', 30.0, 's', 'Wall time to wait for them', 0.0,
              3600.0),
    read_only('lockstep.step_timeout', 'double', 1.0, 's', 'Wall time to wait for a command '
              'before the sample is sent again (counted as a missed answer)', 1e-3, 60.0),
    read_only('stats_file', 'string', '', '', 'Where to write the run statistics as JSON at '
              'shutdown (empty: nowhere)'),
    read_only('realtime.command_timeout', 'double', 0.05, 's', 'With no command for this long '
              'the valve goes to its centre (realtime mode)', 1e-3, 10.0),
)

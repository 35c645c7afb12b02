"""Parameters of the RMSE evaluator (eq. 31), all read-only."""

from pneumatic_servo_control.schema.spec import read_only

EVALUATOR_PARAMETERS = (
    read_only('window_start', 'double', 5.0, 's', 'Start of the RMSE window (eq. 31 N1), '
              'inclusive', 0.0, 1e6),
    read_only('window_end', 'double', 20.0, 's', 'End of the RMSE window (eq. 31 N2), '
              'exclusive', 0.0, 1e6),
    read_only('result_file', 'string', '', '', 'Where to write the final figures as JSON at '
              'shutdown (empty: nowhere)'),
    read_only('start.subscribers', 'integer', 0, '', 'Subscribers of tracking_error (a bag '
              'recorder in another process) to be matched before the evaluator subscribes to '
              'its inputs, so that a lockstep plant, which waits for its measurement '
              'subscribers, cannot start before them (0: subscribe at once)', 0, 100),
    read_only('start.timeout', 'double', 30.0, 's', 'Wall time to wait for them before '
              'subscribing anyway (with a warning)', 0.0, 3600.0),
)

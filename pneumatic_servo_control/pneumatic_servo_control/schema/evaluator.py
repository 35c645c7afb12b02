"""Parameters of the RMSE evaluator (eq. 31), all read-only."""

from pneumatic_servo_control.schema.spec import read_only
from pneumatic_servo_control.schema.start import start_gate_parameters

EVALUATOR_PARAMETERS = (
    read_only('window_start', 'double', 5.0, 's', 'Start of the RMSE window (eq. 31 N1), '
              'inclusive', 0.0, 1e6),
    read_only('window_end', 'double', 20.0, 's', 'End of the RMSE window (eq. 31 N2), '
              'exclusive', 0.0, 1e6),
    read_only('result_file', 'string', '', '', 'Where to write the final figures as JSON at '
              'shutdown (empty: nowhere)'),
    *start_gate_parameters('tracking_error', 'a bag recorder in another process'),
)

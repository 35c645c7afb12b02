"""Control core of the pneumatic servo: the ABSMC law, estimators, references, metrics.

Pure numpy/scipy; importing it never imports ROS.
"""

from .absmc import (AbsmcGains, AbsmcLaw, AdaptationOptions, GainError, LawOutput, q_matrix,
                    theorem1_violations)
from .controller import ControlOutput, OutputFeedbackController
from .estimators import (HighGainObserver, KinematicKalmanFilter, make_estimator,
                         ModelKalmanFilter, StateEstimator)
from .metrics import rmse, RunningRmse
from .parameters import (build_controller, CONTROLLER_PARAMETERS, estimator_from_values,
                         gains_from_values, law_from_values, options_from_values, ParamSpec,
                         preset_values, PRESETS, validate_controller_parameters)
from .references import (InfeasibleReferenceError, make_reference, MultiSineReference,
                         ReferenceSample, ReferenceSignal, SCurveReference, SineReference)

__all__ = [
    'AbsmcGains', 'AbsmcLaw', 'AdaptationOptions', 'build_controller',
    'CONTROLLER_PARAMETERS', 'ControlOutput', 'estimator_from_values', 'GainError',
    'gains_from_values', 'HighGainObserver', 'InfeasibleReferenceError',
    'KinematicKalmanFilter', 'law_from_values', 'LawOutput', 'make_estimator',
    'make_reference', 'ModelKalmanFilter', 'MultiSineReference', 'options_from_values',
    'OutputFeedbackController', 'ParamSpec', 'preset_values', 'PRESETS', 'q_matrix',
    'ReferenceSample', 'ReferenceSignal', 'rmse', 'RunningRmse', 'SCurveReference',
    'SineReference', 'StateEstimator', 'theorem1_violations', 'validate_controller_parameters',
]

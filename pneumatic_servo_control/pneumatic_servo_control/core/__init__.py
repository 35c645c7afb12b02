"""
Control core of the pneumatic servo: the laws, estimators, references, metrics, the loop.

Pure numpy/scipy; importing it never imports ROS.
"""

from .absmc import AbsmcGains, AbsmcLaw, q_matrix, theorem1_violations
from .controller import ControlOutput, OutputFeedbackController
from .estimators import (HighGainObserver, KinematicKalmanFilter, make_estimator,
                         ModelKalmanFilter, StateEstimator)
from .estimators_augmented import DisturbanceKalmanFilter, ExtendedStateObserver
from .law import AdaptationOptions, ControlLaw, GainError, LawOutput
from .loop import ClosedLoopResult, ControlLoop, LoopStep, run_closed_loop, RunRecord
from .metrics import rmse, RunningRmse, window_figures, WindowFigures
from .parameters import (build_controller, CONTROLLER_PARAMETERS, estimator_from_values,
                         gains_from_values, law_from_values, options_from_values, ParamSpec,
                         preset_values, PRESETS, validate_controller_parameters)
from .references import (InfeasibleReferenceError, make_reference, MultiSineReference,
                         ReferenceSample, ReferenceSignal, SCurveReference, SineReference)
from .supervisor import FaultSupervisor

__all__ = [
    'AbsmcGains', 'AbsmcLaw', 'AdaptationOptions', 'build_controller', 'ClosedLoopResult',
    'CONTROLLER_PARAMETERS', 'ControlLaw', 'ControlLoop', 'ControlOutput',
    'DisturbanceKalmanFilter', 'estimator_from_values', 'ExtendedStateObserver',
    'FaultSupervisor', 'GainError', 'gains_from_values',
    'HighGainObserver', 'InfeasibleReferenceError', 'KinematicKalmanFilter',
    'law_from_values', 'LawOutput', 'LoopStep', 'make_estimator', 'make_reference',
    'ModelKalmanFilter', 'MultiSineReference', 'options_from_values',
    'OutputFeedbackController', 'ParamSpec', 'preset_values', 'PRESETS', 'q_matrix',
    'ReferenceSample', 'ReferenceSignal', 'rmse', 'run_closed_loop', 'RunningRmse',
    'RunRecord', 'SCurveReference', 'SineReference', 'StateEstimator',
    'theorem1_violations', 'validate_controller_parameters', 'window_figures',
    'WindowFigures',
]

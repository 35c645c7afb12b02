"""
Nonlinear model of the rig: valve + two chambers + carriage with friction + sensors.

:class:`NonlinearPlant` is the rig as the controller sees it. Its pieces, one concept per
file: valve.py (command, spool, edges, ISO 6358 flow), cylinder.py (pressures, end stops),
friction.py (LuGre / static / viscous), dynamics.py (the assembled right-hand side),
etdrk4.py (the integrator, :func:`advance`), layout.py (the state vector and the packed
parameters), sensor.py (position and pressure sensors). This module adds the initial
state (chambers at their null equilibrium) and the plant object; it also re-exports the
layout and kernel names, so ``plant.S_Y``, ``plant.advance`` and friends keep working.

How the integrator and its step were chosen and verified: docs/simulator.md.
"""

import math

import numpy as np
import scipy.optimize

from . import valve
from .base import Plant, PlantSample
from .dynamics import (acceleration_at, derivatives, state_derivative, stiff_rates,
                       valve_shape)
from .etdrk4 import advance, ETD_THRESHOLD
from .friction import LUGRE, stribeck_curve
from .layout import (N_DYNAMIC, N_PACKED, N_STATE, P_AREA, P_B, P_CLK, P_CMAX, P_CSTOP, P_D0,
                     P_D0H, P_DAC, P_DELAY, P_FC, P_FLOAD, P_FMODEL, P_FS, P_HMAX, P_KR,
                     P_KSTOP, P_MASS, P_N, P_PATM, P_PS, P_PW, P_RHO_T, P_RLAM, P_RT, P_S0,
                     P_S1, P_S2, P_STROKE, P_TAU, P_TSTICK, P_UOFF, P_V0A, P_V0B, P_VS,
                     P_VSTICK, P_WV, P_ZV, pack_parameters, S_ACC, S_MA, S_MB, S_MS, S_PA,
                     S_PB, S_SET_POINT, S_T, S_U_HELD, S_U_HELD2, S_V, S_XS, S_XSD, S_Y, S_Z,
                     STATE_NAMES)
from .rig_parameters import default_parameters, RigParameters
from .sensor import make_sensors, PositionSensor, PressureSensor

__all__ = [
    'acceleration_at', 'advance', 'chamber_equilibrium_pressure', 'check_step_arguments',
    'derivatives', 'ETD_THRESHOLD', 'initial_state', 'make_sensors', 'N_DYNAMIC',
    'N_PACKED', 'N_STATE', 'NonlinearPlant', 'null_equilibrium_pressures',
    'pack_parameters', 'PositionSensor', 'PressureSensor', 'STATE_NAMES', 'state_derivative',
    'stiff_rates', 'P_AREA', 'P_B', 'P_CLK', 'P_CMAX', 'P_CSTOP', 'P_D0', 'P_D0H', 'P_DAC',
    'P_DELAY', 'P_FC', 'P_FLOAD', 'P_FMODEL', 'P_FS', 'P_HMAX', 'P_KR', 'P_KSTOP', 'P_MASS',
    'P_N', 'P_PATM', 'P_PS', 'P_PW', 'P_RHO_T', 'P_RLAM', 'P_RT', 'P_S0', 'P_S1', 'P_S2',
    'P_STROKE', 'P_TAU', 'P_TSTICK', 'P_UOFF', 'P_V0A', 'P_V0B', 'P_VS', 'P_VSTICK', 'P_WV',
    'P_ZV', 'S_ACC', 'S_MA', 'S_MB', 'S_MS', 'S_PA', 'S_PB', 'S_SET_POINT', 'S_T', 'S_U_HELD',
    'S_U_HELD2', 'S_V', 'S_XS', 'S_XSD', 'S_Y', 'S_Z', 'valve_shape']


def chamber_equilibrium_pressure(packed, spool_position, chamber):
    """
    Pressure (Pa) at which chamber ``'a'`` or ``'b'`` has zero net flow, carriage at rest.

    The net flow into a chamber falls monotonically from >= 0 at p_atm to < 0 at p_s, so the
    root is bracketed; at the centred spool this is the null (leakage) equilibrium.
    """
    index = {'a': 0, 'b': 1}[chamber]

    def net_flow(p):
        flows = valve.chamber_mass_flows(spool_position, p, p, packed[P_PS], packed[P_PATM],
                                         valve_shape(packed), packed[P_CMAX], packed[P_CLK],
                                         packed[P_B], packed[P_RLAM], packed[P_RHO_T])
        return flows[index]

    low, high = packed[P_PATM], packed[P_PS]
    if net_flow(low) <= 0.0:
        return float(low)
    if net_flow(high) >= 0.0:
        return float(high)
    return float(scipy.optimize.brentq(net_flow, low, high, xtol=1e-6, rtol=1e-14))


def null_equilibrium_pressures(params=None):
    """Chamber pressures ``(p_A, p_B)`` in Pa with the valve commanded to its 5 V centre."""
    params = default_parameters() if params is None else params
    packed = pack_parameters(params)
    x_s = valve.spool_set_point(0.0, packed[P_UOFF], int(packed[P_DAC]))
    return (chamber_equilibrium_pressure(packed, x_s, 'a'),
            chamber_equilibrium_pressure(packed, x_s, 'b'))


def initial_state(packed, position, velocity=0.0, pressure_a=None, pressure_b=None):
    """
    State vector at time 0: at rest in the bristles, spool centred, chambers balanced.

    Pressures default to each chamber's equilibrium with the spool at the 0 V set point
    (the null). A moving start puts the bristles at their steady sliding deflection.
    """
    stroke = packed[P_STROKE]
    if not (math.isfinite(position) and 0.0 <= position <= stroke):
        raise ValueError(f'position must be within the stroke [0, {stroke}] m, '
                         f'got {position!r}')
    if not math.isfinite(velocity):
        raise ValueError(f'velocity must be finite, got {velocity!r}')
    state = np.zeros(N_STATE)
    set_point = valve.spool_set_point(0.0, packed[P_UOFF], int(packed[P_DAC]))
    for name, value in (('pressure_a', pressure_a), ('pressure_b', pressure_b)):
        if value is not None and not (math.isfinite(value) and value > 0.0):
            raise ValueError(f'{name} must be a positive absolute pressure in Pa, '
                             f'got {value!r}')
    state[S_Y] = position
    state[S_V] = velocity
    state[S_PA] = (chamber_equilibrium_pressure(packed, set_point, 'a')
                   if pressure_a is None else pressure_a)
    state[S_PB] = (chamber_equilibrium_pressure(packed, set_point, 'b')
                   if pressure_b is None else pressure_b)
    if int(packed[P_FMODEL]) == LUGRE and velocity != 0.0 and packed[P_S0] > 0.0:
        g = stribeck_curve(velocity, packed[P_FC], packed[P_FS], packed[P_VS])
        state[S_Z] = math.copysign(g, velocity) / packed[P_S0]
    state[S_XS] = set_point
    state[S_SET_POINT] = set_point
    state[S_ACC] = acceleration_at(state, packed)
    return state


def check_step_arguments(u, dt, io_delay=0.0):
    """Raise ``ValueError`` for a non-finite command, a non-positive step or one < io_delay."""
    if not math.isfinite(dt) or dt <= 0.0:
        raise ValueError(f'dt must be a finite number of seconds > 0, got {dt!r}')
    if np.any(io_delay > dt):
        raise ValueError(f"dt = {dt!r} s is shorter than the rig's io_delay "
                         f'{np.max(io_delay)!r} s (a fractional delay of at most one step)')
    finite = math.isfinite(u) if isinstance(u, float) else bool(np.all(np.isfinite(u)))
    if not finite:
        raise ValueError(f'u must be finite volts, got {u!r}')


class NonlinearPlant(Plant):
    """
    The rig: MPYE valve, DGPL-25-450 chambers, LuGre carriage, potentiometer.

    Equations and sources: valve.py, cylinder.py, friction.py; parameters with units,
    ranges and sources: ``config/rig_parameters.yaml``; integration: etdrk4.py. ``u`` is
    in volts from the 5 V centre and saturates at +-5 V (0-10 V).

    Args:
        parameters: :class:`RigParameters` (default: the YAML defaults).
        seed: seed of the sensors' random streams (``None``: fresh entropy).
        position: initial carriage position, m (default mid-stroke); see :meth:`reset`.

    Attributes:
        parameters: the rig's :class:`RigParameters`.
        position_sensor: the :class:`PositionSensor` behind :meth:`measure`.
        pressure_sensors: the two :class:`PressureSensor` (A, B).

    """

    name = 'nonlinear'

    def __init__(self, parameters=None, seed=None, position=None):
        if parameters is None:
            parameters = default_parameters()
        if not isinstance(parameters, RigParameters):
            raise TypeError(f'parameters must be RigParameters, got {type(parameters)!r}')
        self.parameters = parameters
        self._packed = pack_parameters(parameters)
        self.position_sensor, self.pressure_sensors = make_sensors(parameters, seed)
        self._state = None
        self.reset(0.5 * parameters.stroke if position is None else position)
        # Compile (or load from numba's cache) the step kernel now, on a copy of the state:
        # compiled on first use it would stall the first step for seconds (a cold cache
        # after a fresh build), inside a loop whose peers time their answers by the wall.
        advance(self._state.copy(), self._packed, 0.0, float(parameters.max_substep))

    @property
    def packed_parameters(self):
        """Copy of the packed parameter vector used by the compiled kernel."""
        return self._packed.copy()

    @property
    def state(self):
        """Copy of the full state vector (layout: :data:`STATE_NAMES`)."""
        return self._state.copy()

    def reset(self, position, velocity=0.0, pressure_a=None, pressure_b=None):
        """
        Place the carriage at ``position`` (m) with ``velocity`` (m/s), time 0.

        Chamber pressures default to the null equilibrium (valve at its 5 V centre);
        ``pressure_a`` / ``pressure_b`` (Pa absolute) override them. Sensors keep their
        random streams (a reset does not rewind the noise).
        """
        self._state = initial_state(self._packed, float(position), float(velocity),
                                    pressure_a, pressure_b)

    def step(self, u, dt):
        """Integrate ``dt`` s with ``u`` (V from centre) held; see :func:`advance`."""
        u = float(u)
        dt = float(dt)
        check_step_arguments(u, dt, self._packed[P_TAU])
        advance(self._state, self._packed, u, dt)

    def true_sample(self):
        """Return the true state as :class:`PlantSample`."""
        s = self._state
        return PlantSample(t=float(s[S_T]), position=float(s[S_Y]), velocity=float(s[S_V]),
                           acceleration=float(s[S_ACC]), pressure_a=float(s[S_PA]),
                           pressure_b=float(s[S_PB]))

    def measure(self):
        """Return the measured position (m) through the potentiometer and ADC."""
        return self.position_sensor.measure(self._state[S_Y])

    def measure_pressures(self):
        """Return measured chamber pressures ``(p_A, p_B)`` in Pa absolute."""
        return (self.pressure_sensors[0].measure(self._state[S_PA]),
                self.pressure_sensors[1].measure(self._state[S_PB]))

    def diagnostics(self):
        """Return the internal states by name (``{name: float}``, SI units)."""
        return {name: float(value) for name, value in zip(STATE_NAMES, self._state)}

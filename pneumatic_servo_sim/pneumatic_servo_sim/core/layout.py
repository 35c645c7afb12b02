"""
Memory layout of the nonlinear rig model: the state vector and the packed parameters.

The compiled kernels (``dynamics.py``, ``etdrk4.py``, ``batch.py``) take plain float64
vectors, so the meaning of each entry is fixed here, once. State (:data:`STATE_NAMES`)::

    y, v          carriage position (m from the A-end) and velocity
    p_a, p_b      absolute chamber pressures, Pa
    z             LuGre bristle deflection, m
    x_s, x_s'     normalised spool position and its rate
    m_a, m_b, m_s integrated mass flows into A and B and out of the supply, kg
                  (bookkeeping only; nothing depends on them)
    u_held, s, a, t   held command (for the IO delay), spool set point, acceleration
                  at the current state, plant time
    u_held_2      the command held one sample before u_held (a whole-sample delay plus
                  a fractional one needs two)

The first :data:`N_DYNAMIC` entries are integrated; the rest are set by ``advance``.
"""

import math

import numpy as np

from . import valve
from .cylinder import piston_area

# --- state layout -----------------------------------------------------------------------------
S_Y, S_V, S_PA, S_PB, S_Z, S_XS, S_XSD, S_MA, S_MB, S_MS = range(10)
N_DYNAMIC = 10
S_U_HELD, S_SET_POINT, S_ACC, S_T, S_U_HELD2 = range(10, 15)
N_STATE = 15
STATE_NAMES = ('position', 'velocity', 'pressure_a', 'pressure_b', 'bristle_deflection',
               'spool_position', 'spool_velocity', 'mass_in_a', 'mass_in_b', 'mass_supply',
               'held_command', 'spool_set_point', 'acceleration', 't', 'held_command_2')

# --- packed parameter layout (derived SI quantities the kernel needs) ----------------------
(P_AREA, P_STROKE, P_V0A, P_V0B, P_MASS, P_PS, P_PATM, P_RT, P_N, P_RHO_T, P_CMAX, P_CLK,
 P_B, P_RLAM, P_D0, P_WV, P_ZV, P_UOFF, P_DAC, P_FMODEL, P_FC, P_FS, P_VS, P_S0, P_S1, P_S2,
 P_VSTICK, P_TSTICK, P_KSTOP, P_CSTOP, P_FLOAD, P_HMAX, P_DELAY, P_D0H, P_PW, P_KR,
 P_TAU) = range(37)
N_PACKED = 37


def pack_parameters(params):
    """
    Turn :class:`RigParameters` into the float64 vector the compiled kernel reads.

    Derived here, once: piston area, ``R T``, ``rho_0 sqrt(T_0 / T)``, the sonic
    conductance ``C_max`` from q_nN and b (valve.py), ``C_lk = leakage_fraction C_max``, and
    the overlap of each side (``P_D0``: below 5 V, ``P_D0H``: above) from the mean
    ``spool_overlap`` and ``spool_overlap_asymmetry``.
    """
    p = np.zeros(N_PACKED)
    p[P_AREA] = piston_area(params.bore)
    p[P_STROKE] = params.stroke
    p[P_V0A] = params.dead_volume_a
    p[P_V0B] = params.dead_volume_b
    p[P_MASS] = params.moving_mass
    p[P_PS] = params.supply_pressure
    p[P_PATM] = params.atmospheric_pressure
    p[P_RT] = params.gas_constant * params.temperature
    p[P_N] = params.polytropic_exponent
    p[P_RHO_T] = params.reference_density * math.sqrt(params.reference_temperature
                                                      / params.temperature)
    p[P_CMAX] = valve.sonic_conductance(params.nominal_flow, params.nominal_flow_upstream,
                                        params.nominal_flow_downstream,
                                        params.critical_pressure_ratio,
                                        params.laminar_pressure_ratio)
    p[P_CLK] = params.leakage_fraction * p[P_CMAX]
    p[P_B] = params.critical_pressure_ratio
    p[P_RLAM] = params.laminar_pressure_ratio
    p[P_D0] = params.spool_overlap - params.spool_overlap_asymmetry
    p[P_D0H] = params.spool_overlap + params.spool_overlap_asymmetry
    p[P_PW] = params.spool_progressive_width
    p[P_KR] = params.port_restriction_ratio
    p[P_WV] = params.spool_natural_frequency
    p[P_ZV] = params.spool_damping
    p[P_UOFF] = params.valve_offset
    p[P_DAC] = params.dac_bits
    p[P_FMODEL] = params.friction_model
    p[P_FC] = params.coulomb_friction
    p[P_FS] = params.static_friction
    p[P_VS] = params.stribeck_velocity
    p[P_S0] = params.bristle_stiffness
    p[P_S1] = params.bristle_damping
    p[P_S2] = params.viscous_friction
    p[P_VSTICK] = params.karnopp_velocity
    p[P_TSTICK] = params.karnopp_time_constant
    p[P_KSTOP] = params.stop_stiffness
    p[P_CSTOP] = params.stop_damping
    p[P_FLOAD] = params.load_force
    p[P_HMAX] = params.max_substep
    p[P_DELAY] = params.io_delay_steps
    p[P_TAU] = params.io_delay
    return p

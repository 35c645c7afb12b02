"""
The nonlinear rig model's right-hand side: valve, chambers and carriage assembled.

:func:`derivatives` is the time derivative of the dynamic states (layout.py), from the
physics of valve.py (spool, metering edges, flow), cylinder.py (chamber pressures, end
stops) and friction.py; :func:`stiff_rates` gives the integrator (etdrk4.py) the decay
rates of the two stiff terms, which it solves exactly. Compiled with numba, so the single
plant, the batch and the analysis helpers all run the same code.
"""

from numba import njit
import numpy as np

from . import kernel_cache  # noqa: F401  (drops stale compiled kernels before any compile)
from . import valve
from .cylinder import chamber_pressure_rates, chamber_volumes, end_stop_force
from .friction import friction_force, LUGRE, lugre_stiff_rate
from .layout import (N_DYNAMIC, P_AREA, P_B, P_CLK, P_CMAX, P_CSTOP, P_D0, P_D0H, P_FC,
                     P_FLOAD, P_FMODEL, P_FS, P_KR, P_KSTOP, P_MASS, P_N, P_PATM, P_PS, P_PW,
                     P_RHO_T, P_RLAM, P_RT, P_S0, P_S1, P_S2, P_STROKE, P_TSTICK, P_V0A, P_V0B,
                     P_VS, P_VSTICK, P_WV, P_ZV, S_MA, S_MB, S_MS, S_PA, S_PB, S_SET_POINT, S_V,
                     S_XS, S_XSD, S_Y, S_Z)


@njit(cache=True)
def valve_shape(prm):
    """Return the opening characteristic ``(d_lo, d_hi, w, k)`` (valve.spool_opening)."""
    return (prm[P_D0], prm[P_D0H], prm[P_PW], prm[P_KR])


@njit(cache=True)
def derivatives(x, set_point, prm, dx):
    """Fill ``dx[:N_DYNAMIC]`` with the time derivative of the dynamic states ``x``."""
    y = x[S_Y]
    v = x[S_V]
    p_a = x[S_PA]
    p_b = x[S_PB]
    area = prm[P_AREA]
    m_a, m_b, m_s = valve.chamber_mass_flows(x[S_XS], p_a, p_b, prm[P_PS], prm[P_PATM],
                                             valve_shape(prm), prm[P_CMAX], prm[P_CLK], prm[P_B],
                                             prm[P_RLAM], prm[P_RHO_T])
    dp_a, dp_b = chamber_pressure_rates(p_a, p_b, y, v, m_a, m_b, area, prm[P_STROKE],
                                        prm[P_V0A], prm[P_V0B], prm[P_N], prm[P_RT])
    applied = (area * (p_a - p_b) + prm[P_FLOAD]
               + end_stop_force(y, v, prm[P_STROKE], prm[P_KSTOP], prm[P_CSTOP]))
    f_f, z_dot = friction_force(int(prm[P_FMODEL]), v, x[S_Z], applied, prm[P_FC], prm[P_FS],
                                prm[P_VS], prm[P_S0], prm[P_S1], prm[P_S2], prm[P_MASS],
                                prm[P_VSTICK], prm[P_TSTICK])
    dx[S_Y] = v
    dx[S_V] = (applied - f_f) / prm[P_MASS]
    dx[S_PA] = dp_a
    dx[S_PB] = dp_b
    dx[S_Z] = z_dot
    dx[S_XS] = x[S_XSD]
    dx[S_XSD] = valve.spool_acceleration(x[S_XS], x[S_XSD], set_point, prm[P_WV], prm[P_ZV])
    dx[S_MA] = m_a
    dx[S_MB] = m_b
    dx[S_MS] = m_s


@njit(cache=True)
def stiff_rates(x, prm):
    """
    Decay rates (1/s) of z, p_A and p_B frozen at ``x`` for the exponential part.

    z: the LuGre bristle rate sigma_0 |v| / g(v). p: ``-(n / V) R T d m'/d p`` (the flow's
    own-pressure slope, largest in the laminar segment of a small chamber); the
    compression term ``-n A v / V`` is left to the explicit part (it is slow).
    """
    a_z = 0.0
    if int(prm[P_FMODEL]) == LUGRE:
        a_z = lugre_stiff_rate(x[S_V], prm[P_FC], prm[P_FS], prm[P_VS], prm[P_S0])
    dm_a, dm_b = valve.chamber_flow_self_slopes(x[S_XS], x[S_PA], x[S_PB], prm[P_PS],
                                                prm[P_PATM], valve_shape(prm), prm[P_CMAX],
                                                prm[P_CLK], prm[P_B], prm[P_RLAM],
                                                prm[P_RHO_T])
    vol_a, vol_b = chamber_volumes(x[S_Y], prm[P_AREA], prm[P_STROKE], prm[P_V0A], prm[P_V0B])
    return (a_z, -prm[P_N] / vol_a * prm[P_RT] * dm_a,
            -prm[P_N] / vol_b * prm[P_RT] * dm_b)


@njit(cache=True)
def acceleration_at(state, prm):
    """Carriage acceleration (m/s^2) at ``state`` with its stored spool set point."""
    dx = np.empty(N_DYNAMIC)
    derivatives(state[:N_DYNAMIC], state[S_SET_POINT], prm, dx)
    return dx[S_V]


def state_derivative(packed, state, set_point):
    """
    Time derivative of the dynamic states (array of length N_DYNAMIC), for analysis.

    Args:
        packed: output of :func:`pack_parameters`.
        state: at least the first N_DYNAMIC entries of a state vector.
        set_point: normalised spool set point (see ``valve.spool_set_point``).

    """
    dx = np.empty(N_DYNAMIC)
    derivatives(np.ascontiguousarray(state[:N_DYNAMIC], dtype=np.float64), float(set_point),
                packed, dx)
    return dx

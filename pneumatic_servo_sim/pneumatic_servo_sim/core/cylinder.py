"""
Festo DGPL-25-450 rodless cylinder: chamber pressures, piston force and end stops.

Chamber pressures (the paper's eq. 1 generalised; reference notes plant_and_baselines.md
§4.1 [KNOWN/FOUND])::

    V_A = V_0A + A y,          V_B = V_0B + A (L - y)          (y from the A-end)
    p_A' = (n / V_A) (R T m_A' - p_A A y')
    p_B' = (n / V_B) (R T m_B' + p_B A y')

The paper writes ``K R T m_a' = K p_a A y' + A (y0 + y) p_a'`` with y from mid-stroke and
the isentropic K; that is the case ``n = K``, ``V_0A = V_0B = A (y0 - L/2)`` of the above.
With ``n != 1`` the gas temperature in a closed chamber follows the polytropic law, so the
invariant of a closed chamber is ``p V^n`` (equal to the mass ``p V / (R T)`` for n = 1).

Mechanics (rodless: equal areas, no rod, atmosphere does not act)::

    M y'' = A (p_A - p_B) - F_f + F_stop + F_load

End stops: a stiff contact beyond ``[0, L]`` with Hunt-Crossley damping (Hunt & Crossley,
ASME J. Appl. Mech. 42:440-445, 1975)::

    F_stop = k d (1 + alpha d')   (d = penetration >= 0, clipped so it never pulls)

with k = 1e6 N/m (notes §4.1). The notes' linear damper ``c d'`` would make the force jump
from 0 to ``c v`` at the instant of contact (3 kN at 1.5 m/s), which costs a fixed-step
integrator O(h) in every impact; the Hunt-Crossley force is continuous at contact, so the
step-size error stays small, and its natural frequency sqrt(k / M) < 820 rad/s stays well
inside the explicit part's stability region at the internal step.
"""

import math

from numba import njit


def piston_area(bore):
    """Piston area pi D^2 / 4, m^2, for bore D in m."""
    return math.pi * bore * bore / 4.0


@njit(cache=True)
def chamber_volumes(y, area, stroke, dead_volume_a, dead_volume_b):
    """
    Chamber volumes ``(V_A, V_B)``, m^3, at carriage position ``y`` (m from the A-end).

    Not clipped at the stops: the contact penetration is below 1 mm (below 5 % of the dead
    volume), and an unclipped volume keeps ``V' = A y'`` exact, hence mass bookkeeping.
    """
    return dead_volume_a + area * y, dead_volume_b + area * (stroke - y)


@njit(cache=True)
def chamber_pressure_rates(p_a, p_b, y, v, m_a, m_b, area, stroke, dead_volume_a,
                           dead_volume_b, n, rt):
    """
    Pressure rates ``(p_A', p_B')`` in Pa/s.

    Args:
        p_a: absolute pressure of chamber A, Pa.
        p_b: absolute pressure of chamber B, Pa.
        y: carriage position, m from the A-end.
        v: carriage velocity, m/s.
        m_a: net mass flow into A, kg/s.
        m_b: net mass flow into B, kg/s.
        area: piston area, m^2.
        stroke: L, m.
        dead_volume_a: dead volume of chamber A, m^3.
        dead_volume_b: dead volume of chamber B, m^3.
        n: polytropic exponent.
        rt: R T, J/kg.

    """
    vol_a, vol_b = chamber_volumes(y, area, stroke, dead_volume_a, dead_volume_b)
    dp_a = n / vol_a * (rt * m_a - p_a * area * v)
    dp_b = n / vol_b * (rt * m_b + p_b * area * v)
    return dp_a, dp_b


@njit(cache=True)
def end_stop_force(y, v, stroke, stiffness, damping):
    """
    Contact force of the end stops on the carriage, N (positive towards +y).

    Args:
        y: position, m from the A-end.
        v: velocity, m/s.
        stroke: L, m.
        stiffness: k, N/m.
        damping: Hunt-Crossley alpha, s/m.

    """
    if y < 0.0:
        depth = -y
        return max(0.0, stiffness * depth * (1.0 - damping * v))
    if y > stroke:
        depth = y - stroke
        return min(0.0, -stiffness * depth * (1.0 + damping * v))
    return 0.0

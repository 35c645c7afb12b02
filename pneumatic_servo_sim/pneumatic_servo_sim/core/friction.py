"""
Friction of the carriage: LuGre (default), static Stribeck with stick band, or viscous.

Selected by the rig parameter ``friction_model`` (reference notes plant_and_baselines.md
§4.1 and §4.2; all numbers there are [RECON] typical ranges).

0 - LuGre, Canudas de Wit, Olsson, Astrom, Lischinsky, IEEE TAC 40(3):419-425, 1995::

    g(v) = F_c + (F_s - F_c) exp(-(v / v_s)^2)          Stribeck curve
    z'   = v - sigma_0 |v| z / g(v)                      bristle deflection
    F_f  = sigma_0 z + sigma_1 z' + sigma_2 v

   Below the breakaway force the bristles deflect elastically (pre-sliding, |z| < F_s /
   sigma_0), so the carriage holds; this is the stiction. The bristle equation is stiff in
   sliding (rate ``sigma_0 |v| / g(v)``, up to 1e5 1/s); :func:`lugre_stiff_rate` gives that
   rate to the integrator, which solves the linear part exactly (etdrk4.py).

1 - Static Stribeck + viscous with a Karnopp stick band (Karnopp, ASME J. Dyn. Sys. Meas.
    Control 107:100-103, 1985)::

    |v| >  v_eps:  F_f = sgn(v) g(v) + sigma_2 v
    |v| <= v_eps:  F_f = sat_{+-F_s}(F_app + M v / tau)

   ``F_app`` is the sum of all other forces. While it stays below F_s the friction cancels
   it and the residual velocity decays with time constant ``tau`` (instead of an exact
   zero, which a fixed-step integrator cannot hold).

2 - Viscous only, ``F_f = sigma_2 v`` (the assumption of the linear model, notes §2.1).
"""

import math

from numba import njit

LUGRE = 0
STATIC = 1
VISCOUS = 2


@njit(cache=True)
def stribeck_curve(v, coulomb, static, stribeck_velocity):
    """Steady sliding friction level g(v) >= 0, N (without the viscous part)."""
    if stribeck_velocity <= 0.0:
        return coulomb
    x2 = (v / stribeck_velocity) ** 2
    if x2 > 745.0:
        # exp underflows to exactly 0 here anyway; skipping it saves time in sliding.
        return coulomb
    return coulomb + (static - coulomb) * math.exp(-x2)


@njit(cache=True)
def lugre_stiff_rate(v, coulomb, static, stribeck_velocity, sigma_0):
    """Rate ``sigma_0 |v| / g(v)`` (1/s) of the bristle equation's linear part in z."""
    g = stribeck_curve(v, coulomb, static, stribeck_velocity)
    if g <= 0.0:
        return 0.0
    return sigma_0 * abs(v) / g


@njit(cache=True)
def lugre(v, z, coulomb, static, stribeck_velocity, sigma_0, sigma_1, sigma_2):
    """
    Return the LuGre friction force and bristle rate.

    Args:
        v: sliding velocity, m/s. z: bristle deflection, m.
        coulomb, static: F_c, F_s in N. stribeck_velocity: v_s in m/s.
        sigma_0: N/m. sigma_1, sigma_2: N s/m.

    Returns:
        ``(F_f, z')``: friction force opposing motion (N) and dz/dt (m/s).

    """
    g = stribeck_curve(v, coulomb, static, stribeck_velocity)
    if g <= 0.0 or sigma_0 <= 0.0:
        # No dry friction configured: the bristle state is idle.
        return sigma_2 * v, 0.0
    z_dot = v - sigma_0 * abs(v) * z / g
    return sigma_0 * z + sigma_1 * z_dot + sigma_2 * v, z_dot


@njit(cache=True)
def static_friction(v, applied_force, coulomb, static, stribeck_velocity, sigma_2, mass,
                    stick_velocity, stick_time_constant):
    """
    Stribeck + viscous friction with a Karnopp stick band, N.

    Args:
        v: velocity, m/s.
        applied_force: sum of the other forces on the carriage, N.
        coulomb: Coulomb friction, N (as in :func:`lugre`).
        static: static friction, N (as in :func:`lugre`).
        stribeck_velocity: Stribeck velocity, m/s (as in :func:`lugre`).
        sigma_2: viscous coefficient, N s/m (as in :func:`lugre`).
        mass: moving mass, kg.
        stick_velocity: half-width of the stick band, m/s.
        stick_time_constant: decay of the residual velocity while sticking, s.

    """
    if abs(v) > stick_velocity:
        g = stribeck_curve(v, coulomb, static, stribeck_velocity)
        return math.copysign(g, v) + sigma_2 * v
    holding = applied_force + mass * v / stick_time_constant
    return min(max(holding, -static), static)


@njit(cache=True)
def friction_force(model, v, z, applied_force, coulomb, static, stribeck_velocity, sigma_0,
                   sigma_1, sigma_2, mass, stick_velocity, stick_time_constant):
    """Friction force and bristle rate ``(F_f, z')`` of the selected model."""
    if model == LUGRE:
        return lugre(v, z, coulomb, static, stribeck_velocity, sigma_0, sigma_1, sigma_2)
    if model == STATIC:
        return static_friction(v, applied_force, coulomb, static, stribeck_velocity, sigma_2,
                               mass, stick_velocity, stick_time_constant), 0.0
    return sigma_2 * v, 0.0

"""Nonlinear model of the rig: valve + two chambers + carriage with friction + sensors.

State (one float64 vector; :data:`STATE_NAMES`)::

    y, v          carriage position (m from the A-end) and velocity
    p_a, p_b      absolute chamber pressures, Pa
    z             LuGre bristle deflection, m
    x_s, x_s'     normalised spool position and its rate
    m_a, m_b, m_s integrated mass flows into A and B and out of the supply, kg
                  (bookkeeping only; nothing depends on them)
    u_held, s, a, t   held command (for the IO delay), spool set point, acceleration
                  at the current state, plant time

Physics: valve.py (command, spool, edges, ISO 6358 flow), cylinder.py (pressures, end
stops), friction.py (LuGre / static / viscous); this module assembles them and integrates.

Integration. Within each ``step(u, dt)`` the command is held (zero-order hold, as the DAC
does) and ``ceil(dt / max_substep)`` fixed steps (default 0.2 ms, 50 per 10 ms sample) of
the fourth-order exponential Runge-Kutta scheme ETDRK4 (Cox & Matthews, J. Comput. Phys.
176:430-455, 2002) are taken. Its linear part, frozen over each substep and solved
exactly, is diagonal and holds the two stiff terms of this model:

- the LuGre bristle rate ``sigma_0 |v| / g(v)`` (up to ~1e5 1/s while sliding), and
- each chamber's own-pressure flow slope ``-(n / V) R T d m'/d p`` (up to ~2e4 1/s in the
  laminar segment near r = 1 in the smallest dead volume).

A component whose frozen rate times the substep is below :data:`ETD_THRESHOLD` is left to
the explicit part, which saves the phi functions in the common slow case. For every other
state the scheme is the classical RK4, whose stability bound 2.8 / h covers the remaining
fast modes (spool loop <= 750 rad/s, end-stop contact <= 820 rad/s, Karnopp stick band
1000 1/s) with margin at 0.2 ms. The phi functions are evaluated by their Taylor series
near zero to avoid cancellation (Kassam & Trefethen, SIAM J. Sci. Comput. 26(4), 2005).

Why this scheme (measured): a plain RK4 needs 0.1 ms or less to stay stable over the
parameter ranges (the Jacobian's worst eigenvalue is ~1.6e4 1/s) and then runs at ~250x
real time, below the 300x target; an implicit solver would need a Jacobian and a linear
solve per step. With the exponential part, 0.25 ms runs 25 % faster but doubles the worst
error after +-5 V impacts on corner-case rigs (0.1 -> 0.2 mm), and at 0.33 ms closed-loop
errors grow 30-fold, so 0.2 ms is the default.

Step-size verification (test_plant.py::test_halving_the_internal_step): a 4 s run, +-1 V
staircase through stick-slip and then into the B-end stop at ~1 m/s; halving the internal
step from 0.2 ms to 0.1 ms changes positions by at most 1.3 um, velocities by 2e-4 m/s and
pressures by 19 Pa (0.2 ms against 0.01 ms: 0.8 um). Against 0.01 ms on 25 random rigs
each: closed-loop tracking differs by at most 1.2 um, +-5 V bang-bang into the stops by
7 um, the static friction model (a discontinuous stick band) by 25 um; on 40 corner-case
rigs (most parameters at a range end) with +-5 V bang-bang by 0.1 mm - all below one
12-bit LSB of the position sensor (110 um).

The single plant (:class:`NonlinearPlant`) and the batch (batch.py) call the same compiled
:func:`advance` on the same state layout, so a batch row is bit-identical to a single plant
with the same parameters, seed and commands.
"""

import glob
import hashlib
import math
import os

from numba import njit
import numpy as np
import scipy.optimize

from . import valve
from .base import Plant, PlantSample
from .cylinder import chamber_pressure_rates, chamber_volumes, end_stop_force, piston_area
from .friction import friction_force, LUGRE, lugre_stiff_rate, stribeck_curve
from .rig_parameters import default_parameters, RigParameters
from .sensor import PositionSensor

_KERNEL_SOURCES = ('valve.py', 'cylinder.py', 'friction.py', 'plant.py', 'batch.py')


def _drop_stale_kernel_cache():
    """Delete this module's and batch.py's numba cache when any physics source changed.

    numba's ``cache=True`` keys a compiled function on its own file only, but
    :func:`advance` inlines valve.py, cylinder.py and friction.py (and batch.py inlines
    advance): an edit there would otherwise keep running the old compiled physics. A hash
    of all five sources is kept next to the cache; on a mismatch the cache files of the
    two composing modules are removed before anything is compiled. (valve.py, cylinder.py
    and friction.py call only their own functions, so their caches cannot go stale.)
    Silently does nothing where the cache folder is not writable (an installed package,
    whose sources do not change).
    """
    here = os.path.dirname(os.path.abspath(__file__))
    cache_dir = os.path.join(here, '__pycache__')
    try:
        digest = hashlib.sha256()
        for name in _KERNEL_SOURCES:
            with open(os.path.join(here, name), 'rb') as stream:
                digest.update(stream.read())
        stamp = os.path.join(cache_dir, 'physics_kernel_sources.sha256')
        try:
            with open(stamp, encoding='ascii') as stream:
                if stream.read() == digest.hexdigest():
                    return
        except OSError:
            pass
        for pattern in ('plant.*.nbi', 'plant.*.nbc', 'batch.*.nbi', 'batch.*.nbc'):
            for path in glob.glob(os.path.join(cache_dir, pattern)):
                os.remove(path)
        os.makedirs(cache_dir, exist_ok=True)
        with open(stamp, 'w', encoding='ascii') as stream:
            stream.write(digest.hexdigest())
    except OSError:
        pass


_drop_stale_kernel_cache()

# --- state layout -----------------------------------------------------------------------------
S_Y, S_V, S_PA, S_PB, S_Z, S_XS, S_XSD, S_MA, S_MB, S_MS = range(10)
N_DYNAMIC = 10
S_U_HELD, S_SET_POINT, S_ACC, S_T = range(10, 14)
N_STATE = 14
STATE_NAMES = ('position', 'velocity', 'pressure_a', 'pressure_b', 'bristle_deflection',
               'spool_position', 'spool_velocity', 'mass_in_a', 'mass_in_b', 'mass_supply',
               'held_command', 'spool_set_point', 'acceleration', 't')

# --- packed parameter layout (derived SI quantities the kernel needs) ----------------------
(P_AREA, P_STROKE, P_V0A, P_V0B, P_MASS, P_PS, P_PATM, P_RT, P_N, P_RHO_T, P_CMAX, P_CLK,
 P_B, P_RLAM, P_D0, P_WV, P_ZV, P_UOFF, P_DAC, P_FMODEL, P_FC, P_FS, P_VS, P_S0, P_S1, P_S2,
 P_VSTICK, P_TSTICK, P_KSTOP, P_CSTOP, P_FLOAD, P_HMAX, P_DELAY) = range(33)
N_PACKED = 33


def pack_parameters(params):
    """Turn :class:`RigParameters` into the float64 vector the compiled kernel reads.

    Derived here, once: piston area, ``R T``, ``rho_0 sqrt(T_0 / T)``, the sonic
    conductance ``C_max`` from q_nN and b (valve.py), and ``C_lk = leakage_fraction C_max``.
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
    p[P_D0] = params.spool_overlap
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
    return p


@njit(cache=True)
def derivatives(x, set_point, prm, dx):
    """Fill ``dx[:N_DYNAMIC]`` with the time derivative of the dynamic states ``x``."""
    y = x[S_Y]
    v = x[S_V]
    p_a = x[S_PA]
    p_b = x[S_PB]
    area = prm[P_AREA]
    m_a, m_b, m_s = valve.chamber_mass_flows(x[S_XS], p_a, p_b, prm[P_PS], prm[P_PATM],
                                             prm[P_D0], prm[P_CMAX], prm[P_CLK], prm[P_B],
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
    """Decay rates (1/s) of z, p_A and p_B frozen at ``x`` for the exponential part.

    z: the LuGre bristle rate sigma_0 |v| / g(v). p: ``-(n / V) R T d m'/d p`` (the flow's
    own-pressure slope, largest in the laminar segment of a small chamber); the
    compression term ``-n A v / V`` is left to the explicit part (it is slow).
    """
    a_z = 0.0
    if int(prm[P_FMODEL]) == LUGRE:
        a_z = lugre_stiff_rate(x[S_V], prm[P_FC], prm[P_FS], prm[P_VS], prm[P_S0])
    dm_a, dm_b = valve.chamber_flow_self_slopes(x[S_XS], x[S_PA], x[S_PB], prm[P_PS],
                                                prm[P_PATM], prm[P_D0], prm[P_CMAX],
                                                prm[P_CLK], prm[P_B], prm[P_RLAM],
                                                prm[P_RHO_T])
    vol_a, vol_b = chamber_volumes(x[S_Y], prm[P_AREA], prm[P_STROKE], prm[P_V0A], prm[P_V0B])
    return (a_z, -prm[P_N] / vol_a * prm[P_RT] * dm_a,
            -prm[P_N] / vol_b * prm[P_RT] * dm_b)


#: Components whose frozen decay rate times the substep is below this are integrated by the
#: plain RK4 part (well inside its stability bound of 2.8); above it exponentially.
ETD_THRESHOLD = 0.05

# 1/k! for k = 0..13, for the Taylor branch of the phi functions.
_INV_FACTORIAL = np.array([1.0 / math.factorial(k) for k in range(14)])


@njit(cache=True)
def _phi123(x):
    """phi_1, phi_2, phi_3 of ETDRK4: phi_k(x) = sum_j x^j / (j + k)!.

    Closed forms for |x| >= 0.1; below that they cancel badly, and ten Taylor terms
    (Horner) are exact to rounding (0.1^10 / 11! < 1e-17).
    """
    if abs(x) >= 0.1:
        e = math.exp(x)
        return ((e - 1.0) / x, (e - 1.0 - x) / (x * x),
                (e - 1.0 - x - 0.5 * x * x) / (x * x * x))
    p1 = _INV_FACTORIAL[11]
    p2 = _INV_FACTORIAL[12]
    p3 = _INV_FACTORIAL[13]
    for j in range(9, -1, -1):
        p1 = p1 * x + _INV_FACTORIAL[j + 1]
        p2 = p2 * x + _INV_FACTORIAL[j + 2]
        p3 = p3 * x + _INV_FACTORIAL[j + 3]
    return p1, p2, p3


@njit(cache=True)
def _set_etd_weights(j, rate, h, e_full, e_half, q_half, w1, w23, w4):
    """ETDRK4 weights of component ``j`` whose linear part is ``-rate`` (rate >= 0)."""
    c = -rate * h
    half = 0.5 * c
    e_half[j] = math.exp(half)
    e_full[j] = e_half[j] * e_half[j]
    if abs(half) >= 0.1:
        q_half[j] = 0.5 * h * (e_half[j] - 1.0) / half
    else:
        q_half[j] = 0.5 * h * _phi123(half)[0]
    phi1, phi2, phi3 = _phi123(c)
    w1[j] = h * (phi1 - 3.0 * phi2 + 4.0 * phi3)
    w23[j] = 2.0 * h * (phi2 - 2.0 * phi3)
    w4[j] = h * (4.0 * phi3 - phi2)


@njit(cache=True)
def advance(state, prm, u, dt):
    """Integrate one plant over ``dt`` s with the command ``u`` (V from centre) held.

    Updates ``state`` (length :data:`N_STATE`) in place; see the module docstring.
    """
    if prm[P_DELAY] > 0.5:
        u_applied = state[S_U_HELD]
    else:
        u_applied = u
    state[S_U_HELD] = u
    set_point = valve.spool_set_point(u_applied, prm[P_UOFF], int(prm[P_DAC]))
    state[S_SET_POINT] = set_point
    n_sub = max(1, int(math.ceil(dt / prm[P_HMAX] - 1e-9)))
    h = dt / n_sub
    x = state[:N_DYNAMIC]
    k1 = np.empty(N_DYNAMIC)
    k2 = np.empty(N_DYNAMIC)
    k3 = np.empty(N_DYNAMIC)
    k4 = np.empty(N_DYNAMIC)
    xa = np.empty(N_DYNAMIC)
    xs = np.empty(N_DYNAMIC)
    # Per-component ETDRK4 weights; with no linear part they are the RK4 weights.
    rates = np.zeros(N_DYNAMIC)
    e_full = np.ones(N_DYNAMIC)
    e_half = np.ones(N_DYNAMIC)
    q_half = np.full(N_DYNAMIC, 0.5 * h)
    w1 = np.full(N_DYNAMIC, h / 6.0)
    w23 = np.full(N_DYNAMIC, h / 3.0)
    w4 = np.full(N_DYNAMIC, h / 6.0)
    for _ in range(n_sub):
        rates[S_Z], rates[S_PA], rates[S_PB] = stiff_rates(x, prm)
        for j in (S_Z, S_PA, S_PB):
            if rates[j] * h > ETD_THRESHOLD:
                _set_etd_weights(j, rates[j], h, e_full, e_half, q_half, w1, w23, w4)
            else:
                # Slow enough for the explicit part: plain RK4 for this component.
                rates[j] = 0.0
                e_full[j] = 1.0
                e_half[j] = 1.0
                q_half[j] = 0.5 * h
                w1[j] = h / 6.0
                w23[j] = h / 3.0
                w4[j] = h / 6.0

        derivatives(x, set_point, prm, k1)
        for j in range(N_DYNAMIC):
            k1[j] += rates[j] * x[j]
            xa[j] = e_half[j] * x[j] + q_half[j] * k1[j]
        derivatives(xa, set_point, prm, k2)
        for j in range(N_DYNAMIC):
            k2[j] += rates[j] * xa[j]
            xs[j] = e_half[j] * x[j] + q_half[j] * k2[j]
        derivatives(xs, set_point, prm, k3)
        for j in range(N_DYNAMIC):
            k3[j] += rates[j] * xs[j]
            xs[j] = e_half[j] * xa[j] + q_half[j] * (2.0 * k3[j] - k1[j])
        derivatives(xs, set_point, prm, k4)
        for j in range(N_DYNAMIC):
            k4[j] += rates[j] * xs[j]
            x[j] = (e_full[j] * x[j] + w1[j] * k1[j] + w23[j] * (k2[j] + k3[j])
                    + w4[j] * k4[j])
    derivatives(x, set_point, prm, k1)
    state[S_ACC] = k1[S_V]
    state[S_T] += dt


@njit(cache=True)
def acceleration_at(state, prm):
    """Carriage acceleration (m/s^2) at ``state`` with its stored spool set point."""
    dx = np.empty(N_DYNAMIC)
    derivatives(state[:N_DYNAMIC], state[S_SET_POINT], prm, dx)
    return dx[S_V]


def state_derivative(packed, state, set_point):
    """Time derivative of the dynamic states (array of length N_DYNAMIC), for analysis.

    Args:
        packed: output of :func:`pack_parameters`.
        state: at least the first N_DYNAMIC entries of a state vector.
        set_point: normalised spool set point (see ``valve.spool_set_point``).

    """
    dx = np.empty(N_DYNAMIC)
    derivatives(np.ascontiguousarray(state[:N_DYNAMIC], dtype=np.float64), float(set_point),
                packed, dx)
    return dx


def chamber_equilibrium_pressure(packed, spool_position, chamber):
    """Pressure (Pa) at which chamber ``'a'`` or ``'b'`` has zero net flow, carriage at rest.

    The net flow into a chamber falls monotonically from >= 0 at p_atm to < 0 at p_s, so the
    root is bracketed; at the centred spool this is the null (leakage) equilibrium.
    """
    index = {'a': 0, 'b': 1}[chamber]

    def net_flow(p):
        flows = valve.chamber_mass_flows(spool_position, p, p, packed[P_PS], packed[P_PATM],
                                         packed[P_D0], packed[P_CMAX], packed[P_CLK],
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
    """State vector at time 0: at rest in the bristles, spool centred, chambers balanced.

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


class PressureSensor:
    """Chamber pressure transducer: Gaussian noise, ADC quantisation, span clip.

    Measured value ``Q(p + n)`` clipped to ``[0, span]``, ``n ~ N(0, noise_std^2)``; ``Q``
    rounds to the nearest of ``2^adc_bits`` codes over the span (0 bits = no quantisation).
    Used by the [14] baseline (notes §3.4); noise default 500 Pa rms (notes §4.2 [RECON]).

    Args:
        noise_std: Pa. adc_bits: int >= 0. span: upper end of the range, Pa absolute.
        rng: ``numpy.random.Generator`` or seed. Exactly one normal variate per call.

    """

    def __init__(self, noise_std=500.0, adc_bits=12, span=1.0e6, rng=None):
        if not (math.isfinite(noise_std) and noise_std >= 0.0):
            raise ValueError(f'noise_std must be finite and >= 0 Pa, got {noise_std!r}')
        if int(adc_bits) != adc_bits or not 0 <= adc_bits <= 32:
            raise ValueError(f'adc_bits must be an integer in [0, 32], got {adc_bits!r}')
        if not (math.isfinite(span) and span > 0.0):
            raise ValueError(f'span must be > 0 Pa, got {span!r}')
        self.noise_std = float(noise_std)
        self.adc_bits = int(adc_bits)
        self.span = float(span)
        self.rng = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)

    def measure(self, pressure):
        """Return one measurement (Pa) of the true absolute ``pressure``."""
        value = float(pressure) + self.rng.standard_normal() * self.noise_std
        if self.adc_bits > 0:
            lsb = self.span / 2 ** self.adc_bits
            value = min(max(round(value / lsb), 0), 2 ** self.adc_bits - 1) * lsb
        return min(max(value, 0.0), self.span)


def make_sensors(params, seed):
    """Position sensor and the two pressure sensors of one rig, seeded from ``seed``.

    Three independent streams are spawned from ``numpy.random.SeedSequence(seed)``, so
    reading pressures never shifts the position noise.
    """
    streams = [np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(3)]
    position = PositionSensor(noise_std=params.position_noise_std,
                              adc_bits=params.position_adc_bits or None,
                              span=(0.0, params.stroke),
                              linearity_error=params.position_linearity_error, rng=streams[0])
    pressures = tuple(PressureSensor(noise_std=params.pressure_noise_std,
                                     adc_bits=params.pressure_adc_bits,
                                     span=params.pressure_sensor_span, rng=rng)
                      for rng in streams[1:])
    return position, pressures


def check_step_arguments(u, dt):
    """Raise ``ValueError`` for a non-finite command or a non-positive step."""
    if not math.isfinite(dt) or dt <= 0.0:
        raise ValueError(f'dt must be a finite number of seconds > 0, got {dt!r}')
    finite = math.isfinite(u) if isinstance(u, float) else bool(np.all(np.isfinite(u)))
    if not finite:
        raise ValueError(f'u must be finite volts, got {u!r}')


class NonlinearPlant(Plant):
    """The rig: MPYE valve, DGPL-25-450 chambers, LuGre carriage, potentiometer.

    Equations and sources: valve.py, cylinder.py, friction.py; parameters with units,
    ranges and sources: ``config/rig_parameters.yaml``; integration: this module's
    docstring. ``u`` is in volts from the 5 V centre and saturates at +-5 V (0-10 V).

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
        """Place the carriage at ``position`` (m) with ``velocity`` (m/s), time 0.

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
        check_step_arguments(u, dt)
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

"""Parameters of the five baseline controllers: schema, printed values, checks, factory.

Every baseline's gains are ROS parameters of the controller node under the law's name
(``ren11.c1``, ``bone16.phi``, ...), live-tunable like ABSMC's; the model numbers and
structural switches are read-only. ``controller.type`` (read-only) selects the law. The
printed values (the paper's parameter lists, taken as SI numbers) are :data:`PAPER_VALUES`;
the values found by the common tuning procedure (``pneumatic_servo_bringup.tune``) are in
:mod:`.tuned_presets`. Nothing here imports ROS.
"""

import math

from .baselines import BASELINE_LAWS, Boubakir21Law, Bone16Law, Nguyen14Law, Ren11Law, Ren12Law

#: Selectable controller types, ABSMC first.
CONTROLLER_TYPES = ('absmc',) + tuple(BASELINE_LAWS)

_AREA = math.pi * 0.025 ** 2 / 4.0

#: The printed parameter lists (reference notes §3), as SI numbers; values the paper does
#: not print are marked in the descriptions below.
PAPER_VALUES = {
    'ren11.c1': 50.0, 'ren11.c2': 50.0, 'ren11.c3': 50.0, 'ren11.gamma': 1.0,
    'ren11.lambda': 1.0,
    'ren12.c1': 50.0, 'ren12.c2': 50.0, 'ren12.c3': 50.0, 'ren12.beta0': 1.0,
    'ren12.beta1': 1.0, 'ren12.beta2': 1.0, 'ren12.lambda': 1.0,
    'nguyen14.omega': 50.0, 'nguyen14.xi': 1.0, 'nguyen14.ks2': 1.56, 'nguyen14.delta': 1.0,
    'nguyen14.acceleration_source': 'pressure', 'nguyen14.mass': 2.0,
    'nguyen14.piston_area': _AREA, 'nguyen14.viscous': 60.0,
    'bone16.lambda': 50.0, 'bone16.ks1': 2440.0, 'bone16.phi': 0.05,
    'bone16.normalised_surface': False, 'bone16.n2': 29.5, 'bone16.n1': 218.43,
    'bone16.n0': 0.0, 'bone16.m0': 5531.3,
    'boubakir21.beta1': 1.0, 'boubakir21.beta2': 3.0, 'boubakir21.beta3': 3.0,
    'boubakir21.k0': 20.0, 'boubakir21.k': 4.0, 'boubakir21.eta0': 5.0,
    'boubakir21.sigma': 0.1,
}

_BIG = 1.0e15

# (name, type, unit, description, min, max, read_only); defaults come from the presets.
BASELINE_SPEC_ROWS = (
    ('ren11.c1', 'double', '1/s', '[11] backstepping gain c1', 0.0, 1000.0, False),
    ('ren11.c2', 'double', '1/s', '[11] backstepping gain c2', 0.0, 1000.0, False),
    ('ren11.c3', 'double', '1/s', '[11] backstepping gain c3 (not printed; read as c1)',
     0.0, 1000.0, False),
    ('ren11.gamma', 'double', 'SI', '[11] adaptation gain, Gamma = gamma I on (a1, a2, a3): '
     'units 1/(m^2 s^2), 1/m^2, s^2/m^2 per component', 0.0, _BIG, False),
    ('ren11.lambda', 'double', 'V s^7/m^3', '[11] adaptation gain of rho_hat (estimate of b)', 0.0, _BIG, False),
    ('ren12.c1', 'double', '1/s', '[12] backstepping gain c1', 0.0, 1000.0, False),
    ('ren12.c2', 'double', '1/s', '[12] backstepping gain c2', 0.0, 1000.0, False),
    ('ren12.c3', 'double', '1/s', '[12] backstepping gain c3 (not printed; read as c1)',
     0.0, 1000.0, False),
    ('ren12.beta0', 'double', '1/(m^2 s^2)', '[12] adaptation gain of the a1 estimate', 0.0, _BIG, False),
    ('ren12.beta1', 'double', '1/m^2', '[12] adaptation gain of the a2 estimate',
     0.0, _BIG, False),
    ('ren12.beta2', 'double', 's^2/m^2', '[12] adaptation gain of the a3 estimate',
     0.0, _BIG, False),
    ('ren12.lambda', 'double', '1/(V^2 s^2)', '[12] adaptation gain of g_hat',
     0.0, _BIG, False),
    ('nguyen14.omega', 'double', 'rad/s', '[14] sliding-surface bandwidth omega',
     0.0, 1000.0, False),
    ('nguyen14.xi', 'double', '', '[14] sliding-surface damping ratio xi', 0.0, 100.0, False),
    ('nguyen14.ks2', 'double', 'V', '[14] relay amplitude ks2 about the valve centre',
     0.0, 5.0, False),
    ('nguyen14.delta', 'double', 'm/s^2', '[14] relay dead band on s (not printed)',
     0.0, 1.0e4, False),
    ('nguyen14.acceleration_source', 'string', '', "[14] acceleration from the chamber "
     "'pressure' sensors (the plant must publish them) or from the 'estimator'", None, None,
     True),
    ('nguyen14.mass', 'double', 'kg', '[14] moving mass M of the pressure-to-acceleration '
     'model', 1.0e-3, 1.0e3, True),
    ('nguyen14.piston_area', 'double', 'm^2', '[14] piston area A', 1.0e-6, 1.0, True),
    ('nguyen14.viscous', 'double', 'N s/m', '[14] viscous friction of the acceleration model', 0.0, 1.0e5, True),
    ('bone16.lambda', 'double', '1/s', '[16] sliding-surface bandwidth lambda',
     0.0, 1000.0, False),
    ('bone16.ks1', 'double', 'm/s^3', '[16] switching gain ks1 (divided by m0 into volts)', 0.0, 1.0e7, False),
    ('bone16.phi', 'double', 'm/s^2', '[16] boundary-layer width phi, m/s^2 (m with '
     'bone16.normalised_surface)', 0.0, 1.0e4, False),
    ('bone16.normalised_surface', 'bool', '', '[16] divide s by lambda^2 so that phi is in '
     'metres (the printed scaling is ambiguous)', None, None, True),
    ('bone16.n2', 'double', '1/s', '[16] model n2 of Y/U = m0/(s^3 + n2 s^2 + n1 s + n0)',
     -1.0e4, 1.0e4, True),
    ('bone16.n1', 'double', '1/s^2', '[16] model n1', -1.0e6, 1.0e6, True),
    ('bone16.n0', 'double', '1/s^3', '[16] model n0', -1.0e6, 1.0e6, True),
    ('bone16.m0', 'double', 'm/(V s^3)', '[16] model gain m0', 0.0, 1.0e7, True),
    ('boubakir21.beta1', 'double', '', '[21] coefficient of K0^3 xi in s', 0.0, 1.0e3, False),
    ('boubakir21.beta2', 'double', '', '[21] coefficient of K0^2 e in s', 0.0, 1.0e3, False),
    ('boubakir21.beta3', 'double', '', "[21] coefficient of K0 e' in s", 0.0, 1.0e3, False),
    ('boubakir21.k0', 'double', 'rad/s', '[21] bandwidth K0 of the error polynomial',
     0.0, 1000.0, False),
    ('boubakir21.k', 'double', '1/s', '[21] linear gain K on s', 0.0, 1.0e4, False),
    ('boubakir21.eta0', 'double', 'SI', '[21] adaptation gain of the PID gains: units '
     '1/(m^2 s^2), 1/(m^2 s^4), 1/m^2 for P, I, D', 0.0, _BIG, False),
    ('boubakir21.sigma', 'double', '1/s', '[21] sigma-modification (leakage to 0)',
     0.0, 1.0e3, False),
)

#: Names of the live baseline gains (what a ``gain_preset`` switch sets besides ABSMC's).
LIVE_BASELINE_PARAMETERS = tuple(row[0] for row in BASELINE_SPEC_ROWS if not row[6])

# The designed rate of each law that the sampling period must support.
_RATE_NAMES = {
    'ren11': ('ren11.c1', 'ren11.c2', 'ren11.c3'),
    'ren12': ('ren12.c1', 'ren12.c2', 'ren12.c3'),
    'nguyen14': ('nguyen14.omega',),
    'bone16': ('bone16.lambda',),
    'boubakir21': ('boubakir21.k0',),
}


def baseline_violations(values):
    """Problems of the selected baseline's parameters that would break its loop.

    Checks, for ``controller.type`` only: the rates that must be > 0 for the law to
    converge (backstepping c_i, surface bandwidths), the sampling limit (each designed rate
    r with r * control.period <= 1: a 10 ms loop cannot place a pole beyond 100 rad/s),
    the boundary layer phi > 0 of [16], the relay amplitude of [14] within the command
    limits, and for [21] a Hurwitz sliding polynomial p^3 + beta3 K0 p^2 + beta2 K0^2 p +
    beta1 K0^3 (Routh: all coefficients > 0 and beta3 beta2 > beta1) and K > 0.
    """
    kind = values.get('controller.type')
    if kind not in BASELINE_LAWS:
        return []
    problems = []
    period = values.get('control.period', 0.01)
    for name in _RATE_NAMES[kind]:
        rate = values[name]
        if not rate > 0.0:
            problems.append(f'{name} = {rate!r} must be > 0 for the {kind} loop to converge')
        elif rate * period > 1.0:
            problems.append(f'{name} = {rate!r} 1/s is beyond what control.period = '
                            f'{period!r} s supports ({name} * period = {rate * period:.3g} '
                            '> 1)')
    if kind == 'nguyen14':
        ks2 = values['nguyen14.ks2']
        u_min, u_max = values.get('limits.u_min', -2.0), values.get('limits.u_max', 2.0)
        if not 0.0 < ks2 <= min(u_max, -u_min):
            problems.append(f'nguyen14.ks2 = {ks2!r} V must be > 0 and within the command '
                            f'limits [{u_min!r}, {u_max!r}] V')
        if values['nguyen14.acceleration_source'] not in ('pressure', 'estimator'):
            problems.append("nguyen14.acceleration_source = "
                            f"{values['nguyen14.acceleration_source']!r} must be 'pressure' "
                            "or 'estimator'")
        if not values['nguyen14.xi'] > 0.0:
            problems.append(f"nguyen14.xi = {values['nguyen14.xi']!r} must be > 0")
    elif kind == 'bone16':
        if not values['bone16.phi'] > 0.0:
            problems.append(f"bone16.phi = {values['bone16.phi']!r} must be > 0 (boundary "
                            'layer)')
        if not values['bone16.m0'] > 0.0:
            problems.append(f"bone16.m0 = {values['bone16.m0']!r} m/(V s^3) must be > 0")
    elif kind == 'boubakir21':
        b1, b2, b3 = (values[f'boubakir21.beta{i}'] for i in (1, 2, 3))
        if not (b1 > 0.0 and b2 > 0.0 and b3 > 0.0 and b3 * b2 > b1):
            problems.append(f'boubakir21: p^3 + beta3 K0 p^2 + beta2 K0^2 p + beta1 K0^3 is '
                            f'not Hurwitz (beta1 = {b1!r}, beta2 = {b2!r}, beta3 = {b3!r}; '
                            'need all > 0 and beta3 beta2 > beta1)')
        if not values['boubakir21.k'] > 0.0:
            problems.append(f"boubakir21.k = {values['boubakir21.k']!r} 1/s must be > 0")
    return problems


def baseline_gains_from_values(kind, values):
    """Return the :class:`BaselineGains` of law ``kind`` from a parameter set."""
    cls = BASELINE_LAWS[kind]
    return cls.make_gains(**{g: float(values[f'{kind}.{g}']) for g in cls.GAINS})


def baseline_law_from_values(kind, values, options, nominal, limits):
    """Build the baseline law ``kind`` (not validated; see :func:`baseline_violations`).

    Args:
        kind: a key of :data:`BASELINE_LAWS`.
        values: the full parameter set.
        options: the :class:`AdaptationOptions` (from ``adaptation.*``).
        nominal: dict a1, a2, a3, g of the nominal model.
        limits: (u_min, u_max), V.

    """
    gains = baseline_gains_from_values(kind, values)
    common = dict(nominal, u_min=limits[0], u_max=limits[1])
    if kind == 'nguyen14':
        return Nguyen14Law(gains, options,
                           acceleration_source=values['nguyen14.acceleration_source'],
                           mass=values['nguyen14.mass'],
                           piston_area=values['nguyen14.piston_area'],
                           viscous=values['nguyen14.viscous'], **common)
    if kind == 'bone16':
        return Bone16Law(gains, options, n2=values['bone16.n2'], n1=values['bone16.n1'],
                         n0=values['bone16.n0'], m0=values['bone16.m0'],
                         normalised_surface=values['bone16.normalised_surface'], **common)
    cls = {'ren11': Ren11Law, 'ren12': Ren12Law, 'boubakir21': Boubakir21Law}[kind]
    return cls(gains, options, **common)

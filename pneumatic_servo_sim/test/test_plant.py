"""Nonlinear plant: equilibrium, holding, velocity per volt, linearisation, step size,
determinism, parameters, sensors."""

import math
import pickle

import numpy as np
import pytest

from pneumatic_servo_sim.core import friction, valve
from pneumatic_servo_sim.core import plant as pl
from pneumatic_servo_sim.core import rig_parameters as rp
from pneumatic_servo_sim.core.base import Plant, PlantSample


def test_is_a_plant_with_the_shared_interface():
    plant = pl.NonlinearPlant(seed=0)
    assert isinstance(plant, Plant)
    sample = plant.true_sample()
    assert isinstance(sample, PlantSample)
    assert (sample.t, sample.position, sample.velocity) == (0.0, 0.225, 0.0)
    plant.step(0.0, 0.01)
    assert plant.true_sample().t == pytest.approx(0.01)


def test_null_equilibrium_is_symmetric():
    p_a, p_b = pl.null_equilibrium_pressures()
    params = rp.default_parameters()
    assert p_a == p_b
    # Leakage balance p_s psi(p0/p_s) = p0 (choked exhaust) gives p0 = 0.757 p_s, 5.31 bar;
    # the reference notes §4.4 quote 5.07 bar (0.72 p_s) for their leakage model.
    assert p_a / params.supply_pressure == pytest.approx(0.757, abs=0.002)
    assert valve.flow_function(p_a / params.supply_pressure, params.critical_pressure_ratio,
                               params.laminar_pressure_ratio) == pytest.approx(
        p_a / params.supply_pressure, rel=1e-9)


def test_closed_valve_holds_the_carriage():
    """u = 0 for 5 s: no drift at the null; from unbalanced pressures it settles and holds."""
    plant = pl.NonlinearPlant(seed=0)
    for _ in range(500):
        plant.step(0.0, 0.01)
    assert abs(plant.true_sample().position - 0.225) < 1e-9
    # Chambers 0.3 bar apart: the carriage moves until friction and the pneumatic spring
    # hold it; leakage then equalises the pressures slowly; the drift stays bounded.
    plant.reset(0.225, pressure_a=5.4e5, pressure_b=5.1e5)
    positions = []
    for _ in range(500):
        plant.step(0.0, 0.01)
        positions.append(plant.true_sample().position)
    positions = np.array(positions)
    assert np.max(np.abs(positions - 0.225)) < 5e-3
    assert np.ptp(positions[250:]) < 0.2e-3
    assert abs(plant.true_sample().velocity) < 1e-3


def _steady_velocity(u, params=None):
    plant = pl.NonlinearPlant(params, seed=0)
    plant.reset(0.03 if u > 0 else 0.42)
    velocities = []
    for _ in range(int(0.3 / 0.01)):
        plant.step(u, 0.01)
        velocities.append(plant.true_sample().velocity)
    return float(np.mean(velocities[-5:]))


FORMER_VALVE = {'spool_overlap': 0.02, 'spool_overlap_asymmetry': 0.0,
                'spool_progressive_width': 0.0, 'port_restriction_ratio': 0.0,
                'leakage_fraction': 0.01, 'nominal_flow': 700e-3 / 60}


def test_open_loop_velocity_per_volt_is_about_one_metre_per_second():
    """Notes §4.4: ~1 m/s per V beyond the dead band, with the former sharp, linear valve
    (measured here after 0.3 s: 0.39 m/s at 0.5 V, 0.90 m/s at 1 V, 1.04 m/s per V)."""
    former = rp.default_parameters(**FORMER_VALVE)
    v_half = _steady_velocity(0.5, former)
    v_one = _steady_velocity(1.0, former)
    assert 0.3 < v_half < 0.5
    assert 0.8 < v_one < 1.2
    assert 0.8 < (v_one - v_half) / 0.5 < 1.3
    assert _steady_velocity(-1.0, former) == pytest.approx(-v_one, rel=1e-9)  # symmetric
    assert abs(_steady_velocity(0.05, former)) < 1e-3  # inside the 0.1 V dead band


def test_open_loop_velocity_of_the_catalogue_valve():
    """The fitted MPYE-5 (valve_curve.py): a wider dead band, wider above 5 V than below,
    and a steeper answer past it (measured: 0.00 / -0.06 m/s at +-0.3 V, 0.60 / -0.94 m/s
    at +-1 V, 1.40 / -1.70 m/s at +-1.5 V: 1.6 and 1.5 m/s per V between 1 and 1.5 V,
    as the catalogue's 31 %/V past the overlap against the former linear 20 %/V implies)."""
    assert abs(_steady_velocity(0.3)) < 1e-3  # the side above 5 V: still closed
    assert -0.15 < _steady_velocity(-0.3) < -0.02  # below 5 V: opening
    v_one, v_minus = _steady_velocity(1.0), _steady_velocity(-1.0)
    assert 0.4 < v_one < -v_minus < 1.2
    for sign, v in ((1.0, v_one), (-1.0, v_minus)):
        gain = (_steady_velocity(1.5 * sign) - v) / (0.5 * sign)
        assert 1.2 < gain < 1.9


def _jacobian(packed, x, set_point, n=7):
    jac = np.zeros((n, n))
    for j in range(n):
        eps = 1.0 if j in (pl.S_PA, pl.S_PB) else 1e-8
        dx = np.zeros(x.size)
        dx[j] = eps
        jac[:, j] = (pl.state_derivative(packed, x + dx, set_point)[:n]
                     - pl.state_derivative(packed, x - dx, set_point)[:n]) / (2 * eps)
    return jac


def test_linearisation_at_mid_stroke_matches_closed_form():
    """Finite-difference Jacobian at the null vs notes §2.1 (viscous friction, d0 = 0).

    a2 = -2 n p0 A^2 / (M V), g = 2 n R T A K_q / (M V) with K_q = rho C_max p0 / 5 V
    (valve.flow_gain_at_null), a3 = -sigma_2 / M. Tolerance 1e-6 relative (measured
    agreement ~1e-9: a2 = -1274.8 1/s^2, g = 1424.2 m s^-3 V^-1, a3 = -30 1/s for the
    defaults). The spool loop is static in the 3rd-order model: dx_s / du = 1/5 per V.
    """
    # The fitted valve's series restriction steepens the null's gain by sqrt(1 + k^2)
    # (valve.flow_gain_at_null); k = 0 and q_nN = 700 l/min give the pinned notes values.
    for ratio, flow, g_pinned in ((0.0, 700e-3 / 60, 1424.2), (0.8874, None, None)):
        params = rp.default_parameters(
            spool_overlap=0.0, spool_overlap_asymmetry=0.0, spool_progressive_width=0.0,
            port_restriction_ratio=ratio, friction_model=friction.VISCOUS, dac_bits=0,
            leakage_fraction=0.01, **({} if flow is None else {'nominal_flow': flow}))
        packed = pl.pack_parameters(params)
        x = pl.initial_state(packed, 0.225)
        jac = _jacobian(packed, x, 0.0)
        p0 = x[pl.S_PA]
        area = packed[pl.P_AREA]
        mass = params.moving_mass
        vol = params.dead_volume_a + area * 0.225
        n = params.polytropic_exponent
        k_q = valve.flow_gain_at_null(packed[pl.P_CMAX], 0.0, p0, packed[pl.P_RHO_T], ratio)
        a2_closed = -2 * n * p0 * area ** 2 / (mass * vol)
        g_closed = 2 * n * packed[pl.P_RT] * area * k_q / (mass * vol)
        v, pa, pb, xs = pl.S_V, pl.S_PA, pl.S_PB, pl.S_XS
        a2_num = jac[v, pa] * jac[pa, v] + jac[v, pb] * jac[pb, v]
        g_num = (jac[v, pa] * jac[pa, xs] + jac[v, pb] * jac[pb, xs]) / valve.COMMAND_HALF_SPAN
        assert a2_num == pytest.approx(a2_closed, rel=1e-6)
        assert g_num == pytest.approx(g_closed, rel=1e-6)
        assert jac[v, v] == pytest.approx(-params.viscous_friction / mass, rel=1e-9)
        assert a2_closed == pytest.approx(-1274.8, abs=0.5)
        if g_pinned is not None:
            assert g_closed == pytest.approx(g_pinned, abs=0.5)
    # The full linearised model (spool dynamics, leakage K_c) agrees with the 3rd-order
    # closed form within 3 % in gain up to 5 Hz.
    b_vec = np.zeros(7)
    b_vec[pl.S_XSD] = params.spool_natural_frequency ** 2 / valve.COMMAND_HALF_SPAN
    for f in (0.5, 1.0, 2.0, 5.0):
        s = 2j * math.pi * f
        full = np.linalg.solve(s * np.eye(7) - jac, b_vec)[pl.S_Y]
        third = g_closed / (s ** 3 + params.viscous_friction / mass * s ** 2 - a2_closed * s)
        assert abs(full) == pytest.approx(abs(third), rel=0.03)


def _staircase_run(max_substep, seconds=3.0, seed=5):
    rng = np.random.default_rng(seed)
    params = rp.default_parameters(max_substep=max_substep)
    plant = pl.NonlinearPlant(params, seed=0)
    out = []
    # A +-1 V staircase, then a run into the B-end stop at ~1 m/s and back off it.
    commands = np.concatenate([np.repeat(rng.uniform(-1.0, 1.0, int(seconds / 0.1)), 10),
                               np.full(60, 1.2), np.full(40, -0.3)])
    for u in commands:
        plant.step(u, 0.01)
        out.append(plant.state[:4].copy())
    return np.array(out)


def test_halving_the_internal_step():
    """0.2 ms (default) vs 0.1 ms: +-1 V staircase through stick-slip, then into a stop.

    Measured: 1.3 um position, 2e-4 m/s velocity, 19 Pa pressure (0.1 vs 0.05 ms: 0.7 um,
    1.3e-5 m/s, 13 Pa; 0.2 vs 0.01 ms: 0.8 um).
    """
    coarse = _staircase_run(2e-4)
    fine = _staircase_run(1e-4)
    diff = np.max(np.abs(coarse - fine), axis=0)
    assert np.ptp(fine[:, 0]) > 0.2  # the run covers most of the stroke
    assert np.max(fine[:, 0]) > 0.45  # and hits the end stop
    assert diff[0] < 5e-6   # position, m
    assert diff[1] < 1e-3   # velocity, m/s
    assert max(diff[2], diff[3]) < 100.0  # pressures, Pa


def _run(params, seed, n=300):
    plant = pl.NonlinearPlant(params, seed=seed)
    rng = np.random.default_rng(1)
    out = []
    for u in rng.uniform(-0.5, 0.5, n):
        out.append((plant.measure(), *plant.measure_pressures()))
        plant.step(u, 0.01)
    return np.array(out), plant.state


def test_same_seed_is_bit_identical_and_other_seed_differs():
    params = rp.sample_parameters(np.random.default_rng(3))
    first, state_1 = _run(params, 42)
    second, state_2 = _run(params, 42)
    assert np.array_equal(first, second)
    assert np.array_equal(state_1, state_2)
    other, state_3 = _run(params, 43)
    assert not np.array_equal(first, other)
    assert np.array_equal(state_1, state_3)  # noise only enters through the sensors


def test_randomised_parameters_are_seeded_and_within_ranges():
    specs = rp.load_parameter_specs()
    draws = [rp.sample_parameters(np.random.default_rng(s)) for s in range(20)]
    assert rp.sample_parameters(np.random.default_rng(7)) == draws[7]
    assert draws[0] != draws[1]
    for params in draws:
        for name, spec in specs.items():
            if spec.range is None:
                assert params[name] == spec.default
            else:
                assert spec.range[0] <= params[name] <= spec.range[1]
        assert params.static_friction >= params.coulomb_friction
        assert params.bristle_damping < 2 * math.sqrt(params.bristle_stiffness
                                                      * params.moving_mass)
    varied = [n for n, s in specs.items() if s.range is not None]
    assert all(len({p[n] for p in draws}) > 1 for n in varied)


def test_parameter_file_has_units_sources_and_parses_without_pyyaml():
    path = rp.find_parameter_file()
    with open(path, encoding='utf-8') as stream:
        text = stream.read()
    ours = rp.parse_simple_yaml(text)
    yaml = pytest.importorskip('yaml')
    assert ours == yaml.safe_load(text)
    for spec in rp.load_parameter_specs().values():
        assert spec.unit and spec.source and spec.description


def test_parameters_pickle_and_load_from_another_file(tmp_path, monkeypatch):
    params = rp.sample_parameters(np.random.default_rng(5))
    assert pickle.loads(pickle.dumps(params)) == params
    with open(rp.find_parameter_file(), encoding='utf-8') as stream:
        text = stream.read()
    other = tmp_path / 'rig_parameters.yaml'
    mass_entry = '    default: 2.0\n    unit: kg'
    assert mass_entry in text
    other.write_text(text.replace(mass_entry, '    default: 2.5\n    unit: kg'))
    monkeypatch.setenv(rp.CONFIG_ENV, str(other))
    assert rp.find_parameter_file() == str(other)
    assert rp.load_parameter_specs()['moving_mass'].default == 2.5


def test_invalid_parameters_are_rejected_with_the_reason():
    with pytest.raises(ValueError, match='static_friction'):
        rp.default_parameters(static_friction=10.0)
    with pytest.raises(ValueError, match='unknown'):
        rp.default_parameters(mass=2.0)
    with pytest.raises(ValueError, match='io_delay_steps'):
        rp.default_parameters(io_delay_steps=2)
    plant = pl.NonlinearPlant(seed=0)
    with pytest.raises(ValueError, match='position'):
        plant.reset(0.5)
    with pytest.raises(ValueError, match='u must be finite'):
        plant.step(math.nan, 0.01)
    with pytest.raises(ValueError, match='dt'):
        plant.step(0.0, 0.0)


def test_one_sample_io_delay():
    commands = [0.0] * 5 + [0.8] * 30
    traces = {}
    for delay in (0, 1):
        plant = pl.NonlinearPlant(rp.default_parameters(io_delay_steps=delay, io_delay=0.0),
                                  seed=0)
        trace = []
        for u in commands:
            plant.step(u, 0.01)
            trace.append(plant.true_sample().position)
        traces[delay] = np.array(trace)
    assert np.array_equal(traces[1][1:], traces[0][:-1])


def _delay_trace(steps=0, delay=0.0, dt=0.01):
    commands = [0.0] * 5 + [1.2] * 25 + [-0.6] * 20
    plant = pl.NonlinearPlant(rp.default_parameters(io_delay_steps=steps, io_delay=delay),
                              seed=0)
    trace = []
    for u in commands:
        plant.step(u, dt)
        trace.append(plant.state)
    return np.array(trace)


def test_fractional_io_delay():
    """The command acts io_delay after its sample: 0 = today's path, dt = one whole step."""
    none = _delay_trace()
    one_step = _delay_trace(steps=1)
    # A delay of exactly one period is the whole-sample delay (the same substeps).
    full = _delay_trace(delay=0.01)
    assert np.max(np.abs(full[:, pl.S_Y] - one_step[:, pl.S_Y])) <= 1e-12
    assert np.max(np.abs(full[:, pl.S_PA] - one_step[:, pl.S_PA])) <= 1e-6
    # A fraction lies between, strictly while the carriage answers the step.
    part = _delay_trace(delay=0.004)
    y0, y1, yf = none[:, pl.S_Y], one_step[:, pl.S_Y], part[:, pl.S_Y]
    rising = slice(8, 30)
    assert np.all(y1[rising] < yf[rising]) and np.all(yf[rising] < y0[rising])
    # ... and about 0.4 of the way (a small delay shifts the answer in time).
    share = (y0[rising] - yf[rising]) / (y0[rising] - y1[rising])
    assert np.median(share) == pytest.approx(0.4, abs=0.1)
    # One whole step plus a fraction: the fraction's trace, one step later.
    both = _delay_trace(steps=1, delay=0.004)
    for column in (pl.S_Y, pl.S_V, pl.S_PA, pl.S_PB):
        assert np.allclose(both[1:, column], part[:-1, column], rtol=1e-12, atol=1e-12)
    with pytest.raises(ValueError, match='io_delay'):
        pl.NonlinearPlant(rp.default_parameters(io_delay=0.02), seed=0).step(0.0, 0.01)
    with pytest.raises(ValueError, match='io_delay'):
        rp.default_parameters(io_delay=-1e-3)


def test_zero_io_delay_is_the_undelayed_path():
    """io_delay = 0 integrates each step in one piece with the command just given."""
    plant = pl.NonlinearPlant(rp.default_parameters(io_delay=0.0), seed=0)
    state = plant.state
    pl.advance(state, plant.packed_parameters, 1.2, 0.01)
    plant.step(1.2, 0.01)
    assert np.array_equal(plant.state, state)
    assert state[pl.S_SET_POINT] == valve.spool_set_point(1.2, 0.0, 12)


def test_sensors_measure_the_true_state():
    plant = pl.NonlinearPlant(seed=0)
    lsb = 0.45 / 4096
    ys = np.array([plant.measure() for _ in range(2000)])
    assert np.all(np.abs(ys - 0.225) < 0.3e-3)
    assert np.allclose(ys / lsb, np.round(ys / lsb))
    pressures = np.array([plant.measure_pressures() for _ in range(2000)])
    p0 = plant.true_sample().pressure_a
    assert np.mean(pressures, axis=0) == pytest.approx([p0, p0], abs=60.0)
    assert np.std(pressures[:, 0]) == pytest.approx(500.0, rel=0.1)
    sensor = pl.PressureSensor(noise_std=0.0, adc_bits=0, rng=1)
    assert sensor.measure(3.21e5) == 3.21e5

"""Plant selection: one parameter schema for the plant side, and the factory built on it.

Pure Python (no ROS): the plant simulator node, the offline closed loop and the tests all
build their plant here, so the same parameters give the same plant everywhere.
"""

from pneumatic_servo_control.core.parameters import structural

from pneumatic_servo_sim.core import LinearPlant, PositionSensor

PLANT_MODELS = ('linear', 'nonlinear')


#: Parameters of the plant model and its sensor (all structural: read-only at runtime).
PLANT_PARAMETERS = (
    structural('model', 'string', 'nonlinear', '', "Plant model: 'linear' (paper eq. 2) or "
          "'nonlinear' (valve, chambers, friction; config/rig_parameters.yaml)",
          choices=PLANT_MODELS),
    structural('rig.randomise', 'bool', False, '', 'Nonlinear model: draw the rig parameters '
          'within their stated ranges from the seed (a Monte-Carlo trial)'),
    structural('rig.moving_mass', 'double', 0.0, 'kg', 'Nonlinear model: moving mass; 0 = the '
          'value of rig_parameters.yaml', 0.0, 50.0),
    structural('seed', 'integer', 0, '', "Seed of the plant's random generator (sensor noise); "
          'the same seed gives the same run, bit for bit', 0, 2 ** 31 - 1),
    structural('initial_position', 'double', 0.225, 'm', 'Carriage position at t = 0', 0.0, 0.45),
    structural('linear.a1', 'double', 0.0, '1/s^3', 'a1 of eq. 2 (M = 2 kg linearisation)',
          -1e6, 1e6),
    structural('linear.a2', 'double', -1217.0, '1/s^2', 'a2 of eq. 2 (M = 2 kg linearisation)',
          -1e6, 1e6),
    structural('linear.a3', 'double', -30.0, '1/s', 'a3 of eq. 2 (M = 2 kg linearisation)',
          -1e4, 1e4),
    structural('linear.g', 'double', 1458.0, 'm/(s^3 V)', 'g = 1/b of eq. 2 (M = 2 kg '
          'linearisation)', 1e-3, 1e6),
    structural('sensor.noise_std', 'double', 0.05e-3, 'm', 'Potentiometer noise, standard '
          'deviation', 0.0, 0.01),
    structural('sensor.adc_bits', 'integer', 12, 'bit', 'ADC resolution over the 450 mm span',
          1, 32),
    structural('sensor.pressures', 'bool', False, '', 'Nonlinear model: also measure the two '
          'chamber pressures (rig_parameters.yaml noise and ADC) and publish them in each '
          'measurement, for controllers that use them (ref. [14])'),
)

PLANT_DEFAULTS = {spec.name: spec.default for spec in PLANT_PARAMETERS}


def make_rig_parameters(values=None):
    """The nonlinear rig's RigParameters that a (possibly partial) parameter set describes.

    The one place that turns ``sensor.*``, ``rig.*`` and ``seed`` into a rig: the plant
    node, the offline loop and the batch runner of the comparison study all build it here.
    """
    import numpy as np

    from pneumatic_servo_sim.core.rig_parameters import default_parameters, sample_parameters
    v = dict(PLANT_DEFAULTS)
    v.update(values or {})
    overrides = {'position_noise_std': v['sensor.noise_std'],
                 'position_adc_bits': v['sensor.adc_bits']}
    if v['rig.moving_mass'] > 0.0:
        overrides['moving_mass'] = v['rig.moving_mass']
    rig = default_parameters(**overrides)
    if v['rig.randomise']:
        # A separate stream from the sensor's, so randomising does not shift the noise.
        rig = sample_parameters(np.random.default_rng([int(v['seed']), 1]), base=rig)
    return rig


def make_plant(values=None):
    """Build the plant described by a (possibly partial) parameter set."""
    v = dict(PLANT_DEFAULTS)
    v.update(values or {})
    if v['model'] not in PLANT_MODELS:
        raise ValueError(f"plant model {v['model']!r} is unknown; valid models: "
                         + ', '.join(PLANT_MODELS))
    if v['sensor.pressures'] and v['model'] != 'nonlinear':
        raise ValueError(f"sensor.pressures = True needs the nonlinear model (model "
                         f"{v['model']!r} has no chambers)")
    seed = int(v['seed'])
    if v['model'] == 'linear':
        sensor = PositionSensor(noise_std=v['sensor.noise_std'],
                                adc_bits=v['sensor.adc_bits'], rng=seed)
        plant = LinearPlant(a1=v['linear.a1'], a2=v['linear.a2'], a3=v['linear.a3'],
                            g=v['linear.g'], sensor=sensor)
    else:
        # Imported here: the nonlinear model compiles its inner loop (numba) on first use.
        from pneumatic_servo_sim.core.plant import NonlinearPlant
        plant = NonlinearPlant(make_rig_parameters(v), seed=seed)
    plant.reset(v['initial_position'])
    return plant

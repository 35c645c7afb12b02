"""
Plant selection: one parameter schema for the plant side, and the factory built on it.

Pure Python (no ROS): the plant simulator node, the offline closed loop and the tests all
build their plant here, so the same parameters give the same plant everywhere.
"""

from pneumatic_servo_control.schema.plant import PLANT_MODELS, PLANT_PARAMETERS
from pneumatic_servo_control.schema.spec import defaults

from pneumatic_servo_sim.core import LinearPlant, PositionSensor


PLANT_DEFAULTS = defaults(PLANT_PARAMETERS)


def make_rig_parameters(values=None):
    """
    Return the nonlinear rig's RigParameters that a (possibly partial) parameter set describes.

    The one place that turns ``sensor.*``, ``rig.*`` and ``seed`` into a rig: the plant
    node, the offline loop and the batch runner of the comparison study all build it here.
    """
    import numpy as np

    from pneumatic_servo_sim.core.rig_parameters import default_parameters, sample_parameters
    v = dict(PLANT_DEFAULTS)
    v.update(values or {})
    overrides = {'position_noise_std': v['sensor.noise_std'],
                 'position_adc_bits': v['sensor.adc_bits'],
                 'io_delay_steps': int(v['rig.io_delay_steps'])}
    if v['rig.io_delay'] >= 0.0:
        overrides['io_delay'] = float(v['rig.io_delay'])
    fixed = ()
    if v['rig.valve'] == 'former':
        from pneumatic_servo_sim.core.rig_parameters import FORMER_VALVE
        overrides.update(FORMER_VALVE)
        fixed = tuple(FORMER_VALVE)
    elif v['rig.valve'] != 'catalogue':
        raise ValueError(f"rig.valve {v['rig.valve']!r} is unknown; valid: catalogue, former")
    if v['rig.moving_mass'] > 0.0:
        # A payload is a configuration of the rig, not an uncertainty: a randomised rig
        # keeps it (rig_parameters.yaml, the note above its parameters).
        overrides['moving_mass'] = v['rig.moving_mass']
        fixed += ('moving_mass',)
    rig = default_parameters(**overrides)
    if v['rig.randomise']:
        # A separate stream from the sensor's, so randomising does not shift the noise.
        rig = sample_parameters(np.random.default_rng([int(v['seed']), 1]), base=rig,
                                fixed=fixed)
    return rig


def make_plant(values=None):
    """Build the plant described by a (possibly partial) parameter set."""
    v = dict(PLANT_DEFAULTS)
    v.update(values or {})
    if v['model'] not in PLANT_MODELS:
        raise ValueError(f"plant model {v['model']!r} is unknown; valid models: "
                         + ', '.join(PLANT_MODELS))
    if v['sensor.pressures'] and v['model'] != 'nonlinear':
        raise ValueError(f'sensor.pressures = True needs the nonlinear model (model '
                         f"{v['model']!r} has no chambers)")
    seed = int(v['seed'])
    if v['model'] == 'linear':
        sensor = PositionSensor(noise_std=v['sensor.noise_std'],
                                adc_bits=v['sensor.adc_bits'], rng=seed)
        plant = LinearPlant(a1=v['linear.a1'], a2=v['linear.a2'], a3=v['linear.a3'],
                            g=v['linear.g'], sensor=sensor)
    else:
        # Imported here: the nonlinear model compiles its inner loop (numba) on first use.
        try:
            from pneumatic_servo_sim.core.plant import NonlinearPlant
        except ModuleNotFoundError as exc:
            if exc.name != 'numba':
                raise
            raise RuntimeError('the nonlinear plant needs numba: install it (pip install '
                               'numba, or the rosdep key python3-numba)') from None
        plant = NonlinearPlant(make_rig_parameters(v), seed=seed)
    plant.reset(v['initial_position'])
    return plant

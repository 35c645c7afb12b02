"""
Parameters of the plant model and its sensor (simulator, offline loop, batch runner).

All read-only: the plant is built once per run from them (``pneumatic_servo_sim.plant_factory``).
"""

from pneumatic_servo_control.schema.spec import read_only

PLANT_MODELS = ('linear', 'nonlinear')


#: Parameters of the plant model and its sensor (all structural: read-only at runtime).
PLANT_PARAMETERS = (
    read_only('model', 'string', 'nonlinear', '', "Plant model: 'linear' (paper eq. 2) or "
              "'nonlinear' (valve, chambers, friction; config/rig_parameters.yaml)",
              choices=PLANT_MODELS),
    read_only('rig.randomise', 'bool', False, '', 'Nonlinear model: draw the rig parameters '
              'within their stated ranges from the seed (a Monte-Carlo trial)'),
    read_only('rig.moving_mass', 'double', 0.0, 'kg', 'Nonlinear model: moving mass; 0 = the '
              'value of rig_parameters.yaml (kept when the rig is randomised)', 0.0, 50.0),
    read_only('rig.io_delay_steps', 'integer', 0, 'sample', 'Nonlinear model: computation/IO '
              'delay; 0 = each command acts over the interval it was given for, 1 = one step '
              'later', 0, 1),
    read_only('rig.valve', 'string', 'catalogue', '', "Nonlinear model: 'catalogue' = the "
              "valve fitted to Festo's MPYE-5 flow curve (rig_parameters.yaml), 'former' = the "
              'earlier sharp 0.1 V overlap, linear valve the controller presets were tuned on '
              '(kept when the rig is randomised)', choices=('catalogue', 'former')),
    read_only('rig.io_delay', 'double', -1.0, 's', 'Nonlinear model: fractional I/O delay on '
              'top of rig.io_delay_steps, each command acting this long after its sample (at '
              'most one period); < 0 = the value of rig_parameters.yaml, the latency measured '
              'on the rig runner', -1.0, 1.0),
    read_only('seed', 'integer', 0, '', "Seed of the plant's random generator (sensor noise); "
              'the same seed gives the same run, bit for bit', 0, 2 ** 31 - 1),
    read_only('initial_position', 'double', 0.225, 'm', 'Carriage position at t = 0', 0.0, 0.45),
    read_only('linear.a1', 'double', 0.0, '1/s^3', 'a1 of eq. 2 (M = 2 kg linearisation)',
              -1e6, 1e6),
    read_only('linear.a2', 'double', -1217.0, '1/s^2', 'a2 of eq. 2 (M = 2 kg linearisation)',
              -1e6, 1e6),
    read_only('linear.a3', 'double', -30.0, '1/s', 'a3 of eq. 2 (M = 2 kg linearisation)',
              -1e4, 1e4),
    read_only('linear.g', 'double', 1458.0, 'm/(s^3 V)', 'g = 1/b of eq. 2 (M = 2 kg '
              'linearisation)', 1e-3, 1e6),
    read_only('sensor.noise_std', 'double', 0.05e-3, 'm', 'Potentiometer noise, standard '
              'deviation', 0.0, 0.01),
    read_only('sensor.adc_bits', 'integer', 12, 'bit', 'ADC resolution over the 450 mm span',
              1, 32),
    read_only('sensor.pressures', 'bool', False, '', 'Nonlinear model: also measure the two '
              'chamber pressures (rig_parameters.yaml noise and ADC) and publish them in each '
              'measurement, for controllers that use them (ref. [14])'),
)

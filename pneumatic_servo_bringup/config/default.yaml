# Generated from the parameter schemas by
#   python -m pneumatic_servo_bringup.config --write pneumatic_servo_bringup/config
# Do not edit by hand (a test compares). Units: SI (m, s, V); see the parameter tables in docs/parameters.md.
# Preset: default
reference_generator:
  ros__parameters:
    use_sim_time: true
    signal: sine
    duration: 20.0
    sine:
      amplitude: 0.167475
      omega: 1.5707963267948966
      centre: 0.225
    s_curve:
      amplitude: 0.055825
      omega: 1.5707963267948966
      variant: rise_return
      start: .nan
    multi_sine:
      amplitude: 0.033495000000000004
      centre: 0.225
    start:
      subscribers: 0
      timeout: 30.0
absmc_controller:
  ros__parameters:
    use_sim_time: true
    preset: default
    gains:
      c1: 60.0
      c2: 60.0
      c3: 0.03
      c4: 0.08
      k1: 1.0
      k2: 1.0
      beta1: 1.0
      beta2: 0.5
      beta3: 100000.0
      lambda: 1000000000.0
    adaptation:
      enabled: true
      projection: true
      b_min: 0.0002
      b_max: 0.0035
      freeze_on_saturation: true
      leakage: 0.05
      tau1_radius: 1000000000000000.0
      tau2_radius: 1000000000000000.0
      tau3_radius: 1000000000000000.0
    model:
      a1: 0.0
      a2: -1217.0
      a3: -30.0
      g: 1458.0
    estimator:
      type: model_kf
      jerk_noise: 100.0
      sigma_y: 5.0e-05
      lsb: 0.00010986328125
      hgo_epsilon: 0.04
      disturbance_noise: 0.01
      eso_bandwidth: 70.0
      eso_model_assisted: true
    limits:
      u_min: -2.0
      u_max: 2.0
    control:
      period: 0.01
    gain_preset: ''
    bumpless:
      steps: 20
    watchdog:
      measurement_periods: 200
    controller:
      type: absmc
    ren11:
      c1: 60.542878021127905
      c2: 60.542878021127905
      c3: 60.542878021127905
      gamma: 0.009213810530181114
      lambda: 1.953423975453886e-13
    ren12:
      c1: 47.81659709694659
      c2: 47.81659709694659
      c3: 47.81659709694659
      beta0: 0.23885116954625146
      beta1: 0.23885116954625146
      beta2: 0.23885116954625146
      lambda: 2.950537573488302
    nguyen14:
      omega: 10.515553865861675
      xi: 1.0
      ks2: 0.7056261997905753
      delta: 8.70898718250581
      acceleration_source: pressure
      mass: 2.0
      piston_area: 0.0004908738521234052
      viscous: 60.0
    bone16:
      lambda: 51.10784759709398
      ks1: 5326.3021091456485
      phi: 90.2682211395604
      normalised_surface: false
      n2: 30.0
      n1: 1217.0
      n0: 0.0
      m0: 1458.0
    boubakir21:
      beta1: 1.0
      beta2: 3.0
      beta3: 3.0
      k0: 19.96460891765038
      k: 140.59809678403747
      eta0: 0.01849917367046502
      sigma: 0.1
    start:
      subscribers: 0
      timeout: 30.0
rmse_evaluator:
  ros__parameters:
    use_sim_time: true
    window_start: 5.0
    window_end: 20.0
    result_file: ''
    start:
      subscribers: 0
      timeout: 30.0
plant_simulator:
  ros__parameters:
    use_sim_time: false
    model: nonlinear
    rig:
      randomise: false
      moving_mass: 0.0
      io_delay_steps: 0
      valve: catalogue
      io_delay: -1.0
    seed: 0
    initial_position: 0.225
    linear:
      a1: 0.0
      a2: -1217.0
      a3: -30.0
      g: 1458.0
    sensor:
      noise_std: 5.0e-05
      adc_bits: 12
      pressures: false
    mode: lockstep
    period: 0.01
    duration: 20.0
    exit_when_done: true
    lockstep:
      expected_subscribers: 3
      wait_for_recorder: false
      start_timeout: 30.0
      step_timeout: 1.0
    stats_file: ''
    realtime:
      command_timeout: 0.05
rig_driver:
  ros__parameters:
    use_sim_time: false
    backend: serial
    period: 0.01
    duration: 0.0
    exit_when_done: true
    start:
      subscribers: 0
      timeout: 30.0
    command_timeout: 0.05
    valve:
      centre: 5.0
      u_min: 0.0
      u_max: 10.0
    safety:
      u_min: -2.0
      u_max: 2.0
      max_command_age: 0.05
      position_min: 0.005
      position_max: 0.445
      centre_retry_time: 0.2
    calibration:
      offset: 0.0
      scale: 0.045
      direction: 1
      stroke: 0.45
      drive: 0.8
      still_band: 0.01
      still_time: 0.3
      phase_timeout: 10.0
    limits:
      position_min: 0.005
      position_max: 0.445
    iio:
      root: /sys/bus/iio/devices
      adc_device: iio:device0
      adc_channel: 0
      adc_gain: 1.0
      dac_device: iio:device1
      dac_channel: 0
      dac_gain: 1.0
    serial:
      port: /dev/ttyACM0
      baudrate: 921600
      timeout: 0.008
      board_watchdog: 0.1
    daqmx:
      ai_channel: Dev1/ai0
      ao_channel: Dev1/ao0
      terminal_config: RSE
      ai_min: 0.0
      ai_max: 10.0
      timeout: 0.005
    io:
      max_consecutive_errors: 3
    diagnostics:
      period: 1.0
    realtime:
      priority: 0
    stats_file: ''

# Generated from the parameter schemas by
#   python -m pneumatic_servo_bringup.config --write pneumatic_servo_bringup/config
# Do not edit by hand (a test compares). Units: SI (m, s, V); see the README parameter table.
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
rmse_evaluator:
  ros__parameters:
    use_sim_time: true
    window_start: 5.0
    window_end: 20.0
    result_file: ''
plant_simulator:
  ros__parameters:
    use_sim_time: false
    model: nonlinear
    rig:
      randomise: false
      moving_mass: 0.0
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

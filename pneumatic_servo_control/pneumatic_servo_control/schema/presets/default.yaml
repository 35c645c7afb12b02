# Preset 'default': every controller parameter that is not a baseline's gain, and [16]'s
# model replaced by the nominal one every other method uses. The baselines' other values
# are their printed ones (paper.yaml) and their gains the tuned ones (tuned.yaml).
# What this preset is for and how it was measured: docs/presets.md.
# Floats keep a '.' and a signed exponent ('1.0e+9'), so that YAML reads them as floats.
description: ABSMC hand-tuned on the nonlinear rig, robust adaptation; baselines tuned
values:
  # ABSMC gains (eqs. 7, 12, 14, 16, 17), SI
  gains.c1: 60.0
  gains.c2: 60.0
  gains.c3: 0.03
  gains.c4: 0.08
  gains.k1: 1.0
  gains.k2: 1.0
  gains.beta1: 1.0
  gains.beta2: 0.5
  gains.beta3: 1.0e+5
  gains.lambda: 1.0e+9
  # adaptation options (not in the paper)
  adaptation.enabled: true
  adaptation.projection: true
  adaptation.b_min: 2.0e-4
  adaptation.b_max: 3.5e-3
  adaptation.freeze_on_saturation: true
  adaptation.leakage: 0.05
  adaptation.tau1_radius: 1.0e+15
  adaptation.tau2_radius: 1.0e+15
  adaptation.tau3_radius: 1.0e+15
  # nominal model: the physical linearisation at mid-stroke, M = 2 kg
  model.a1: 0.0
  model.a2: -1217.0
  model.a3: -30.0
  model.g: 1458.0
  estimator.type: model_kf
  estimator.jerk_noise: 100.0
  estimator.sigma_y: 5.0e-5
  estimator.lsb: 0.00010986328125  # 0.45 m over 4096 codes
  estimator.hgo_epsilon: 0.04
  estimator.disturbance_noise: 0.01  # V^2/s; measured in bench/bench_estimators.py
  estimator.eso_bandwidth: 70.0
  estimator.eso_model_assisted: true
  limits.u_min: -2.0
  limits.u_max: 2.0
  control.period: 0.01
  gain_preset: ''
  bumpless.steps: 20
  # 2 s at 10 ms: above lockstep.step_timeout (1 s), so that in lockstep the plant's
  # re-send of a lost sample comes first; a rig in realtime mode wants it shorter.
  watchdog.measurement_periods: 200
  controller.type: absmc
  # [16] on the nominal model (n2 = -a3, n1 = -a2, n0 = -a1, m0 = g)
  bone16.n2: 30.0
  bone16.n1: 1217.0
  bone16.n0: 0.0
  bone16.m0: 1458.0

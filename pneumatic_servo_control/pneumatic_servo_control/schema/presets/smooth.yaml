# Preset 'smooth': the first default, tuned on the linear plant, over the default preset.
# Its command is smooth and it is robust to the payload on the linear plant, but soft
# against the valve's overlap on the nonlinear rig (docs/presets.md).
description: the first ABSMC default (linear plant), a smooth command
values:
  gains.c1: 40.0
  gains.c2: 40.0
  gains.c3: 0.01
  gains.c4: 0.005
  gains.beta1: 10.0
  gains.beta2: 10.0
  gains.beta3: 1.0e+4
  gains.lambda: 1.0e+8
  adaptation.leakage: 0.01

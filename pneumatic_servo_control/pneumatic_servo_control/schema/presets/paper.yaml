# Preset 'paper': the printed parameter lists of the six methods, taken as SI numbers, over
# the default preset. The baselines' printed values are also what the other presets use
# for every baseline parameter no tuning sets. docs/presets.md says how this preset fares.
description: the printed gains as SI numbers, eq. 17 exactly as printed
values:
  # ABSMC: the printed gains; c4 is never given (0.005 V: about two steps of a 12-bit
  # 0-10 V DAC); eq. 17 as printed, without the robust options
  gains.c1: 60.0
  gains.c2: 60.0
  gains.c3: 0.01
  gains.c4: 0.005
  gains.k1: 1.0
  gains.k2: 1.0
  gains.beta1: 1.0
  gains.beta2: 1.0
  gains.beta3: 1.0
  gains.lambda: 1.0
  adaptation.enabled: true
  adaptation.projection: false
  adaptation.freeze_on_saturation: false
  adaptation.leakage: 0.0
  # ref. [11]; c3 is not printed and is read as c1
  ren11.c1: 50.0
  ren11.c2: 50.0
  ren11.c3: 50.0
  ren11.gamma: 1.0
  ren11.lambda: 1.0
  # ref. [12]; c3 as for [11]
  ren12.c1: 50.0
  ren12.c2: 50.0
  ren12.c3: 50.0
  ren12.beta0: 1.0
  ren12.beta1: 1.0
  ren12.beta2: 1.0
  ren12.lambda: 1.0
  # ref. [14]; delta is not printed; M, A and the viscous friction are the nominal rig's
  nguyen14.omega: 50.0
  nguyen14.xi: 1.0
  nguyen14.ks2: 1.56
  nguyen14.delta: 1.0
  nguyen14.acceleration_source: pressure
  nguyen14.mass: 2.0
  nguyen14.piston_area: 0.0004908738521234052  # pi 0.025^2 / 4 m^2
  nguyen14.viscous: 60.0
  # ref. [16], with its printed model
  bone16.lambda: 50.0
  bone16.ks1: 2440.0
  bone16.phi: 0.05
  bone16.normalised_surface: false
  bone16.n2: 29.5
  bone16.n1: 218.43
  bone16.n0: 0.0
  bone16.m0: 5531.3
  # ref. [21]
  boubakir21.beta1: 1.0
  boubakir21.beta2: 3.0
  boubakir21.beta3: 3.0
  boubakir21.k0: 20.0
  boubakir21.k: 4.0
  boubakir21.eta0: 5.0
  boubakir21.sigma: 0.1

# Physical parameters of the nonlinear rig model (pneumatic_servo_sim.core.plant).
#
# One source of truth: pneumatic_servo_sim/core/rig_parameters.py reads this file; the
# defaults, units, Monte-Carlo ranges and sources are written here and nowhere else.
#
# Each entry:
#   default       value used by NonlinearPlant() (SI units)
#   unit          SI unit of the value ('-' = dimensionless)
#   range         [low, high] drawn by sample_parameters(rng); null = not randomised
#   distribution  uniform | log_uniform (only read when range is set)
#   source        where the value comes from; "notes" = shared/reference/
#                 plant_and_baselines.md (section given), whose tags [KNOWN]/[RECON]/...
#                 are repeated so their status stays visible
#   description   meaning
#
# The Monte-Carlo ranges describe uncertainty about this one rig, not other payload
# configurations: a 0.6 kg bare slide or a 10 kg payload (notes §4.2) is an override of
# moving_mass, not a random draw.
#
# Format: plain nested mappings with scalars and [a, b] lists only, so that the fallback
# parser in rig_parameters.py reads it without PyYAML.

parameters:
  # --- cylinder: Festo DGPL-25-450 --------------------------------------------------------
  bore:
    default: 0.025
    unit: m
    range: null
    distribution: uniform
    source: 'paper (DGPL-25); notes §4.2'
    description: 'piston bore D; area A = pi D^2 / 4 acts on both sides (rodless)'
  stroke:
    default: 0.450
    unit: m
    range: null
    distribution: uniform
    source: 'paper (DGPL-25-450); notes §4.2'
    description: 'stroke L between the end stops; y = 0 at the A-end'
  dead_volume_a:
    default: 1.0e-5
    unit: m^3
    range: [0.5e-5, 2.0e-5]
    distribution: uniform
    source: 'notes §4.2 [RECON]: 0.5 m of 4 mm tube plus end cap and fittings'
    description: 'chamber A volume at y = 0 (end cap, fittings, tube)'
  dead_volume_b:
    default: 1.0e-5
    unit: m^3
    range: [0.5e-5, 2.0e-5]
    distribution: uniform
    source: 'notes §4.2 [RECON]; drawn apart from side A so the rig may be asymmetric'
    description: 'chamber B volume at y = L'
  moving_mass:
    default: 2.0
    unit: kg
    range: [1.5, 3.0]
    distribution: uniform
    source: 'notes §4.2 [RECON]: slide + yoke + payload; 0.6 kg bare slide, 10 kg payload'
    description: 'total moving mass M'
  load_force:
    default: 0.0
    unit: N
    range: null
    distribution: uniform
    source: 'this model (horizontal axis, no payload force)'
    description: 'constant external force on the carriage, positive towards +y'
  stop_stiffness:
    default: 1.0e+6
    unit: N/m
    range: null
    distribution: uniform
    source: 'notes §4.1 (stiff spring-damper beyond [0, L])'
    description: 'end-stop contact stiffness'
  stop_damping:
    default: 2.0
    unit: s/m
    range: null
    distribution: uniform
    source: 'this model: Hunt & Crossley 1975 contact damping (continuous at contact, unlike
      the notes §4.1 linear damper c = 2e3 N s/m); about the same dissipation at 1 mm depth
      and 1 m/s'
    description: 'end-stop damping alpha in F = k d (1 + alpha d_dot), d = penetration'

  # --- air ----------------------------------------------------------------------------------
  supply_pressure:
    default: 7.013e+5
    unit: Pa
    range: [6.8e+5, 7.2e+5]
    distribution: uniform
    source: 'notes §4.2 [RECON]: 0.6 MPa gauge; range = regulator setting +-0.2 bar'
    description: 'absolute supply pressure p_s'
  atmospheric_pressure:
    default: 1.013e+5
    unit: Pa
    range: null
    distribution: uniform
    source: 'standard atmosphere'
    description: 'absolute exhaust pressure p_atm'
  temperature:
    default: 293.15
    unit: K
    range: [288.15, 298.15]
    distribution: uniform
    source: 'notes §4.2 (isothermal supply); range = lab temperature +-5 K'
    description: 'air temperature T of supply and chambers'
  gas_constant:
    default: 287.0
    unit: J/(kg K)
    range: null
    distribution: uniform
    source: 'air'
    description: 'specific gas constant R'
  polytropic_exponent:
    default: 1.2
    unit: '-'
    range: [1.1, 1.4]
    distribution: uniform
    source: 'notes §4.2 [KNOWN]; Richer & Hurmuzlu 2000 use 1.2; paper eq. 1 uses K = 1.4'
    description: 'polytropic exponent n of the chamber pressure equation'
  reference_density:
    default: 1.185
    unit: kg/m^3
    range: null
    distribution: uniform
    source: 'ISO 8778 standard reference atmosphere (ANR: 20 C, 100 kPa, 65 % RH)'
    description: 'density rho_0 that turns ANR volume flow into mass flow (ISO 6358)'
  reference_temperature:
    default: 293.15
    unit: K
    range: null
    distribution: uniform
    source: 'ISO 8778 (ANR)'
    description: 'reference temperature T_0 of the ISO 6358 flow equation'

  # --- valve: Festo MPYE-5-1/8-HF-010-B -----------------------------------------------------
  nominal_flow:
    default: 1.18331e-2
    unit: m^3/s
    range: [1.05e-2, 1.2833e-2]
    distribution: uniform
    source: 'Festo catalogue [KNOWN]: q_nN = 700 l/min (ANR); its flow curve reaches 102.9 %
      of q_nN at full opening, and the fit (spool_overlap comment) gives 1.0143 q_nN = 710
      l/min; range 630-770 l/min (q_nN +-10 %, assumed)'
    description: 'flow per path at full opening, 6 -> 5 bar gauge (C_max is derived from it)'
  nominal_flow_upstream:
    default: 7.013e+5
    unit: Pa
    range: null
    distribution: uniform
    source: 'Festo definition of q_nN (p1 = 6 bar gauge); notes §4.3'
    description: 'absolute upstream pressure of the q_nN rating'
  nominal_flow_downstream:
    default: 6.013e+5
    unit: Pa
    range: null
    distribution: uniform
    source: 'Festo definition of q_nN (p2 = 5 bar gauge); notes §4.3'
    description: 'absolute downstream pressure of the q_nN rating'
  critical_pressure_ratio:
    default: 0.30
    unit: '-'
    range: [0.2, 0.45]
    distribution: uniform
    source: 'notes §4.2 [RECON] (not in Festo data); ISO 6358 form'
    description: 'critical pressure ratio b; the sonic conductance is derived from q_nN and b'
  laminar_pressure_ratio:
    default: 0.999
    unit: '-'
    range: null
    distribution: uniform
    source: 'notes §4.1 (regularise above r = 0.999); the stiffness this leaves is taken by
      the exponential integrator (etdrk4.py)'
    description: 'above this downstream/upstream ratio the ISO 6358 flow function is replaced
      by a straight line to zero at r = 1'
  # The opening characteristic (spool_overlap, spool_overlap_asymmetry,
  # spool_progressive_width, port_restriction_ratio, leakage_fraction and nominal_flow) is
  # a least-squares fit of the model's static flow at 6 -> 5 bar to Festo's curve of the
  # MPYE-5 (catalogue MPYE 2006/03 p. 1.5-5, digitised: config/mpye_flow_curve.csv; fit:
  # python -m pneumatic_servo_sim.valve_curve; docs/simulator.md "Valve opening"). Fit:
  # RMS residual 0.69 %-points over the 42 points, largest |residual| 1.70 %-points
  # (3.67 V: -1.70; 8.52 V: +1.21; 0 and 10 V: -1.14), full opening 101.8 % of 700 l/min
  # against the curve's 102.9 %. Fitted crossings: 10 % of q_nN at 0.68 V below / 0.91 V
  # above the 5 V centre (curve: 0.69 / 0.86 V, the latter interpolated across the curve's
  # gap 5.58-7.0 V, so not measured), 50 % at 2.15 / 2.30 V (curve: 2.11 / 2.30 V). The
  # former default (overlap 0.02 both sides, linear opening, 1 % leakage, 700 l/min) is
  # 5.60 %-points RMS from the curve.
  # The ranges hold the fitted valve strictly inside, with margin on both sides.
  spool_overlap:
    default: 0.09428
    unit: '-'
    range: [0.06, 0.13]
    distribution: uniform
    source: 'fit to the Festo MPYE-5 flow curve (comment above): mean of 0.06940 (below
      5 V, 0.347 V) and 0.11917 (above, 0.596 V); the former 0.02 was notes §4.2 [RECON]'
    description: 'mean spool overlap d0 of the two sides as a fraction of the full spool
      stroke (where the opening would start without the rounded corner)'
  spool_overlap_asymmetry:
    default: 0.02488
    unit: '-'
    range: [-0.01, 0.04]
    distribution: uniform
    source: 'fit to the Festo MPYE-5 flow curve (comment above): the side above 5 V
      overlaps 0.0498 (0.25 V) more than the side below'
    description: 'half the difference of the overlaps: d_hi = d0 + this (commands above
      5 V), d_lo = d0 - this (below)'
  spool_progressive_width:
    default: 0.04095
    unit: '-'
    range: [0.02, 0.07]
    distribution: uniform
    source: 'fit to the Festo MPYE-5 flow curve (comment above): the curve rises over
      ~0.2-0.5 V past the centre before its steep part; sampling keeps w below each
      side''s d / (1 - d) so that the centre stays closed'
    description: 'half-width w of the rounded (quadratic) corner of the opening around each
      overlap, in units of the opening travel (valve.spool_opening)'
  port_restriction_ratio:
    default: 0.8874
    unit: '-'
    range: [0.5, 1.3]
    distribution: uniform
    source: 'fit to the Festo MPYE-5 flow curve (comment above): the curve is about twice as
      steep just past the overlap (31 %/V) as near full opening (16 %/V)'
    description: 'k: full metering conductance over a fixed series (port) conductance;
      opening o = r sqrt(1 + k^2) / sqrt(1 + k^2 r^2), 0 = proportional'
  leakage_fraction:
    default: 0.003628
    unit: '-'
    range: [0.002, 0.03]
    distribution: log_uniform
    source: 'fit to the Festo MPYE-5 flow curve (comment above): 0.2-0.4 % of q_nN within
      0.3 V of the centre; the former 0.01 was notes §4.2 [RECON]'
    description: 'null leakage conductance of every metering edge over C_max'
  spool_natural_frequency:
    default: 565.487
    unit: rad/s
    range: [502.655, 753.982]
    distribution: uniform
    source: 'notes §4.2 [KNOWN, verify]: Festo critical frequency ~90-100 Hz; 2 pi (80-120 Hz)'
    description: 'natural frequency omega_v of the spool position loop (default 2 pi 90 Hz)'
  spool_damping:
    default: 0.7
    unit: '-'
    range: [0.6, 0.8]
    distribution: uniform
    source: 'notes §4.1 [KNOWN approximately]'
    description: 'damping ratio zeta_v of the spool position loop'
  valve_offset:
    default: 0.0
    unit: V
    range: [-0.03, 0.03]
    distribution: uniform
    source: 'this model [RECON]: null shift of the valve electronics (notes §8.9 list it)'
    description: 'command offset added to u before the spool (positive opens P->A)'
  dac_bits:
    default: 12
    unit: bit
    range: null
    distribution: uniform
    source: 'notes §4.1 [RECON]: 12-bit DAC over 0-10 V; 0 disables quantisation'
    description: 'resolution of the valve-command DAC (LSB = 10 V / 2^bits, so 5 V is a code)'

  # --- friction -----------------------------------------------------------------------------
  friction_model:
    default: 0
    unit: '-'
    range: null
    distribution: uniform
    source: 'this model'
    description: '0 = LuGre (Canudas de Wit et al. 1995), 1 = static Stribeck with Karnopp
      stick band, 2 = viscous only'
  coulomb_friction:
    default: 20.0
    unit: N
    range: [10.0, 40.0]
    distribution: uniform
    source: 'notes §4.2 [RECON]: typical for slotted rodless cylinders'
    description: 'Coulomb friction F_c'
  static_friction:
    default: 30.0
    unit: N
    range: [15.0, 50.0]
    distribution: uniform
    source: 'notes §4.2 [RECON]; sampling keeps F_s >= F_c'
    description: 'static (breakaway) friction F_s'
  stribeck_velocity:
    default: 0.02
    unit: m/s
    range: [0.005, 0.05]
    distribution: log_uniform
    source: 'notes §4.2 [RECON]'
    description: 'Stribeck velocity v_s'
  viscous_friction:
    default: 60.0
    unit: N s/m
    range: [30.0, 150.0]
    distribution: uniform
    source: 'notes §4.2 [RECON] (sigma_2 / M = 30 1/s, close to the paper n2)'
    description: 'viscous coefficient sigma_2'
  bristle_stiffness:
    default: 2.0e+5
    unit: N/m
    range: [1.0e+5, 1.0e+6]
    distribution: log_uniform
    source: 'notes §4.2 [RECON]'
    description: 'LuGre bristle stiffness sigma_0'
  bristle_damping:
    default: 400.0
    unit: N s/m
    range: [100.0, 1000.0]
    distribution: uniform
    source: 'notes §4.2 [RECON]; sampling keeps sigma_1 < 2 sqrt(sigma_0 M)'
    description: 'LuGre bristle damping sigma_1'
  karnopp_velocity:
    default: 1.0e-3
    unit: m/s
    range: null
    distribution: uniform
    source: 'this model (Karnopp 1985 stick band half-width)'
    description: 'static model: |v| below this counts as sticking'
  karnopp_time_constant:
    default: 1.0e-3
    unit: s
    range: null
    distribution: uniform
    source: 'this model: decay of the residual velocity inside the stick band'
    description: 'static model: time constant that brings v to 0 while sticking'

  # --- sensors --------------------------------------------------------------------------------
  position_noise_std:
    default: 0.05e-3
    unit: m
    range: [0.005e-3, 0.1e-3]
    distribution: log_uniform
    source: 'notes §4.2 [RECON]'
    description: 'rms electrical noise of the potentiometer signal'
  position_adc_bits:
    default: 12
    unit: bit
    range: null
    distribution: uniform
    source: 'notes §4.2 [RECON] (DAQ not named in the paper); 16 is the alternative'
    description: 'position ADC resolution over the 0-0.45 m span'
  position_linearity_error:
    default: 0.0
    unit: m
    range: [0.0, 0.1e-3]
    distribution: uniform
    source: 'notes §4.1 (0.1 mm sin(pi y / L) example); MLO-POT-450 [KNOWN, verify]'
    description: 'amplitude of the smooth potentiometer linearity error'
  pressure_noise_std:
    default: 500.0
    unit: Pa
    range: [200.0, 2000.0]
    distribution: log_uniform
    source: 'notes §4.2 [RECON] (only the [14] baseline uses pressures)'
    description: 'rms noise of each chamber pressure sensor'
  pressure_adc_bits:
    default: 12
    unit: bit
    range: null
    distribution: uniform
    source: 'this model [RECON]: 12-bit ADC like the position channel; 0 disables'
    description: 'pressure ADC resolution over the sensor span'
  pressure_sensor_span:
    default: 1.0e+6
    unit: Pa
    range: null
    distribution: uniform
    source: 'this model [RECON]: 0-10 bar absolute transducer'
    description: 'upper end of the pressure sensor range (lower end 0 Pa absolute)'

  # --- integration and IO -------------------------------------------------------------------
  max_substep:
    default: 2.0e-4
    unit: s
    range: null
    distribution: uniform
    source: 'this model: step-size study in docs/simulator.md: halving it changes positions
      by < 2 um'
    description: 'largest internal integration step; each step(u, dt) uses ceil(dt / h) steps'
  io_delay_steps:
    default: 0
    unit: sample
    range: null
    distribution: uniform
    source: 'notes §4.1 (optional one-sample computation/IO delay)'
    description: '0 = command applied over the interval it was given for, 1 = one step later'
  io_delay:
    default: 1.2e-3
    unit: s
    range: null
    distribution: uniform
    source: 'measured: p50 of the sample-to-command latency (sample requested from the
      board to the command frame written) of the rig runner (run_rig, composed, SCHED_FIFO)
      on the HIL emulator, bench/bench_rt.py 30 3 0 on 2026-12-23 on the shared 2-core VM
      under load: p50 1.19 ms (runs 1.38, 1.01, 1.19), p99 2.54 ms; docs/rig.md §5 (quiet
      machine): p50 0.88 ms, p99 1.57 ms. The valve''s own spool lag is in the spool model'
    description: 'fractional I/O delay added to io_delay_steps: each command acts from this
      long after its sample (0 <= io_delay <= the step dt; etdrk4.advance)'

# The robustness study (python -m pneumatic_servo_bringup.robustness, or make robustness):
# every method on randomised rigs, the three test signals, without and with one sample of
# I/O delay, through the sweep engine (Dask). 200 rigs x 6 methods x 3 signals x 2 delays
# = 7200 runs of 20 s. The rig seeds are disjoint from the tuning rigs (tune.TUNING_RIGS)
# and the comparison's trials (compare.TRIAL_SEED + 1..5): a test checks it.
controller: [absmc, ren11, ren12, nguyen14, bone16, boubakir21]
preset: [tuned]
signal: [sine, s_curve, multi_sine]
io_delay_steps: [0, 1]
seed: {from: 5000, to: 5199}
randomise: [true]
duration: 20

# A sweep SPEC (python -m pneumatic_servo_bringup.sweep SPEC.yaml, or make sweep): each key
# a list of levels, the sweep runs the cross product (here 2 x 2 x 4 = 16 runs of 10 s).
# Keys: docs/studies.md; any controller or plant parameter by its ROS name is a key too.
controller: [absmc, boubakir21]
preset: [tuned]
signal: [sine]
payload_kg: [2.0, 5.0]
seed: {from: 1, to: 4}
randomise: [true]
io_delay_steps: [0]
duration: 10

# True plant state, published by the simulator only (for analysis; a real rig has no such topic).
std_msgs/Header header
float64 position      # true position x1, m
float64 velocity      # true velocity x2, m/s
float64 acceleration  # true acceleration x3, m/s^2
float64 pressure_a    # chamber A absolute pressure, Pa (NaN when the model has no chambers)
float64 pressure_b    # chamber B absolute pressure, Pa (NaN when the model has no chambers)
float64 valve_voltage # valve command being applied, V (0-10 V, 5 V = closed centre)
string model          # plant model name: linear, nonlinear

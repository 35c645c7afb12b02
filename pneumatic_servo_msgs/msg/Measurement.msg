# Sampled carriage position as the controller sees it (potentiometer through the ADC).
# header.stamp is the sampling instant.
std_msgs/Header header
float64 position      # measured position y, m (0 at the A-end of the stroke)
uint64 sequence       # sample index k since the start of the run
float64 pressure_a    # chamber A absolute pressure, Pa; 0 when the rig does not measure it
float64 pressure_b    # chamber B absolute pressure, Pa; 0 when the rig does not measure it

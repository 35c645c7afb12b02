# Command for the proportional valve. header.stamp equals the stamp of the measurement it answers.

# The valve input at its closed centre, V (MPYE-5: 0-10 V, 5 V = closed). Every node that
# converts between voltage and u uses this constant.
float64 CENTRE = 5.0

std_msgs/Header header
float64 voltage       # valve input, V (0-10 V absolute, CENTRE = closed)
float64 u             # the same command relative to the centre, V (voltage - CENTRE)
bool saturated        # true when the law's output was clipped to [U_min, U_max]
bool fault            # true when the controller is in a latched fault (voltage is then the centre)

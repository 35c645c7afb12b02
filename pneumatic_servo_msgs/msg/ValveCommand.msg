# Command for the proportional valve. header.stamp equals the stamp of the measurement it answers.
std_msgs/Header header
float64 voltage       # valve input, V (0-10 V absolute, 5 V = closed centre)
float64 u             # the same command relative to the centre, V (voltage - 5)
bool saturated        # true when the law's output was clipped to [U_min, U_max]
bool fault            # true when the controller is in a latched fault (voltage is then the centre)

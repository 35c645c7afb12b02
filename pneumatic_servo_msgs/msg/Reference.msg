# Reference trajectory sample y_m(t) and its first three time derivatives (paper eqs. 28-30).
# header.stamp is the time the sample is for (sim time in lockstep).
std_msgs/Header header
float64 position      # y_m, m (absolute carriage position, 0 at the A-end of the stroke)
float64 velocity      # dy_m/dt, m/s
float64 acceleration  # d2y_m/dt2, m/s^2
float64 jerk          # d3y_m/dt3, m/s^3
float64 time          # time since the start of the reference, s
string signal         # name of the signal: sine, s_curve, multi_sine

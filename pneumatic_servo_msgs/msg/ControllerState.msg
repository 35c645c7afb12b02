# Internal signals of the controller at one control step (like control_msgs/PidState for PID).
std_msgs/Header header
string controller             # controller type, e.g. absmc
string estimator              # state estimator, e.g. model_kf
float64 reference_position    # y_m, m
float64 measured_position     # y, m
float64 position_estimate     # x1 estimate, m
float64 velocity_estimate     # x2 estimate, m/s
float64 acceleration_estimate # x3 estimate, m/s^2
float64 z1                    # x1 - y_m, m (paper eq. 3)
float64 z2                    # x2 - alpha1, m/s
float64 z3                    # x3 - alpha2, m/s^2
float64 s                     # sliding variable k1 z1 + k2 z2 + z3, m/s^2 (eq. 14)
float64[3] tau_hat            # estimates of tau_i = b a_i (eq. 16): V/m, V s/m, V s^2/m
float64 b_hat                 # estimate of b = 1/g, V s^3/m
float64 u_unsaturated         # law output before saturation, V relative to the 5 V centre (eq. 16)
float64 u_applied             # applied command, V relative to the 5 V centre
bool saturated                # true when u_unsaturated was outside [U_min, U_max]
string gains_hash             # fingerprint of the gain set in force at this step
uint32 gains_revision         # increments each time a new gain set is applied
bool fault                    # latched fault: valve held at centre
string fault_reason           # why the fault latched, empty when none

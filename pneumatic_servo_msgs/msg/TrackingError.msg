# Tracking error e_k = y_k - y_m(t_k) and the running RMSE of paper eq. 31.
std_msgs/Header header
float64 error                 # measured position minus reference, m
float64 reference_position    # y_m, m
float64 measured_position     # y, m
float64 time                  # time since the start of the reference, s
bool in_window                # true when time is inside the RMSE window [window_start, window_end)
float64 window_start          # s
float64 window_end            # s
uint32 window_samples         # samples accumulated in the window so far
float64 rmse                  # RMSE over the window so far, m (NaN before the window starts)

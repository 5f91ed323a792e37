# Online linear model mapping one device counter to the session clock:
#   host_ns = host_ref_ns + rate * (device_ns - device_ref_ns)
# Stamps are estimated acquisition times: the fit is shifted to the lower
# envelope of the receive latency (latency_floor_ns is what was removed).
std_msgs/Header header   # stamp: session time of the fit; frame_id: device name
string device
string source            # the device counter behind device_ns, e.g. "frame_count"
int64 device_ref_ns
int64 host_ref_ns
float64 rate             # host nanoseconds per device nanosecond (1 + drift)
float64 residual_rms_ns  # spread of the inliers around the fit
float64 latency_floor_ns
uint64 samples           # points in the fit window
uint64 outliers          # points rejected in the fit window

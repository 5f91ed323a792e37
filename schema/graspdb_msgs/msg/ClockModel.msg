# Online linear model mapping one device counter to the session clock:
#   acquired_ns = host_ref_ns + rate * (device_ns - device_ref_ns)
# Stamps are estimated acquisition times: the fit is shifted to the lower
# envelope of the receive latency (latency_floor_ns is what was removed) and
# then by the modelled minimum latency (min_latency_ns), and no stamp is later
# than its receipt minus min_latency_ns (bounded counts those that needed it).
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
float64 uncertainty_ns   # one standard error of a stamp at the newest point
float64 min_latency_ns   # the modelled least delay from acquisition to receipt
string latency_model     # its parts, e.g. "processing 1.000 ms + transmission 2.344 ms = 3.344 ms"
uint64 stamps            # stamps made so far
uint64 bounded           # of which bounded by receipt - min_latency_ns

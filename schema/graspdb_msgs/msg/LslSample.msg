# One sample of a numeric Lab Streaming Layer stream recorded with the session.
std_msgs/Header header    # stamp: lsl_timestamp + time_correction on the session clock; frame_id: device name
float64 lsl_timestamp     # the sample's own timestamp (s, the sending machine's LSL clock)
float64 time_correction   # the measured offset applied (s): sender's clock + this = the box's LSL clock
uint64 sample_index       # samples received by this device in the session
float64[] values          # the channels, converted to float64

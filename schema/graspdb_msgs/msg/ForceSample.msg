# One line of the force board: raw 10-bit readings and calibrated forces per channel.
std_msgs/Header header    # stamp: estimated acquisition time; frame_id: device name
uint64 sample_index
string[] channels         # channel names from the config
uint16[] counts           # raw readings 0-1023
float64[] force_n         # (counts - offset) * newtons_per_count

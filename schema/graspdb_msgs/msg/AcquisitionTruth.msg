# What an emulated device knows and the host cannot: when a sample was really
# acquired. Written on /<device>/truth only when the device's emulator has
# `truth = true`, so tests and evaluations compare the recorded stamps with it.
std_msgs/Header header   # stamp: the stamp the host gave the sample; frame_id: device name
uint64 key               # the sample's identity on the device (frame count, sequence, index)
int64 acquired_ns        # the true acquisition time on the session clock
int64 received_ns        # the host's receipt of the sample (its log_time)

# Bytes exactly as one read returned them from a device port, in read order.
# Re-decoding an archived session runs the device codec over these bytes.
std_msgs/Header header  # stamp: host receive time of the read (session clock); frame_id: device name
uint64 offset           # position of data[0] in the device's byte stream of this session
uint8[] data

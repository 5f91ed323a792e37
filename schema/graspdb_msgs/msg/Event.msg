# Something that happened during a session: a gap in a stream, an annotation,
# a device fault. Times are session-clock nanoseconds since the Unix epoch.
std_msgs/Header header  # stamp: when the event was logged; frame_id: device name or ""
string kind             # "gap", "annotation", "device_error", "session"
string device
int64 start_ns
int64 end_ns            # equal to start_ns for an instant
string detail           # free text or JSON

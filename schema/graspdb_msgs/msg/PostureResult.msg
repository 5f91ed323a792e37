# Hand posture of one camera frame from a posture model (a derived channel: written by the
# `posture` job or `graspdb recognize posture` into a file beside the session, never into it).
std_msgs/Header header    # stamp and frame_id: those of the classified frame (its acquisition time)
string source_topic       # the camera topic of the frame
uint32 source_sequence    # the frame's MCAP sequence number on that topic
bool ok                   # false: no class for this frame; error says why
string class_name         # predicted class, "" when not ok
float64 probability       # its probability, 0 when not ok
float64 orientation_deg   # hand axis (PCA) folded into 0..180 degrees, NaN when not ok
string[] classes          # the model's classes
float64[] probabilities   # per class in `classes` order, empty when not ok
string error              # why not ok, "" otherwise

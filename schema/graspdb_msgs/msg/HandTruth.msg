# What an emulated camera drew of the hand in one image, for training and scoring hand
# recognition on the box's own sessions. Written on /<camera>/hand_truth by emulated
# cameras only, one per image, with the image's stamp.
std_msgs/Header header   # stamp: the image's stamp; frame_id: camera name
bool in_view             # some of the hand is inside the image
bool open                # mean flexion at most 0.5
float32[5] flexion       # thumb, index, middle, ring, little: 0 straight .. 1 flexed (the glove emulator's)
bool[5] flexed           # each finger's flexion above 0.5
string approach          # the reach's approach: "top" or "side"
uint32 bbox_x            # the hand's pixel bounds inside the image (0 when not in view)
uint32 bbox_y
uint32 bbox_width
uint32 bbox_height

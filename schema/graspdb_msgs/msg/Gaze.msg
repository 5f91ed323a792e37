# One gaze sample of a Tobii Pro Glasses 2 (live data API).
std_msgs/Header header    # stamp: estimated acquisition time; frame_id: device name
uint64 device_time_us     # the glasses' own timestamp "ts"
uint64 gaze_index         # "gidx"
float64 x                 # gaze point "gp" in the scene camera image, normalised 0..1
float64 y
bool valid                # status "s" == 0 and a gaze point present
int32 status

# One 5DT Data Glove sample: raw sensor values and the subject's range calibration applied.
std_msgs/Header header    # stamp: estimated acquisition time; frame_id: device name
uint64 sample_index       # samples since streaming started (the device has no counter)
uint8[5] raw              # thumb, index, middle, ring, little as the glove sent them (0-255)
float64[5] flexure        # normalised N = (raw - min) * 255 / (max - min), clamped, then / 255 (0..1)
bool calibrated           # false: no range calibration for this subject, flexure = raw / 255
uint8[5] range_min
uint8[5] range_max
float64 pitch_deg         # from the tilt sensor when fitted (else 0)
float64 roll_deg
bool has_tilt

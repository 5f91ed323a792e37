# Live reach-to-grasp recognition: the posterior over the grasp classes after a part of a reach.
std_msgs/Header header    # stamp: acquisition time of the sample that completed the part; frame_id: device
uint32 trial              # reach number within the session, from 0
uint32 part               # completed part, 1-based (of the model's parts)
string[] classes          # class labels, the model's order
float64[] posterior       # P(class | parts 1..part), sums to 1
string decision           # class decided (first part whose posterior reached the threshold), "" while none
int32 decision_part       # part of that decision, -1 while none

# A whole-body reference sampled at knots; arrays are flattened row-major per knot.
# Legs are in the order FL FR RL RR.
std_msgs/Header header
string[] joint_names
float64[] time_from_start    # s, one per knot (K)
float64[] base_pose          # K x 7: x y z (m), qx qy qz qw
float64[] joint_positions    # K x nj, rad
float64[] momentum           # K x 6: linear (N s), angular about the CoM (N m s)
float64[] joint_velocities   # K x nj, rad/s
float64[] contact_forces     # K x 4 x 3, N
float64[] foot_positions     # K x 4 x 3, m
bool[] contact               # K x 4, stance flags
uint32[] segment_starts      # first knot of each mode transition

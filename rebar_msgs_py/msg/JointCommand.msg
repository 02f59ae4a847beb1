# Joint-level command from the whole-body controller to a robot driver or the simulator:
# effort = tau_ff + kp (position - q) + kd (velocity - dq), clamped to the effort limits.
std_msgs/Header header
uint64 step                  # controller step, for lockstep simulation
string[] name
float64[] position           # rad
float64[] velocity           # rad/s
float64[] effort             # N m, feed-forward
float64[] kp                 # N m / rad
float64[] kd                 # N m s / rad

# One foot resting on a bar.
string leg                   # FL, FR, RL or RR
int32 bar_id
float64 coparameter          # chi in [0, 1] along the bar
geometry_msgs/Point position # m, bar-axis point at chi

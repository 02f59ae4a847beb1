# A straight rebar segment in the grid frame; a point on it is start + chi (end - start).
int32 id
geometry_msgs/Point start    # m, bar axis
geometry_msgs/Point end      # m, bar axis
float64 diameter             # m

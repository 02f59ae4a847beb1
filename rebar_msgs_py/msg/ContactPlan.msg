# A lead: the start footholds and the sequence of contact modes to the goal.
std_msgs/Header header
string grid_fingerprint
Foothold[] start_footholds   # all four feet at the start
ContactMode[] modes
float64 cost                 # sum of edge weights of the lead
float64 search_time          # s
uint32 expanded_nodes
bool used_torso_path

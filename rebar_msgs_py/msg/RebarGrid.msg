# A rebar mat with its obstacles and the traversal's start and goal torso poses.
std_msgs/Header header       # frame_id: the grid frame
string name
string fingerprint           # SHA-256 of the geometry; keys the experience store
float64 bar_diameter         # m, default diameter
Bar[] bars
Obstacle[] obstacles
geometry_msgs/Pose2D start   # m, m, rad
geometry_msgs/Pose2D goal    # m, m, rad

# A box obstacle on or above the mat.
int32 id
geometry_msgs/Point center   # m
geometry_msgs/Vector3 size   # m, full extents along the box axes
float64 yaw                  # rad, about +z

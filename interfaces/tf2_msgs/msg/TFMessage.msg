# The transforms of one /tf or /tf_static message (the standard tf2_msgs/TFMessage definition).
geometry_msgs/TransformStamped[] transforms

# tf2_msgs/TFMessage only, built from the standard definition where the environment has no tf2_msgs
# (the ROS 2 wheels on PyPI ship none). Same name and definition as upstream, so the type hash, RViz,
# Foxglove and any tf2 listener agree with it. scripts/setup.sh builds it only when tf2_msgs is missing.
cmake_minimum_required(VERSION 3.16)
project(tf2_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(geometry_msgs REQUIRED)

include(${CMAKE_CURRENT_SOURCE_DIR}/../../rebar_msgs_py/cmake/fix_wheel_python_includes.cmake)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/TFMessage.msg"
  DEPENDENCIES geometry_msgs
)

rebar_fix_python_include_dirs()

ament_export_dependencies(rosidl_default_runtime)
ament_package()

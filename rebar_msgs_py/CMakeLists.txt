cmake_minimum_required(VERSION 3.16)
project(rebar_msgs_py)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(std_msgs REQUIRED)
find_package(geometry_msgs REQUIRED)

include(cmake/fix_wheel_python_includes.cmake)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/Bar.msg"
  "msg/Obstacle.msg"
  "msg/RebarGrid.msg"
  "msg/Foothold.msg"
  "msg/ContactMode.msg"
  "msg/ContactPlan.msg"
  "msg/WholeBodyTrajectory.msg"
  "msg/TrialReport.msg"
  "msg/JointCommand.msg"
  "srv/PlanTraversal.srv"
  "srv/SolveTransition.srv"
  "srv/LoadGrid.srv"
  "action/AccumulateExperience.action"
  "action/ExecuteTrajectory.action"
  DEPENDENCIES builtin_interfaces std_msgs geometry_msgs
)

rebar_fix_python_include_dirs()

ament_export_dependencies(rosidl_default_runtime)
ament_package()

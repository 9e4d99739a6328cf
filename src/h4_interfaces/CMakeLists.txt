cmake_minimum_required(VERSION 3.8)
project(h4_interfaces)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(action_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/DriveCommand.msg"
  "msg/EncoderCounts.msg"
  "msg/ControllerState.msg"
  "msg/LoopStats.msg"
  "msg/Waypoint.msg"
  "srv/Move.srv"
  "srv/GetState.srv"
  "srv/StartRecording.srv"
  "action/RunProgram.action"
  DEPENDENCIES builtin_interfaces action_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()

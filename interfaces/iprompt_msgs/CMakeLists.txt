cmake_minimum_required(VERSION 3.16)
project(iprompt_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(action_msgs REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(geometry_msgs REQUIRED)
find_package(std_msgs REQUIRED)
find_package(unique_identifier_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/Allocation.msg"
  "msg/AllocationDecision.msg"
  "msg/ArmActivity.msg"
  "msg/FruitDistances.msg"
  "msg/GripperReport.msg"
  "msg/Neighbour.msg"
  "msg/PickReport.msg"
  "msg/PlanReport.msg"
  "msg/Push.msg"
  "msg/SyncClock.msg"
  "msg/SyncDone.msg"
  "msg/SyncParticipant.msg"
  "msg/SyncTurn.msg"
  "msg/ViaPoint.msg"
  "action/Pick.action"
  DEPENDENCIES action_msgs builtin_interfaces geometry_msgs std_msgs unique_identifier_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()

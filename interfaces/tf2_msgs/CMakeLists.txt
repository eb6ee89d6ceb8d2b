cmake_minimum_required(VERSION 3.16)
project(tf2_msgs)

# Fallback subset of tf2_msgs (ROS 2 Jazzy): only TFMessage, the type of /tf and /tf_static. Its text
# is the upstream text, so the generated RIHS01 type hash equals the real package's.

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(geometry_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/TFMessage.msg"
  DEPENDENCIES geometry_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()

<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>iprompt_msgs</name>
  <version>0.1.0</version>
  <description>
    Typed interfaces of iprompt_ros: planner_node's Pick action and plan report (SIP's decisions,
    pushes, via-points, plan time), the gripper's report, and harvester_sim_node's pick report
    (outcome, Table I per fruit).
  </description>
  <maintainer email="iprompt-ros@example.org">iprompt_ros maintainers</maintainer>
  <license>Apache-2.0</license>

  <buildtool_depend>ament_cmake</buildtool_depend>
  <buildtool_depend>rosidl_default_generators</buildtool_depend>

  <depend>action_msgs</depend>
  <depend>builtin_interfaces</depend>
  <depend>geometry_msgs</depend>
  <depend>std_msgs</depend>
  <depend>unique_identifier_msgs</depend>

  <exec_depend>rosidl_default_runtime</exec_depend>

  <member_of_group>rosidl_interface_packages</member_of_group>
  <export>
    <build_type>ament_cmake</build_type>
  </export>
</package>

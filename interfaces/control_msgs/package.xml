<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>control_msgs</name>
  <version>5.3.0</version>
  <description>
    Fallback subset of ros-controls/control_msgs (Jazzy, 5.x): only FollowJointTrajectory and the
    two tolerance messages it uses, with definitions identical to upstream so the RIHS01 type hashes
    match. Built only on machines where the real control_msgs is not installed (see README.md).
  </description>
  <maintainer email="iprompt-ros@example.org">iprompt_ros maintainers</maintainer>
  <!-- The interface definitions are copied from control_msgs, which is BSD-3-Clause. -->
  <license>BSD-3-Clause</license>
  <url type="repository">https://github.com/ros-controls/control_msgs</url>

  <buildtool_depend>ament_cmake</buildtool_depend>
  <buildtool_depend>rosidl_default_generators</buildtool_depend>

  <depend>action_msgs</depend>
  <depend>builtin_interfaces</depend>
  <depend>geometry_msgs</depend>
  <depend>std_msgs</depend>
  <depend>trajectory_msgs</depend>

  <exec_depend>rosidl_default_runtime</exec_depend>

  <member_of_group>rosidl_interface_packages</member_of_group>
  <export>
    <build_type>ament_cmake</build_type>
  </export>
</package>

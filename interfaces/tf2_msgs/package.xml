<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>tf2_msgs</name>
  <version>0.36.4</version>
  <description>
    Fallback subset of ros2/geometry2's tf2_msgs (Jazzy): only TFMessage, with the upstream definition so
    the RIHS01 type hash matches. Built only on machines where the real tf2_msgs is not installed (see
    README.md).
  </description>
  <maintainer email="iprompt-ros@example.org">iprompt_ros maintainers</maintainer>
  <!-- The interface definition is copied from ros2/geometry2, which is BSD-3-Clause. -->
  <license>BSD-3-Clause</license>
  <url type="repository">https://github.com/ros2/geometry2</url>

  <buildtool_depend>ament_cmake</buildtool_depend>
  <buildtool_depend>rosidl_default_generators</buildtool_depend>

  <depend>geometry_msgs</depend>

  <exec_depend>rosidl_default_runtime</exec_depend>

  <member_of_group>rosidl_interface_packages</member_of_group>
  <export>
    <build_type>ament_cmake</build_type>
  </export>
</package>

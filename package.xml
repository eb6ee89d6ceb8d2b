<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>iprompt_ros</name>
  <version>0.1.0</version>
  <description>
    Interactive ProMP (I-ProMP, IROS 2020) for strawberry harvesting: the Stochastically-driven
    Interactive Planner (SIP) chooses which unripe neighbours to push, two ProMPs are conditioned through
    the pushes, and the result is a joint trajectory for a SCARA PRR arm.
  </description>
  <maintainer email="iprompt-ros@example.org">iprompt_ros maintainers</maintainer>
  <license>Apache-2.0</license>

  <!-- Numeric core, simulation, recording, tools. Keys as in rosdistro's rosdep/python.yaml.
       mcap (the recorder's MCAP writer and reader) has no key of its own there: mcap-ros2-support,
       a pip key, installs mcap_ros2 and, as its dependency, mcap. Ray (iprompt-evaluate
       -\-engine ray only) comes from PyPI (requirements.txt); test/test_package.py holds the
       reasons. -->
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <exec_depend>python3-pybullet-pip</exec_depend>
  <exec_depend>mcap-ros2-support</exec_depend>

  <!-- ROS nodes -->
  <exec_depend>rclpy</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>trajectory_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>iprompt_msgs</exec_depend>  <!-- interfaces/iprompt_msgs, built beside this package -->
  <exec_depend>tf2_msgs</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>control_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>action_msgs</exec_depend>
  <exec_depend>unique_identifier_msgs</exec_depend>
  <!-- iprompt_ros/ros/vision.py: detections as vision_msgs/msg/Detection3DArray -->
  <exec_depend>vision_msgs</exec_depend>
  <!-- planner_node takes detections in other frames through tf2 where it is installed -->
  <exec_depend>tf2_ros_py</exec_depend>
  <!-- launch/harvester.launch.py -->
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-hypothesis</test_depend>
  <test_depend>diagnostic_msgs</test_depend>  <!-- iprompt_ros/hardening's damaged bags -->
  <!-- the reference implementations and readers the tests compare against -->
  <test_depend>python3-toppra-pip</test_depend>
  <test_depend>python3-rosbags-pip</test_depend>
  <!-- test/test_lint.py runs the ament linters' checks through ruff (ruff.toml). rosdistro's
       rosdep/python.yaml has no key for ruff (no python3-ruff, ruff or ruff-pip): it comes from
       PyPI, pinned in requirements.txt. ament_flake8 and ament_pep257 stay declared: they are what
       a Jazzy machine runs over this package with the same checks. -->
  <test_depend>ament_flake8</test_depend>
  <test_depend>ament_pep257</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>

<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>multiagent_ptc</name>
  <version>0.1.0</version>
  <description>
    Adaptive predefined-time event-triggered consensus tracking of robot arms
    (Yan et al., IJICS 2025) as distributed ROS 2 nodes, with an in-process simulator,
    MCAP bags, metrics and figures.
  </description>
  <maintainer email="maintainers@multiagent-ptc.invalid">multiagent_ptc maintainers</maintainer>
  <license>Apache-2.0</license>

  <!-- every key resolves with rosdep for Jazzy on Ubuntu 24.04 (rosdistro's jazzy/distribution.yaml,
       rosdep/base.yaml and rosdep/python.yaml); test/test_package_xml.py checks that every import of
       the package and its tests is declared here -->
  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-numba</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>pinocchio</exec_depend>
  <!-- the MCAP library (Python import mcap) has no rosdep key of its own; mcap-ros2-support (pip)
       depends on it and so installs it -->
  <exec_depend>mcap-ros2-support</exec_depend>

  <test_depend>ament_copyright</test_depend>
  <test_depend>ament_flake8</test_depend>
  <test_depend>ament_pep257</test_depend>
  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-hypothesis</test_depend>
  <test_depend>python3-rosbags-pip</test_depend>
  <test_depend>python3-catkin-pkg</test_depend>
  <test_depend>python3-colcon-common-extensions</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>

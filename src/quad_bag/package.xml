<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>quad_bag</name>
  <version>0.1.0</version>
  <description>rosbag2-compatible MCAP bags (metadata.yaml v9 + .mcap): reader, writer, QoS adaptation, recorder and player nodes; usable alone.</description>
  <maintainer email="quad-stack@example.com">quad stack team</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>quad_common</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <!-- mcap is on PyPI (pip install mcap); rosdep key python3-mcap where available -->
  <exec_depend>python3-mcap</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>

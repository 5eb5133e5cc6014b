<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>tractor_pitch_ros</name>
  <version>0.1.0</version>
  <description>
    Online pitch estimation for farm tractors with a suspended front axle: the anti-dive and
    anti-lift line of Gobbi, Mastinu, Previati (J. Terramechanics 56, 2014), a Kalman filter for
    the front/rear force split and the driveline torque ratio, a truth-model simulator, and a
    rosbag2 replay node.
  </description>
  <maintainer email="dev@tractor-pitch.invalid">tractor_pitch_ros developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <!-- config.py finds the installed config/ through the ament index -->
  <exec_depend>ament_index_python</exec_depend>
  <!-- launch/tractor_pitch.launch.py (ros2 launch, launch_ros) -->
  <exec_depend>ros2launch</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-filterpy-pip</exec_depend>
  <!-- the same rosbags as requirements.txt: the reader and writer are tested with it -->
  <exec_depend version_eq="0.11.9">python3-rosbags-pip</exec_depend>
  <!-- `tractor-pitch batch` (optional): dask[distributed] and pyarrow have no rosdep key on
       Jazzy (neither a system nor a pip key), so they are not declared here; install them
       with pip where the batch runs (README, docs/batch.md). -->

  <test_depend>ament_copyright</test_depend>
  <test_depend>ament_flake8</test_depend>
  <test_depend>ament_pep257</test_depend>
  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-hypothesis</test_depend>
  <test_depend>test_msgs</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>

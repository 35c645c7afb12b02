<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>pneumatic_servo_bringup</name>
  <version>0.1.0</version>
  <description>Bringup of the pneumatic position servo: launch files, parameter presets, experiment runner and offline closed loop.</description>
  <maintainer email="maintainers@pneumatic-servo.org">Pneumatic servo maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>lifecycle_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>pneumatic_servo_msgs</exec_depend>
  <exec_depend>pneumatic_servo_control</exec_depend>
  <exec_depend>pneumatic_servo_sim</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <!-- batch: the batched nonlinear plant's compiled step. -->
  <exec_depend>python3-numba</exec_depend>
  <!-- Bags: rosbags (typesys and the MCAP writer; 0.11.9 is the version tested), mcap (the
       reader; stock Jazzy has no key of its own for the mcap library: mcap-ros2-support, a
       pip key, installs it), ruamel.yaml (metadata.yaml as rosbag2 writes it). -->
  <exec_depend version_gte="0.11.9">python3-rosbags-pip</exec_depend>
  <exec_depend>mcap-ros2-support</exec_depend>
  <exec_depend>python3-ruamel.yaml</exec_depend>
  <!-- Studies on a cluster (sweep, and compare with a scheduler) need dask and distributed, and
       Parquet output pyarrow, and make tune optuna: none has a rosdep key, pip installs them
       (README). -->
  <!-- The runners' Foxglove server (watching and tuning a run from the Foxglove app) needs
       foxglove-sdk (pip install foxglove-sdk==0.30.3): no rosdep key; optional. -->
  <!-- Progress bars on a terminal (plain lines without it). -->
  <exec_depend>python3-tqdm</exec_depend>

  <test_depend>python3-pytest</test_depend>
  <test_depend>rosgraph_msgs</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>

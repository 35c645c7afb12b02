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
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>pneumatic_servo_msgs</exec_depend>
  <exec_depend>pneumatic_servo_control</exec_depend>
  <exec_depend>pneumatic_servo_sim</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <!-- Studies (sweep, compare on a cluster): Dask distributed and progress bars; pyarrow
       (Parquet output) has no rosdep key: pip installs it (README). -->
  <exec_depend>python3-dask</exec_depend>
  <exec_depend>python3-distributed</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>

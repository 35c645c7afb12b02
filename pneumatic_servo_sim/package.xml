<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>pneumatic_servo_sim</name>
  <version>0.1.0</version>
  <description>Plant side of the pneumatic position servo: plant models (linear eq. 2 and nonlinear rig) and the plant simulator node.</description>
  <maintainer email="maintainers@pneumatic-servo.org">Pneumatic servo maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>pneumatic_servo_msgs</exec_depend>
  <exec_depend>pneumatic_servo_control</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-numba</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <!-- The serial backend of the rig driver (and hil_emulator); without it the backend says
       so in one line. The nidaqmx backend needs NI's nidaqmx package and driver, which have
       no rosdep key (pip install nidaqmx). -->
  <exec_depend>python3-serial</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>

  <test_depend>python3-pytest</test_depend>
  <test_depend>lifecycle_msgs</test_depend>
  <test_depend>action_msgs</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>

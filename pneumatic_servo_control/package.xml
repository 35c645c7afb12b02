<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>pneumatic_servo_control</name>
  <version>0.1.0</version>
  <description>Adaptive backstepping sliding-mode control (ABSMC) of a pneumatic position servo: pure numpy core, reference generator, controller and RMSE evaluator nodes.</description>
  <maintainer email="maintainers@pneumatic-servo.org">Pneumatic servo maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>pneumatic_servo_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-numba</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <!-- ros.cdr: the message classes' field types (builtin_interfaces/Time) and their IDL. -->
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>rosidl_parser</exec_depend>

  <!-- Tests of this package only: what spans packages is in the workspace's test/ folder
       (sim and bringup depend on this package, so its tests cannot depend on them). -->
  <test_depend>python3-pytest</test_depend>
  <test_depend>geometry_msgs</test_depend>
  <test_depend>rosgraph_msgs</test_depend>
  <test_depend>sensor_msgs</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>

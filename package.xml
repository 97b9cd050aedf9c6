<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>attitude_ftc</name>
  <version>0.1.0</version>
  <description>Finite-time spacecraft attitude control (MRP backstepping with time-varying gains) in a simulated ROS 2 closed loop: plant, star-tracker/gyro estimator, controller and reference nodes.</description>
  <maintainer email="dev@attitude-ftc.invalid">attitude_ftc developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <!-- plots of the simulator CLI and the demo recorder -->
  <exec_depend>python3-matplotlib</exec_depend>
  <!-- progress bars of the sweep, Monte Carlo and paper-table command lines -->
  <exec_depend>python3-tqdm</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>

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
  <!-- JointState: wheels/state and cmd/wheel_torque (attitude_ftc/nodes/wheels.py) -->
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <!-- parameter files of the nodes (attitude_ftc/nodes/defaults.py) -->
  <exec_depend>python3-yaml</exec_depend>
  <!-- rosbag2 (MCAP) bags of the recorder and of simulate (its bag option) -->
  <exec_depend>python3-rosbags-pip</exec_depend>
  <!-- plots of the simulator CLI and the demo recorder -->
  <exec_depend>python3-matplotlib</exec_depend>
  <!-- progress bars of the sweep, Monte Carlo and paper-table command lines -->
  <exec_depend>python3-tqdm</exec_depend>

  <!-- Optional at run time, and used by test/test_montecarlo_dask.py and
       test/test_cli_arguments.py: dask[distributed] (the dask engine of
       python -m attitude_ftc.montecarlo) has no rosdep key; pip install -r requirements.txt -->

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-hypothesis</test_depend>
  <!-- test/conftest.py, test/test_ros_build.py and test/test_colcon_test.py run colcon -->
  <test_depend>python3-colcon-common-extensions</test_depend>
  <!-- reads the recorded bags back (an implementation independent of rosbags) -->
  <test_depend>mcap-ros2-support</test_depend>
  <!-- test/test_flake8.py and test/test_pep257.py, with flake8 and every flake8 plugin
       the ament_lint_common linters run with (the ones requirements.txt pins) -->
  <test_depend>ament_flake8</test_depend>
  <test_depend>ament_pep257</test_depend>
  <test_depend>python3-flake8</test_depend>
  <test_depend>python3-flake8-blind-except</test_depend>
  <test_depend>python3-flake8-builtins</test_depend>
  <test_depend>python3-flake8-class-newline</test_depend>
  <test_depend>python3-flake8-comprehensions</test_depend>
  <test_depend>python3-flake8-deprecated</test_depend>
  <test_depend>python3-flake8-docstrings</test_depend>
  <test_depend>python3-flake8-import-order</test_depend>
  <test_depend>python3-flake8-quotes</test_depend>
  <!-- test/basilisk_pd.py (used by test/test_robustness_core.py and test/test_ros_faults.py)
       needs Basilisk, PyPI package bsk==2.12.1, which has no rosdep key:
       pip install it without its dependencies, as scripts/bootstrap does
       (requirements-nodeps.txt) -->

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>

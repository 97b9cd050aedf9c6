"""attitude_ftc: finite-time spacecraft attitude control (MRP backstepping).

The modules directly under this package are the ROS-free core (numpy/scipy only);
``attitude_ftc.nodes`` holds the thin rclpy glue.
"""

__version__ = '0.1.0'

"""
rclpy glue: the four nodes of the closed loop and the one-process ``sim``.

Thin wrappers over the ROS-free core in :mod:`attitude_ftc` (docs/LOOP.md):

* :mod:`.plant`      -- rigid body, owns time in lockstep (publishes /clock)
* :mod:`.estimator`  -- star tracker / gyro measurement model at 100 Hz
* :mod:`.controller` -- finite-time controller (Eqs. 35 / 51 with the mu caps)
* :mod:`.reference`  -- desired trajectory (Eq. 54) or a constant hold target
* :mod:`.sim`        -- all four on one executor in one process
"""

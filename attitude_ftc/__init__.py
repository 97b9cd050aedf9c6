"""
attitude_ftc: finite-time spacecraft attitude control (MRP backstepping).

The modules directly under this package are the ROS-free core (numpy/scipy only);
``attitude_ftc.nodes`` holds the thin rclpy glue. One module per idea:

=================  ==========================================================
the law            ``laws`` (Eqs. 35, 47-51, PD), ``schedule`` (mu(t), Eqs. 10-12, 52),
                   ``fft_cap`` (the FFT heuristic), ``guard`` (sampled-data mu limit)
the controller     ``control`` (schedule + caps + law + torque limit + hand-over, for
                   one run or a batch)
the loop           ``simulate`` (the sampled loop for one run or a batch, the continuous
                   loop, the command line), ``montecarlo`` (campaigns of batches),
                   ``sweep``, ``scenarios`` (the paper's Figs. 1-4)
the plant          ``dynamics`` (the rigid body, Eqs. 2 and 8, RK4), ``reference``
                   (Eq. 54 and a constant target)
the sensors        ``sensors`` (the paper's noise model, gyro, star tracker),
                   ``sensor_stream`` (truth, offline sensor streams, filter replay)
the estimators     ``estimators`` (noise, MEKF), ``mekf`` (the filter)
attitude algebra   ``mrp`` (Eqs. 1-7), ``quaternion``, ``vec3`` (component kernels)
numbers            ``constants`` (the paper's J, noise levels, machine zero, units)
=================  ==========================================================
"""

__version__ = '0.1.0'

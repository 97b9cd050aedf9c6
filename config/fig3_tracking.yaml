# Fig. 3: tracking the torque-free tumbling reference of Eq. 54, perfect measurements, kappa = 0.995
# Generated from attitude_ftc.scenarios.SCENARIOS['fig3_tracking'] by
#   python -m attitude_ftc.nodes.defaults config
# Load with:  ros2 run attitude_ftc sim --ros-args --params-file <this file>
# or pass it to each of plant, estimator, controller, reference.
# Lockstep sim time (plant publishes /clock); units in docs/REFERENCE.md.
/plant:
  ros__parameters:
    control_period: 0.01
    disturbance: [0.0, 0.0, 0.0]
    duration: 30.0
    inertia: [95.0, -0.69, 0.18, -0.69, 190.0, 0.12, 0.18, 0.12, 142.5]
    lockstep: true
    omega0: [-0.03, 0.04, -0.05]
    sigma0: [0.5773502691896257, 0.5773502691896257, 0.5773502691896257]
    substeps: 1
    torque_timeout: 0.5
    use_sim_time: true
/estimator:
  ros__parameters:
    attitude_noise_std: 0.0
    lockstep: true
    mode: noise
    rate_hz: 100.0
    rate_noise_std: 0.0
    seed: 0
    use_sim_time: true
/controller:
  ros__parameters:
    control_period: 0.01
    disturbance_observer: false
    fft_split_hz: 10.0
    fft_window: 256
    guard: true
    guard_margin: 0.25
    inertia: [95.0, -0.69, 0.18, -0.69, 190.0, 0.12, 0.18, 0.12, 142.5]
    k: 1.0
    kappa: 0.995
    lambda: 8.0
    lockstep: true
    mode: track
    mu_cap: kappa
    observer_bandwidth: 2.0
    pd_K: 30.0
    pd_P: 75.5
    stale_timeout: 0.5
    t_f: 30.0
    torque_limit: 0.0
    use_sim_time: true
/reference:
  ros__parameters:
    control_period: 0.01
    hold: false
    inertia: [95.0, -0.69, 0.18, -0.69, 190.0, 0.12, 0.18, 0.12, 142.5]
    lockstep: true
    omega_d0: [0.01, 0.01, 0.01]
    sigma_d0: [-0.5773502691896258, -0.5773502691896258, -0.5773502691896258]
    substeps: 1
    use_sim_time: true

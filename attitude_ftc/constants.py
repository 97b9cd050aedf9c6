"""
Numbers the package takes from elsewhere, each with its source, defined once.

Paper: "New Class of Attitude Controllers Guaranteed to Converge within Specified
Finite-Time" (section "Simulation Results").
"""
import math

#: Inertia of the paper's spacecraft, kg m^2, body frame (Eq. 53).
PAPER_INERTIA = ((95.0, -0.69, 0.18), (-0.69, 190.0, 0.12), (0.18, 0.12, 142.5))

#: Measurement noise of the paper's 100 Hz estimator (section "Noise Corrupted
#: Measurements"): attitude error 1-sigma per axis, "2 arcsec = 9.7e-6 rad" as printed,
#: and angular-velocity noise 1-sigma per axis.
PAPER_ATTITUDE_STD = 9.7e-6      # rad
PAPER_RATE_STD = 0.002           # rad/s

#: The paper's Fig. 1 text: "Values below 2.20e-16 are considered zero and are not shown
#: on the log plot" (double-precision machine epsilon, 2^-52 = 2.2204e-16).
MACHINE_ZERO = 2.2e-16

# Unit conversions, datasheet units -> SI (definitions: 1 deg = pi/180 rad, 1 h = 3600 s).
ARCSEC = math.pi / (180.0 * 3600.0)                       # rad per arcsecond
DEG_PER_H = math.pi / 180.0 / 3600.0                      # rad/s per deg/h
DEG_PER_SQRT_H = math.pi / 180.0 / 60.0                   # rad/sqrt(s) per deg/sqrt(h)
DEG_PER_H_PER_SQRT_H = math.pi / 180.0 / 3600.0 / 60.0    # rad/s^1.5 per deg/h/sqrt(h)

# Reaction wheels of the HR16 class: Honeywell "Constellation Series Reaction Wheels" data
# sheet (HR16: 50, 75 or 100 N m s of momentum at 6000 rpm, 0.1-0.2 N m motor torque); the
# same figures Basilisk's simIncludeRW.rwFactory uses for "Honeywell_HR16" (Omega_max =
# 6000 rpm, u_max = 0.200 N m, Js = maxMomentum / Omega_max).
HR16_MAX_SPEED = 6000.0 * 2.0 * math.pi / 60.0          # rad/s (6000 rpm)
HR16_MAX_TORQUE = 0.2                                   # N m, motor torque limit
HR16_MOMENTUM = 50.0                                    # N m s at 6000 rpm (HR16-50)
HR16_SPIN_INERTIA = HR16_MOMENTUM / HR16_MAX_SPEED      # kg m^2 (0.0796)

#: A 4-wheel pyramid: spin axes along the diagonals of a cube (cant angle atan(1/sqrt(2))
#: = 35.26 deg from the x-y plane), the common "NASA pyramid"; G_s G_s^T = 4/3 I, so the
#: array gives the same torque and momentum about every axis.
_C = 1.0 / math.sqrt(3.0)
PYRAMID_AXES = ((_C, _C, _C), (-_C, _C, _C), (-_C, -_C, _C), (_C, -_C, _C))

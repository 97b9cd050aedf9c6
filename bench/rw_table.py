"""
Print the table of docs/WHEELS.md: the finite-time law vs Basilisk's PD on rw_slew.

    python bench/rw_table.py [--pd-duration 1500]

Both fly the rw_slew spacecraft (the paper's J, pi about [1, 1, 1]/sqrt(3) from rest, four
HR16-50 wheels in a pyramid, 0.2 N m and 6000 rpm) at 100 Hz with perfect measurements:

* FTC: the package's headless loop on rw_slew (the planner's slew tracked with Eq. 51);
* Basilisk PD: Basilisk's own loop, mrpFeedback (K, P, no integral) + rwMotorTorque driving
  its reactionWheelStateEffector (test/basilisk_rw.py), once with gains that keep every
  wheel within its torque limit from the start (critically damped about the slew axis) and
  once twice as stiff (its first seconds ask more than 0.2 N m: the effector clips each
  wheel).

Columns: the time after which |sigma| stays below 1e-6; the peak wheel speed; the peak motor
torque applied; the motor work sum_i int |u_s,i Omega_i| dt (mechanical, no regeneration,
no electrical losses); the samples at which a wheel was at its torque limit.
"""
import math
import os
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, '..'))
sys.path.insert(0, os.path.join(HERE, '..', 'test'))

from attitude_ftc import cli  # noqa: E402 (see above)
from attitude_ftc import scenarios  # noqa: E402 (see above)
from attitude_ftc.simulate import simulate_sampled  # noqa: E402 (see above)
from basilisk_rw import BASILISK_RW, pd_loop  # noqa: E402 (see above)
import numpy as np  # noqa: E402 (see above)


def stays_below(t, x, tol=1e-6):
    """Return the first time after which x stays below tol (None: never)."""
    bad = np.nonzero(x >= tol)[0]
    if bad.size == 0:
        return float(t[0])
    return None if bad[-1] + 1 >= len(t) else float(t[bad[-1] + 1])


def metrics(t, sigma, speeds, torque, u_max):
    """Return (time to 1e-6, peak |Omega|, peak |u_s|, motor work, samples at the limit)."""
    h = t[1] - t[0]
    u = torque[:-1]
    om = 0.5 * (speeds[:-1] + speeds[1:])
    work = float(np.sum(np.abs(u * om)) * h)
    at_limit = int(np.sum(np.any(np.abs(u) >= u_max * (1.0 - 1e-12), axis=1)))
    return (stays_below(t, np.linalg.norm(sigma, axis=1)), float(np.abs(speeds).max()),
            float(np.abs(u).max()), work, at_limit)


def pd_gains(scn, K):
    """Return (K, P): P for critical damping about the slew axis (J_e = e^T J e)."""
    J = np.reshape(scn.plant_inertia, (3, 3))
    e = np.asarray(scn.sigma0) / np.linalg.norm(scn.sigma0)
    Je = float(e @ J @ e)
    # small angles: sigma = theta / 4, so J_e theta_ddot = -K theta / 4 - P theta_dot
    wn = math.sqrt(K / (4.0 * Je))
    return K, 2.0 * Je * wn


def main(argv=None):
    p = cli.Parser(prog='bench/rw_table.py', description=__doc__)
    p.add_argument('--pd-duration', type=cli.number(lo=200.0, hi=5000.0, unit='s'),
                   default=1500.0, help='[s] simulated time of the PD runs (default 1500)')
    a = p.parse_args(argv)
    scn = scenarios.get('rw_slew')
    u_max = scn.wheel_max_torque
    rows = []
    res = simulate_sampled(scn)
    w = res.wheels
    rows.append(('FTC, planned slew (Eq. 51)', 't_f = %g s, lambda %g, k %g'
                 % (scn.controller.t_f, scn.controller.lam, scn.controller.k),
                 metrics(res.t, res.sigma, w.speeds, w.torque, u_max)))
    K0 = u_max      # pyramid: |u_s,i| = 0.75 |g_i . K sigma| <= 0.75 u_max at t = 0
    for K in (K0, 2.0 * K0):
        K, P = pd_gains(scn, K)
        r = pd_loop(scn, K, P, a.pd_duration)
        applied = np.clip(r['u_s'], -u_max, u_max)
        rows.append(('Basilisk PD (mrpFeedback + rwMotorTorque)', 'K = %.3g N m, P = %.3g '
                     'N m s' % (K, P), metrics(r['t'], r['sigma'], r['speeds'], applied,
                                               u_max)))
    print('rw_slew, 100 Hz, perfect measurements; PD: %s; PD runs %g s'
          % (BASILISK_RW, a.pd_duration))
    print()
    print('| controller | gains | \\|sigma\\| < 1e-6 from | peak wheel speed | peak motor '
          'torque | motor work | samples at the torque limit |')
    print('|---|---|---|---|---|---|---|')
    for name, gains, (t6, ps, pu, work, sat) in rows:
        print('| %s | %s | %s | %.1f rad/s (%.0f rpm) | %.3f N m | %.1f J | %d |' % (
            name, gains, 'never' if t6 is None else '%.1f s' % t6, ps, ps * 30.0 / math.pi,
            pu, work, sat))
    return 0


if __name__ == '__main__':
    sys.exit(main())

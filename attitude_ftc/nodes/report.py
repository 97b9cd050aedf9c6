r"""
Report of a loop run: controller status + the plant's trajectory -> summary, plots.

The truth trajectory comes from the plant's own record (``record_path``: every state and
torque, nothing lost to a slow subscriber); this node adds the controller's ``status``
stream (mu, cap reason, V) and, once the plant's record appears, prints a convergence
summary and writes log-scale plots of |sigma|, |omega|, |u| and mu versus t (and, for a
reaction-wheel plant, the wheel speeds and motor torques against their limits, drawn by
the headless simulator's :func:`attitude_ftc.simulate.wheel_panels`).

    python -m attitude_ftc.nodes.report --record out/plant.npz --out out \\
        [--name fig4_noise_fft] [--scenario fig4_noise_fft] [--ros-args ...]

``--scenario`` also runs the headless core simulation of that scenario and reports the
largest difference to it (lockstep reproduces it to round-off).
"""
import argparse
import json
import os
import sys
import time

import numpy as np
from rclpy.node import Node
from std_msgs.msg import String

from . import qos
from ..constants import MACHINE_ZERO


class StatusCollector(Node):
    """Collects controller/status (JSON) keyed by stamp. kwargs go to rclpy Node."""

    def __init__(self, **kwargs):
        super().__init__('report', **kwargs)
        self.statuses = {}
        self.create_subscription(String, 'controller/status', self._on_status, qos.RECORD)

    def _on_status(self, msg):
        d = json.loads(msg.data)
        if d.get('t') is not None:
            self.statuses[round(d['t'] * 1e9)] = d


def load_record(path):
    data = np.load(path)
    return {k: data[k] for k in data.files}


def norms(rec, statuses=None):
    """
    Return (label, t, |sigma|, |omega|, t_u, |u|) of a run.

    (label, t, |sigma|, |omega|, t_u, |u|): the plant's state, or in 'track' mode the
    tracking errors |delta sigma|, |delta omega| the controller reported.
    """
    n = len(rec['u'])
    nu = np.linalg.norm(rec['u'], axis=1)
    if statuses and any(st.get('mode') == 'track' for st in statuses.values()):
        keys = sorted(statuses)
        return ('delta ', np.array(keys) / 1e9,
                np.array([statuses[k].get('delta_sigma_norm') for k in keys], dtype=float),
                np.array([statuses[k].get('delta_omega_norm') for k in keys], dtype=float),
                rec['t'][:n], nu)
    return ('', rec['t'], np.linalg.norm(rec['sigma'], axis=1),
            np.linalg.norm(rec['omega'], axis=1), rec['t'][:n], nu)


def summary(rec, statuses, times=(0.0, 5.0, 10.0, 15.0, 20.0, 25.0, 29.99), last=10.0):
    """Text table of |sigma|, |omega|, |u| (and mu when known) at ``times``."""
    err, t, ns, nw, tu, nu = norms(rec, statuses)
    lines = ['%8s %15s %15s %13s %9s' % ('t [s]', '|%ssigma|' % err, '|%somega|' % err,
                                         '|u| [N m]', 'mu')]
    for tt in times:
        i = int(np.argmin(np.abs(t - tt)))
        j = int(np.argmin(np.abs(tu - tt)))
        st = statuses.get(round(t[i] * 1e9), {})
        mu = st.get('mu')
        lines.append('%8.2f %15.4e %15.4e %13.4e %9s' % (
            t[i], ns[i], nw[i], nu[j], '%.4g' % mu if mu is not None else '-'))
    tail_u = tu >= tu[-1] - last
    tail = t >= t[-1] - last
    lines.append('mean |u| = %.4g N m, over the last %g s %.4g N m; rms |%ssigma| there '
                 '%.3e, rms |%somega| %.3e rad/s' % (
                     nu.mean(), last, nu[tail_u].mean(), err,
                     np.sqrt(np.nanmean(ns[tail] ** 2)), err,
                     np.sqrt(np.nanmean(nw[tail] ** 2))))
    if statuses:
        capped = [st for _, st in sorted(statuses.items()) if st.get('mu_capped')]
        if capped:
            c = capped[0]
            lines.append('mu capped at maneuver time %.2f s (%s), mu = %.4g' % (
                c['maneuver_time'], c['cap_reason'], c['mu']))
        final = statuses[max(statuses)]
        if final.get('fft_time') is not None:
            lines.append('FFT heuristic fired at maneuver time %.2f s' % final['fft_time'])
    counters = {k: int(rec[k]) for k in ('steps', 'torque_timeouts', 'stale_torques',
                                         'unconnected', 'wheel_torque_limited',
                                         'wheel_speed_limited') if k in rec}
    lines.append('plant: %s' % ', '.join('%s %d' % kv for kv in counters.items()))
    if 'wheel_speed' in rec:
        lines.append(wheel_line(rec))
    return '\n'.join(lines)


def wheel_line(rec):
    """One line of a wheel record: each wheel's peak |u_s| and |Omega| against the limits."""
    pu = np.abs(rec['wheel_torque']).max(axis=0) if len(rec['wheel_torque']) else \
        np.zeros(rec['wheel_speed'].shape[1])
    ps = np.abs(rec['wheel_speed']).max(axis=0)
    return 'wheels (limits %.3g N m, %.4g rad/s): %s' % (
        np.max(rec['wheel_max_torque']), np.max(rec['wheel_max_speed']), ', '.join(
            'wheel_%d peak |u_s| %.4f N m, |Omega| %.1f rad/s' % (i + 1, a, b)
            for i, (a, b) in enumerate(zip(pu, ps))))


def _wheel_run(rec):
    """Return the plant's wheel record in the shape simulate.wheel_panels draws (a Result's)."""
    from types import SimpleNamespace
    n = rec['wheel_speed'].shape[1]
    torque = np.vstack([rec['wheel_torque'], np.full((1, n), np.nan)])
    wheels = SimpleNamespace(names=tuple('wheel_%d' % (i + 1) for i in range(n)),
                             speeds=rec['wheel_speed'], torque=torque,
                             wheels=SimpleNamespace(u_max=tuple(rec['wheel_max_torque']),
                                                    speed_max=tuple(rec['wheel_max_speed'])))
    return SimpleNamespace(t=rec['t'], wheels=wheels)


def plot(rec, statuses, path, title):
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    err, t, ns, nw, tu, nu = norms(rec, statuses)
    wheels = 'wheel_speed' in rec
    fig, axes = plt.subplots(6 if wheels else 4, 1, figsize=(7, 13 if wheels else 9),
                             sharex=True)
    for ax, x, y, label in ((axes[0], t, ns, '|%ssigma|' % err),
                            (axes[1], t, nw, '|%somega| [rad/s]' % err),
                            (axes[2], tu, nu, '|u| [N m]')):
        ax.semilogy(x, np.where(y < MACHINE_ZERO, np.nan, y), lw=0.8)
        ax.set_ylabel(label)
        ax.grid(True, which='both', alpha=0.3)
    if statuses:
        ts = np.array(sorted(statuses)) / 1e9
        axes[3].plot(ts, [statuses[k]['mu'] for k in sorted(statuses)], lw=0.8)
    axes[3].set_ylabel('mu')
    axes[3].grid(True, which='both', alpha=0.3)
    if wheels:
        from ..simulate import wheel_panels
        wheel_panels(axes[4:], [_wheel_run(rec)])
    axes[-1].set_xlabel('t [s]')
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def compare_headless(rec, scenario):
    """Return max |ROS - headless| / max |headless| of sigma and omega."""
    from ..scenarios import get
    from ..simulate import simulate
    res = simulate(get(scenario), sampled=True)
    n = min(len(rec['t']), len(res.t))
    out = {k: float(np.max(np.abs(rec[k][:n] - getattr(res, k)[:n])) /
                    np.max(np.abs(getattr(res, k)[:n]))) for k in ('sigma', 'omega')}
    if 'wheel_speed' in rec and res.wheels is not None:
        out['wheel speed'] = float(np.max(np.abs(rec['wheel_speed'][:n] - res.wheels.speeds[:n]))
                                   / np.max(np.abs(res.wheels.speeds[:n])))
    return out


def main(argv=None):
    import rclpy
    from .entry import make_executor
    argv = list(sys.argv if argv is None else argv)
    ros_args = argv[argv.index('--ros-args'):] if '--ros-args' in argv else []
    own = argv[1:len(argv) - len(ros_args)] if ros_args else argv[1:]
    p = argparse.ArgumentParser(prog='python -m attitude_ftc.nodes.report',
                                description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument('--record', required=True, help="the plant's record_path")
    p.add_argument('--out', default='out', help='directory for the PNG plot')
    p.add_argument('--name', default='ros_loop', help='plot file name (without .png)')
    p.add_argument('--scenario', default=None, help='compare with the headless core run')
    p.add_argument('--timeout', type=float, default=300.0, help='[s] wall time to wait')
    a = p.parse_args(own)
    rclpy.init(args=[argv[0]] + ros_args)
    node = StatusCollector()
    ex = make_executor()
    ex.add_node(node)
    deadline = time.monotonic() + a.timeout
    try:
        while not os.path.exists(a.record):
            if time.monotonic() > deadline:
                print('report: no record at %s after %g s' % (a.record, a.timeout),
                      file=sys.stderr)
                return 1
            ex.spin_once(timeout_sec=0.1)
        for _ in range(20):         # the last status messages
            ex.spin_once(timeout_sec=0.01)
    except KeyboardInterrupt:
        return 1
    finally:
        ex.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
    rec = load_record(a.record)
    print(summary(rec, node.statuses))
    if a.scenario:
        diff = compare_headless(rec, a.scenario)
        print('largest relative difference to the headless simulation of %s: %s' % (
            a.scenario, ', '.join('%s %.3g' % kv for kv in diff.items())))
    os.makedirs(a.out, exist_ok=True)
    path = plot(rec, node.statuses, os.path.join(a.out, a.name + '.png'),
                'ROS loop, separate processes, lockstep: %s' % a.name)
    print('plot: %s' % path)
    return 0


if __name__ == '__main__':
    sys.exit(main())

"""
Cost of one 100 Hz MEKF step (propagate, plus update when a 10 Hz star sample is due).

Run from the repository root after ``. scripts/bootstrap``::

    python bench/bench_mekf.py [--runs 5] [--duration 60] [--seed 0] [--gyro-range DEG_S]

Each run simulates a fresh seeded tumbling truth and sensor stream (not timed), then
times every filter step with ``time.perf_counter_ns`` around the filter calls only.
Prints the machine, the command, and the per-step cost distribution (median, p99, min,
max) pooled over the runs, split into all steps / propagate-only steps / steps with an
update, and the per-run mean step cost (min / median / max over runs). ``--gyro-range``
below the body's rates (|w(0)| ~ 0.05 rad/s per axis: e.g. 0.5 deg/s) makes readings
saturate, so the filter's fault path (replaced axes) is timed.
"""
import argparse
import os
import platform
import shlex
import sys
import time

# The repository first on sys.path (no install needed), so the imports below follow code
# (E402); the third-party ones sort after attitude_ftc in the google order.
sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), '..'))

from attitude_ftc import sensor_stream as sg  # noqa: E402 (see above)
from attitude_ftc.mekf import Mekf, MekfConfig  # noqa: E402 (see above)
from attitude_ftc.sensors import GyroConfig, StarTrackerConfig  # noqa: E402 (see above)
from benchlib import cpu_model  # noqa: E402 (see above)
import numpy as np  # noqa: E402 (see above)
import scipy  # noqa: E402 (see above)
from scipy.spatial.transform import Rotation  # noqa: E402 (see above)


def time_run(stream, cfg):
    """Per-step wall time (ns) of the filter calls and whether the step had an update."""
    f = Mekf(cfg)
    f.initialize(stream.truth.q[0])
    star_at = dict(zip(stream.star_idx.tolist(), stream.star_q))
    if 0 in star_at:
        f.update(star_at[0])
    gyro, dt = stream.gyro.tolist(), stream.dt
    m = len(gyro)
    ns = np.empty(m, np.int64)
    upd = np.zeros(m, bool)
    clock = time.perf_counter_ns
    propagate, update = f.propagate, f.update
    for k in range(m):
        q = star_at.get(k + 1)
        t0 = clock()
        propagate(gyro[k], dt)
        if q is not None:
            update(q)
        ns[k] = clock() - t0
        upd[k] = q is not None
    return ns, upd, f


def describe(label, us):
    return (f'{label:<22s} n={len(us):7d}  median {np.median(us):7.2f} us  '
            f'p99 {np.percentile(us, 99):7.2f} us  min {us.min():7.2f} us  max {us.max():8.2f} us')


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    ap.add_argument('--runs', type=int, default=5, help='repeated runs (default 5)')
    ap.add_argument('--duration', type=float, default=60.0, help='simulated s per run')
    ap.add_argument('--seed', type=int, default=0)
    ap.add_argument('--gyro-range', type=float, default=GyroConfig().range_deg_s,
                    help='gyro measurement range, deg/s (default %(default)s)')
    args = ap.parse_args(argv)

    print(f'command: {shlex.join([sys.executable] + sys.argv)}')
    print(f'cpu: {cpu_model()} ({os.cpu_count()} logical cpus)')
    print(f'python {platform.python_version()} ({platform.python_implementation()}), '
          f'numpy {np.__version__}, scipy {scipy.__version__}, {platform.platform()}')
    star, gyro = StarTrackerConfig(), GyroConfig(range_deg_s=args.gyro_range)
    cfg = MekfConfig.from_sensors(star, gyro)
    print(f'sensors: gyro {gyro.rate_hz:g} Hz (range {gyro.range_deg_s:g} deg/s), star '
          f'tracker {star.rate_hz:g} Hz; {args.runs} runs x {args.duration:g} s')

    rng = np.random.default_rng(args.seed)
    truths = sg.Truth.torque_free_batch(Rotation.random(args.runs, rng).as_quat(),
                                        rng.normal(0.0, 0.05, (args.runs, 3)),
                                        args.duration, gyro.dt, substeps=1)
    all_ns, all_upd, per_run, replaced = [], [], [], 0
    for i, truth in enumerate(truths):
        stream = sg.simulate_sensors(truth, star, gyro, seed=args.seed * 1000 + i)
        ns, upd, f = time_run(stream, cfg)
        replaced += f.stats.gyro_replaced
        all_ns.append(ns)
        all_upd.append(upd)
        per_run.append(ns.mean() / 1e3)
    us = np.concatenate(all_ns) / 1e3
    upd = np.concatenate(all_upd)
    print(f'per 100 Hz step (propagate + update when due), pooled over runs '
          f'({replaced} of {len(us)} gyro samples with an axis replaced):')
    print('  ' + describe('all steps', us))
    print('  ' + describe('propagate only', us[~upd]))
    print('  ' + describe('propagate + update', us[upd]))
    per_run = np.array(per_run)
    print(f'  per-run mean step cost: min {per_run.min():.2f} us, median '
          f'{np.median(per_run):.2f} us, max {per_run.max():.2f} us '
          f'({1e6 / np.median(per_run) / gyro.rate_hz:.0f}x real time on one core)')


if __name__ == '__main__':
    main()

"""Real-time mode of the ROS loop at 100 Hz, one process per node: timing and CPU.

Run from the repository root after ``. scripts/bootstrap``::

    python bench/bench_realtime.py [--window 60] [--executor events|single] [--bare 20]

The plant, estimator and controller run as separate processes with the Fig. 1 params
file and ``lockstep:=false use_sim_time:=false`` (wall-clock timers at 100 Hz). After a
3 s warm-up, a listener node in this process records, for ``--window`` seconds, the
arrival time (CLOCK_MONOTONIC) and header stamp of every estimate/attitude and
cmd/torque message, and /diagnostics. Reported:

* estimator period jitter: |inter-arrival - 10 ms| of estimates at the listener, p50 /
  p99 / max (an upper bound on the estimator timer's own jitter: it includes the DDS
  hop and the listener's wake-up). Target p99 <= 0.5 ms.
* estimate-to-torque latency: arrival of cmd/torque stamped s minus arrival of the
  estimate stamped s (the controller stamps its torque with the estimate's stamp; both
  measured by the same listener, so the common transport delay cancels). p50 / p99.
  Target <= 1 ms.
* missed periods: estimates expected in the window minus received; estimates whose
  stamp (the plant's state time) advanced by less than half a period (an old sample
  re-sent) or more than 1.5 periods (a sample skipped); the estimator's idle_ticks and
  the plant's torque_timeouts counters (window deltas from /diagnostics).
* CPU % of each node process (utime + stime from /proc/<pid>/stat over the window).
  Anchor: rclpy issue 1389, 16 % CPU for a bare 100 Hz timer node with the default
  executor; ``--bare`` seconds of such a node (both executors) are measured here too.
"""
import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from benchlib import REPO, header, loadavg

# 201..231: outside the 1..200 that test/conftest.py gives test runs (no cross-talk)
os.environ.setdefault('ROS_DOMAIN_ID', str(201 + os.getpid() % 31))
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ.setdefault('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp')

import numpy as np  # noqa: E402

CONFIG = str(Path(REPO) / 'config' / 'fig1_regulation.yaml')
NODES = ('estimator', 'controller', 'plant')
H_NS = 10_000_000
CLK_TCK = os.sysconf('SC_CLK_TCK')
ANCHOR_BARE_TIMER_CPU = 16.0         # % (rclpy issue 1389, default executor, 100 Hz)

BARE_NODE = r'''
import os, sys, rclpy
from rclpy.node import Node
rclpy.init()
node = Node('bare_timer')
node.create_timer(0.01, lambda: None)
if sys.argv[1] == 'events':
    from rclpy.experimental import EventsExecutor
    ex = EventsExecutor()
else:
    from rclpy.executors import SingleThreadedExecutor
    ex = SingleThreadedExecutor()
ex.add_node(node)
from rclpy.task import Future
f = Future()
try:
    while rclpy.ok():
        ex.spin_until_future_complete(f, timeout_sec=0.5)
except KeyboardInterrupt:
    pass
'''


def proc_cpu(pid):
    with open('/proc/%d/stat' % pid) as f:
        fields = f.read().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / CLK_TCK


def stop(procs):
    for p in procs:
        if p.poll() is None:
            p.send_signal(signal.SIGINT)
    for p in procs:
        try:
            p.wait(15)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()


def bare_timer_cpu(executor, seconds, env):
    p = subprocess.Popen([sys.executable, '-c', BARE_NODE, executor], env=env,
                         stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                         stderr=subprocess.DEVNULL)
    try:
        time.sleep(2.0)
        c0, t0 = proc_cpu(p.pid), time.monotonic()
        time.sleep(seconds)
        return 100.0 * (proc_cpu(p.pid) - c0) / (time.monotonic() - t0)
    finally:
        stop([p])


def pct(x, q):
    return float(np.percentile(x, q)) if len(x) else float('nan')


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--window', type=float, default=60.0, help='measured seconds')
    ap.add_argument('--executor', choices=('events', 'single'), default='events')
    ap.add_argument('--fifo', type=int, default=0, metavar='PRIO',
                    help='run the node processes and the listener under SCHED_FIFO with '
                         'this priority (chrt; needs root or CAP_SYS_NICE); 0 = normal')
    ap.add_argument('--logs', default=None, help='keep the node logs in this directory')
    ap.add_argument('--bare', type=float, default=20.0,
                    help='seconds of the bare 100 Hz timer anchor per executor (0: skip)')
    a = ap.parse_args(argv)
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import QuaternionStamped, Vector3Stamped
    from importlib.metadata import version
    from rclpy.context import Context
    from rclpy.experimental import EventsExecutor
    from rclpy.node import Node
    from rclpy.task import Future

    from attitude_ftc.nodes import qos
    from attitude_ftc.nodes.conversions import stamp_ns
    header(['rclpy %s' % version('ros-jazzy-rclpy'), os.environ['RMW_IMPLEMENTATION'],
            'ROS_DOMAIN_ID %s' % os.environ['ROS_DOMAIN_ID']])
    if a.fifo:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(a.fifo))
    print('real time, 100 Hz, one process per node, node executor %s; window %g s; %s'
          % (a.executor, a.window, 'SCHED_FIFO priority %d' % a.fifo if a.fifo
             else 'normal scheduling (SCHED_OTHER)'))
    env = dict(os.environ, ATTITUDE_FTC_EXECUTOR=a.executor, PYTHONUNBUFFERED='1')

    ctx = Context()
    rclpy.init(args=['bench_realtime'], context=ctx)
    node = Node('bench_listener', context=ctx)
    rec = {'est': [], 'u': []}
    diag = {}
    clock = time.monotonic_ns
    node.create_subscription(QuaternionStamped, 'estimate/attitude',
                             lambda m: rec['est'].append((clock(), stamp_ns(m.header.stamp))),
                             qos.RECORD)
    node.create_subscription(Vector3Stamped, 'cmd/torque',
                             lambda m: rec['u'].append((clock(), stamp_ns(m.header.stamp))),
                             qos.RECORD)

    def on_diag(msg):
        for st in msg.status:
            diag[st.name] = {kv.key: kv.value for kv in st.values}
    node.create_subscription(DiagnosticArray, '/diagnostics', on_diag, qos.MONITOR)
    ex = EventsExecutor(context=ctx)
    ex.add_node(node)
    never = Future()

    def spin_for(seconds):
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            ex.spin_until_future_complete(never, timeout_sec=min(0.2, end - time.monotonic()))

    procs = {}
    if a.logs:
        os.makedirs(a.logs, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix='bench_rt_') as tmp:
        wd = a.logs or tmp
        try:
            for name in NODES:
                args = ['--ros-args', '--params-file', CONFIG, '-p', 'lockstep:=false',
                        '-p', 'use_sim_time:=false']
                if name == 'plant':
                    args += ['-p', 'duration:=0.0']
                rt = ['chrt', '-f', str(a.fifo)] if a.fifo else []
                procs[name] = subprocess.Popen(
                    rt + [sys.executable, '-m', 'attitude_ftc.nodes.' + name] + args, env=env,
                    stdin=subprocess.DEVNULL, stdout=open(os.path.join(wd, name + '.log'),
                                                          'w'), stderr=subprocess.STDOUT)
            spin_for(3.0)
            if not rec['est']:
                spin_for(10.0)
            for p in procs.values():
                if p.poll() is not None:
                    sys.exit('a node exited: %s' % {n: q.returncode for n, q in procs.items()})
            rec['est'].clear()
            rec['u'].clear()
            diag0 = json.loads(json.dumps(diag))
            cpu0 = {n: proc_cpu(p.pid) for n, p in procs.items()}
            t0 = time.monotonic()
            spin_for(a.window)
            elapsed = time.monotonic() - t0
            cpu1 = {n: proc_cpu(p.pid) for n, p in procs.items()}
            spin_for(1.5)                       # one more /diagnostics round
        finally:
            stop(list(procs.values()))
    ex.shutdown()
    node.destroy_node()
    rclpy.try_shutdown(context=ctx)

    est = np.array(rec['est'], dtype=np.int64).reshape(-1, 2)
    u = np.array(rec['u'], dtype=np.int64).reshape(-1, 2)
    est = est[est[:, 0] <= est[0, 0] + int(a.window * 1e9)] if len(est) else est
    period = np.diff(est[:, 0]) / 1e6                       # ms
    jitter = np.abs(period - 10.0)
    first = {}
    for t, s in est:
        first.setdefault(int(s), int(t))
    lat = []
    seen_u = set()
    for t, s in u:
        s = int(s)
        if s in first and s not in seen_u:
            seen_u.add(s)
            lat.append((t - first[s]) / 1e6)
    lat = np.array(lat)
    dstamp = np.diff(est[:, 1])
    expected = int(round(a.window * 100))
    print('\nestimator period jitter |dt - 10 ms| at the listener (%d estimates): p50 %.3f '
          'ms, p99 %.3f ms, max %.3f ms (target p99 <= 0.5 ms: %s)'
          % (len(est), pct(jitter, 50), pct(jitter, 99), jitter.max() if len(jitter) else
             float('nan'), 'met' if pct(jitter, 99) <= 0.5 else 'MISSED'))
    src = diag.get('/estimator', {})
    if 'timer_jitter_p99_ms' in src:
        p99 = float(src['timer_jitter_p99_ms'])
        print('estimator timer period jitter at the source (its /diagnostics, last %s ticks): '
              'p50 %.3f ms, p99 %.3f ms, max %.3f ms (target p99 <= 0.5 ms: %s)'
              % (src.get('timer_ticks'), float(src['timer_jitter_p50_ms']), p99,
                 float(src['timer_jitter_max_ms']), 'met' if p99 <= 0.5 else 'MISSED'))
    print('estimate-to-torque latency (%d pairs matched by stamp): p50 %.3f ms, p99 %.3f ms, '
          'max %.3f ms (target <= 1 ms: %s)'
          % (len(lat), pct(lat, 50), pct(lat, 99), lat.max() if len(lat) else float('nan'),
             'met' if pct(lat, 99) <= 1.0 else 'MISSED'))

    def counter(node_name, key):
        full = '/' + node_name
        try:
            return int(diag[full][key]) - int(diag0.get(full, {}).get(key, 0))
        except (KeyError, ValueError):
            return None
    # real time: the plant stamps each state with its clock (about, not exactly, 10 ms
    # apart); a stamp step under half a period is a repeated sample, over 1.5 a skip
    print('missed periods: %d of %d expected estimates not received; estimate stamps that '
          'repeated a sample %d, skipped one or more %d; estimator idle_ticks %s, plant '
          'torque_timeouts %s, controller stale %s (window deltas from /diagnostics)'
          % (max(0, expected - len(est)), expected, int(np.sum(dstamp < H_NS // 2)),
             int(np.sum(dstamp > 3 * H_NS // 2)),
             counter('estimator', 'idle_ticks'), counter('plant', 'torque_timeouts'),
             counter('controller', 'stale')))
    cpu = {n: 100.0 * (cpu1[n] - cpu0[n]) / elapsed for n in NODES}
    print('CPU per node process over %.1f s: %s' % (
        elapsed, ', '.join('%s %.1f %%' % (n, cpu[n]) for n in NODES)))
    if a.bare > 0:
        bare = {ex_: bare_timer_cpu(ex_, a.bare, env) for ex_ in ('single', 'events')}
        print('bare 100 Hz timer node (no work), %g s each: SingleThreadedExecutor %.1f %%, '
              'EventsExecutor %.1f %%; rclpy issue 1389 anchor %.0f %% (default executor)'
              % (a.bare, bare['single'], bare['events'], ANCHOR_BARE_TIMER_CPU))
    print('\nload average at the end: %s' % loadavg())


if __name__ == '__main__':
    main()

"""
Real-time mode of the ROS loop at 100 Hz, one process per node: timing and CPU.

Run from the repository root after ``. scripts/bootstrap``::

    python bench/bench_realtime.py [--window 60] [--executor events|single] [--bare 20]
                                   [--listener] [--fifo PRIO | --nice N]
                                   [--plant-period 0.02]

The plant, estimator and controller run as separate processes with the Fig. 1 params
file and ``lockstep:=false use_sim_time:=false`` (wall-clock timers at 100 Hz), each with
a ``timing_record_path``: every node records (stamp, CLOCK_MONOTONIC) of each estimate
published / torque published / torque accepted, and writes it at shutdown. CLOCK_MONOTONIC
is one clock for all processes, so joining the records by stamp gives per-sample figures
across processes with nothing else in the loop (this process only reads /diagnostics, 1
Hz). After a warm-up (until every node has reported on /diagnostics with the loop
running) the window lasts ``--window`` seconds. Reported:

* estimator period jitter |period - 10 ms| p50 / p99 / max at the source: its timer
  callback's steady clock (``timer_jitter_*`` in /diagnostics; target p99 <= 0.5 ms), and
  of its publications (the timing record: adds its processing).
* estimate-to-torque latency, stamps in -> stamps out: the estimate stamped s published by
  the estimator -> the torque stamped s published by the controller (target p50 and p99 <=
  1 ms); the controller's own share (``latency_*``); estimate published -> torque accepted
  by the plant; sample time -> torque published (``sample_to_torque_*``).
* missed periods (target none): 10 ms slots between the first and the last estimate
  stamp of the window without an estimate (a tick that came late but ran is jitter, not
  a missed period), estimates never answered with a torque, and the window deltas of the
  nodes' loop counters (estimator idle_ticks, truth_timeouts; controller stale,
  bad_input, out_of_order; plant torque_timeouts). The same stalls seen at the source
  are printed beside them (estimator missed_ticks, plant late_ticks). Not a missed
  period, reported too: the estimator's truth_repeats (ticks that sampled the same plant
  state as the tick before; with the plant at 100 Hz and the sample clock locked half a
  period after the truth, about none; with ``--plant-period 0.02``, a plant at 50 Hz,
  about half of the estimates), how often the sample clock realigned to the truth
  arrivals, and the age of the sampled truth (about h/2 = 5 ms once locked).
* the age of each torque when the plant accepted it (``torque_age_*``: sample time ->
  actuator).
* with ``--listener``, this process also subscribes to the estimates and torques and
  reports arrival jitter and arrival-to-arrival latency there (the earlier method; a
  fourth process waking every period on two cores perturbs what it measures).
* CPU % of each node process (utime + stime from /proc/<pid>/stat over the window).
  Anchor: rclpy issue 1389, 16 % CPU for a bare 100 Hz timer node with the default
  executor; ``--bare`` seconds of such a node (both executors) are measured here too.
"""
import argparse
import json
import os
from pathlib import Path
import signal
import subprocess
import sys
import tempfile
import time

from benchlib import header, loadavg, REPO
import numpy as np

# 201..231: outside the 1..101 that test/conftest.py gives test runs (no cross-talk)
os.environ.setdefault('ROS_DOMAIN_ID', str(201 + os.getpid() % 31))
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ.setdefault('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp')

CONFIG = str(Path(REPO) / 'config' / 'fig1_regulation.yaml')
NODES = ('estimator', 'controller', 'plant')
H_NS = 10_000_000
CLK_TCK = os.sysconf('SC_CLK_TCK')
ANCHOR_BARE_TIMER_CPU = 16.0         # % (rclpy issue 1389, default executor, 100 Hz)

BARE_NODE = r"""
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
"""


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


def load_record(path):
    """Map stamp ns -> CLOCK_MONOTONIC ns of a node's timing record (first event per stamp)."""
    if not os.path.exists(path):
        return {}
    with np.load(path) as z:
        out = {}
        for s_, t in zip(z['stamp_ns'].tolist(), z['monotonic_ns'].tolist()):
            out.setdefault(s_, t)
        return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    ap.add_argument('--window', type=float, default=60.0, help='measured seconds')
    ap.add_argument('--executor', choices=('events', 'single'), default='events')
    ap.add_argument('--listener', action='store_true',
                    help='also subscribe this process to the estimates and torques and '
                         'report the figures seen there (a 4th process waking every period: '
                         'it perturbs the loop it measures)')
    ap.add_argument('--fifo', type=int, default=0, metavar='PRIO',
                    help='run the node processes and this one under SCHED_FIFO with '
                         'this priority (chrt; needs root or CAP_SYS_NICE); 0 = normal')
    ap.add_argument('--nice', type=int, default=0, metavar='N',
                    help='run the node processes and this one at this nice value '
                         '(negative values need root or CAP_SYS_NICE); 0 = unchanged')
    ap.add_argument('--logs', default=None,
                    help='keep the node logs and timing records in this directory')
    ap.add_argument('--bare', type=float, default=20.0,
                    help='seconds of the bare 100 Hz timer anchor per executor (0: skip)')
    ap.add_argument('--plant-period', type=float, default=None, metavar='S',
                    help='step the plant every S seconds instead of the 10 ms of the params '
                         "file (e.g. 0.02: a plant at half the estimator's rate)")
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
    if a.nice:
        os.nice(a.nice)
    print('real time, 100 Hz%s, one process per node, node executor %s; window %g s; %s; %s'
          % (' (plant every %g s)' % a.plant_period if a.plant_period else '', a.executor,
             a.window, 'SCHED_FIFO priority %d' % a.fifo if a.fifo
             else 'normal scheduling (SCHED_OTHER%s)' % (', nice %d' % a.nice
                                                         if a.nice else ''),
             'with a listener on the loop topics' if a.listener
             else 'no listener on the loop topics (timing records of the nodes)'))
    env = dict(os.environ, ATTITUDE_FTC_EXECUTOR=a.executor, PYTHONUNBUFFERED='1')

    ctx = Context()
    rclpy.init(args=['bench_realtime'], context=ctx)
    node = Node('bench_monitor', context=ctx)
    rec = {'est': [], 'rate': [], 'u': []}
    diag = {}
    clock = time.monotonic_ns
    if a.listener:
        for key, msg_type, topic in (('est', QuaternionStamped, 'estimate/attitude'),
                                     ('rate', Vector3Stamped, 'estimate/angular_velocity'),
                                     ('u', Vector3Stamped, 'cmd/torque')):
            node.create_subscription(
                msg_type, topic,
                lambda m, into=rec[key]: into.append((clock(), stamp_ns(m.header.stamp))),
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
        timing = {n: os.path.join(wd, n + '_timing.npz') for n in NODES}
        try:
            for name in NODES:
                args = ['--ros-args', '--params-file', CONFIG, '-p', 'lockstep:=false',
                        '-p', 'use_sim_time:=false', '-p',
                        'timing_record_path:=' + timing[name]]
                if name == 'plant':
                    args += ['-p', 'duration:=0.0']
                    if a.plant_period:
                        args += ['-p', 'control_period:=%r' % a.plant_period]
                rt = ['chrt', '-f', str(a.fifo)] if a.fifo else []
                if a.nice:
                    rt = ['nice', '-n', str(a.nice)] + rt
                procs[name] = subprocess.Popen(
                    rt + [sys.executable, '-m', 'attitude_ftc.nodes.' + name] + args, env=env,
                    stdin=subprocess.DEVNULL, stdout=open(os.path.join(wd, name + '.log'),
                                                          'w'), stderr=subprocess.STDOUT)
            # warm-up: 3 s, and until every node has reported on /diagnostics with the
            # loop running (the controller has answered 100 estimates), so the
            # counters' window deltas start from a report of the running loop, not from
            # zero or the start-up
            deadline = time.monotonic() + 30.0
            spin_for(3.0)
            while not (all('/' + n in diag for n in NODES) and
                       int(diag['/controller'].get('updates', 0)) >= 100):
                if time.monotonic() > deadline or any(p.poll() is not None
                                                      for p in procs.values()):
                    break
                spin_for(0.2)
            for p in procs.values():
                if p.poll() is not None:
                    sys.exit('a node exited: %s' % {n: q.returncode for n, q in procs.items()})
            for v in rec.values():
                v.clear()
            diag0 = json.loads(json.dumps(diag))
            cpu0 = {n: proc_cpu(p.pid) for n, p in procs.items()}
            t0_ns = time.monotonic_ns()
            spin_for(a.window)
            t1_ns = time.monotonic_ns()
            elapsed = (t1_ns - t0_ns) / 1e9
            cpu1 = {n: proc_cpu(p.pid) for n, p in procs.items()}
            spin_for(1.5)                       # one more /diagnostics round
        finally:
            stop(list(procs.values()))
        records = {n: load_record(timing[n]) for n in NODES}
    ex.shutdown()
    node.destroy_node()
    rclpy.try_shutdown(context=ctx)

    def fig(x):
        x = np.asarray(x, dtype=float)
        return 'p50 %.3f ms, p99 %.3f ms, max %.3f ms' % (
            pct(x, 50), pct(x, 99), x.max() if len(x) else float('nan'))

    def src(node_name, prefix):
        d = diag.get('/' + node_name, {})
        if prefix + '_p99_ms' not in d:
            return None
        return tuple(float(d[prefix + k]) for k in ('_p50_ms', '_p99_ms', '_max_ms'))

    def src_text(v):
        return 'p50 %.3f ms, p99 %.3f ms, max %.3f ms' % v if v else 'not reported'

    def verdict(p99, target):
        return 'met' if p99 <= target else 'MISSED'

    def counter(node_name, key):
        full = '/' + node_name
        try:
            return int(diag[full][key]) - int(diag0.get(full, {}).get(key, 0))
        except (KeyError, ValueError):
            return None

    # the estimates published in the window, in stamp order, and what became of them
    est_rec, ctl_rec, plant_rec = records['estimator'], records['controller'], records['plant']
    window = sorted((s_, t) for s_, t in est_rec.items() if t0_ns <= t <= t1_ns)
    stamps = np.array([s_ for s_, _ in window], dtype=np.int64)
    t_est = np.array([t for _, t in window], dtype=np.int64)
    expected = int(round(a.window * 100))
    lat = [(ctl_rec[s_] - t) / 1e6 for s_, t in window if s_ in ctl_rec]
    act = [(plant_rec[s_] - t) / 1e6 for s_, t in window if s_ in plant_rec]
    pub_jitter = np.abs(np.diff(t_est) / 1e6 - 10.0)

    jit_src = src('estimator', 'timer_jitter')
    print('\nestimator period jitter |period - 10 ms|')
    print('  timer, at the source (estimator /diagnostics, last %s ticks): %s (target p99 '
          '<= 0.5 ms: %s)' % (diag.get('/estimator', {}).get('timer_ticks'),
                              src_text(jit_src),
                              verdict(jit_src[1], 0.5) if jit_src else 'n/a'))
    print('  estimate publications (estimator timing record, %d estimates; adds the '
          "estimator's processing): %s" % (len(t_est), fig(pub_jitter)))
    print('estimate-to-torque latency, stamps in -> stamps out: estimate published '
          '(estimator) -> torque with its stamp published (controller), one CLOCK_MONOTONIC '
          'for both processes, %d of %d estimates answered' % (len(lat), len(window)))
    print('  %s (target p50 and p99 <= 1 ms: %s)'
          % (fig(lat), verdict(max(pct(lat, 50), pct(lat, 99)), 1.0) if lat else 'n/a'))
    print("  the controller's share (its /diagnostics: estimate complete -> torque "
          'published): %s' % src_text(src('controller', 'latency')))
    print('  estimate published -> torque accepted by the plant (actuation): %s' % fig(act))
    print('  sample time (estimate stamp) -> torque published (controller /diagnostics): %s'
          % src_text(src('controller', 'sample_to_torque')))

    # periods without an estimate: the stamps (tick times) span this many 10 ms slots; a
    # tick that came late but ran fills its slot (jitter), only a skipped one does not
    slots = int(round((stamps[-1] - stamps[0]) / H_NS)) + 1 if len(stamps) else expected
    loop = {
        'periods without an estimate': max(0, slots - len(stamps)),
        'estimates without a torque': max(0, len(window) - len(lat) - 1),   # last in flight
        'estimator idle_ticks': counter('estimator', 'idle_ticks'),
        'estimator truth_timeouts': counter('estimator', 'truth_timeouts'),
        'controller stale': counter('controller', 'stale'),
        'controller bad_input': counter('controller', 'bad_input'),
        'controller out_of_order': counter('controller', 'out_of_order'),
        'plant torque_timeouts': counter('plant', 'torque_timeouts'),
    }
    total = sum(v for v in loop.values() if v is not None)
    print('missed periods: %d (target none: %s) of %d expected; %s' % (
        total, 'met' if total == 0 else 'MISSED', expected,
        ', '.join('%s %s' % (k, v) for k, v in loop.items())))
    print('  the same stalls seen at the source: estimator missed_ticks %s (timer periods '
          'skipped), plant late_ticks %s (plant ticks > 1.5 periods apart)'
          % (counter('estimator', 'missed_ticks'), counter('plant', 'late_ticks')))
    repeats = counter('estimator', 'truth_repeats')
    estimates = counter('estimator', 'estimates')
    print('sampling (not a missed period): estimator truth_repeats %s of %s estimates%s '
          '(ticks that sampled the same plant state again), sample clock realigned %s '
          'times in the window (%s since the start); age of the sampled truth %s'
          % (repeats, estimates, ' (%.0f %%)' % (100.0 * repeats / estimates)
             if repeats is not None and estimates else '',
             counter('estimator', 'realigned'),
             diag.get('/estimator', {}).get('realigned'),
             src_text(src('estimator', 'truth_age'))))
    print('torque age at the plant (sample time -> torque accepted, plant /diagnostics): %s'
          % src_text(src('plant', 'torque_age')))

    if a.listener:
        est = np.array(rec['est'], dtype=np.int64).reshape(-1, 2)
        first, last = {}, {}            # estimate stamp -> first / complete arrival
        for t, s_ in list(rec['est']) + list(rec['rate']):
            first[s_] = min(first.get(s_, t), t)
            last[s_] = max(last.get(s_, t), t)
        lat_c, lat_f, answered = [], [], set()
        for t, s_ in rec['u']:
            if s_ in first and s_ not in answered:
                answered.add(s_)
                lat_c.append((t - last[s_]) / 1e6)
                lat_f.append((t - first[s_]) / 1e6)
        print('listener process (arrivals, CLOCK_MONOTONIC):')
        print('  estimate arrival jitter (adds the DDS hop and the listener): %s'
              % fig(np.abs(np.diff(est[:, 0]) / 1e6 - 10.0)))
        print('  complete estimate (later of its 2 messages) -> torque: %s' % fig(lat_c))
        print('  first message of the estimate -> torque: %s' % fig(lat_f))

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

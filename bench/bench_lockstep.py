"""
Lockstep real-time factor of the ROS loop (plant + estimator + controller at 100 Hz).

Run from the repository root after ``. scripts/bootstrap``::

    python bench/bench_lockstep.py [--duration 30] [--runs 3] [--mode both]
                                   [--executor both] [--profile] [--colcon]

RTF = simulated seconds / wall seconds of the Fig. 1 params file (config/
fig1_regulation.yaml, lockstep sim time: the plant advances one 10 ms period per torque).

* in-process: the three nodes on one executor in this process (what ``sim`` does, minus
  the reference node, which regulation does not need); wall time from the first spin to
  the plant's ``done``. Target >= 25x.
* processes: each node its own process (``python -m attitude_ftc.nodes.<node>``, or the
  colcon-installed executables with ``--colcon``); wall time between the controller's
  "maneuver armed" log line (first estimate) and the plant's "duration reached" line,
  both stamped by rcutils with the system clock. Per-process CPU from /proc/<pid>/stat
  over the same window. Target >= 10x.

Executors: ``events`` = rclpy.experimental.EventsExecutor (the nodes' default),
``single`` = SingleThreadedExecutor (ATTITUDE_FTC_EXECUTOR=single). ``--profile`` adds a
cProfile pass of each configuration (in-process: this process; processes: every node
under ``python -m cProfile``) and prints where the time goes, grouped.
"""
import argparse
import os
from pathlib import Path
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time

from benchlib import header, loadavg, REPO, spread
import numpy as np

# 201..231: outside the 1..200 that test/conftest.py gives test runs (no cross-talk)
os.environ.setdefault('ROS_DOMAIN_ID', str(201 + os.getpid() % 31))
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ.setdefault('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp')

CONFIG = str(Path(REPO) / 'config' / 'fig1_regulation.yaml')
NODES = ('estimator', 'controller', 'plant')       # the plant last: it starts the loop
H = 0.01
LOG_FORMAT = '[{severity}] [{time}] [{name}]: {message}'
CLK_TCK = os.sysconf('SC_CLK_TCK')


# ---------------------------------------------------------------------------------
# In-process
# ---------------------------------------------------------------------------------

def inproc_run(duration, executor, profiler=None, clients_wall=False):
    """
    Run the three nodes in lockstep once on one executor: (wall s, cpu s, steps).

    A ``profiler`` is enabled around the loop only (not start-up).
    """
    os.environ['ATTITUDE_FTC_EXECUTOR'] = executor
    import rclpy
    from rclpy.context import Context

    from attitude_ftc.nodes.controller import Controller
    from attitude_ftc.nodes.entry import make_executor
    from attitude_ftc.nodes.estimator import Estimator
    from attitude_ftc.nodes.plant import Plant
    ctx = Context()
    rclpy.init(args=['bench', '--ros-args', '--params-file', CONFIG, '-p',
                     'duration:=%r' % float(duration)], context=ctx)
    ex = make_executor(ctx)
    nodes = []
    try:
        from rclpy.parameter import Parameter
        wall = [Parameter('use_sim_time', value=False)] if clients_wall else []
        nodes = [Plant(context=ctx)] + [cls(context=ctx, parameter_overrides=wall)
                                        for cls in (Estimator, Controller)]
        for n in nodes:
            ex.add_node(n)
        plant, ctl = nodes[0], nodes[2]
        if profiler is not None:
            profiler.enable()
        w, c = time.perf_counter(), time.process_time()
        while not plant.done.done():
            ex.spin_until_future_complete(plant.done, timeout_sec=1.0)
            if time.perf_counter() - w > 600:
                raise RuntimeError('lockstep run did not finish in 600 s')
        wall, cpu = time.perf_counter() - w, time.process_time() - c
        if profiler is not None:
            profiler.disable()
        assert ctl.counters['updates'] == plant.k, (ctl.counters, plant.k)
        assert plant.counters['torque_timeouts'] == 0, plant.counters
        return wall, cpu, plant.k
    finally:
        ex.shutdown()
        for n in nodes:
            n.destroy_node()
        rclpy.try_shutdown(context=ctx)


def group_profile(stats, total):
    """Group tottime by where the code lives."""
    groups = {}
    for (path, _line, name), row in stats.stats.items():
        tt = row[2]
        if path == '~':
            key = 'C builtins: ' + ('rclpy C extension (wait/take/publish)'
                                    if 'rclpy' in name or '_rclpy' in name
                                    else name.split(' ')[-1].strip('>').split('.')[0])
        elif '/attitude_ftc/nodes/' in path:
            key = 'attitude_ftc.nodes (node glue)'
        elif '/attitude_ftc/' in path:
            key = 'attitude_ftc core (laws, plant, MRP)'
        elif '/rclpy/' in path:
            key = 'rclpy Python (executor, node, pub/sub)'
        elif re.search(r'/(geometry_msgs|rosgraph_msgs|builtin_interfaces|std_msgs|'
                       r'diagnostic_msgs)/', path):
            key = 'generated message classes (constructors, field setters)'
        else:
            key = 'other Python (%s)' % Path(path).name
        groups[key] = groups.get(key, 0.0) + tt
    rows = sorted(groups.items(), key=lambda kv: -kv[1])
    out = []
    for key, tt in rows[:10]:
        out.append('    %5.1f %%  %s' % (100.0 * tt / total, key))
    return out


def profile_inproc(duration, executor):
    import cProfile
    import pstats
    prof = cProfile.Profile(time.process_time)
    wall, _, steps = inproc_run(duration, executor, prof)
    st = pstats.Stats(prof)
    total = sum(r[2] for r in st.stats.values())
    print('  cProfile (cpu time), in-process %s, the loop only: %d steps, %.1f us cpu per '
          'step under the profiler:' % (executor, steps, total / steps * 1e6))
    for line in group_profile(st, total):
        print(line)
    st.sort_stats('tottime')
    top = sorted(st.stats.items(), key=lambda kv: -kv[1][2])[:8]
    print('    top functions by own time:')
    for (path, line, name), row in top:
        print('      %5.1f %%  %6.1f us/step  %s:%d %s' % (
            100.0 * row[2] / total, row[2] / steps * 1e6, Path(path).name, line, name))


def decompose(step_s):
    """
    Split one in-process lockstep step (median wall) into its parts.

    The parts: the core's arithmetic, building the six messages the nodes publish, and the
    rest (rclpy executor, publish/take, rmw/DDS).
    """
    import timeit
    from geometry_msgs.msg import QuaternionStamped, Vector3Stamped
    from rosgraph_msgs.msg import Clock as ClockMsg

    from attitude_ftc import scenarios as S
    from attitude_ftc.nodes.conversions import ns_to_stamp, sigma_to_quat_msg, vec_to_msg
    from attitude_ftc.simulate import simulate_sampled
    scn = S.get('fig1_regulation')
    w = min(timeit.repeat(lambda: simulate_sampled(scn), number=1, repeat=5))
    core = w / 3001
    s, v = (0.1, 0.2, 0.3), (0.01, 0.02, 0.03)

    def messages():
        c = ClockMsg()
        c.clock = ns_to_stamp(12340000000)
        for _ in range(2):                          # truth and estimate
            a = QuaternionStamped()
            a.header.stamp = ns_to_stamp(12340000000)
            a.header.frame_id = 'inertial'
            sigma_to_quat_msg(s, a.quaternion)
            r = Vector3Stamped()
            r.header.stamp = ns_to_stamp(12340000000)
            r.header.frame_id = 'body'
            vec_to_msg(v, r.vector)
        u = Vector3Stamped()
        u.header.stamp = ns_to_stamp(12340000000)
        u.header.frame_id = 'body'
        vec_to_msg(v, u.vector)
    msgs = min(timeit.repeat(messages, number=2000, repeat=5)) / 2000
    rest = step_s - core - msgs
    print('         one step (%.0f us wall) = core arithmetic %.0f us (headless loop) + '
          'building the 6 published messages %.0f us + the rest %.0f us (rclpy executor, '
          'publish/take, rmw/DDS, received-message objects; 8 deliveries incl. /clock to 3 '
          'nodes)' % (step_s * 1e6, core * 1e6, msgs * 1e6, rest * 1e6))


# ---------------------------------------------------------------------------------
# Separate processes
# ---------------------------------------------------------------------------------

def proc_cpu(pid):
    """Return utime + stime (s) of a process."""
    with open('/proc/%d/stat' % pid) as f:
        fields = f.read().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / CLK_TCK


def _log_time(path, pattern):
    try:
        text = Path(path).read_text()
    except OSError:
        return None
    m = re.search(r'\[INFO\] \[(\d+\.\d+)\] \[[^\]]*\]: ' + pattern, text)
    return float(m.group(1)) if m else None


def procs_run(duration, executor, workdir, install=None, profile=False, clients_wall=False):
    """
    One lockstep run with each node in its own process.

    Returns (wall s, {node: cpu s in the window}, steps, {node: profile path}).
    """
    env = dict(os.environ, ATTITUDE_FTC_EXECUTOR=executor, PYTHONUNBUFFERED='1',
               RCUTILS_CONSOLE_OUTPUT_FORMAT=LOG_FORMAT, RCUTILS_COLORIZED_OUTPUT='0')
    if install is not None:
        env.update(install.env, ATTITUDE_FTC_EXECUTOR=executor,
                   RCUTILS_CONSOLE_OUTPUT_FORMAT=LOG_FORMAT)
    record = os.path.join(workdir, 'record.npz')
    if os.path.exists(record):
        os.remove(record)
    procs, logs, profs = {}, {}, {}
    try:
        for name in NODES:
            args = ['--ros-args', '--params-file',
                    install.config('fig1_regulation') if install else CONFIG]
            if name == 'plant':
                args += ['-p', 'duration:=%r' % float(duration), '-p', 'record_path:=%s' % record]
            elif clients_wall:
                args += ['-p', 'use_sim_time:=false']
            if profile:
                profs[name] = os.path.join(workdir, name + '.prof')
                cmd = [sys.executable, os.path.join(REPO, 'bench', 'cpuprofile.py'),
                       profs[name], '-m', 'attitude_ftc.nodes.' + name]
            elif install is not None:
                cmd = [install.exe(name)]
            else:
                cmd = [sys.executable, '-m', 'attitude_ftc.nodes.' + name]
            logs[name] = os.path.join(workdir, name + '.log')
            procs[name] = subprocess.Popen(cmd + args, env=env, stdin=subprocess.DEVNULL,
                                           stdout=open(logs[name], 'w'),
                                           stderr=subprocess.STDOUT)
        cpu0 = None
        deadline = time.monotonic() + 120.0 + 10.0 * duration
        while not os.path.exists(record):
            for name, p in procs.items():
                if p.poll() is not None:
                    raise RuntimeError('%s exited (%s):\n%s' % (name, p.returncode,
                                                                Path(logs[name]).read_text()))
            if cpu0 is None and _log_time(logs['controller'], 'maneuver armed') is not None:
                cpu0 = {n: proc_cpu(p.pid) for n, p in procs.items()}
            if time.monotonic() > deadline:
                raise RuntimeError('no record in time')
            time.sleep(0.01)
        cpu1 = {n: proc_cpu(p.pid) for n, p in procs.items()}
        t0 = _log_time(logs['controller'], 'maneuver armed')
        t1 = None
        while t1 is None:
            t1 = _log_time(logs['plant'], 'duration reached')
            time.sleep(0.01)
        steps = int(np.load(record)['steps'])
        cpu0 = cpu0 or dict.fromkeys(procs, 0.0)
        return t1 - t0, {n: cpu1[n] - cpu0[n] for n in procs}, steps, profs
    finally:
        for p in procs.values():
            if p.poll() is None:
                p.send_signal(signal.SIGINT)
        for p in procs.values():
            try:
                p.wait(15)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()


def profile_procs(duration, executor, workdir, install):
    import pstats
    _, _, steps, profs = procs_run(duration, executor, workdir, install, profile=True)
    print('  cProfile (cpu time), one process per node, %s, %d steps (whole process life, '
          'start-up included):' % (executor, steps))
    for name, path in profs.items():
        st = pstats.Stats(path)
        total = sum(r[2] for r in st.stats.values())
        print('   %s: %.2f s cpu profiled (%.0f us per step)'
              % (name, total, total / steps * 1e6))
        for line in group_profile(st, total)[:6]:
            print('  ' + line)


# ---------------------------------------------------------------------------------

def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    ap.add_argument('--duration', type=float, default=30.0, help='simulated s per run')
    ap.add_argument('--runs', type=int, default=3)
    ap.add_argument('--mode', choices=('inproc', 'procs', 'both'), default='both')
    ap.add_argument('--executor', choices=('events', 'single', 'both'), default='both')
    ap.add_argument('--profile', action='store_true')
    ap.add_argument('--colcon', action='store_true',
                    help='colcon-build into a temp dir and run the installed executables')
    ap.add_argument('--clients-wall-clock', action='store_true',
                    help='estimator and controller without use_sim_time (no /clock '
                         'subscription; they act on message stamps in lockstep)')
    a = ap.parse_args(argv)
    import rclpy  # noqa: F401  (version print)
    from importlib.metadata import version
    header(['rclpy %s' % version('ros-jazzy-rclpy'), os.environ['RMW_IMPLEMENTATION'],
            'ROS_DOMAIN_ID %s' % os.environ['ROS_DOMAIN_ID']])
    executors = ('events', 'single') if a.executor == 'both' else (a.executor,)
    steps_expected = int(round(a.duration / H))
    print('scenario: config/fig1_regulation.yaml, lockstep, %g s simulated (%d steps of 10 ms)'
          % (a.duration, steps_expected))
    if a.mode in ('inproc', 'both'):
        print('\nin-process (plant + estimator + controller on one executor); target >= 25x:')
        inproc_run(1.0, executors[0])                           # warm up imports
        for ex in executors:
            rows = [inproc_run(a.duration, ex, clients_wall=a.clients_wall_clock)
                    for _ in range(a.runs)]
            wall = np.array([r[0] for r in rows])
            cpu = np.array([r[1] for r in rows])
            rtf = a.duration / wall
            print('  %-6s RTF %s; %.3f ms wall per step (cpu %.3f ms)' % (
                ex, spread(rtf, 'x', fmt='%.1f'), np.median(wall) / steps_expected * 1e3,
                np.median(cpu) / steps_expected * 1e3))
            decompose(np.median(wall) / steps_expected)
        if a.profile:
            for ex in executors:
                profile_inproc(min(a.duration, 10.0), ex)
    if a.mode in ('procs', 'both'):
        install = None
        if a.colcon:
            sys.path.insert(0, str(Path(REPO) / 'test'))
            from conftest import Install, colcon_build
            root = tempfile.mkdtemp(prefix='bench_colcon_')
            res = colcon_build(root)
            if res.returncode != 0:
                sys.exit('colcon build failed:\n' + res.stdout[-3000:] + res.stderr[-3000:])
            install = Install(root)
        try:
            run_procs(a, executors, install)
        finally:
            if install is not None:
                shutil.rmtree(install.root, ignore_errors=True)
    print('\nload average at the end: %s' % loadavg())


def run_procs(a, executors, install):
    """Return the one-process-per-node rows (and their profiles)."""
    with tempfile.TemporaryDirectory(prefix='bench_lockstep_') as wd:
        print('\none process per node (%s); target >= 10x:'
              % ('colcon-installed executables' if install else
                 'python -m attitude_ftc.nodes.<node>'))
        for ex in executors:
            rows = [procs_run(a.duration, ex, wd, install,
                              clients_wall=a.clients_wall_clock) for _ in range(a.runs)]
            wall = np.array([r[0] for r in rows])
            rtf = np.array([r[2] * H / r[0] for r in rows])
            cpu = {n: np.median([r[1][n] for r in rows]) for n in NODES}
            steps = rows[0][2]
            print('  %-6s RTF %s; %.3f ms wall per step' % (
                ex, spread(rtf, 'x', fmt='%.1f'), np.median(wall) / steps * 1e3))
            print('         cpu per step: ' + ', '.join(
                '%s %.3f ms (%.0f %% of wall)' % (n, cpu[n] / steps * 1e3,
                                                  100 * cpu[n] / np.median(wall))
                for n in NODES))
        if a.profile:
            for ex in executors:
                profile_procs(min(a.duration, 10.0), ex, wd, install)


if __name__ == '__main__':
    main()

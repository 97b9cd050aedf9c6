"""
Lockstep real-time factor of the ROS loop against its messaging floor, in one run.

Run from the repository root after ``. scripts/bootstrap``::

    python bench/bench_lockstep.py [--duration 30] [--repeats 5] [--mode all]
                                   [--executor events] [--profile] [--colcon]

RTF = simulated seconds / wall seconds, with the Fig. 1 params file (config/
fig1_regulation.yaml, lockstep sim time: the plant advances one 10 ms period per torque),
from the first to the last step (the plant's timing record: CLOCK_MONOTONIC of every
accepted torque), so start-up and discovery are not counted.

Each repeat runs the floor and then the package loop in the same layout, back to back,
so both see the same machine load; printed: each RTF and the ratio loop / floor (min /
median / max over the repeats). The floor (bench/floor_chain.py) is the same three-node
chain with the same messages per step (/clock, truth pair, estimate pair, torque), the
same QoS, ``use_sim_time`` and executor (attitude_ftc.nodes.entry.make_executor), and
no math, conversion or check.

* inproc: the three nodes on one executor in this process.
* sim: ``python -m attitude_ftc.nodes.sim`` (or the installed ``sim``) with
  config/fig4_noise_fft.yaml, from its "maneuver armed" log line to its "duration
  reached" line (rcutils system-clock stamps), against the in-process floor.
* procs: each node its own process (``python -m attitude_ftc.nodes.<node>``, or the
  colcon-installed executables with ``--colcon``), against the floor in three
  processes. Per-process CPU from /proc/<pid>/stat between the controller's "maneuver
  armed" and the plant's "duration reached".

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
import floor_chain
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
        # the plant's timing record (kept in memory: monotonic time of every accepted
        # torque) gives the loop's own wall time from the first to the last step
        rec = [Parameter('timing_record_path', value=os.path.join(
            tempfile.gettempdir(), 'bench_lockstep_unused_%d.npz' % os.getpid()))]
        nodes = [Plant(context=ctx, parameter_overrides=rec)] + [
            cls(context=ctx, parameter_overrides=wall) for cls in (Estimator, Controller)]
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
        mono = [m for _, m in plant.timing._x]
        return wall, cpu, plant.k, floor_chain.rtf(mono)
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
    wall, _, steps, _ = inproc_run(duration, executor, prof)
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


def decompose(step_s, floor_s):
    """
    Split one in-process lockstep step (median wall) into its parts.

    The parts: the floor (the same messages on the same executor, measured in the same
    run), the core's arithmetic (the headless loop per step) and the rest, the node glue
    (input checks, conversions, pairing by stamp, filling messages, counters, status).
    """
    import timeit

    from attitude_ftc import scenarios as S
    from attitude_ftc.simulate import simulate_sampled
    scn = S.get('fig1_regulation')
    w = min(timeit.repeat(lambda: simulate_sampled(scn), number=1, repeat=5))
    core = w / 3001
    print('  one step %.0f us wall = floor %.0f us (messaging) + core arithmetic %.0f us '
          '(headless loop) + node glue %.0f us' % (
              step_s * 1e6, floor_s * 1e6, core * 1e6, (step_s - floor_s - core) * 1e6))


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
    timing = os.path.join(workdir, 'plant_timing.npz')
    for path in (record, timing):
        if os.path.exists(path):
            os.remove(path)
    procs, logs, profs = {}, {}, {}
    try:
        for name in NODES:
            args = ['--ros-args', '--params-file',
                    install.config('fig1_regulation') if install else CONFIG]
            if name == 'plant':
                args += ['-p', 'duration:=%r' % float(duration), '-p', 'record_path:=%s' % record,
                         '-p', 'timing_record_path:=%s' % timing]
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
        _stop(procs)
        mono = np.load(timing)['monotonic_ns']
        return (t1 - t0, {n: cpu1[n] - cpu0[n] for n in procs}, steps, profs,
                floor_chain.rtf(mono))
    finally:
        _stop(procs)


def _stop(procs):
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
    _, _, steps, profs, _ = procs_run(duration, executor, workdir, install, profile=True)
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
# The floor (bench/floor_chain.py) and ``sim``
# ---------------------------------------------------------------------------------

def floor_inproc_run(duration, executor):
    """Run the bare chain on one executor in this process: its RTF, first to last step."""
    os.environ['ATTITUDE_FTC_EXECUTOR'] = executor
    import rclpy
    from rclpy.context import Context

    from attitude_ftc.nodes.entry import make_executor
    ctx = Context()
    rclpy.init(args=['floor'], context=ctx)
    ex = make_executor(ctx)
    nodes = []
    try:
        nodes = floor_chain.make_nodes(int(round(duration / H)), context=ctx)
        for n in nodes:
            ex.add_node(n)
        plant = nodes[-1]
        w = time.perf_counter()
        while not plant.done.done():
            ex.spin_until_future_complete(plant.done, timeout_sec=1.0)
            if time.perf_counter() - w > 600:
                raise RuntimeError('floor run did not finish in 600 s')
        return floor_chain.rtf(plant.mono)
    finally:
        ex.shutdown()
        for n in nodes:
            n.destroy_node()
        rclpy.try_shutdown(context=ctx)


def floor_procs_run(duration, executor, workdir):
    """Run the bare chain, each node its own process: its RTF, first to last step."""
    env = dict(os.environ, ATTITUDE_FTC_EXECUTOR=executor, PYTHONUNBUFFERED='1')
    record = os.path.join(workdir, 'floor.npz')
    if os.path.exists(record):
        os.remove(record)
    procs = {}
    try:
        for name in NODES:
            args = ['--steps', str(int(round(duration / H)))]
            if name == 'plant':
                args += ['--record', record]
            log = open(os.path.join(workdir, 'floor_%s.log' % name), 'w')
            procs[name] = subprocess.Popen(
                [sys.executable, os.path.join(REPO, 'bench', 'floor_chain.py'), name] + args,
                env=env, stdin=subprocess.DEVNULL, stdout=log, stderr=subprocess.STDOUT)
        deadline = time.monotonic() + 120.0 + 10.0 * duration
        while procs['plant'].poll() is None:
            if time.monotonic() > deadline:
                raise RuntimeError('floor plant did not finish in time')
            time.sleep(0.01)
        if not os.path.exists(record):
            raise RuntimeError('floor plant exited without a record:\n' + Path(
                workdir, 'floor_plant.log').read_text())
        return floor_chain.rtf(np.load(record)['monotonic_ns'])
    finally:
        _stop(procs)


SIM_CONFIG = 'fig4_noise_fft'


def sim_run(executor, workdir, install=None):
    """
    ``sim`` (attitude_ftc.nodes.sim, or the installed executable) with the Fig. 4 params.

    Returns the RTF from its "maneuver armed" log line (first estimate) to its "duration
    reached" line: simulated seconds between the two (from the lines) over the rcutils
    time stamps of the two lines.
    """
    env = dict(os.environ, ATTITUDE_FTC_EXECUTOR=executor, PYTHONUNBUFFERED='1',
               RCUTILS_CONSOLE_OUTPUT_FORMAT=LOG_FORMAT, RCUTILS_COLORIZED_OUTPUT='0')
    if install is not None:
        env.update(install.env, ATTITUDE_FTC_EXECUTOR=executor,
                   RCUTILS_CONSOLE_OUTPUT_FORMAT=LOG_FORMAT)
        cmd = [install.exe('sim'), '--ros-args', '--params-file', install.config(SIM_CONFIG)]
    else:
        cmd = [sys.executable, '-m', 'attitude_ftc.nodes.sim', '--ros-args', '--params-file',
               str(Path(REPO) / 'config' / (SIM_CONFIG + '.yaml'))]
    log = os.path.join(workdir, 'sim.log')
    with open(log, 'w') as out:
        res = subprocess.run(cmd, env=env, stdin=subprocess.DEVNULL, stdout=out,
                             stderr=subprocess.STDOUT, timeout=600)
    text = Path(log).read_text()
    arm = re.search(r'\[INFO\] \[(\d+\.\d+)\] \[controller\]: maneuver armed at '
                    r't=(\d+\.\d+) s', text)
    end = re.search(r'\[INFO\] \[(\d+\.\d+)\] \[plant\]: duration reached at '
                    r't=(\d+\.\d+) s', text)
    if res.returncode != 0 or arm is None or end is None:
        raise RuntimeError('sim failed (exit %s):\n%s' % (res.returncode, text[-3000:]))
    sim_s = float(end.group(2)) - float(arm.group(2))
    return sim_s / (float(end.group(1)) - float(arm.group(1)))


def _pairs(label, loop, floor):
    """Print the loop's RTF, the floor's, and their ratio (per repeat, then summarised)."""
    loop, floor = np.asarray(loop), np.asarray(floor)
    ratio = loop / floor
    print('  %-26s RTF %s' % (label, spread(loop, 'x', fmt='%.1f')))
    print('  %-26s RTF %s' % ('floor (bare chain)', spread(floor, 'x', fmt='%.1f')))
    print('  %-26s     %s; median/median %.2f' % ('ratio loop / floor', spread(
        ratio, '', fmt='%.2f'), np.median(loop) / np.median(floor)))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    ap.add_argument('--duration', type=float, default=30.0, help='simulated s per run')
    ap.add_argument('--repeats', '--runs', dest='repeats', type=int, default=3,
                    help='runs of each configuration (interleaved with its floor)')
    ap.add_argument('--mode', choices=('inproc', 'procs', 'sim', 'both', 'all'),
                    default='all', help='both = inproc + procs; all = both + sim')
    ap.add_argument('--executor', choices=('events', 'single', 'both'), default='events')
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
    modes = {'inproc', 'procs', 'sim'} if a.mode == 'all' else (
        {'inproc', 'procs'} if a.mode == 'both' else {a.mode})
    steps_expected = int(round(a.duration / H))
    print('scenario: config/fig1_regulation.yaml, lockstep, %g s simulated (%d steps of 10 ms)'
          % (a.duration, steps_expected))
    print('RTF of the loop: simulated time / wall time from its first to its last step (the '
          "plant's accepted torques); the floor: bench/floor_chain.py, the same messages, "
          'QoS, use_sim_time and executor, no math; each repeat runs the floor and the loop '
          'back to back')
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
        with tempfile.TemporaryDirectory(prefix='bench_lockstep_') as wd:
            for ex in executors:
                run_executor(a, ex, modes, wd, install)
    finally:
        if install is not None:
            shutil.rmtree(install.root, ignore_errors=True)
    print('\nload average at the end: %s' % loadavg())


def run_executor(a, ex, modes, wd, install):
    """All configurations of one executor, each repeat interleaved with its floor."""
    steps = int(round(a.duration / H))
    if 'inproc' in modes or 'sim' in modes:
        inproc_run(1.0, ex)                                     # warm up imports
        floor_inproc_run(1.0, ex)
    rows = {k: [] for k in ('floor_in', 'loop_in', 'wall_in', 'cpu_in', 'sim', 'floor_pr',
                            'loop_pr', 'wall_pr')}
    cpu_pr = []
    for _ in range(a.repeats):
        if 'inproc' in modes or 'sim' in modes:
            rows['floor_in'].append(floor_inproc_run(a.duration, ex))
        if 'inproc' in modes:
            wall, cpu, k, rtf = inproc_run(a.duration, ex, clients_wall=a.clients_wall_clock)
            rows['loop_in'].append(rtf)
            rows['wall_in'].append(wall)
            rows['cpu_in'].append(cpu)
        if 'sim' in modes:
            rows['sim'].append(sim_run(ex, wd, install))
        if 'procs' in modes:
            rows['floor_pr'].append(floor_procs_run(a.duration, ex, wd))
            wall, cpu, k, _, rtf = procs_run(a.duration, ex, wd, install,
                                             clients_wall=a.clients_wall_clock)
            rows['loop_pr'].append(rtf)
            rows['wall_pr'].append(wall)
            cpu_pr.append({n: c / k for n, c in cpu.items()})
    print('\nexecutor %s, %d repeats:' % (ex, a.repeats))
    if 'inproc' in modes:
        print(' in one process (plant + estimator + controller on one executor):')
        _pairs('loop', rows['loop_in'], rows['floor_in'])
        print('  whole run incl. discovery: %.3f ms wall per step (cpu %.3f ms)' % (
            np.median(rows['wall_in']) / steps * 1e3, np.median(rows['cpu_in']) / steps * 1e3))
        decompose(H / np.median(rows['loop_in']), H / np.median(rows['floor_in']))
    if 'sim' in modes:
        print(' `sim` with config/%s.yaml, "maneuver armed" to "duration reached", against '
              'the in-process floor:' % SIM_CONFIG)
        _pairs('sim', rows['sim'], rows['floor_in'])
    if 'procs' in modes:
        print(' one process per node (%s):' % ('colcon-installed executables' if install
                                               else 'python -m attitude_ftc.nodes.<node>'))
        _pairs('loop', rows['loop_pr'], rows['floor_pr'])
        print('  cpu per step (median): ' + ', '.join(
            '%s %.3f ms' % (n, np.median([c[n] for c in cpu_pr]) * 1e3) for n in NODES))
    if a.profile:
        if 'inproc' in modes:
            profile_inproc(min(a.duration, 10.0), ex)
        if 'procs' in modes:
            profile_procs(min(a.duration, 10.0), ex, wd, install)


if __name__ == '__main__':
    main()

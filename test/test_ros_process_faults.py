"""
Process faults: an installed executable SIGKILLed mid-maneuver and started again.

Process faults: the installed executables as separate processes, one of them
SIGKILLed mid-maneuver and started again.

Every wait is for a condition (the plant's states advancing past the kill, the
STALE report, a state republished), never a fixed time followed by a count.

Real time (the plant steps on its wall-clock timer whatever happens): t_f = 4 s,
kappa = 0.6 (robust to the 1-2 periods of transport delay a real-time loop has; the
sampled-data guard assumes none), stale_timeout 0.3 s, torque_timeout 0.2 s.
* controller killed: the plant keeps integrating and applies zero torque once the last
  command is older than torque_timeout; a new controller re-arms from the current state
  and converges.
* estimator killed: the controller goes STALE (status, zero torque) within its timeout,
  the plant keeps integrating with zero torque; a new estimator makes the controller
  re-arm and converge.
Lockstep: the plant holds time while the controller is gone (counting timeouts, the
state published again each torque_timeout); a new controller picks up the held sample
and the loop goes on, the trajectory up to the kill being the headless one.
"""
import json
import os
from pathlib import Path
import signal
import time

from attitude_ftc.nodes import qos
from attitude_ftc.nodes.conversions import stamp_ns
from attitude_ftc.scenarios import SCENARIOS
from attitude_ftc.simulate import simulate
from fault_matrix import record, worst
from geometry_msgs.msg import QuaternionStamped, Vector3Stamped
import numpy as np
import pytest
from rclpy.node import Node
from std_msgs.msg import String

pytestmark = [pytest.mark.ros, pytest.mark.slow]

T_F = 4.0
STALE = 0.3
TORQUE_TIMEOUT = 0.2
REALTIME = ['-p', 'lockstep:=false', '-p', 'use_sim_time:=false', '-p', 't_f:=%r' % T_F,
            '-p', 'kappa:=0.6', '-p', 'stale_timeout:=%r' % STALE,
            '-p', 'torque_timeout:=%r' % TORQUE_TIMEOUT, '-p', 'duration:=0.0']


SHM = Path('/dev/shm')


def _shm_names():
    return {n for n in os.listdir(SHM) if 'fastrtps' in n} if SHM.is_dir() else set()


def _shm_in_use():
    """Names under /dev/shm that some live process maps or has open."""
    used = set()
    for pid in os.listdir('/proc'):
        if not pid.isdigit():
            continue
        try:
            with open('/proc/%s/maps' % pid) as f:
                used.update(line.rsplit('/dev/shm/', 1)[1].strip() for line in f
                            if '/dev/shm/' in line)
            for fd in os.listdir('/proc/%s/fd' % pid):
                target = os.readlink('/proc/%s/fd/%s' % (pid, fd))
                if target.startswith('/dev/shm/'):
                    used.add(target[len('/dev/shm/'):])
        except OSError:
            continue
    return used


@pytest.fixture(autouse=True)
def no_dds_leftovers(ros_processes):
    """
    Remove the Fast DDS shared-memory segments SIGKILLed processes leave behind.

    A SIGKILLed process cannot remove its Fast DDS shared-memory segments: after the
    test (all its processes stopped) remove the ones created during it that no live
    process uses; a node process of this test left running fails the test.
    """
    before = _shm_names()
    yield
    ros_processes.stop_all()
    alive = [p.pid for p in ros_processes.procs if p.poll() is None]
    used = _shm_in_use()
    for name in _shm_names() - before - used:
        try:
            (SHM / name).unlink()
        except OSError:
            pass
    assert not alive, alive


class Probe(Node):
    """
    Record the test's view of the loop.

    The test's view of the loop: truth stamps, torques and controller status, each
    with the (monotonic) time the probe received it.
    """

    def __init__(self, context):
        super().__init__('fault_probe', context=context)
        self.truth = []             # (wall time, stamp ns)
        self.torques = []           # (wall time, stamp ns, u)
        self.status = []            # (wall time, dict)
        self.create_subscription(QuaternionStamped, 'truth/attitude', lambda m: self.truth.append(
            (time.monotonic(), stamp_ns(m.header.stamp))), qos.RECORD)
        self.create_subscription(Vector3Stamped, 'cmd/torque', lambda m: self.torques.append(
            (time.monotonic(), stamp_ns(m.header.stamp),
             (m.vector.x, m.vector.y, m.vector.z))), qos.RECORD)
        self.create_subscription(String, 'controller/status', lambda m: self.status.append(
            (time.monotonic(), json.loads(m.data))), qos.MONITOR)

    def last_status(self):
        return self.status[-1][1] if self.status else {}

    def newest_truth(self):
        return self.truth[-1][1] if self.truth else -1


def _spin(ros, ex, procs, done, what, timeout=120.0):
    """
    Spin the probe until done(), or fail naming ``what`` never happened.

    Spin the probe until done(); fail naming ``what`` never happened, with the
    processes' logs (a guard against hangs, not a timing check).
    """
    deadline = time.monotonic() + timeout
    while not done():
        assert time.monotonic() < deadline, 'gave up waiting for %s after %.0f s\n%s' % (
            what, timeout, procs.logs())
        ex.spin_once(timeout_sec=0.02)


def _kill(p):
    p.send_signal(signal.SIGKILL)
    p.wait(10)
    assert p.returncode == -signal.SIGKILL


def _start_loop(ros, procs, tmp_path, extra):
    ctx = ros.context()
    ex = ros.executor(ctx)
    probe = ros.add(ex, Probe(ctx))
    record_path = str(tmp_path / 'plant.npz')
    args = ['--ros-args', '--params-file', procs.install.config('fig1_regulation')] + extra
    plant = ['-p', 'record_path:=%s' % record_path,
             '-p', 'timing_record_path:=%s' % (tmp_path / 'plant_timing.npz')]
    started = {'estimator': procs.start('estimator', *args),
               'controller': procs.start('controller', *args),
               'plant': procs.start('plant', *(args + plant))}
    return ex, probe, started, args, record_path


def _finish(procs, started, record_path):
    """
    Stop the processes and return the plant's record.

    Stop the processes (quietly: status 0 on SIGINT); the plant's record, with its
    timing record (when it accepted each torque) as ``accepted``: stamp ns -> time of
    acceptance on the system clock (ns).
    """
    rc = {n: procs.stop(p) for n, p in started.items() if p.poll() is None}
    assert all(v == 0 for v in rc.values()), (rc, procs.logs())
    data = np.load(record_path)
    rec = {k: data[k] for k in data.files}
    timing = Path(record_path).with_name('plant_timing.npz')
    if timing.exists():
        with np.load(timing) as z:
            offset = _system_minus_monotonic_ns()
            rec['accepted'] = dict(zip(z['stamp_ns'].tolist(),
                                       (z['monotonic_ns'] + offset).tolist()))
    return rec


def _system_minus_monotonic_ns():
    """
    Return CLOCK_REALTIME - CLOCK_MONOTONIC now.

    CLOCK_REALTIME - CLOCK_MONOTONIC now (the smallest of a few reads: a read
    interrupted between the two clocks only makes the difference look larger).
    """
    return min(time.time_ns() - time.monotonic_ns() for _ in range(20))


def _zero_torque_window(rec, last_old_ns, first_new_ns, margin_s=0.05):
    """
    Return the ticks that must apply zero torque (a mask) and the applied |u|.

    The plant's decision rule in real time: at each tick it applies the last torque
    it accepted, or zero once that one is older than torque_timeout. So a tick more than
    torque_timeout after it accepted the last command of the old loop (``last_old_ns``)
    and before it accepted the first command of the new one (``first_new_ns``) must
    apply zero. Returns (mask over rec['u'], the applied |u|): u[i] is what the tick
    that produced state i + 1 decided, at time t[i + 1].
    """
    t = rec['t']
    u = np.linalg.norm(rec['u'], axis=1)
    t_tick = t[1:len(u) + 1]
    window = (t_tick > last_old_ns / 1e9 + TORQUE_TIMEOUT + margin_s) & \
        (t_tick < first_new_ns / 1e9 - margin_s)
    return window, u


def _maneuver_time(probe, armed_after=None):
    st = probe.last_status()
    if not st or st.get('maneuver_time') is None or not probe.truth or not probe.torques:
        return -1.0
    if armed_after is not None and not st['armed_at'] > armed_after:
        return -1.0
    return st['maneuver_time']


def _kill_mid_maneuver(ros, ex, procs, probe, started, name):
    """
    SIGKILL ``name`` once the maneuver has run 1 s.

    SIGKILL ``name`` once the maneuver has run 1 s; returns the kill time on the
    system clock, the time base of the real-time stamps (ns).
    """
    _spin(ros, ex, procs, lambda: _maneuver_time(probe) >= 1.0, 'maneuver time 1 s')
    _kill(started.pop(name))
    return time.time_ns()


def _converged(ros, ex, procs, probe, kill_ns, tol=1e-7):
    """
    Wait until the loop has converged again under a controller armed after the kill.

    Wait until the loop has converged again under a controller armed after the kill:
    its status shows |sigma| and |omega| (of the estimate it acted on) below ``tol``.
    How long that takes is not checked: it depends on the machine (on a loaded one the
    real-time loop has more delay).
    """
    def done():
        st = probe.last_status()
        return (_maneuver_time(probe, kill_ns / 1e9) >= 0.0 and not st['stale'] and
                st['delta_sigma_norm'] < tol and st['delta_omega_norm'] < tol)
    _spin(ros, ex, procs, done, 'convergence under a controller armed after the kill',
          timeout=240.0)
    return probe.last_status()


def test_sigkill_controller_realtime(ros, ros_processes, tmp_path):
    """
    A SIGKILLed controller in real time: zero torque, then a new one converges.

    Controller killed mid-maneuver: the plant keeps stepping and, once the last
    torque is torque_timeout old, applies zero; no torque is published until a new
    controller is started, which arms from the current state and converges.
    """
    ex, probe, started, args, record_path = _start_loop(ros, ros_processes, tmp_path,
                                                        REALTIME)
    kill_ns = _kill_mid_maneuver(ros, ex, ros_processes, probe, started, 'controller')
    # the plant goes on alone: its states advance a second past the kill
    _spin(ros, ex, ros_processes, lambda: probe.newest_truth() >= kill_ns + 1_000_000_000,
          'plant states 1 s past the kill')
    restart_ns = time.time_ns()
    started['controller'] = ros_processes.start('controller', *args, name='controller2')
    st = _converged(ros, ex, ros_processes, probe, kill_ns)
    rec = _finish(ros_processes, started, record_path)

    # A torque's stamp is the sample time of the estimate it answers. The killed
    # controller answered only samples before the kill; the new one answers samples no
    # older than stale_timeout when it receives them,
    # so nobody published a torque stamped in between.
    quiet = [ns for w, ns, u in probe.torques if kill_ns < ns < restart_ns - STALE * 1e9]
    assert not quiet, quiet
    armed = st['armed_at']
    t = rec['t']
    kill = kill_ns / 1e9
    # the last command was held until it was torque_timeout old, then zero until the
    # new controller's first torque arrived
    acc = rec['accepted']
    old = max(a for s_, a in acc.items() if s_ < kill_ns)
    new = min(a for s_, a in acc.items() if s_ > kill_ns)
    zero, u = _zero_torque_window(rec, old, new)
    assert zero.any() and np.all(u[zero] == 0.0)
    assert np.any(u[t[:len(u)] < kill] > 0.0)
    assert int(rec['torque_timeouts']) > 0
    assert armed > kill and st['counters']['rearms'] >= 1      # a fresh process, armed
    fig = worst(rec)
    assert fig['sigma_end'] < 1e-6 and fig['omega_end'] < 1e-6, fig
    assert np.all(np.diff(t) > 0)      # the plant integrated all along
    gap = int(np.sum((t > kill) & (t < restart_ns / 1e9)))
    record('sigkill_controller_realtime', 'SIGKILL of the controller process at maneuver '
           'time >= 1 s (real time, separate processes), a new controller started once '
           'the plant had stepped 1 s past the kill', 'plant kept stepping (%d states '
           'before the restart), zero torque after torque_timeout (%d ticks), new '
           'controller armed at t = %.2f s and converged' % (
               gap, int(rec['torque_timeouts']), armed - t[0]), fig,
           gap_states=gap, torque_timeouts=int(rec['torque_timeouts']),
           after_restart=worst(rec, start=armed))


def test_sigkill_estimator_realtime(ros, ros_processes, tmp_path):
    """
    A SIGKILLed estimator in real time: STALE, zero torque, then re-arm and converge.

    Estimator killed mid-maneuver: the controller reports STALE and publishes a zero
    torque, the plant keeps stepping with zero torque; a new estimator makes the
    controller re-arm from the current state and converge.
    """
    ex, probe, started, args, record_path = _start_loop(ros, ros_processes, tmp_path,
                                                        REALTIME)
    kill_ns = _kill_mid_maneuver(ros, ex, ros_processes, probe, started, 'estimator')
    killed_at = time.monotonic()
    _spin(ros, ex, ros_processes, lambda: probe.last_status().get('stale') is True,
          'the controller reporting STALE')
    stale_after = probe.status[-1][0] - killed_at
    # the watchdog publishes its zero torque and the STALE status on two topics: their
    # deliveries are not ordered, so wait for the torque too
    _spin(ros, ex, ros_processes, lambda: any(
        w > killed_at and u == (0.0, 0.0, 0.0) for w, ns, u in probe.torques),
          "the watchdog's zero torque")
    stale_ns = time.time_ns()
    _spin(ros, ex, ros_processes, lambda: probe.newest_truth() >= stale_ns + 500_000_000,
          'plant states 0.5 s past the STALE report')
    restart_ns = time.time_ns()
    started['estimator'] = ros_processes.start('estimator', *args, name='estimator2')
    st = _converged(ros, ex, ros_processes, probe, kill_ns)
    rec = _finish(ros_processes, started, record_path)

    statuses = [d for w, d in probe.status]
    assert any(d['stale'] for d in statuses)
    assert any(not d['stale'] and d['armed_at'] > kill_ns / 1e9 for d in statuses)
    # armed at the first estimate, re-armed (at least once more) when they resumed
    assert st['counters']['rearms'] >= 2 and st['counters']['watchdog_zero'] >= 1
    armed = st['armed_at']
    t = rec['t']
    # zero torque from torque_timeout after the last real command (the watchdog's zero
    # torque in between is zero too) until the first torque answering a new estimate
    # (its sample no older than stale_timeout when the controller got it)
    acc = rec['accepted']
    old = max(a for s_, a in acc.items() if s_ < kill_ns)
    new = min(a for s_, a in acc.items() if s_ > restart_ns - STALE * 1e9)
    zero, u = _zero_torque_window(rec, old, new)
    assert zero.any() and np.all(u[zero] == 0.0)
    fig = worst(rec)
    assert fig['sigma_end'] < 1e-6 and fig['omega_end'] < 1e-6, fig
    assert np.all(np.diff(t) > 0)
    record('sigkill_estimator_realtime', 'SIGKILL of the estimator process at maneuver '
           'time >= 1 s (real time, separate processes), a new estimator started once '
           'the plant had stepped 0.5 s past the STALE report', 'controller STALE '
           '%.2f s after the kill (stale_timeout %.1f s), zero torque; plant kept '
           'stepping; re-armed at t = %.2f s when estimates resumed and converged' % (
               stale_after, STALE, armed - t[0]), fig, stale_after_s=stale_after,
           after_restart=worst(rec, start=armed))


def test_sigkill_controller_lockstep_holds_time(ros, ros_processes, tmp_path,
                                                param_client):
    """
    A SIGKILLed controller in lockstep: the plant holds time until a new one answers.

    Lockstep: with the controller gone the plant holds time, counts timeouts and
    publishes the state again; a new controller answers the held sample, re-arms there
    (t = 0 from the current state) and the maneuver converges within t_f of it (the
    plant's duration is moved to t_f + 1 s after the held time).
    """
    ex, probe, started, args, record_path = _start_loop(
        ros, ros_processes, tmp_path, ['-p', 'duration:=0.0', '-p', 'torque_timeout:=0.2'])
    _spin(ros, ex, ros_processes, lambda: probe.newest_truth() >= 5e9, 'sim time 5 s')
    _kill(started.pop('controller'))
    n_kill = len(probe.truth)

    def republished(times):
        """
        Return whether the newest state was received ``times`` times since the kill.

        The newest state received ``times`` times since the kill (published, then
        published again after each torque_timeout).
        """
        after = [ns for w, ns in probe.truth[n_kill:]]
        return len(after) >= times and after.count(after[-1]) >= times

    # (a torque in flight at the kill may still have made the plant step once)
    # sim time must not advance without a controller: the plant holds its state and
    # publishes it again after each torque_timeout (the wait fails if it never does)
    _spin(ros, ex, ros_processes, lambda: republished(5), 'the state republished 4 times')
    t_held = probe.newest_truth()
    end = t_held / 1e9 + 31.0
    r, = param_client(ex, probe.context, '/plant').set(duration=end)
    assert r.successful, r.reason
    started['controller'] = ros_processes.start('controller', *args, name='controller2')
    _spin(ros, ex, ros_processes, lambda: probe.newest_truth() >= end * 1e9 - 5e6,
          'the new duration reached', timeout=300.0)
    rec = _finish(ros_processes, started, record_path)
    # lockstep: no stale period (sim time stands still while the loop waits), one arming,
    # at the held time: the new controller's own account, its log (complete once it has
    # exited; its status topic can have run its course before this probe matched it)
    armed = [line for line in ros_processes.log(started['controller']).splitlines()
             if 'maneuver armed at' in line]
    assert len(armed) == 1 and 'armed at t=%.3f s' % (t_held / 1e9) in armed[0], armed
    assert int(rec['torque_timeouts']) >= 4 and int(rec['republished']) >= 4
    t = rec['t']
    np.testing.assert_allclose(np.diff(t), 0.01, rtol=0, atol=1e-12)   # no gap, no skip
    # up to the kill: the headless Fig. 1 run, bit for bit
    res = simulate(SCENARIOS['fig1_regulation'], sampled=True)
    k = min(int(round(t_held / 1e7)), len(res.t) - 1)
    assert np.array_equal(rec['sigma'][:k + 1], res.sigma[:k + 1])
    fig = worst(rec)
    assert fig['sigma_end'] < 1e-9 and fig['omega_end'] < 1e-9, fig
    record('sigkill_controller_lockstep', 'SIGKILL of the controller at t >= 5 s (lockstep, '
           'separate processes), a new controller once the plant had republished the '
           'held state 4 times', 'plant held t = %.2f s (%d timeouts, state republished), '
           'new controller re-armed there, converged by t_f after it; trajectory up to '
           'the kill = headless' % (t_held / 1e9, int(rec['torque_timeouts'])), fig,
           torque_timeouts=int(rec['torque_timeouts']))

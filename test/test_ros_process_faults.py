"""Process faults (issue 4): the installed executables as separate processes, one of them
SIGKILLed mid-maneuver and started again.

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
and the loop goes on, the trajectory up to the kill being the headless one."""
import json
import os
import signal
import time
from pathlib import Path

import numpy as np
import pytest
from geometry_msgs.msg import QuaternionStamped, Vector3Stamped
from rclpy.node import Node
from std_msgs.msg import String

from attitude_ftc.nodes import qos
from attitude_ftc.nodes.conversions import stamp_ns
from attitude_ftc.scenarios import SCENARIOS
from attitude_ftc.simulate import simulate

from fault_matrix import record, worst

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
    """A SIGKILLed process cannot remove its Fast DDS shared-memory segments: after the
    test (all its processes stopped) remove the ones created during it that no live
    process uses; a node process of this test left running fails the test."""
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
    """The test's view of the loop: truth stamps, torques and controller status."""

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


def _spin(ros, ex, procs, done, timeout=60.0):
    """Spin the probe until done(); fail with the processes' logs on a timeout or if a
    process that should run has died."""
    deadline = time.monotonic() + timeout
    while not done():
        assert time.monotonic() < deadline, 'gave up waiting\n' + procs.logs()
        ex.spin_once(timeout_sec=0.02)


def _spin_for(ex, seconds):
    end = time.monotonic() + seconds
    while time.monotonic() < end:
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
    started = {'estimator': procs.start('estimator', *args),
               'controller': procs.start('controller', *args),
               'plant': procs.start('plant', *(args + ['-p', 'record_path:=%s' % record_path]))}
    return ex, probe, started, args, record_path


def _finish(procs, started, record_path):
    rc = {n: procs.stop(p) for n, p in started.items() if p.poll() is None}
    assert all(v == 0 for v in rc.values()), (rc, procs.logs())
    data = np.load(record_path)
    return {k: data[k] for k in data.files}


def _maneuver_time(probe, armed_after=None):
    st = probe.last_status()
    if not st or st.get('maneuver_time') is None or not probe.truth or not probe.torques:
        return -1.0
    if armed_after is not None and not st['armed_at'] > armed_after:
        return -1.0
    return st['maneuver_time']


def _kill_mid_maneuver(ros, ex, procs, probe, started, name):
    """SIGKILL ``name`` once the maneuver has run 1 s; (wall time, last truth stamp ns)."""
    _spin(ros, ex, procs, lambda: _maneuver_time(probe) >= 1.0)
    _kill(started.pop(name))
    return time.monotonic(), probe.truth[-1][1]


def test_sigkill_controller_realtime(ros, ros_processes, tmp_path):
    ex, probe, started, args, record_path = _start_loop(ros, ros_processes, tmp_path,
                                                        REALTIME)
    killed_at, t_kill = _kill_mid_maneuver(ros, ex, ros_processes, probe, started,
                                           'controller')
    n_torques = len(probe.torques)
    _spin_for(ex, 1.0)                  # the plant goes on alone
    gap = [ns for w, ns in probe.truth if w > killed_at]
    assert len(gap) >= 30, 'the plant stopped stepping'
    assert len(probe.torques) == n_torques
    started['controller'] = ros_processes.start('controller', *args, name='controller2')
    _spin(ros, ex, ros_processes, lambda: _maneuver_time(probe, t_kill / 1e9) >= 1.25 * T_F)
    st = probe.last_status()
    rec = _finish(ros_processes, started, record_path)

    armed = st['armed_at']
    t = rec['t']
    u = np.linalg.norm(rec['u'], axis=1)
    t_u = t[:len(u)]                   # u[i] is held over [t[i], t[i + 1])
    kill = t_kill / 1e9
    # the last command was held until it was torque_timeout old, then zero until the
    # new controller's first torque
    zero = (t_u > kill + TORQUE_TIMEOUT + 0.1) & (t_u < armed - 0.05)
    assert zero.sum() >= 20
    assert np.all(u[zero] == 0.0)
    assert np.any(u[t_u < kill] > 0.0)
    assert int(rec['torque_timeouts']) > 0
    assert armed > kill and st['counters']['rearms'] == 1      # a fresh process, armed once
    fig = worst(rec)
    assert fig['sigma_end'] < 1e-6 and fig['omega_end'] < 1e-6, fig
    assert np.all(np.diff(t) > 0)      # the plant integrated all along
    record('sigkill_controller_realtime', 'SIGKILL of the controller process at maneuver '
           'time >= 1 s (real time, separate processes), a new controller started ~1 s '
           'later', 'plant kept stepping (%d states in the gap), zero torque after '
           'torque_timeout (%d ticks), new controller armed at t = %.2f s and '
           'converged' % (len(gap), int(rec['torque_timeouts']), armed - t[0]), fig,
           gap_states=len(gap), torque_timeouts=int(rec['torque_timeouts']),
           after_restart=worst(rec, start=armed))


def test_sigkill_estimator_realtime(ros, ros_processes, tmp_path):
    ex, probe, started, args, record_path = _start_loop(ros, ros_processes, tmp_path,
                                                        REALTIME)
    killed_at, t_kill = _kill_mid_maneuver(ros, ex, ros_processes, probe, started,
                                           'estimator')
    _spin(ros, ex, ros_processes, lambda: probe.last_status().get('stale') is True,
          timeout=10.0)
    stale_after = probe.status[-1][0] - killed_at
    # the watchdog publishes its zero torque and the STALE status on two topics: their
    # deliveries are not ordered, so wait for the torque too (bounded) before checking it
    _spin(ros, ex, ros_processes,
          lambda: any(w > killed_at for w, ns, u in probe.torques), timeout=5.0)
    zero = [u for w, ns, u in probe.torques if w > killed_at]
    assert zero and zero[-1] == (0.0, 0.0, 0.0)         # the watchdog's zero torque
    _spin_for(ex, 0.5)
    n_gap = len([1 for w, _ in probe.truth if w > killed_at])
    assert n_gap >= 40, 'the plant stopped stepping'
    started['estimator'] = ros_processes.start('estimator', *args, name='estimator2')
    _spin(ros, ex, ros_processes, lambda: _maneuver_time(probe, t_kill / 1e9) >= 1.25 * T_F)
    st = probe.last_status()
    rec = _finish(ros_processes, started, record_path)

    assert st['stale'] is False
    assert st['counters']['rearms'] == 2 and st['counters']['watchdog_zero'] >= 1
    armed = st['armed_at']
    t = rec['t']
    u = np.linalg.norm(rec['u'], axis=1)
    t_u = t[:len(u)]
    kill = t_kill / 1e9
    zero = (t_u > kill + STALE + 0.2) & (t_u < armed - 0.05)
    assert zero.sum() >= 20 and np.all(u[zero] == 0.0)
    fig = worst(rec)
    assert fig['sigma_end'] < 1e-6 and fig['omega_end'] < 1e-6, fig
    assert np.all(np.diff(t) > 0)
    record('sigkill_estimator_realtime', 'SIGKILL of the estimator process at maneuver '
           'time >= 1 s (real time, separate processes), a new estimator started ~0.5 s '
           'after the controller reported STALE', 'controller STALE %.2f s after the kill '
           '(stale_timeout %.1f s), zero torque; plant kept stepping; re-armed at t = '
           '%.2f s when estimates resumed and converged' % (
               stale_after, STALE, armed - t[0]), fig, stale_after_s=stale_after,
           after_restart=worst(rec, start=armed))


def test_sigkill_controller_lockstep_holds_time(ros, ros_processes, tmp_path,
                                               param_client):
    """Lockstep: with the controller gone the plant holds time, counts timeouts and
    publishes the state again; a new controller answers the held sample, re-arms there
    (t = 0 from the current state) and the maneuver converges within t_f of it (the
    plant's duration is moved to t_f + 1 s after the held time)."""
    ex, probe, started, args, record_path = _start_loop(
        ros, ros_processes, tmp_path, ['-p', 'duration:=0.0', '-p', 'torque_timeout:=0.2'])
    _spin(ros, ex, ros_processes, lambda: probe.truth and probe.truth[-1][1] >= 5e9)
    _kill(started.pop('controller'))
    killed_at = time.monotonic()
    _spin_for(ex, 1.0)
    held = {ns for w, ns in probe.truth if w > killed_at + 0.1}
    assert len(held) == 1, 'sim time must not advance without a controller'
    t_held = held.pop()
    end = t_held / 1e9 + 31.0
    r, = param_client(ex, probe.context, '/plant').set(duration=end)
    assert r.successful, r.reason
    started['controller'] = ros_processes.start('controller', *args, name='controller2')
    _spin(ros, ex, ros_processes, lambda: probe.truth[-1][1] >= end * 1e9 - 5e6)
    rec = _finish(ros_processes, started, record_path)
    st = probe.last_status()
    assert st['armed_at'] == pytest.approx(t_held / 1e9) and st['counters']['rearms'] == 1
    assert int(rec['torque_timeouts']) >= 3 and int(rec['republished']) >= 3
    t = rec['t']
    np.testing.assert_allclose(np.diff(t), 0.01, rtol=0, atol=1e-12)   # no gap, no skip
    # up to the kill: the headless Fig. 1 run, bit for bit
    res = simulate(SCENARIOS['fig1_regulation'], sampled=True)
    k = min(int(round(t_held / 1e7)), len(res.t) - 1)
    assert np.array_equal(rec['sigma'][:k + 1], res.sigma[:k + 1])
    fig = worst(rec)
    assert fig['sigma_end'] < 1e-9 and fig['omega_end'] < 1e-9, fig
    record('sigkill_controller_lockstep', 'SIGKILL of the controller at t >= 5 s (lockstep, '
           'separate processes), a new controller ~1 s later', 'plant held t = %.2f s '
           '(%d timeouts, state republished), new controller re-armed there, converged '
           'by t_f after it; trajectory up to the kill = headless' % (
               t_held / 1e9, int(rec['torque_timeouts'])), fig,
           torque_timeouts=int(rec['torque_timeouts']))

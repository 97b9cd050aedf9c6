"""The closed loop in one process (all four nodes on one executor, as ``sim`` runs them):
lockstep equals the headless sampled simulation, timing semantics, real-time mode,
missing nodes, namespaces."""
from pathlib import Path

import numpy as np
import pytest
import yaml
from geometry_msgs.msg import QuaternionStamped, Vector3Stamped
from rclpy.node import Node
from rclpy.parameter import Parameter

from attitude_ftc.nodes import qos
from attitude_ftc.nodes.conversions import stamp_ns
from attitude_ftc.nodes.controller import Controller
from attitude_ftc.nodes.estimator import Estimator
from attitude_ftc.nodes.plant import Plant
from attitude_ftc.nodes.sim import NODE_CLASSES
from attitude_ftc.scenarios import SCENARIOS
from attitude_ftc.simulate import simulate

pytestmark = pytest.mark.ros

CONFIG = Path(__file__).resolve().parents[1] / 'config'


def run_loop(ros, scenario, *args):
    """All four nodes of ``scenario``'s params file on one executor, until the plant's
    duration; returns the nodes (plant, estimator, controller, reference)."""
    path = str(CONFIG / (scenario + '.yaml'))
    ctx = ros.context(['--ros-args', '--params-file', path] + list(args))
    ex = ros.executor(ctx)
    nodes = [ros.add(ex, cls(context=ctx)) for cls in NODE_CLASSES]
    ros.wait(ex, nodes[0].done, timeout=600.0)
    return nodes


def record_stamps(node, msg_type, topic, into):
    """Append the header stamp (ns) of every ``topic`` message ``node`` receives."""
    node.create_subscription(msg_type, topic,
                             lambda m: into.append(stamp_ns(m.header.stamp)), qos.RECORD)


def rel_err(a, b):
    """max |a - b| / max |b| over a whole signal."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    assert a.shape == b.shape, (a.shape, b.shape)
    return float(np.max(np.abs(a - b)) / np.max(np.abs(b)))


def compare_with_headless(traj, scenario):
    res = simulate(SCENARIOS[scenario], sampled=True)
    n = len(traj['t'])
    assert len(res.t) == n
    np.testing.assert_allclose(traj['t'], res.t, rtol=0, atol=1e-12)
    errs = {'sigma': rel_err(traj['sigma'], res.sigma),
            'omega': rel_err(traj['omega'], res.omega),
            'u': rel_err(traj['u'], np.asarray(res.u)[:len(traj['u'])])}
    return res, errs


@pytest.mark.parametrize('scenario', ['fig1_regulation', 'fig3_tracking', 'fig4_noise_fft'])
def test_lockstep_equals_headless_sampled_simulation(ros, scenario):
    plant, est, ctl, ref = run_loop(ros, scenario)
    traj = plant.trajectory()
    res, errs = compare_with_headless(traj, scenario)
    print('%s: relative difference to headless %r' % (scenario, errs))
    for key, err in errs.items():
        assert err <= 1e-9, (key, err)
    n = plant.k
    assert ctl.counters['updates'] == n and est.counters['estimates'] >= n
    assert plant.counters['torque_timeouts'] == 0
    assert plant.counters['stale_torques'] == 0
    if scenario == 'fig3_tracking':
        assert ref.counters['published'] >= n


def test_lockstep_timing_semantics(ros):
    """One estimate per truth sample with the truth stamp; the torque computed from the
    estimate stamped t_i carries t_i and is what the plant holds over [t_i, t_i + h)."""
    path = str(CONFIG / 'fig1_regulation.yaml')
    ctx = ros.context(['--ros-args', '--params-file', path, '-p', 'duration:=0.5'])
    ex = ros.executor(ctx)
    probe = ros.add(ex, Node('probe', context=ctx))
    seen = {'truth': [], 'estimate': [], 'torque': []}
    record_stamps(probe, QuaternionStamped, 'truth/attitude', seen['truth'])
    record_stamps(probe, QuaternionStamped, 'estimate/attitude', seen['estimate'])
    probe.create_subscription(
        Vector3Stamped, 'cmd/torque',
        lambda m: seen['torque'].append((stamp_ns(m.header.stamp),
                                         (m.vector.x, m.vector.y, m.vector.z))), qos.RECORD)
    plant, est, ctl, ref = [ros.add(ex, cls(context=ctx)) for cls in NODE_CLASSES]
    ros.wait(ex, plant.done)
    ros.spin_until(ex, lambda: len(seen['torque']) >= plant.k and
                   len(seen['truth']) >= plant.k + 1 and
                   len(seen['estimate']) >= plant.k + 1)
    h_ns = 10_000_000
    assert seen['truth'] == [i * h_ns for i in range(plant.k + 1)]
    assert seen['estimate'] == seen['truth']
    assert [s for s, _ in seen['torque']] == seen['truth'][:-1]
    traj = plant.trajectory()
    np.testing.assert_array_equal(traj['u'], np.array([u for _, u in seen['torque']]))
    assert ctl.armed_at == 0.0
    assert plant.k == 50


def test_missing_nodes_are_reported_not_a_hang(ros):
    """No controller: the plant reports that it waits for the loop. A controller that
    is there but does not answer (track mode without a reference node): counted
    timeouts, the state is published again, and the estimator answers the repeated
    sample with the same estimate (no second noise draw)."""
    ctx = ros.context(['--ros-args', '-p', 'use_sim_time:=true', '-p',
                       'torque_timeout:=0.05'])
    ex = ros.executor(ctx)
    plant = ros.add(ex, Plant(context=ctx))
    est = ros.add(ex, Estimator(context=ctx))
    ros.spin_until(ex, lambda: plant.counters['unconnected'] >= 2)
    assert plant.k == 0 and plant.counters['torque_timeouts'] == 0
    ctl = ros.add(ex, Controller(context=ctx, parameter_overrides=[
        Parameter('mode', value='track')]))
    ros.spin_until(ex, lambda: plant.counters['torque_timeouts'] >= 3 and
                   est.counters['repeated'] >= 2)
    assert plant.k == 0
    assert est.counters['estimates'] == 1
    assert ctl.counters['updates'] == 0


def test_realtime_mode(ros):
    """Wall-clock timers: the plant steps every control period with the latest torque,
    the estimator publishes at rate_hz, the controller answers each estimate."""
    path = str(CONFIG / 'fig1_regulation.yaml')
    ctx = ros.context(['--ros-args', '--params-file', path, '-p', 'lockstep:=false',
                       '-p', 'use_sim_time:=false'])
    ex = ros.executor(ctx)
    plant, est, ctl, ref = [ros.add(ex, cls(context=ctx)) for cls in NODE_CLASSES]
    ros.spin_until(ex, lambda: plant.k >= 100 and ctl.counters['updates'] >= 50)
    traj = plant.trajectory()
    assert np.all(np.diff(traj['t_ns']) > 0)        # stamped with the node clock
    assert np.any(np.abs(traj['u']) > 0.0)
    assert est.counters['estimates'] > 0
    assert ctl.armed_at is not None
    assert ctl.counters['out_of_order'] == 0


def _realtime_loop(ros, plant_period=None, args=()):
    """Plant, estimator, controller in real time on one executor, and a listener that
    records the stamps of estimate/attitude and cmd/torque."""
    path = str(CONFIG / 'fig1_regulation.yaml')
    ctx = ros.context(['--ros-args', '--params-file', path, '-p', 'lockstep:=false',
                       '-p', 'use_sim_time:=false'] + list(args))
    ex = ros.executor(ctx)
    over = [Parameter('control_period', value=plant_period)] if plant_period else []
    plant = ros.add(ex, Plant(context=ctx, parameter_overrides=over))
    est = ros.add(ex, Estimator(context=ctx))
    ctl = ros.add(ex, Controller(context=ctx))
    seen = {'est': [], 'u': []}
    probe = ros.add(ex, Node('probe', context=ctx))
    record_stamps(probe, QuaternionStamped, 'estimate/attitude', seen['est'])
    record_stamps(probe, Vector3Stamped, 'cmd/torque', seen['u'])
    return ex, plant, est, ctl, seen


def test_realtime_estimator_is_the_sample_clock(ros):
    """Real time with a plant stepping at 50 Hz and the estimator at 100 Hz: every
    estimator tick still publishes one estimate, stamped with its own sample time (not a
    truth stamp), about half the ticks see the same plant state again (counted), and
    the controller answers every estimate; the timing figures are in /diagnostics."""
    ex, plant, est, ctl, seen = _realtime_loop(ros, plant_period=0.02)
    ros.spin_until(ex, lambda: est.counters['estimates'] >= 100 and len(seen['u']) >= 80)
    stamps = np.array(seen['est'])
    assert np.all(np.diff(stamps) > 0)                  # one new stamp per estimate
    truth = set(plant.trajectory()['t_ns'].tolist())
    assert not truth & set(stamps.tolist())             # sample times, not truth stamps
    n = est.counters['estimates']
    assert 0.3 * n <= est.counters['truth_repeats'] <= 0.7 * n, est.counters
    assert est.counters['idle_ticks'] <= 2 and est.counters['truth_timeouts'] == 0
    # aligned once to the first truth; a plant at half the rate does not make it hunt
    assert est.counters['realigned'] == 1
    assert set(seen['u']) <= set(stamps.tolist())         # torques carry those stamps
    assert ctl.counters['updates'] >= len(seen['u']) - 1
    _, _, e_diag = est._diagnostics()
    for key in ('timer_jitter_p99_ms', 'truth_age_p50_ms', 'truth_age_max_ms'):
        assert key in e_diag, key
    # the sampled truth is never newer than the sample and at most a plant period old
    # plus the scheduling delay of this shared executor
    assert 0.0 <= e_diag['truth_age_p50_ms'] <= 20.0 + 10.0, e_diag
    _, _, c_diag = ctl._diagnostics()
    assert 0.0 <= c_diag['latency_p50_ms'] <= c_diag['latency_max_ms']
    assert 'sample_to_torque_p99_ms' in c_diag
    _, _, p_diag = plant._diagnostics()
    assert p_diag['torque_age_p50_ms'] >= 0.0


def test_realtime_sample_clock_locks_half_a_period_after_the_truth(ros):
    """Plant and estimator both at 100 Hz: the estimator's ticks are phase-locked half a
    period after the truth arrivals, so each tick samples a new plant state (no repeats,
    no race with the delivery) that is about h/2 old, whatever the two timers' start
    times."""
    ex, plant, est, ctl, seen = _realtime_loop(ros)
    ros.spin_until(ex, lambda: est.counters['estimates'] >= 150)
    assert est.counters['realigned'] == 1
    assert est.counters['truth_repeats'] <= 2, est.counters
    _, _, d = est._diagnostics()
    assert 3.0 <= d['truth_age_p50_ms'] <= 8.0, d


def test_timing_records_join_by_stamp(ros, tmp_path):
    """timing_record_path: each node writes (stamp, CLOCK_MONOTONIC) of its event at
    close(); joined by stamp, every torque follows the estimate it answers and precedes
    its acceptance by the plant (what bench_realtime measures across processes)."""
    paths = {n: tmp_path / (n + '.npz') for n in ('plant', 'estimator', 'controller')}
    args = ['-p', 'plant:timing_record_path:=%s' % paths['plant'],
            '-p', 'estimator:timing_record_path:=%s' % paths['estimator'],
            '-p', 'controller:timing_record_path:=%s' % paths['controller']]
    ex, plant, est, ctl, seen = _realtime_loop(ros, args=args)
    ros.spin_until(ex, lambda: ctl.counters['updates'] >= 50)
    for node in (plant, est, ctl):
        node.close()
    rec = {}
    for name, path in paths.items():
        with np.load(path) as z:
            rec[name] = dict(zip(z['stamp_ns'].tolist(), z['monotonic_ns'].tolist()))
    assert len(rec['estimator']) >= 50 and len(rec['controller']) >= 50
    assert set(rec['controller']) <= set(rec['estimator'])
    assert all(rec['controller'][s] >= rec['estimator'][s] for s in rec['controller'])
    joined = set(rec['plant']) & set(rec['controller'])
    assert len(joined) >= 40
    assert all(rec['plant'][s] >= rec['controller'][s] for s in joined)


def test_estimator_counts_skipped_periods_not_late_ticks(ros):
    """The executor blocked 6.5 ms at a time (a tick that comes late but runs: jitter)
    never counts as a missed tick; blocked 30 ms (rcl skips the periods the callback
    missed) it does."""
    import time
    ex, plant, est, ctl, seen = _realtime_loop(ros)
    ros.spin_until(ex, lambda: est.counters['realigned'] == 1 and
                   est.counters['estimates'] >= 20)
    blocker = ros.add(ex, Node('blocker', context=plant.context))
    block = {'s': 0.0065}
    blocker.create_timer(0.0137, lambda: time.sleep(block['s']))   # drifts over the phase
    n0, m0 = est.counters['estimates'], est.counters['missed_ticks']   # (start-up aside)
    ros.spin_until(ex, lambda: est.counters['estimates'] >= n0 + 300)
    assert est.counters['missed_ticks'] == m0, est.counters
    assert est._tick_jitter.values('j')['j_max_ms'] >= 2.0     # ticks did come late
    block['s'] = 0.030
    n0 = est.counters['estimates']
    ros.spin_until(ex, lambda: est.counters['estimates'] >= n0 + 20)
    assert est.counters['missed_ticks'] >= m0 + 1, est.counters


def test_realtime_dead_plant_makes_the_controller_stale(ros):
    """Real time: when the plant stops (removed from the executor), the estimator stops
    publishing after truth_timeout instead of re-sampling the last state forever, so
    the controller's stale watchdog publishes zero torque."""
    ex, plant, est, ctl, seen = _realtime_loop(ros)
    ros.spin_until(ex, lambda: ctl.counters['updates'] >= 30)
    ex.remove_node(plant)
    ros.spin_until(ex, lambda: ctl.status()['stale'], timeout=10.0)
    n = est.counters['estimates']
    ros.spin_until(ex, lambda: est.counters['truth_timeouts'] >= 5)
    assert est.counters['estimates'] == n
    assert ctl.counters['watchdog_zero'] == 1


def test_realtime_plant_running_forever_keeps_no_history(ros, tmp_path):
    """duration 0 and no record_path in real time: no trajectory kept (bounded memory);
    setting record_path at run time starts the history at the current state."""
    ctx = ros.context(['--ros-args', '-p', 'lockstep:=false', '-p', 'duration:=0.0'])
    ex = ros.executor(ctx)
    plant = ros.add(ex, Plant(context=ctx))
    ros.spin_until(ex, lambda: plant.k >= 10)
    assert len(plant.trajectory()['t']) == 0
    plant.set_parameters([Parameter('record_path', value=str(tmp_path / 'rec.npz'))])
    k0 = plant.k
    ros.spin_until(ex, lambda: plant.k >= k0 + 5)
    traj = plant.trajectory()
    assert len(traj['t']) == plant.k - k0 + 1 and len(traj['u']) == plant.k - k0
    assert np.all(np.diff(traj['t_ns']) > 0)


def test_namespace_moves_the_whole_loop(ros, tmp_path):
    """Relative topic names: `-r __ns:=/sat1` moves every loop topic (the params file
    then names the nodes /sat1/plant, ... as `ros2 param dump` would)."""
    data = yaml.safe_load((CONFIG / 'fig1_regulation.yaml').read_text())
    path = tmp_path / 'sat1.yaml'
    path.write_text(yaml.safe_dump({'/sat1' + k: v for k, v in data.items()}))
    ctx = ros.context(['--ros-args', '--params-file', str(path), '-r', '__ns:=/sat1',
                       '-p', 'duration:=0.2'])
    ex = ros.executor(ctx)
    plant, est, ctl, ref = [ros.add(ex, cls(context=ctx)) for cls in NODE_CLASSES]
    ros.wait(ex, plant.done)
    assert plant.k == 20 and ctl.counters['updates'] == 20
    assert plant.get_parameter('use_sim_time').value is True
    topics = {n for n, _ in plant.get_topic_names_and_types()}
    for t in ('truth/attitude', 'truth/angular_velocity', 'estimate/attitude',
              'estimate/angular_velocity', 'cmd/torque', 'reference/attitude',
              'controller/status'):
        assert '/sat1/' + t in topics, t
    assert '/clock' in topics


def test_estimator_backend_hook(ros):
    """register_backend: a new mode with its own parameter plugs into the estimator
    node (the hook the MEKF mode uses)."""
    from attitude_ftc.nodes import estimator as est_mod
    from attitude_ftc.nodes.params import Spec

    class Biased:
        def __init__(self, v):
            self.bias = v['test_rate_bias']
            self.times = []

        def estimate_t(self, t, sigma, omega):
            self.times.append(t)
            return sigma, tuple(w + self.bias for w in omega)

    est_mod.register_backend('biased', Biased, [Spec('test_rate_bias', 0.0, 'rad/s')])
    try:
        ctx = ros.context(['--ros-args', '-p', 'use_sim_time:=true', '-p', 'duration:=0.05'])
        ex = ros.executor(ctx)
        probe = ros.add(ex, Node('probe', context=ctx))
        rates = []
        probe.create_subscription(Vector3Stamped, 'estimate/angular_velocity',
                                  lambda m: rates.append((m.vector.x, m.vector.y,
                                                          m.vector.z)), qos.RECORD)
        mine = [Parameter('mode', value='biased'), Parameter('test_rate_bias', value=0.25)]
        plant, est, ctl, ref = [
            ros.add(ex, cls(context=ctx, parameter_overrides=mine if cls is Estimator else []))
            for cls in NODE_CLASSES]
        ros.wait(ex, plant.done)
        ros.spin_until(ex, lambda: len(rates) >= plant.k)
        assert est.get_parameter('mode').value == 'biased'
        np.testing.assert_allclose(rates[0], np.array([-0.03, 0.04, -0.05]) + 0.25)
        assert est._backend.times[:3] == [0.0, 0.01, 0.02]
    finally:
        del est_mod.BACKENDS['biased']


def test_switch_to_track_mode_on_a_running_lockstep_loop(ros):
    """The controller keeps the references it receives in any mode, so switching
    regulate -> track mid-run finds the reference of the current stamp (no timeout)."""
    path = str(CONFIG / 'fig3_tracking.yaml')
    ctx = ros.context(['--ros-args', '--params-file', path])
    ex = ros.executor(ctx)
    mode = [Parameter('mode', value='regulate')]
    plant, est, ctl, ref = [
        ros.add(ex, cls(context=ctx, parameter_overrides=mode if cls is Controller else []))
        for cls in NODE_CLASSES]
    ros.spin_until(ex, lambda: plant.k >= 50)
    result, = ctl.set_parameters([Parameter('mode', value='track')])
    assert result.successful, result.reason
    k = plant.k
    ros.spin_until(ex, lambda: plant.k >= k + 50)
    assert plant.counters['torque_timeouts'] == 0
    # the first estimate arms the maneuver; the switch of law re-arms it from the
    # current state (a law switched at a grown mu would jump)
    assert ctl.last_output.mode == 'track' and ctl.counters['rearms'] == 2
    assert ctl.last_output.tau < 0.6 and ctl.armed_at >= k * 0.01 - 1e-9

"""
The closed loop of the four nodes in one process.

The closed loop in one process (all four nodes on one executor, as ``sim`` runs them):
lockstep equals the headless sampled simulation, timing semantics, real-time mode
(behaviour only; the timing figures are bench/bench_realtime.py's), missing nodes,
namespaces.
"""
from pathlib import Path

from attitude_ftc.nodes import qos
from attitude_ftc.nodes.controller import Controller
from attitude_ftc.nodes.conversions import stamp_ns
from attitude_ftc.nodes.estimator import Estimator
from attitude_ftc.nodes.plant import Plant
from attitude_ftc.nodes.sim import NODE_CLASSES
from attitude_ftc.scenarios import SCENARIOS
from attitude_ftc.simulate import simulate
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import QuaternionStamped, Vector3Stamped
import numpy as np
import pytest
from rclpy.node import Node
from rclpy.parameter import Parameter
import yaml

pytestmark = pytest.mark.ros

CONFIG = Path(__file__).resolve().parents[1] / 'config'


def run_loop(ros, scenario, *args):
    """
    Run all four nodes of ``scenario``'s params file on one executor.

    All four nodes of ``scenario``'s params file on one executor, until the plant's
    duration; returns the nodes (plant, estimator, controller, reference).
    """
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
    """Return max |a - b| / max |b| over a whole signal."""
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
    # a torque_timeout or a start-up wait (a stall of 0.5 s, e.g. at start-up on a loaded
    # machine) makes the plant publish the state again; its answer then comes twice, the
    # second is a repeat (repeated_torques), never stale
    assert plant.counters['stale_torques'] <= (plant.counters['torque_timeouts'] +
                                               plant.counters['startup_waits'])
    if scenario == 'fig3_tracking':
        assert ref.counters['published'] >= n


def _runs(seq):
    """Return the values of ``seq`` with consecutive repeats collapsed."""
    return [x for i, x in enumerate(seq) if i == 0 or x != seq[i - 1]]


def test_lockstep_timing_semantics(ros):
    """
    Lockstep timing: every message is answered with the stamp of its sample.

    One estimate per truth sample with the truth stamp; the torque computed from the
    estimate stamped t_i carries t_i and is what the plant holds over [t_i, t_i + h). A
    state published again after a torque_timeout (a stall of the loop) or by the
    start-up repeater (to subscriptions matched after it went out) gets the same
    estimate and the same torque again: every message is accounted for.
    """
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
    ros.spin_until(ex, lambda: (
        est.counters['estimates'] == plant.k + 1 and ctl.counters['updates'] == plant.k and
        len(seen['truth']) == (plant.k + 1 + plant.counters['republished'] +
                               plant.startup.repeats[0]) and
        len(seen['estimate']) == (est.counters['estimates'] + est.counters['repeated'] +
                                  est.startup.repeats[0]) and
        len(seen['torque']) == (ctl.counters['updates'] + ctl.counters['repeated'] +
                                ctl.startup.repeats[0])),
        what='every state, estimate and torque published')
    h_ns = 10_000_000
    assert _runs(seen['truth']) == [i * h_ns for i in range(plant.k + 1)]
    assert _runs(seen['estimate']) == _runs(seen['truth'])
    torques = _runs(seen['torque'])             # a repeated sample: the same torque again
    assert [s for s, _ in torques] == _runs(seen['truth'])[:-1]
    traj = plant.trajectory()
    np.testing.assert_array_equal(traj['u'], np.array([u for _, u in torques]))
    assert ctl.armed_at == 0.0
    assert plant.k == 50


def test_missing_nodes_are_reported_not_a_hang(ros):
    """
    No controller: the plant reports that it waits for the loop.

    A controller that is there but does not answer (track mode without a reference node): counted
    waits (start-up: the initial state; a timeout once the loop has run), the state is published
    again, and the estimator answers the repeated sample with the same estimate (no second noise
    draw).
    """
    ctx = ros.context(['--ros-args', '-p', 'use_sim_time:=true', '-p',
                       'torque_timeout:=0.05'])
    ex = ros.executor(ctx)
    plant = ros.add(ex, Plant(context=ctx))
    est = ros.add(ex, Estimator(context=ctx))
    ros.spin_until(ex, lambda: plant.counters['unconnected'] >= 2)
    assert plant.k == 0 and plant.counters['torque_timeouts'] == 0
    ctl = ros.add(ex, Controller(context=ctx, parameter_overrides=[
        Parameter('mode', value='track')]))
    ros.spin_until(ex, lambda: plant.counters['startup_waits'] >= 3 and
                   est.counters['repeated'] >= 2)
    assert plant.k == 0 and plant.counters['torque_timeouts'] == 0
    assert est.counters['estimates'] == 1
    assert ctl.counters['updates'] == 0


# Real time: behaviour only. How well the timers keep their period and phase on a given
# machine (jitter, latency, truth age, repeated or skipped samples) is measured by
# bench/bench_realtime.py, not asserted here: those figures depend on the scheduler.
# stale_timeout is raised where the test checks which stamps the torques carry: on a
# loaded machine a stalled executor would otherwise let the controller's watchdog step
# in, and its zero torque answers no estimate.
PATIENT = ['-p', 'controller:stale_timeout:=10.0']


def test_realtime_mode(ros):
    """
    Real-time mode: the nodes run on wall-clock timers.

    Wall-clock timers: the plant steps on its timer with the latest torque, the
    estimator publishes on its own, the controller answers each estimate.
    """
    path = str(CONFIG / 'fig1_regulation.yaml')
    ctx = ros.context(['--ros-args', '--params-file', path, '-p', 'lockstep:=false',
                       '-p', 'use_sim_time:=false'] + PATIENT)
    ex = ros.executor(ctx)
    plant, est, ctl, ref = [ros.add(ex, cls(context=ctx)) for cls in NODE_CLASSES]
    ros.spin_until(ex, lambda: plant.k >= 100 and ctl.counters['updates'] >= 50 and
                   np.any(plant.trajectory()['u'] != 0.0), what='a torque applied')
    traj = plant.trajectory()
    assert np.all(np.diff(traj['t_ns']) > 0)        # stamped with the node clock
    assert est.counters['estimates'] >= ctl.counters['updates']
    assert ctl.armed_at is not None
    assert ctl.counters['out_of_order'] == 0


def _realtime_loop(ros, plant_period=None, args=()):
    """
    Start plant, estimator and controller in real time with a recording probe.

    Plant, estimator, controller in real time on one executor, and a probe that
    records estimate/angular_velocity and cmd/torque as (stamp ns, vector) in
    ``seen['est']``, ``seen['u']`` (the probe node: ``seen['probe']``).
    """
    path = str(CONFIG / 'fig1_regulation.yaml')
    ctx = ros.context(['--ros-args', '--params-file', path, '-p', 'lockstep:=false',
                       '-p', 'use_sim_time:=false'] + list(args))
    ex = ros.executor(ctx)
    over = [Parameter('control_period', value=plant_period)] if plant_period else []
    seen = {'est': [], 'u': []}
    seen['probe'] = probe = ros.add(ex, Node('probe', context=ctx))
    for key, topic in (('est', 'estimate/angular_velocity'), ('u', 'cmd/torque')):
        probe.create_subscription(
            Vector3Stamped, topic, lambda m, into=seen[key]: into.append(
                (stamp_ns(m.header.stamp), (m.vector.x, m.vector.y, m.vector.z))),
            qos.RECORD)
    plant = ros.add(ex, Plant(context=ctx, parameter_overrides=over))
    est = ros.add(ex, Estimator(context=ctx))
    ctl = ros.add(ex, Controller(context=ctx))
    return ex, plant, est, ctl, seen


def _repeat_seen(seen):
    """
    Return two consecutive estimates with the same content and different stamps.

    Two consecutive estimates the probe received with the same content (the same
    plant state sampled again) and different stamps.
    """
    e = seen['est']
    return any(e[i][1] == e[i + 1][1] and e[i][0] != e[i + 1][0] for i in range(len(e) - 1))


def test_realtime_estimator_is_the_sample_clock(ros):
    """
    In real time the estimator is the sample clock.

    Real time with the plant stepping at 50 Hz and the estimator at 100 Hz: the
    estimator publishes on its own clock, each estimate stamped with its sample time
    (never a truth stamp) and carrying the newest plant state, which is older than the
    sample; a plant state sampled twice goes out twice, with two stamps (counted as
    truth_repeats). The controller answers the estimates: every torque carries an
    estimate's stamp. /diagnostics reports the timing figures (their values are
    bench/bench_realtime.py's business).
    """
    ex, plant, est, ctl, seen = _realtime_loop(ros, plant_period=0.02, args=PATIENT)
    diag = {}
    seen['probe'].create_subscription(DiagnosticArray, '/diagnostics', lambda m: diag.update(
        {s.name: {kv.key for kv in s.values} for s in m.status}), qos.MONITOR)
    ros.spin_until(ex, lambda: len(seen['est']) >= 100 and len(seen['u']) >= 80,
                   what='100 estimates and 80 torques')
    ros.spin_until(ex, lambda: _repeat_seen(seen), what='a plant state sampled twice')
    assert est.counters['truth_repeats'] >= 1, est.counters
    stamps = [s for s, _ in seen['est']]
    assert all(b > a for a, b in zip(stamps, stamps[1:]))      # one new stamp each
    traj = plant.trajectory()
    truth = dict(zip(map(tuple, traj['omega'].tolist()), traj['t_ns'].tolist()))
    assert not set(traj['t_ns'].tolist()) & set(stamps)        # sample times, not truth's
    for s, w in seen['est']:        # noise-free: the estimate is a plant state, sampled
        assert w in truth and truth[w] < s, (s, w)              # after its time
    assert {s for s, _ in seen['u']} <= set(stamps)            # torques carry those stamps
    assert ctl.counters['updates'] >= len(seen['u'])
    keys = {'/estimator': ('timer_jitter_p99_ms', 'truth_age_p50_ms', 'truth_age_max_ms',
                           'truth_repeats', 'missed_ticks'),
            '/controller': ('latency_p50_ms', 'latency_max_ms', 'sample_to_torque_p99_ms'),
            '/plant': ('torque_age_p50_ms',)}
    ros.spin_until(ex, lambda: all(n in diag and set(k) <= diag[n] for n, k in keys.items()),
                   what='the timing figures on /diagnostics')


def test_realtime_sample_clock_aligns_to_the_truth_arrivals(ros):
    """
    In real time the sample clock aligns to the truth arrivals.

    Plant and estimator both at 100 Hz: after the first truth arrivals the
    estimator restarts its sample clock half a period after one (counted as
    realigned) and goes on publishing one estimate per tick. (How close to h/2 the
    phase then stays is measured by bench/bench_realtime.py.)
    """
    ex, plant, est, ctl, seen = _realtime_loop(ros)
    ros.spin_until(ex, lambda: est.counters['realigned'] >= 1, what='a realignment')
    n = len(seen['est'])
    ros.spin_until(ex, lambda: len(seen['est']) >= n + 50, what='50 estimates after it')
    stamps = [s for s, _ in seen['est']]
    assert all(b > a for a, b in zip(stamps, stamps[1:]))


@pytest.mark.parametrize('since_ms,interval_ms,off', [
    (5.0, 10.0, False),          # half a period after the truth: where it should be
    (2.5, 10.0, False), (7.5, 10.0, False),      # the edges of [h/4, 3h/4] are inside
    (2.4, 10.0, True), (7.6, 10.0, True),        # just outside
    (0.1, 10.0, True), (9.9, 10.0, True),        # racing the truth delivery
    (0.1, 20.0, True),           # a plant at half the rate: the phase still matters
    (0.1, 7.6, True), (0.1, 7.5, False),         # a faster plant: any phase will do
    (9.9, 5.0, False),
])
def test_sample_clock_phase_rule(since_ms, interval_ms, off):
    """
    The estimator realigns its sample clock by the phase rule.

    The rule the estimator realigns by (after ALIGN_AFTER such ticks in a row): a
    tick is off phase when the newest truth arrived less than h/4 or more than 3h/4
    before it, unless the plant steps faster than 4/3 of the sample rate.
    """
    from attitude_ftc.nodes.estimator import off_phase
    ms = 1_000_000
    assert off_phase(round(since_ms * ms), round(interval_ms * ms), 10 * ms) is off


@pytest.mark.parametrize('periods,error_us,skipped', [
    (1, 0, 0), (1, 40, 0), (1, -40, 0),       # the next period: nothing skipped
    (2, 0, 1), (3, 25, 2), (3, -25, 2), (11, 0, 10),
    (0, 0, 0),                                # (a restarted timer: never negative)
])
def test_skipped_periods_from_the_timers_next_call(periods, error_us, skipped):
    """
    Skipped periods follow from the timer's next call time.

    rcl moves a timer's next call time on by whole periods, past every period the
    callback was too late for: the next call times after two ticks ``periods`` periods
    apart mean ``periods - 1`` skipped periods. The estimator reads the next call time
    as the clock now + the time until it, read a few microseconds apart: rounding to
    whole periods absorbs that.
    """
    from attitude_ftc.nodes.estimator import skipped_periods
    p = 10_000_000
    prev = 1_000 * p
    assert skipped_periods(prev, prev + periods * p + error_us * 1000, p) == skipped


def test_estimator_counts_skipped_periods_not_late_ticks(ros):
    """
    The estimator counts skipped periods, not late ticks.

    Real-time estimator on a sim-time clock the test moves (the rcl timer follows
    it): a tick that comes late but runs is not a missed tick, whole periods the clock
    jumped past are (missed_ticks), counted from the timer's own next call time. No
    truth arrives, so every tick is an idle tick.
    """
    from rosgraph_msgs.msg import Clock as ClockMsg
    from attitude_ftc.nodes.conversions import ns_to_stamp
    ctx = ros.context()
    ex = ros.executor(ctx)
    est = ros.add(ex, Estimator(context=ctx, parameter_overrides=[
        Parameter('lockstep', value=False), Parameter('use_sim_time', value=True)]))
    feed = ros.add(ex, Node('clock_feed', context=ctx))
    pub = feed.create_publisher(ClockMsg, '/clock', qos.CLOCK)
    ros.spin_until(ex, lambda: pub.get_subscription_count() > 0, what='the /clock reader')
    h = 10_000_000
    now = [1000 * h]

    def advance(dt_ns):
        """Move the clock on; wait until the estimator's timer has ticked on it."""
        ticks = est.counters['idle_ticks']
        now[0] += dt_ns
        msg = ClockMsg()
        msg.clock = ns_to_stamp(now[0])
        pub.publish(msg)
        ros.spin_until(ex, lambda: est.counters['idle_ticks'] > ticks,
                       what='a tick at t = %d ns' % now[0])
        return est.counters['missed_ticks']

    advance(0)                                  # the first tick (no next call before it)
    m0 = advance(h)
    for _ in range(5):
        assert advance(h) == m0                 # on time
    assert advance(h + 6_500_000) == m0         # 6.5 ms late: jitter
    assert advance(3_500_000) == m0             # the next one on time again
    assert advance(3 * h) == m0 + 2             # two periods jumped past
    assert advance(h) == m0 + 2
    assert est.counters['truth_timeouts'] == 0 and est.counters['estimates'] == 0


def test_timing_records_join_by_stamp(ros, tmp_path):
    """
    The nodes' timing records join by stamp in causal order.

    timing_record_path: each node writes (stamp, CLOCK_MONOTONIC) of its event at
    close(); joined by stamp, every torque follows the estimate it answers and precedes
    its acceptance by the plant (what bench_realtime measures across processes).
    """
    paths = {n: tmp_path / (n + '.npz') for n in ('plant', 'estimator', 'controller')}
    args = ['-p', 'plant:timing_record_path:=%s' % paths['plant'],
            '-p', 'estimator:timing_record_path:=%s' % paths['estimator'],
            '-p', 'controller:timing_record_path:=%s' % paths['controller']] + PATIENT
    ex, plant, est, ctl, seen = _realtime_loop(ros, args=args)
    ros.spin_until(ex, lambda: ctl.counters['updates'] >= 50 and
                   np.any(plant.trajectory()['u'] != 0.0), what='a torque applied')
    for node in (plant, est, ctl):
        node.close()
    rec = {}
    for name, path in paths.items():
        with np.load(path) as z:
            rec[name] = dict(zip(z['stamp_ns'].tolist(), z['monotonic_ns'].tolist()))
    assert len(rec['estimator']) >= 50 and len(rec['controller']) >= 50
    assert set(rec['controller']) <= set(rec['estimator'])
    assert all(rec['controller'][s] >= rec['estimator'][s] for s in rec['controller'])
    assert rec['plant'] and set(rec['plant']) <= set(rec['controller'])
    assert all(rec['plant'][s] >= rec['controller'][s] for s in rec['plant'])


def test_realtime_dead_plant_makes_the_controller_stale(ros):
    """
    In real time a dead plant makes the controller stale.

    Real time: when the plant stops (removed from the executor), the estimator stops
    publishing after truth_timeout instead of re-sampling the last state forever, so
    the controller's stale watchdog publishes zero torque.
    """
    ex, plant, est, ctl, seen = _realtime_loop(ros)
    ros.spin_until(ex, lambda: ctl.counters['updates'] >= 30, what='30 torques')
    ex.remove_node(plant)
    ros.spin_until(ex, lambda: ctl.status()['stale'], what='the controller going stale')
    n, timeouts = est.counters['estimates'], est.counters['truth_timeouts']
    ros.spin_until(ex, lambda: est.counters['truth_timeouts'] >= timeouts + 5,
                   what='5 more truth timeouts')
    assert est.counters['estimates'] == n
    assert ctl.counters['watchdog_zero'] >= 1
    ros.spin_until(ex, lambda: seen['u'] and seen['u'][-1][1] == (0.0, 0.0, 0.0),
                   what='the zero torque')


def test_realtime_plant_running_forever_keeps_no_history(ros, tmp_path):
    """
    In real time a plant running forever keeps no history.

    duration 0 and no record_path in real time: no trajectory kept (bounded memory);
    setting record_path at run time starts the history at the current state.
    """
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


def test_lockstep_plant_running_forever_keeps_no_history(ros, tmp_path):
    """
    In lockstep too a plant running forever keeps no history.

    duration 0 and no record_path in lockstep (``sim -p duration:=0.0``): the loop runs
    many times faster than real time, so a kept history would grow by thousands of
    states a second; setting record_path at run time starts it at the current state.
    """
    path = str(CONFIG / 'fig1_regulation.yaml')
    ctx = ros.context(['--ros-args', '--params-file', path, '-p', 'duration:=0.0'])
    ex = ros.executor(ctx)
    plant, est, ctl, ref = [ros.add(ex, cls(context=ctx)) for cls in NODE_CLASSES]
    ros.spin_until(ex, lambda: plant.k >= 10, what='10 lockstep steps')
    assert len(plant.trajectory()['t']) == 0 and len(plant.trajectory()['u']) == 0
    plant.set_parameters([Parameter('record_path', value=str(tmp_path / 'rec.npz'))])
    k0 = plant.k
    ros.spin_until(ex, lambda: plant.k >= k0 + 5, what='5 more lockstep steps')
    traj = plant.trajectory()
    assert len(traj['t']) == plant.k - k0 + 1 and len(traj['u']) == plant.k - k0
    assert np.all(np.diff(traj['t_ns']) == 10_000_000)  # control_period 0.01 s (config)


def test_namespace_moves_the_whole_loop(ros, tmp_path):
    """
    A namespace moves the whole loop.

    Relative topic names: `-r __ns:=/sat1` moves every loop topic (the params file
    then names the nodes /sat1/plant, ... as `ros2 param dump` would).
    """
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
    """
    The estimator's backend hook takes a new mode with its own parameter.

    register_backend: a new mode with its own parameter plugs into the estimator
    node (the hook the MEKF mode uses).
    """
    from attitude_ftc.nodes import estimator as est_mod
    from attitude_ftc.nodes.params import Spec

    class Biased:

        def __init__(self, v):
            self.bias = v['test_rate_bias']
            self.times = []

        def estimate_t(self, t, sigma, omega):
            self.times.append(t)
            return sigma, tuple(w + self.bias for w in omega)

    made = []

    def factory(values):
        made.append(Biased(values))
        return made[-1]

    est_mod.register_backend('biased', factory, [Spec('test_rate_bias', 0.0, 'rad/s')])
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
        backend, = [b for b in made if b.times]     # (validation builds candidates too)
        assert backend.bias == 0.25
        assert backend.times[:3] == [0.0, 0.01, 0.02]
    finally:
        del est_mod.BACKENDS['biased']


def test_switch_to_track_mode_on_a_running_lockstep_loop(ros):
    """
    Switching to track mode on a running lockstep loop finds the current reference.

    The controller keeps the references it receives in any mode, so switching
    regulate -> track mid-run finds the reference of the current stamp (no timeout).
    """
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
    # lockstep track mode waits for the reference of each stamp: 50 more steps are 50
    # references found
    ros.spin_until(ex, lambda: plant.k >= k + 50, what='50 steps in track mode')
    # the first estimate arms the maneuver; the switch of law re-arms it from the
    # current state (a law switched at a grown mu would jump)
    assert ctl.last_output.mode == 'track' and ctl.counters['rearms'] == 2
    assert ctl.last_output.tau < 0.6 and ctl.armed_at >= k * 0.01 - 1e-9

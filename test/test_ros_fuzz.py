"""
Hypothesis fuzz of the nodes' message handling.

Hypothesis fuzz of the nodes' message handling: a live controller (and plant) node is
fed arbitrary floats, quaternions and stamps through its own subscription and timer
callbacks (the functions rclpy calls for each message and timer event), on a sim-time
clock the fuzz sets. Whatever it is fed, every torque the controller publishes is finite
and within the torque limit in force, its status is valid JSON, and the plant only ever
applies finite torques within its limit and keeps a finite state.

What the controller publishes is read off the wire: a probe node, spun on its own
executor, subscribes cmd/torque and the status; after every callback the probe is spun
until it has received as many torques as the controller's counters say it published
(one per update, per repeated sample and per watchdog zero), so each torque is checked
against the limit in force when it was published.
"""
import json
import math
import time

from attitude_ftc.nodes import qos
from attitude_ftc.nodes.controller import Controller
from attitude_ftc.nodes.plant import Plant
from fault_matrix import record
from geometry_msgs.msg import QuaternionStamped, Vector3Stamped
from hypothesis import example, given, HealthCheck, settings
from hypothesis import strategies as st
import pytest
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.time import Time
from std_msgs.msg import String

pytestmark = pytest.mark.ros

H_NS = 10_000_000
SPECIAL = [0.0, -0.0, 1.0, -1.0, 1e300, -1e300, 1e-300, 5e-324, 1.7976931348623157e308,
           math.nan, math.inf, -math.inf]
FLOAT = st.one_of(st.floats(-2.0, 2.0), st.floats(-1e6, 1e6), st.sampled_from(SPECIAL),
                  st.floats(allow_nan=True, allow_infinity=True))
VEC = st.tuples(FLOAT, FLOAT, FLOAT)


def _unit(q):
    n = math.sqrt(sum(x * x for x in q))
    return tuple(x / n for x in q)


# arbitrary, unit (often: the guard passes them on), or nearly unit
QUAT = st.one_of(st.tuples(FLOAT, FLOAT, FLOAT, FLOAT),
                 st.tuples(st.floats(-1, 1), st.floats(-1, 1), st.floats(-1, 1),
                           st.floats(0.1, 1)).map(_unit),
                 st.tuples(st.floats(-1, 1), st.floats(-1, 1), st.floats(-1, 1),
                           st.floats(0.1, 1), st.floats(0.99, 1.01)).map(
                     lambda q: tuple(x * q[4] for x in _unit(q[:4]))))
# mostly the controller's (fake) clock now + a few periods (0: the current sample; < 0:
# older; > 0: ahead, some beyond the future tolerance), sometimes anything
# builtin_interfaces/Time holds (negative seconds, nanosec >= 1e9)
OFFSET = st.sampled_from([0, 0, 0, 0, -1, -2, 1, 2, -40]).map(lambda d: ('step', d))
STAMP = st.one_of(OFFSET, OFFSET, OFFSET,
                  st.tuples(st.integers(-2 ** 31, 2 ** 31 - 1), st.integers(0, 2 ** 32 - 1)))
LIMIT = st.sampled_from([0.0, 1.0, 28.7, 1000.0])
ESTIMATE = st.tuples(st.just('estimate'), STAMP, QUAT, VEC)
BOTH = st.tuples(st.just('both'), STAMP, st.tuples(QUAT, QUAT), st.tuples(VEC, VEC, VEC))
EVENT = st.one_of(
    ESTIMATE, ESTIMATE, ESTIMATE, BOTH, BOTH,       # (one_of picks uniformly: weights)
    st.tuples(st.just('reference'), STAMP, QUAT, st.tuples(VEC, VEC)),
    st.tuples(st.sampled_from(['estimate/attitude', 'reference/attitude']), STAMP, QUAT,
              st.none()),
    st.tuples(st.sampled_from(['estimate/angular_velocity', 'reference/angular_velocity',
                               'reference/angular_acceleration']), STAMP, st.none(), VEC),
    st.tuples(st.just('watchdog'), st.none(), st.none(), st.none()),
    st.tuples(st.just('repeat'), st.none(), st.none(), st.none()),
    st.tuples(st.just('repeat'), st.none(), st.none(), st.none()),
    # the node clock moves on (one period, or long enough for the stale rule / watchdog)
    st.tuples(st.just('clock'), st.none(), st.none(),
              st.sampled_from([H_NS, 5 * H_NS, 50 * H_NS, 500 * H_NS])),
    st.tuples(st.just('limit'), st.none(), st.none(), LIMIT),
)


NOW = [1_000_000_000_000]      # the node clock (ns) the fuzz gives the controller
FUZZ_NS = '/attitude_ftc_fuzz'


def _resolve(stamp, base=None):
    """
    Return the (sec, nanosec) of a drawn stamp.

    (sec, nanosec) of a drawn stamp: ('step', d) is d periods after ``base``
    (default: the fake clock's now).
    """
    if isinstance(stamp, tuple) and stamp[0] == 'step':
        ns = (NOW[0] if base is None else base) + stamp[1] * H_NS
        return divmod(ns, 1_000_000_000)
    return stamp


def _stamp(msg, stamp):
    msg.header.stamp.sec, msg.header.stamp.nanosec = stamp


def _quat_msg(stamp, q):
    m = QuaternionStamped()
    _stamp(m, stamp)
    m.quaternion.x, m.quaternion.y, m.quaternion.z, m.quaternion.w = q
    return m


def _vec_msg(stamp, v):
    m = Vector3Stamped()
    _stamp(m, stamp)
    m.vector.x, m.vector.y, m.vector.z = v
    return m


class WireProbe:
    """
    Keep every torque and status message the controller publishes.

    A node on its own executor that keeps every torque and status message the
    controller publishes; :meth:`sync` spins it until it has ``torques`` and
    ``statuses`` of them.
    """

    def __init__(self, ros, ctx):
        self.torques, self.statuses = [], []
        self.executor = ros.executor(ctx)
        node = ros.add(self.executor, Node('fuzz_probe', context=ctx))
        node.create_subscription(Vector3Stamped, FUZZ_NS + '/cmd/torque',
                                 lambda m: self.torques.append(
                                     (m.vector.x, m.vector.y, m.vector.z)), qos.RECORD)
        node.create_subscription(String, FUZZ_NS + '/controller/status',
                                 lambda m: self.statuses.append(m.data), qos.RECORD)

    def sync(self, torques, statuses, timeout=60.0):
        deadline = time.monotonic() + timeout
        while len(self.torques) < torques or len(self.statuses) < statuses:
            assert time.monotonic() < deadline, (
                'the probe got %d of %d torques, %d of %d statuses' % (
                    len(self.torques), torques, len(self.statuses), statuses))
            self.executor.spin_once(timeout_sec=0.01)
        assert len(self.torques) == torques and len(self.statuses) == statuses


def _published(ctl):
    """
    Return the (torques, statuses) the controller has published.

    (torques, statuses) the controller has published: a torque per update, per
    repeated sample (the same torque again) and per watchdog zero; a status with each
    update and each watchdog zero (someone subscribes).
    """
    c = ctl.counters
    return (c['updates'] + c['repeated'] + c['watchdog_zero'],
            c['updates'] + c['watchdog_zero'])


def _norm(v):
    return math.hypot(*v)       # inf only if the norm itself exceeds the largest float


STATS = {}
EXAMPLES = 200


@pytest.mark.parametrize('mode,lockstep', [('regulate', True), ('track', True),
                                           ('track', False), ('pd', False)])
def test_controller_publishes_only_finite_bounded_torques(ros, mode, lockstep):
    ctx = ros.context()
    # a namespace of its own: the probe counts exactly this controller's messages, even
    # if some other ROS graph shares the domain
    ctl = Controller(context=ctx, namespace=FUZZ_NS, parameter_overrides=[
        Parameter('mode', value=mode), Parameter('lockstep', value=lockstep),
        Parameter('torque_limit', value=28.7), Parameter('stale_timeout', value=0.3),
        Parameter('use_sim_time', value=True)])
    ros.nodes.append(ctl)               # never spun: the fuzz calls its callbacks
    callbacks = {s.topic_name[len(FUZZ_NS) + 1:]: s.callback for s in ctl.subscriptions
                 if s.topic_name.startswith(FUZZ_NS + '/')}
    # the stale watchdog (real time only: in lockstep nothing goes stale, docs/FAULTS.md)
    watchdogs = [t.callback for t in ctl.timers if t.timer_period_ns == 50_000_000]
    assert len(watchdogs) == (0 if lockstep else 1), watchdogs
    clock = ctl.get_clock()             # sim time, moved by the fuzz (as /clock would)

    def set_clock():
        clock.set_ros_time_override(Time(nanoseconds=NOW[0]))

    set_clock()
    probe = WireProbe(ros, ctx)
    pubs = {p.topic_name: p for p in ctl.publishers}
    ros.spin_until(probe.executor, lambda: all(
        pubs[FUZZ_NS + t].get_subscription_count() > 0
        for t in ('/cmd/torque', '/controller/status')),
        what='the probe matched')
    stats = STATS.setdefault((mode, lockstep), {'events': 0, 'torques': 0, 'max_u': 0.0})

    def deliver(fn, *args):
        """One callback; the torques it published, read off the wire."""
        n = len(probe.torques)
        fn(*args)
        probe.sync(*_published(ctl))
        return probe.torques[n:]

    @settings(max_examples=EXAMPLES, deadline=None, database=None,
              suppress_health_check=[HealthCheck.function_scoped_fixture,
                                     HealthCheck.too_slow])
    @given(st.lists(EVENT, min_size=1, max_size=40))
    # first, a clean sample (estimate and reference of the current stamp): the drawn lists
    # rarely close a lockstep tracking update (tens of torques in 200 examples, sometimes
    # none), so without it the check below that torques were checked at all could fail by
    # chance
    @example([('both', ('step', 0),
               ((0.1, -0.2, 0.3, 0.9273618495495703), (0.0, 0.0, 0.0, 1.0)),
               ((0.01, -0.02, 0.03), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)))])
    def run(events):
        n_status = len(probe.statuses)
        checked = []                    # (torque, the limit in force when published)
        last = None
        for kind, stamp, q, v in events:
            if kind == 'repeat':             # the same sample again
                if last is None:
                    continue
                kind, stamp, q, v = last
            if stamp is not None:
                stamp = _resolve(stamp)
            if kind in ('estimate', 'both'):
                last = (kind, stamp, q, v)
            lim = ctl.config.torque_limit
            out = []
            if kind == 'estimate':
                out += deliver(callbacks['estimate/attitude'], _quat_msg(stamp, q))
                out += deliver(callbacks['estimate/angular_velocity'], _vec_msg(stamp, v))
            elif kind == 'reference':
                out += deliver(callbacks['reference/attitude'], _quat_msg(stamp, q))
                out += deliver(callbacks['reference/angular_velocity'], _vec_msg(stamp, v[0]))
                out += deliver(callbacks['reference/angular_acceleration'],
                               _vec_msg(stamp, v[1]))
            elif kind == 'both':             # estimate + reference of one stamp
                out += deliver(callbacks['reference/attitude'], _quat_msg(stamp, q[1]))
                out += deliver(callbacks['reference/angular_velocity'], _vec_msg(stamp, v[1]))
                out += deliver(callbacks['reference/angular_acceleration'],
                               _vec_msg(stamp, v[2]))
                out += deliver(callbacks['estimate/attitude'], _quat_msg(stamp, q[0]))
                out += deliver(callbacks['estimate/angular_velocity'], _vec_msg(stamp, v[0]))
            elif kind == 'watchdog':
                for watchdog in watchdogs:
                    out += deliver(watchdog)
            elif kind == 'clock':
                NOW[0] += v
                set_clock()
            elif kind == 'limit':
                result, = ctl.set_parameters([Parameter('torque_limit', value=v)])
                assert result.successful, result.reason
            elif q is not None:
                out += deliver(callbacks[kind], _quat_msg(stamp, q))
            else:
                out += deliver(callbacks[kind], _vec_msg(stamp, v))
            checked += [(u, lim) for u in out]
            if kind in ('estimate', 'both'):
                NOW[0] += H_NS              # time moves on with the samples
                set_clock()
        stats['events'] += len(events)
        stats['torques'] += len(checked)
        for u, lim in checked:
            assert all(map(math.isfinite, u)), u
            n = _norm(u)
            stats['max_u'] = max(stats['max_u'], n)
            if lim > 0.0:
                assert n <= lim * (1.0 + 1e-12), (u, lim)
        for data in probe.statuses[n_status:]:
            d = json.loads(data)             # valid JSON (no NaN/Infinity tokens)
            assert d['u_norm'] is None or d['u_norm'] >= 0.0

    run()
    assert stats['torques'] > 0
    record('fuzz_controller', 'hypothesis: %d examples x <= 40 events per (mode, '
           'lockstep): arbitrary floats (NaN, Inf, 1e308, subnormal), quaternions, '
           'stamps (negative, nanosec >= 1e9), node clock jumps, the watchdog, repeated '
           "samples, torque_limit changes, fed through the live controller's "
           'subscription and timer callbacks; torques and status read off the wire'
           % EXAMPLES,
           'every published torque finite and within the limit in force; status valid '
           'JSON', {'u_max': max(s['max_u'] for s in STATS.values())},
           runs={'%s/%s' % k: v for k, v in STATS.items()})


@pytest.mark.parametrize('lockstep', [True, False])
def test_plant_applies_only_finite_bounded_torques(ros, lockstep):
    """
    The plant applies only finite torques within its limit, whatever it is fed.

    The plant's cmd/torque callback (and, in real time, its step timer) fed arbitrary
    torques and stamps: what it applies (its trajectory) is finite and within its
    limit, its state stays finite. duration 1e9 s: the plant keeps its history in real
    time too.
    """
    ctx = ros.context()
    plant = Plant(context=ctx, parameter_overrides=[
        Parameter('lockstep', value=lockstep), Parameter('torque_limit', value=50.0),
        Parameter('duration', value=1e9)])
    ros.nodes.append(plant)             # never spun: the fuzz calls its callbacks
    callback, = [s.callback for s in plant.subscriptions if 'cmd/torque' in s.topic_name]
    tick = [t.callback for t in plant.timers if t.timer_period_ns == 10_000_000]
    assert len(tick) == (0 if lockstep else 1)
    applied = [0]

    @settings(max_examples=150, deadline=None, database=None,
              suppress_health_check=[HealthCheck.function_scoped_fixture])
    @given(st.lists(st.tuples(st.one_of(STAMP, st.just(None)), VEC,
                              st.booleans()),
                    min_size=1, max_size=30))
    # first, two clean torques of the current state (in real time the first tick only
    # starts the plant's clock): at least one step whatever is drawn after them
    @example([(None, (0.1, -0.2, 0.3), True), (None, (0.1, -0.2, 0.3), True)])
    def run(events):
        for stamp, v, ticks in events:
            stamp = _resolve(('step', 0) if stamp is None else stamp, plant.now_ns)
            callback(_vec_msg(stamp, v))
            if ticks and tick:
                tick[0]()
        u = plant.trajectory()['u']
        for x in u[applied[0]:].tolist():
            assert all(map(math.isfinite, x)) and _norm(x) <= 50.0 * (1 + 1e-12), x
        applied[0] = len(u)
        assert all(map(math.isfinite, plant.sigma + plant.omega))

    run()
    assert plant.k > 0 and applied[0] == plant.k
    u = plant.trajectory()['u']
    record('fuzz_plant', 'hypothesis: 150 examples x <= 30 cmd/torque messages with '
           'arbitrary floats and stamps into the live plant (lockstep and real time), '
           'torque_limit 50 N m', 'only finite torques applied, /u/ <= 50 N m, state '
           'finite', {'u_max': max((_norm(x) for x in u.tolist()), default=0.0)},
           steps=plant.k, counters=plant.guard.summary())

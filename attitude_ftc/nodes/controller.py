"""
``controller``: the finite-time attitude controller (core FiniteTimeController).

Subscribes estimate/attitude + estimate/angular_velocity (paired by stamp) and, in
'track' mode, reference/attitude + reference/angular_velocity +
reference/angular_acceleration; publishes cmd/torque (Vector3Stamped, N m, body frame)
stamped with the estimate's stamp t_i: the plant holds it over [t_i, t_i + h). With
reaction wheels (``wheel_axes`` set) it also reads wheels/state (the wheel momentum h_w in
the law) and publishes cmd/wheel_torque, the allocated wheel torques the plant then
applies (:mod:`.wheels`).

The maneuver clock (mu(t), t = 0 .. t_f) starts at the stamp of the first estimate.
It re-arms (t = 0 at the next estimate, from the current state) on ``~/start``
(std_srvs/Trigger) and on any accepted change of t_f, lambda, k or kappa.

lockstep = true: one torque per estimate, immediately; in 'track' mode the controller
waits until the reference of the same stamp has arrived too. A repeated estimate stamp
gets the same torque again, older stamps are ignored; the first torque also goes out
again to subscriptions matched after it was published, until the next estimate
(``startup_repeats``, see :mod:`.startup`). lockstep = false: the newest
reference is used with each estimate, and an estimate older than stale_timeout (node
clock) is not acted on, and a watchdog publishes zero torque once if no estimate arrived
for stale_timeout (node clock) and reports it in the status. Lockstep has no watchdog:
sim time only advances when the loop closes, so no estimate goes stale (the plant holds
the state and publishes it again, docs/FAULTS.md).

Plottable signals: one typed topic per quantity of a control update under ``~/``
(``mu``, ``mu_dot``, ``t_go``, ``lyapunov``, ``attitude_error_norm``, ``rate_error_norm``,
``torque_norm`` as std_msgs/Float64; ``saturated``, ``mu_capped`` as std_msgs/Bool;
``attitude_error``, ``rate_error`` as geometry_msgs/Vector3Stamped with the estimate's
stamp; ``cap_reason`` on change), each published only while it has a subscriber
(:mod:`attitude_ftc.nodes.signals`, docs/ROS.md, "Plotting the controller").

Status: ``~/status`` (std_msgs/String, one JSON object per control update; keys in
docs/LOOP.md) and ``/diagnostics`` (diagnostic_msgs/DiagnosticArray, 1 Hz wall time), which
also carries the controller's own timing over the last 6000 updates: ``latency_*``
(the estimate complete -> its torque published, steady clock) and, in real time,
``sample_to_torque_*`` (the estimate's stamp, i.e. the estimator's sample time -> the
torque published, node clock), p50 / p99 / max in ms. The JSON status stays beside
the signals: it is the one message that carries a whole update together with the
node's state (counters, input checks, stale flag, watchdog, caps, hand-over), which the
status recorder and the tests read by stamp; the plot tools cannot read it, hence the
typed signals. It is only serialised while someone subscribes.
"""
import json
import math
import time

from geometry_msgs.msg import Vector3Stamped
from rclpy.event_handler import PublisherEventCallbacks
from std_msgs.msg import String
from std_srvs.srv import Trigger

from . import qos
from . import wheels as wheels_glue
from .conversions import (grid_seconds, ns_to_sec, ns_to_stamp, period_ns, set_stamp,
                          time_text, vec_to_msg)
from .defaults import DEFAULTS
from .diagnostics import OK, publish_periodically, RollingStats, TimingRecord, WARN
from .entry import run
from .input_guard import InputGuard
from .lifecycle import autostart_spec, ManagedNode
from .params import (control_period_spec, inertia_spec, INF, lockstep_spec, node_options,
                     ParamGlue, Spec, timing_record_spec)
from .signals import ControllerSignals
from .startup import StartupRepeater
from .sync import REFERENCE_TOPICS, STATE_TOPICS
from ..control import ControllerConfig, FiniteTimeController, MODES, MU_CAPS, saturate_t
from ..quaternion import to_mrp_t
from ..wheel_loop import OBSERVER_WITH_WHEELS

_D = DEFAULTS['controller']

# Parameters whose change re-arms the maneuver (t = 0 at the next estimate): the gains,
# what the sampled-data guard / FFT detector are built from (a new controller), and the
# law and mu-cap method (a law switched mid-maneuver at a large mu would jump; the FFT
# detector only exists for mu_cap = fft).
REARM = frozenset(('t_f', 'lambda', 'k', 'kappa', 'inertia', 'guard', 'guard_margin',
                   'guard_delay',
                   'fft_window', 'fft_split_hz', 'mode', 'mu_cap', 'pd_handover'))
# Parameters the running controller reads at every sample: applied without re-arming.
LIVE = frozenset(('torque_limit', 'pd_K', 'pd_P'))
# The disturbance observer: retuned in place (its estimate kept); a re-arm only if the
# guard's mu cap moves with it.
OBSERVER = frozenset(('disturbance_observer', 'observer_bandwidth'))
# ROS parameter -> ControllerConfig field (all others have the same name).
FIELD = {'lambda': 'lam'}
NOT_CONFIG = frozenset(('stale_timeout', 'lockstep', 'timing_record_path', 'autostart')) | \
    wheels_glue.CONTROLLER_NAMES
# Control periods of transport delay the guard assumes in real time when guard_delay = -1:
# the estimator's timer phase against the plant's (< 1) plus publish latency (< 1).
REALTIME_GUARD_DELAY = 2

SPECS = [
    Spec('t_f', _D['t_f'], 'Prescribed convergence time t_f (s) of Eq. 10; > 0',
         range=(0.0, INF)),
    Spec('lambda', _D['lambda'],
         'Exponent lambda of the Lyapunov function (Eq. 13), dimensionless, > 0; lambda = 8 '
         'gives complete disturbance rejection', range=(0.0, INF)),
    Spec('k', _D['k'], 'Convergence gain k (1/s) of Eq. 18, > 0', range=(0.0, INF)),
    Spec('kappa', _D['kappa'],
         'Gain cap of Eq. 52: mu stops growing at t = kappa t_f, i.e. mu <= 1/(1 - kappa); '
         'in (0, 1)', range=(0.0, 1.0)),
    inertia_spec(_D['inertia'], 'the controller assumes'),
    Spec('mode', _D['mode'],
         'Control law: regulate (Eq. 35, to sigma = 0), track (Eq. 51, follows the '
         'reference topics), pd (PD baseline with pd_K, pd_P)', choices=MODES),
    Spec('mu_cap', _D['mu_cap'],
         'How mu is capped: kappa (Eq. 52 only) or fft (also frozen when the FFT of '
         '|omega| shows noise dominating, Fig. 4)', choices=MU_CAPS),
    Spec('fft_window', _D['fft_window'],
         'FFT heuristic: window length (samples of |omega|)', range=(8, 65536)),
    Spec('fft_split_hz', _D['fft_split_hz'],
         'FFT heuristic: frequency (Hz) separating signal (below) from noise (above); '
         'below the Nyquist frequency 1/(2 control_period)', range=(0.0, INF)),
    control_period_spec(_D['control_period'], 'the sample time the FFT heuristic and the '
                        'sampled-data guard assume'),
    Spec('guard', _D['guard'],
         'Cap mu at the sampled-data stability limit of the control period'),
    Spec('guard_margin', _D['guard_margin'],
         'Guard: fractional margin below the critical mu (dimensionless), in [0, 1)',
         range=(0.0, 1.0)),
    Spec('guard_delay', -1,
         'Guard: transport delay (whole control periods) between a state sample and its '
         'torque that the stability limit on mu assumes; -1 = auto: 0 in lockstep, 2 in '
         'real time (estimator timer phase + latency)', range=(-1, 50)),
    Spec('torque_limit', _D['torque_limit'],
         'Saturation of |u| (N m, on the vector norm); 0 = no limit', range=(0.0, INF)),
    Spec('pd_K', _D['pd_K'], 'PD mode: attitude gain K (N m per unit MRP)',
         range=(0.0, INF)),
    Spec('pd_P', _D['pd_P'], 'PD mode: rate gain P (N m s/rad)', range=(0.0, INF)),
    Spec('pd_handover', False,
         'Switch to the PD law (pd_K, pd_P) for good once in the residual set: at maneuver '
         "time kappa t_f or when the FFT heuristic fires (the paper's Practical "
         'Considerations); status handover_time'),
    Spec('disturbance_observer', _D['disturbance_observer'],
         'Estimate the disturbance torque with a ZOH-exact momentum observer on the applied '
         'torque and cancel it (docs/CONTROL_LAW.md); the guard covers the loop with it. '
         'Live: switching keeps the maneuver; status disturbance_estimate'),
    Spec('observer_bandwidth', _D['observer_bandwidth'],
         'Disturbance observer bandwidth omega_o (rad/s): its three poles at '
         'exp(-omega_o control_period); in (0, 0.5/control_period]. Live (estimate kept)',
         range=(0.0, INF)),
    Spec('stale_timeout', _D['stale_timeout'],
         'Real time: an estimate older than this (s, node clock) is stale: zero torque, '
         'reported in the status; 0 disables (unused in lockstep: nothing goes stale)',
         range=(0.0, INF)),
    lockstep_spec(_D['lockstep'], 'true: one torque per estimate (track mode: per estimate '
                  '+ reference of the same stamp); false: newest reference, stale '
                  'estimates dropped'),
    timing_record_spec('torque published'),
    autostart_spec(),
] + wheels_glue.controller_specs()


def make_config(v):
    """Return the ControllerConfig of the ROS parameter values; ValueError if invalid."""
    kwargs = {FIELD.get(n, n): val for n, val in v.items() if n not in NOT_CONFIG}
    if kwargs.get('guard_delay', 0) < 0:        # auto: lockstep has no transport delay
        kwargs['guard_delay'] = 0 if v.get('lockstep', True) else REALTIME_GUARD_DELAY
    cfg = ControllerConfig(**kwargs)
    cfg.validate()
    return cfg


def _build(v):
    """Check the values on set: build the ControllerConfig and the wheel array (ValueError)."""
    if 'wheel_axes' in v and wheels_glue.array_of(v) is not None and \
            v.get('disturbance_observer'):
        raise ValueError(OBSERVER_WITH_WHEELS)  # as the headless wheel loop refuses it
    return make_config(v)


def _json_safe(v):
    """JSON has no inf/nan: non-finite numbers become null."""
    if isinstance(v, float):
        return v if math.isfinite(v) else None
    if isinstance(v, dict):
        return {k: _json_safe(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_json_safe(x) for x in v]
    return v


# Topics of the node (name as created, type, pub/sub, QoS profile in nodes/qos.py or
# (lockstep, real time) profiles, when, meaning); test_reference_doc.py checks them
# against the live node, docs/REFERENCE.md is generated from them.
TOPICS = (
    ('estimate/attitude', 'geometry_msgs/msg/QuaternionStamped', 'sub',
     ('INPUT', 'SENSOR_INPUT'), '',
     'estimated attitude of the body w.r.t. the inertial frame'),
    ('estimate/angular_velocity', 'geometry_msgs/msg/Vector3Stamped', 'sub',
     ('INPUT', 'SENSOR_INPUT'), '',
     'estimated body rate (rad/s)'),
    ('reference/attitude', 'geometry_msgs/msg/QuaternionStamped', 'sub', 'INPUT', '',
     'desired attitude (track mode)'),
    ('reference/angular_velocity', 'geometry_msgs/msg/Vector3Stamped', 'sub', 'INPUT', '',
     'desired rate (rad/s, desired frame; track mode)'),
    ('reference/angular_acceleration', 'geometry_msgs/msg/Vector3Stamped', 'sub', 'INPUT',
     '', 'desired angular acceleration (rad/s^2, desired frame; track mode)'),
    ('cmd/torque', 'geometry_msgs/msg/Vector3Stamped', 'pub', 'LOOP', '',
     'control torque u (N m, body frame), stamped with its estimate'),
    ('wheels/state', 'sensor_msgs/msg/JointState', 'sub', ('INPUT', 'SENSOR_INPUT'),
     'wheels', 'wheel speeds (velocity, rad/s) for the wheel momentum h_w of the law'),
    ('cmd/wheel_torque', 'sensor_msgs/msg/JointState', 'pub', 'LOOP', 'wheels',
     'effort = wheel motor torques (N m) allocated from u, stamped with its estimate'),
    ('~/status', 'std_msgs/msg/String', 'pub', 'MONITOR', '',
     'one JSON object per control update (mu, t_go, V, cap reason, counters)'),
    # the plottable signals (nodes/signals.py), published while subscribed
    ('~/mu', 'std_msgs/msg/Float64', 'pub', 'MONITOR', '',
     'gain schedule mu(t) (Eq. 10, capped per Eq. 52 / guard / FFT)'),
    ('~/mu_dot', 'std_msgs/msg/Float64', 'pub', 'MONITOR', '', 'd mu / dt (1/s)'),
    ('~/t_go', 'std_msgs/msg/Float64', 'pub', 'MONITOR', '',
     't_f - maneuver time (s; negative after t_f)'),
    ('~/lyapunov', 'std_msgs/msg/Float64', 'pub', 'MONITOR', '', 'V of Eq. 31'),
    ('~/attitude_error_norm', 'std_msgs/msg/Float64', 'pub', 'MONITOR', '',
     '|delta sigma| (MRP)'),
    ('~/rate_error_norm', 'std_msgs/msg/Float64', 'pub', 'MONITOR', '',
     '|delta omega| (rad/s)'),
    ('~/torque_norm', 'std_msgs/msg/Float64', 'pub', 'MONITOR', '',
     '|u| of the torque published (N m)'),
    ('~/saturated', 'std_msgs/msg/Bool', 'pub', 'MONITOR', '',
     '|u| was limited to torque_limit'),
    ('~/mu_capped', 'std_msgs/msg/Bool', 'pub', 'MONITOR', '', 'mu has stopped growing'),
    ('~/attitude_error', 'geometry_msgs/msg/Vector3Stamped', 'pub', 'MONITOR', '',
     "delta sigma (MRP, body frame), the estimate's stamp"),
    ('~/rate_error', 'geometry_msgs/msg/Vector3Stamped', 'pub', 'MONITOR', '',
     "delta omega (rad/s, body frame), the estimate's stamp"),
    ('~/cap_reason', 'std_msgs/msg/String', 'pub', 'signals.ON_CHANGE_QOS', '',
     "why mu is capped: kappa, guard, fft ('' after a re-arm); on change only"),
    ('/diagnostics', 'diagnostic_msgs/msg/DiagnosticArray', 'pub', 'MONITOR', '',
     'level, message and counters, 1 Hz wall time'),
    # rcl_lifecycle's own (rmw default QoS = MONITOR), in every lifecycle state
    ('~/transition_event', 'lifecycle_msgs/msg/TransitionEvent', 'pub', 'MONITOR', '',
     'each lifecycle transition (start, goal state), as `ros2 lifecycle` shows them'),
)


class Controller(ManagedNode):
    """
    A managed node (:mod:`.lifecycle`): commands torque only while active.

    kwargs go to rclpy.node.Node (context, parameter_overrides, cli_args, ...).
    """

    def __init__(self, **kwargs):
        super().__init__('controller', **node_options(kwargs))
        self._params = ParamGlue(self, SPECS, _build, self._apply)
        self.config = make_config(self._params.values)
        # an in-process observer of every control update, called with (stamp ns,
        # ControlOutput) after the torque is published (sim's summary), or None
        self.update_hook = None
        self._commanded = False         # active since the last configure
        self.autostart()

    def configure_node(self):
        """Configure: build the core controller, create the topics, services, timers."""
        v = self._params.values
        reason = self._params.check(v)
        if reason:
            raise ValueError(reason)
        self.config = make_config(v)
        self._commanded = False
        self._ctrl = FiniteTimeController(self.config)
        self._lockstep = v['lockstep']
        self._h = v['control_period']
        self._h_ns = period_ns(self._h)
        self._arm_pending = 'first estimate'
        self._armed_ns = None           # stamp (ns) of the current maneuver's t = 0
        self.armed_at = None            # the same in seconds
        self.last_output = None
        self.counters = {'updates': 0, 'repeated': 0, 'out_of_order': 0, 'stale': 0,
                         'bad_input': 0, 'rearms': 0, 'no_reference': 0,
                         'watchdog_zero': 0, 'startup_repeats': 0, 'idle': 0}
        self._last_ns = None
        self._last_torque = None
        self._last_rx = None            # real time: node-clock ns of the last estimate
        self._stale = False
        self._est_pending = {}          # lockstep track: ns -> (sigma, omega)
        self._ref_by_ns = {}            # lockstep track: ns -> reference
        self._ref_latest = None
        self._sat_n = 0                 # saturated / all updates of the current maneuver
        self._upd_n = 0
        # timing of the last 6000 updates: complete estimate -> torque published (steady
        # clock), and (real time) estimate stamp -> torque published (node clock)
        self._rx_mono = None
        self._latency = RollingStats()
        self._sample_age = RollingStats()
        self.timing = TimingRecord(v['timing_record_path'])

        # lockstep: the first torque goes out again to plants matched after it
        self.startup = StartupRepeater(self, self._send_last, self._lockstep)
        self._pub_u = self.startup.create_publisher(Vector3Stamped, 'cmd/torque', qos.LOOP)
        self._torque_msg = Vector3Stamped()
        self._torque_msg.header.frame_id = 'body'
        # its parts, looked up once (the message is filled in place, never replaced)
        self._torque_parts = (self._torque_msg.header.stamp, self._torque_msg.vector)
        # ~/status is serialised only while it has subscribers: their count follows the
        # matched events and is read again from the graph at each (re)arming, as the
        # signals' (a count read per update costs more than the rest of the update's glue)
        self._status_subs = 0
        self._pub_status = self.create_publisher(
            String, '~/status', qos.MONITOR, event_callbacks=PublisherEventCallbacks(
                matched=self._on_status_matched))
        self.signals = ControllerSignals(self)
        # every input message is checked first (NaN/Inf, quaternion norm, stamps)
        self.guard = InputGuard(self, self._h, self._lockstep)
        self.guard.subscribe_synced('estimate', STATE_TOPICS, self._on_estimate,
                                    qos.reader(self._lockstep, sensor=True))
        self.guard.subscribe_synced('reference', REFERENCE_TOPICS, self._on_reference,
                                    qos.reader(self._lockstep))
        # reaction wheels (wheel_axes set): wheels/state in, cmd/wheel_torque out
        wheels = wheels_glue.array_of(v)
        self._wheels = (wheels_glue.ControllerWheels(self, wheels, self._lockstep,
                                                     self._compute, 1)
                        if wheels is not None else None)
        self.create_service(Trigger, '~/start', self._on_start)
        if not self._lockstep:
            # real time only: a timer on the node clock costs the executor work at every
            # /clock message in lockstep, where nothing can go stale
            self.create_timer(0.05, self._watchdog)
        publish_periodically(self, self._diagnostics)

    # -- parameters ---------------------------------------------------------------------
    def _apply(self, v, changed):
        if not self.configured or not (changed - NOT_CONFIG):  # configure reads them
            return
        self.config = make_config(v)
        names = ', '.join(sorted(changed))
        if changed & REARM:
            old, self._ctrl = self._ctrl, FiniteTimeController(self.config)
            self._ctrl.adopt_estimate(old)      # the disturbance did not change
            self._arm_pending = 'parameters ' + names
            self.get_logger().info('parameters changed (%s): the maneuver re-arms from the '
                                   'current state at the next estimate' % names)
        else:                           # read at every sample: no re-arm
            self._ctrl.config = self.config
            if changed & OBSERVER and self._ctrl.retune_observer(self.config):
                self._arm_pending = 'parameters ' + names      # the guard's mu cap moved
            self.get_logger().info('parameters changed (%s)' % names)

    def _on_start(self, request, response):
        self._arm_pending = '~/start'
        response.success = True
        response.message = 'maneuver re-armed: t = 0 at the next estimate'
        return response

    # -- inputs -----------------------------------------------------------------------
    def _on_reference(self, ns, parts):
        try:
            # the components as the guard checked them (finite)
            ref = (to_mrp_t(parts[0][1]), parts[1][1], parts[2][1])
        except ValueError:
            self.counters['bad_input'] += 1
            return
        self._ref_latest = ref
        if self._lockstep:          # kept in any mode, so a switch to 'track' finds it
            self._ref_by_ns[ns] = ref
            self._prune(self._ref_by_ns)
            est = self._est_pending.pop(ns, None)
            if est is not None and self.config.mode == 'track':
                self._compute(ns, est[0], est[1], ref)

    @staticmethod
    def _prune(d, keep=8):
        while len(d) > keep:
            del d[min(d)]

    def _on_estimate(self, ns, parts):
        if not self.active:
            self._idle(ns)
            return
        self._rx_mono = time.monotonic_ns()
        if not self._lockstep:          # the arrival time, for the stale rules
            self._last_rx = self.get_clock().now().nanoseconds
            self.guard.note_clock(self._last_rx)  # the guard then needs no reading of its own
        if self._stale:                 # data is back: a new maneuver from the current state
            self._stale = False
            self._arm_pending = 'estimates resumed after a stale period'
        if self._last_ns is not None:
            if ns == self._last_ns:     # the same sample again: the same torque again
                self.counters['repeated'] += 1
                if self._last_torque is not None:
                    self._pub_u.publish(self._within_limit(self._last_torque))
                    if self._wheels is not None:
                        self._wheels.republish()
                return
            if ns < self._last_ns:
                self.counters['out_of_order'] += 1
                return
        if not self._lockstep and self._params.values['stale_timeout'] > 0.0:
            age = self._last_rx - ns
            if age > self._params.values['stale_timeout'] * 1e9:
                self.counters['stale'] += 1
                return
        try:
            sigma = to_mrp_t(parts[0][1])   # the components as the guard checked them
            omega = parts[1][1]
        except ValueError:
            self.counters['bad_input'] += 1
            return
        if self.config.mode != 'track':
            self._compute(ns, sigma, omega, None)
        elif self._lockstep:
            ref = self._ref_by_ns.get(ns)
            if ref is None:             # wait for the reference of this stamp
                self._est_pending[ns] = (sigma, omega)
                self._prune(self._est_pending)
                return
            self._compute(ns, sigma, omega, ref)
        elif self._ref_latest is None:
            self.counters['no_reference'] += 1
        else:
            self._compute(ns, sigma, omega, self._ref_latest)

    def _within_limit(self, msg):
        """
        Scale a cached torque to the torque limit in force now.

        A cached torque scaled to the torque limit in force now (it may have been
        lowered since the torque was computed).
        """
        v = msg.vector
        u, saturated = saturate_t((v.x, v.y, v.z), self.config.torque_limit)
        if not saturated:
            return msg
        out = Vector3Stamped()
        out.header = msg.header
        vec_to_msg(u, out.vector)
        return out

    def _send_last(self, key):
        """Publish the first torque again (start-up, see :mod:`.startup`)."""
        self.counters['startup_repeats'] += 1
        self._pub_u.publish(self._within_limit(self._last_torque))
        if self._wheels is not None and key in (None, self._wheels.key):
            self._wheels.republish()

    # -- control ------------------------------------------------------------------------
    def _compute(self, ns, sigma, omega, ref):
        h_w = None
        if self._wheels is not None:    # None: waits for the wheel state of this stamp
            h_w = self._wheels.momentum(ns, sigma, omega, ref)
            if h_w is None:
                return
        self._last_ns = ns
        if self._ref_by_ns:
            for old in [s for s in self._ref_by_ns if s < ns]:
                del self._ref_by_ns[old]
        if self._est_pending:
            for old in [s for s in self._est_pending if s <= ns]:
                del self._est_pending[old]
        if self._arm_pending:
            # The core's maneuver time is t - t0; it is given the time since arming,
            # from integer ns (precise even with wall-clock stamps), and armed at 0.
            self._ctrl.arm(0.0)
            self._armed_ns = ns
            self.armed_at = ns_to_sec(ns)
            self.counters['rearms'] += 1
            self._sat_n = self._upd_n = 0
            self.signals.armed()
            self._status_subs = self._pub_status.get_subscription_count()
            self.get_logger().info('maneuver armed at %s (%s)' % (
                time_text(ns, True) if self._lockstep
                else 'tau = 0, ' + time_text(ns, False), self._arm_pending))
            self._arm_pending = None
            if self._wheels is not None:    # one warning if the wheels cannot fly it
                self._wheels.armed(self.config, ns, sigma, omega, ref)
        t = grid_seconds(ns - self._armed_ns, self._h_ns, self._h)
        out = self._ctrl.update_t(t, sigma, omega, ref, h_w)
        msg = self._torque_msg          # filled in place: publish serialises it at once
        stamp, vector = self._torque_parts
        set_stamp(stamp, ns)
        vec_to_msg(out.u, vector)
        self._last_torque = msg
        self.last_output = out
        self.counters['updates'] += 1
        self._upd_n += 1
        self._sat_n += bool(out.saturated)
        self._pub_u.publish(msg)
        if self._wheels is not None:
            self._wheels.publish(ns, out.u)
        self.timing.add(ns)
        if self.startup.active:
            self.startup.sample()
        if self._rx_mono is not None:
            self._latency.add(time.monotonic_ns() - self._rx_mono)
            if not self._lockstep:
                self._sample_age.add(self.get_clock().now().nanoseconds - ns)
        self.signals.publish(ns, out)
        if self.update_hook is not None:
            self.update_hook(ns, out)
        if self._status_subs:
            self._publish_status(ns_to_sec(ns), out)

    def status(self, t=None, out=None):
        """Return the status dict (also published as JSON on ~/status)."""
        out = out if out is not None else self.last_output
        d = {'t': t, 'armed_at': self.armed_at, 'stale': self._stale,
             'lifecycle': self.lifecycle_state,
             'mode': self.config.mode, 'mu_cap': self.config.mu_cap,
             # |u| limit on the vector norm (0 = none); saturated time and fraction of
             # the control updates of the current maneuver
             'torque_limit': self.config.torque_limit,
             'saturation_time': self._sat_n * self._h,
             'saturation_duty': self._sat_n / self._upd_n if self._upd_n else 0.0,
             'stale_timeout': self._params.values['stale_timeout'],
             'inputs': self.guard.summary()}
        if out is not None:
            d.update({
                'maneuver_time': float(out.tau), 'law': out.mode,
                'mu': float(out.mu), 'mu_dot': float(out.mu_dot), 't_go': float(out.t_go),
                'V': float(out.V), 'mu_capped': bool(out.mu_capped),
                'cap_reason': out.cap_reason, 'mu_limit': float(out.mu_limit),
                'u': [float(x) for x in out.u], 'u_norm': out.u_norm,
                'saturated': bool(out.saturated), 'valid': bool(out.valid),
                'delta_sigma_norm': out.delta_sigma_norm,
                'delta_omega_norm': out.delta_omega_norm,
            })
        core = self._ctrl.status()
        d['fft_time'] = core['fft_time']
        d['handover_time'] = core['handover_time']
        d['guard_mu_cap'] = core['guard_mu_cap']
        d['kappa_mu_cap'] = core['kappa_mu_cap']
        est = core['disturbance_estimate']      # N m, body frame; None: no observer
        d['disturbance_estimate'] = None if est is None else [float(x) for x in est]
        d['counters'] = dict(self.counters, saturated=core['saturated'],
                             invalid=core['invalid'])
        if self._wheels is not None:
            d['wheels'] = self._wheels.status()
        return d

    def _publish_status(self, t, out):
        self._pub_status.publish(String(data=json.dumps(_json_safe(self.status(t, out)),
                                                        allow_nan=False)))

    def _on_status_matched(self, info):
        self._status_subs = info.current_count

    def _watchdog(self):
        timeout = self._params.values['stale_timeout']
        if timeout <= 0.0 or self._last_rx is None or self._stale or not self.active:
            return
        now = self.get_clock().now().nanoseconds
        if now <= 0:                    # sim time before this node's first /clock
            return
        if self._last_rx <= 0:          # an estimate came in before the first /clock: its
            self._last_rx = now         # age is unknown, so count it from now
            return
        if now - self._last_rx <= timeout * 1e9:
            return
        self._stale = True
        self.counters['watchdog_zero'] += 1
        stamp = self._publish_zero(now)
        text = ('STALE: no estimate for %.3g s: zero torque published; the maneuver '
                're-arms when estimates resume' % timeout)
        # no plant listening any more (the end of a run): not a fault of the loop. One
        # call site per severity: rclpy refuses (ValueError) a call site whose severity
        # changes from one call to the next.
        if self._pub_u.get_subscription_count():
            self.get_logger().warning(text, throttle_duration_sec=5.0)
        else:
            self.get_logger().info(text, throttle_duration_sec=5.0)
        if self._pub_status.get_subscription_count():
            st = self.status(ns_to_sec(stamp))
            st.update(u=[0.0, 0.0, 0.0], u_norm=0.0, saturated=False)
            self._pub_status.publish(String(data=json.dumps(_json_safe(st),
                                                            allow_nan=False)))

    def _diagnostics(self):
        st = self.status(ns_to_sec(self._last_ns) if self._last_ns is not None else None)
        values = {k: v for k, v in st.items()
                  if k not in ('counters', 'u', 'inputs', 'wheels')}
        values.update(st['counters'])
        if 'wheels' in st:
            values.update({k: v for k, v in st['wheels'].items() if k != 'wheel_torque'})
        inputs, recent = self.guard.diagnostic_values()
        values.update(inputs)
        values.update(self._latency.values('latency'))
        values.update(self._sample_age.values('sample_to_torque'))
        if self._stale:
            return WARN, 'STALE: no estimate for stale_timeout, zero torque', values
        if recent:
            return WARN, 'rejected %d malformed inputs in the last period' % recent, values
        if self.last_output is None:
            return OK, 'waiting for estimates', values
        return OK, ('mu capped (%s)' % st['cap_reason'] if st.get('mu_capped')
                    else 'mu growing'), values

    # -- lifecycle (see .lifecycle; what inactive means: docs/LOOP.md, "Lifecycle") --------
    def activate_node(self):
        """Command again: the maneuver re-arms from the current state at the next estimate."""
        self._commanded = True
        self._arm_pending = self._arm_pending or 'activated'
        self._stale = False
        self._last_rx = None            # real time: no stale verdict on the inactive time
        if not self._autostarting:
            self.get_logger().info('active: commanding; the maneuver re-arms at the next '
                                   'estimate')

    def deactivate_node(self):
        """Zero torque once; then no control law runs (lockstep: zero answers, _idle)."""
        if self._lockstep:              # the plant takes a torque for its current state only
            pending = max(self._est_pending) if self._est_pending else None
            self._est_pending.clear()
            if pending is not None:
                self._idle(pending)
        elif self.context.ok():
            self._publish_zero(self.get_clock().now().nanoseconds)
        text = 'inactive: zero torque, no control law runs%s' % (
            ' (every estimate is answered with zero torque)' if self._lockstep else '')
        if self.shutting_down:          # one call site per severity (see _watchdog)
            self.get_logger().debug(text)
        else:
            self.get_logger().info(text)

    def _idle(self, ns):
        """
        Answer an estimate while inactive: zero torque in lockstep, nothing in real time.

        Lockstep answers only once the controller has been active since it was configured
        (a loop under a supervisor waits at t = 0 until the first activation).
        """
        if not (self._lockstep and self._commanded):
            return
        if self._last_ns is not None and ns <= self._last_ns:
            if ns == self._last_ns and self._last_torque is not None:
                self.counters['repeated'] += 1
                self._pub_u.publish(self._last_torque)
                if self._wheels is not None:
                    self._wheels.republish()
            return
        stamp, vector = self._torque_parts
        set_stamp(stamp, ns)
        vec_to_msg((0.0, 0.0, 0.0), vector)
        self._last_ns = ns
        self._last_torque = self._torque_msg
        self.counters['idle'] += 1
        self._pub_u.publish(self._torque_msg)
        if self._wheels is not None:    # the wheeled plant steps on cmd/wheel_torque
            self._wheels.publish_zero(ns)

    def _publish_zero(self, now):
        """Real time: publish zero torque in the estimates' time base; return its stamp."""
        msg = Vector3Stamped()
        # the last estimate's stamp + the time since then (the plant rejects a torque
        # older than the last one it accepted)
        stamp = now if self._last_ns is None or self._last_rx is None else \
            self._last_ns + (now - self._last_rx)
        msg.header.stamp = ns_to_stamp(stamp)
        msg.header.frame_id = 'body'
        self._pub_u.publish(msg)
        self._last_torque = msg
        if self._wheels is not None:
            self._wheels.publish_zero(stamp)
        return stamp

    def release_node(self):
        """Cleanup / shutdown: write the timing record."""
        self.timing.write()


def main(args=None):
    return run([Controller], args)


if __name__ == '__main__':
    import sys
    sys.exit(main())

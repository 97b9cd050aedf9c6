"""
``estimator``: the on-board state estimate the controller sees.

Subscribes truth/attitude + truth/angular_velocity (paired by stamp) and publishes
estimate/attitude (QuaternionStamped) + estimate/angular_velocity (Vector3Stamped),
stamped with the truth stamp they estimate.

mode 'noise' (the paper's Fig. 4 model): the truth corrupted by the core's noise model,
attitude_noise_std (rad per axis, a small error rotation per sample) and
rate_noise_std (rad/s per axis), reproducible from ``seed`` (one draw of six normals per
sample). With both at 0 the measurement is perfect. Either way the truth quaternion is
decoded to an MRP, estimated, and encoded again, exactly as the headless simulator does.

Other estimators plug in with :func:`register_backend`: a factory taking the node's
parameter dict and returning an object with ``estimate_t(t, sigma, omega) -> (sigma_est,
omega_est)`` (tuples; called once per truth sample; t in s since the first sample, on
the grid of period 1/rate_hz: i * h as in the headless simulator), plus the extra
:class:`~.params.Spec` rows it needs (declared by the node for every registered
backend). The online estimators of :mod:`attitude_ftc.estimators` (e.g. the MEKF) have
exactly that interface.

lockstep = true: exactly one estimate per truth sample, immediately, stamped with the
truth stamp (a repeated truth stamp gets the same estimate again, older stamps are
ignored). The first estimate also goes out again to subscriptions matched after it was
published, until the next truth sample (``startup_repeats``, see :mod:`.startup`).

lockstep = false (real time): the node is the sensor's sample clock. A timer at rate_hz
samples the plant's output, i.e. the newest truth sample (held between plant steps),
and publishes its estimate stamped with the sample time (the node clock at the tick),
so every period yields exactly one new estimate whatever the phase between the plant's
timer and this one. The sample clock is phase-locked to the plant: it starts half a
period after the 11th truth arrival, and restarts there (``realigned``) when 10 ticks in
a row find the newest truth less than a quarter or more than three quarters of a period
old (a restarted plant, or a plant stepping at another rate), so a tick does not race the
truth delivery. How old the sampled truth was (sample time - truth stamp) is in
/diagnostics (``truth_age_*``), with ``truth_repeats``: ticks that found the same plant
state as the tick before (a plant stepping slower than rate_hz, or late). A tick
publishes nothing while there is no truth yet (``idle_ticks``) or when the newest truth
arrived more than ``truth_timeout`` ago (``truth_timeouts``: the plant is gone, so the
controller's stale watchdog takes over). ``missed_ticks`` counts the timer periods rcl
skipped because a callback came more than a period late (a late tick that still ran is
jitter, in ``timer_jitter_*``).
"""
import time

from geometry_msgs.msg import QuaternionStamped, Vector3Stamped
from rclpy.node import Node

from . import qos
from .conversions import grid_seconds, period_ns, set_stamp, sigma_to_quat_msg, vec_to_msg
from .defaults import DEFAULTS
from .diagnostics import OK, publish_periodically, RollingStats, TimingRecord, WARN
from .entry import run
from .input_guard import InputGuard
from .params import INF, lockstep_spec, node_options, ParamGlue, Spec, timing_record_spec
from .startup import StartupRepeater
from .sync import STATE_TOPICS
from ..estimators import MekfEstimator, PaperNoiseEstimator
from ..mekf import MekfConfig
from ..quaternion import to_mrp_t
from ..sensors import GyroConfig, StarTrackerConfig

_D = DEFAULTS['estimator']
# Real time: realign the sample clock after this many ticks in a row that found the
# newest truth outside [1/4, 3/4] of a period old (since its arrival).
ALIGN_AFTER = 10


def skipped_periods(previous_next_call_ns, next_call_ns, period_ns):
    """
    Return the timer periods skipped between two ticks.

    Timer periods skipped between two ticks, from the timer's next call times after
    each: rcl moves a timer's next call time on by whole periods and skips the periods a
    callback more than one period late has missed; a tick that came late but ran moved
    it by one period (that is jitter, not a skipped period).
    """
    return max(0, round((next_call_ns - previous_next_call_ns) / period_ns) - 1)


def off_phase(since_arrival_ns, truth_interval_ns, period_ns):
    """
    Return True if a tick is out of phase with the truth arrivals.

    True if a tick ``since_arrival_ns`` after the newest truth arrival is outside
    [1/4, 3/4] of a period of it (the sample clock should sample half a period after
    each truth); never for a plant stepping faster (truth interval <= 3/4 period), for
    which any phase is fine.
    """
    p = period_ns
    return truth_interval_ns > 3 * p // 4 and (since_arrival_ns < p // 4
                                               or since_arrival_ns > 3 * p // 4)


def _noise_backend(v):
    """Return the paper's noise model (the core object the headless simulator uses)."""
    return PaperNoiseEstimator(v['attitude_noise_std'], v['rate_noise_std'], v['seed'])


def _mekf_backend(v):
    """Return a simulated star tracker + gyro fused by the MEKF (attitude_ftc.estimators)."""
    w = v['mekf_star_dropout_windows']
    if len(w) % 2:
        raise ValueError('mekf_star_dropout_windows needs pairs [t0, t1, t0, t1, ...] (s)')
    windows = tuple((w[i], w[i + 1]) for i in range(0, len(w), 2))
    if any(not (a <= b) for a, b in windows):
        raise ValueError('mekf_star_dropout_windows: each window needs t0 <= t1 (s)')
    windows = tuple((a, b) for a, b in windows if a < b)     # [t0, t0) is empty
    star = StarTrackerConfig(rate_hz=v['mekf_star_rate_hz'],
                             sigma_arcsec=v['mekf_star_std_arcsec'],
                             dropout_windows=windows,
                             dropout_probability=v['mekf_star_dropout_probability'])
    gyro = GyroConfig(rate_hz=v['rate_hz'], arw_deg_rt_h=v['mekf_gyro_arw_deg_rt_h'],
                      rrw_deg_h_rt_h=v['mekf_gyro_rrw_deg_h_rt_h'],
                      initial_bias_deg_h=tuple(v['mekf_gyro_bias_deg_h']),
                      range_deg_s=v['mekf_gyro_range_deg_s'])
    mekf = MekfConfig.from_sensors(
        star, gyro, gate_false_alarm=v['mekf_gate_false_alarm'],
        gyro_gate_false_alarm=v['mekf_gyro_gate_false_alarm'],
        rate_accel_sigma=v['mekf_rate_accel_sigma'],
        rate_prior_sigma=v['mekf_rate_prior_sigma'], acquire=v['mekf_acquire'],
        acquire_fixes=v['mekf_acquire_fixes'], lost_lock_after=v['mekf_lost_lock_after'])
    return MekfEstimator(star, gyro, seed=v['seed'], mekf=mekf)


# defaults: the core's sensor and filter configurations
_STAR, _GYRO, _MEKF = StarTrackerConfig(), GyroConfig(), MekfConfig()
_MEKF_SPECS = (
    Spec('mekf_star_rate_hz', float(_STAR.rate_hz), 'mekf mode: star-tracker update rate '
         '(Hz); rate_hz / mekf_star_rate_hz must be a whole number (a commercial tracker: '
         '1-10 Hz)', range=(1e-3, 1e6)),
    Spec('mekf_star_std_arcsec', float(_STAR.sigma_arcsec), 'mekf mode: star-tracker '
         'attitude noise, 1-sigma per axis (arcsec); the paper: 2 arcsec',
         range=(1e-6, 3600.0)),
    Spec('mekf_star_dropout_probability', float(_STAR.dropout_probability), 'mekf mode: '
         'probability that a star-tracker sample is lost (dimensionless)', range=(0.0, 1.0)),
    Spec('mekf_star_dropout_windows', (0.0, 0.0), 'mekf mode: star-tracker outages as '
         'pairs [t0, t1, ...] (s since the first sample), no output in [t0, t1); the '
         'default [0, 0] is an empty window (no outage)'),
    Spec('mekf_gyro_arw_deg_rt_h', float(_GYRO.arw_deg_rt_h), 'mekf mode: gyro angle '
         'random walk (deg/sqrt(h)); navigation grade 0.001-0.005', range=(0.0, 100.0)),
    Spec('mekf_gyro_rrw_deg_h_rt_h', float(_GYRO.rrw_deg_h_rt_h), 'mekf mode: gyro rate '
         '(bias) random walk (deg/h/sqrt(h))', range=(0.0, 100.0)),
    Spec('mekf_gyro_bias_deg_h', tuple(float(b) for b in _GYRO.initial_bias_deg_h),
         'mekf mode: constant initial gyro bias (deg/h, body frame) that the filter has '
         'to estimate', length=3),
    Spec('mekf_gyro_range_deg_s', float(_GYRO.range_deg_s), 'mekf mode: gyro measurement '
         'range per axis (deg/s): the simulated gyro clips there and the filter takes a '
         'reading at the range as saturated (not used)', range=(1e-6, 1e6)),
    Spec('mekf_gate_false_alarm', float(_MEKF.gate_false_alarm), 'mekf mode: probability '
         'that a correct star fix is gated out (chi-square(3) test of its innovation), '
         'and of the test that consecutive fixes agree through the gyro (dimensionless)',
         range=(1e-15, 0.5)),
    Spec('mekf_gyro_gate_false_alarm', float(_MEKF.gyro_gate_false_alarm), 'mekf mode: '
         'probability that a gyro sample that follows the rate model has an axis rejected '
         'by the rate innovation test (per sample, dimensionless)', range=(1e-15, 0.5)),
    Spec('mekf_rate_accel_sigma', float(_MEKF.rate_accel_sigma), 'mekf mode: 1-sigma '
         'angular acceleration of the body (rad/s^2, its torque / inertia authority) for '
         'the gyro rate innovation test and the replacement of rejected readings; the '
         "default covers the paper's Fig. 4 loop (0.95 rad/s^2)", range=(0.0, 1e6)),
    Spec('mekf_rate_prior_sigma', float(_MEKF.rate_prior_sigma), 'mekf mode: 1-sigma body '
         'rate (rad/s) assumed on an axis before its first good gyro reading',
         range=(1e-9, 1e6)),
    Spec('mekf_acquire', bool(_MEKF.acquire), 'mekf mode: take the attitude from the star '
         'tracker once mekf_acquire_fixes consecutive fixes agree through the gyro (false: '
         'update the initial estimate normally)'),
    Spec('mekf_acquire_fixes', int(_MEKF.acquire_fixes), 'mekf mode: consecutive fixes '
         'that must agree through the gyro before the attitude is taken from them (1: the '
         'first fix, unchecked)', range=(1, 1000)),
    Spec('mekf_lost_lock_after', float(_MEKF.lost_lock_after), 'mekf mode: lost lock (s): '
         'when gated fixes have agreed with each other through the gyro for this long, '
         'reset the attitude to the newest fix; the bias too (to its prior) unless the '
         'recent fixes agree through the gyro at the bias estimate; 0 disables',
         range=(0.0, 1e6)),
)

# mode name -> (factory(values) -> backend, extra parameter specs)
BACKENDS = {'noise': (_noise_backend, ()), 'mekf': (_mekf_backend, _MEKF_SPECS)}


def register_backend(name, factory, specs=()):
    """Make ``mode: <name>`` available (call before the node is created)."""
    BACKENDS[name] = (factory, tuple(specs))


def _specs():
    return [
        Spec('mode', _D['mode'],
             'Estimator: "noise" = truth + measurement noise (Fig. 4 model); "mekf" = '
             'simulated star tracker + gyro fused by a multiplicative EKF'),
        Spec('rate_hz', _D['rate_hz'],
             'Estimator rate (Hz): the real-time publication rate and the sample grid '
             '(period 1/rate_hz) of the times given to the estimator; lockstep publishes '
             'one estimate per truth sample. Start-up only', range=(1e-3, 1e6),
             read_only=True),
        Spec('attitude_noise_std', _D['attitude_noise_std'],
             'Star tracker attitude noise: per-axis standard deviation of the small error '
             'rotation (rad); the paper uses 2 arcsec = 9.7e-6 rad', range=(0.0, INF)),
        Spec('rate_noise_std', _D['rate_noise_std'],
             'Gyro rate noise, standard deviation per axis (rad/s); the paper uses 0.002',
             range=(0.0, INF)),
        Spec('seed', _D['seed'], 'Seed of the noise generator (reproducible runs)',
             range=(0, 2 ** 63 - 1)),
        lockstep_spec(_D['lockstep'], 'true: one estimate per truth sample (sim time, plant '
                      'owns time); false: timer at rate_hz samples the newest truth, '
                      'estimates stamped with the sample time'),
        Spec('truth_timeout', 0.1,
             'Real time: a tick publishes no estimate when the newest truth arrived longer '
             'ago than this (s, steady clock; the plant is gone), counted as truth_timeouts',
             range=(1e-3, INF)),
        timing_record_spec('estimate published'),
    ] + [spec for _, extra in BACKENDS.values() for spec in extra]


# Topics of the node (name as created, type, pub/sub, QoS profile in nodes/qos.py or
# (lockstep, real time) profiles, when, meaning); test_reference_doc.py checks them
# against the live node, docs/REFERENCE.md is generated from them.
TOPICS = (
    ('truth/attitude', 'geometry_msgs/msg/QuaternionStamped', 'sub',
     ('INPUT', 'SENSOR_INPUT'), '',
     "the plant's true attitude"),
    ('truth/angular_velocity', 'geometry_msgs/msg/Vector3Stamped', 'sub',
     ('INPUT', 'SENSOR_INPUT'), '',
     "the plant's true body rate (rad/s)"),
    ('estimate/attitude', 'geometry_msgs/msg/QuaternionStamped', 'pub', 'LOOP', '',
     'estimated attitude, stamped with the sample time'),
    ('estimate/angular_velocity', 'geometry_msgs/msg/Vector3Stamped', 'pub', 'LOOP', '',
     'estimated body rate (rad/s, body frame)'),
    ('/diagnostics', 'diagnostic_msgs/msg/DiagnosticArray', 'pub', 'MONITOR', '',
     'level, message and counters, 1 Hz wall time'),
)


class Estimator(Node):
    """kwargs go to rclpy.node.Node (context, parameter_overrides, cli_args, ...)."""

    def __init__(self, **kwargs):
        super().__init__('estimator', **node_options(kwargs))
        specs = _specs()
        self._params = ParamGlue(self, specs, self._build, self._apply,
                                 extra_constraints={'mode': 'one of: ' + ', '.join(BACKENDS)})
        v = self._params.values
        self._backend = self._build(v)
        self._lockstep = v['lockstep']
        self._h = 1.0 / v['rate_hz']
        self._h_ns = period_ns(self._h)
        self._t0_ns = None
        self.counters = {'estimates': 0, 'repeated': 0, 'out_of_order': 0, 'bad_truth': 0,
                         'idle_ticks': 0, 'truth_repeats': 0, 'truth_timeouts': 0,
                         'missed_ticks': 0, 'realigned': 0, 'startup_repeats': 0}
        self._last_ns = None            # stamp of the last estimate
        self._cache = None              # (att, rate) messages of the last estimate
        self._msgs = att, rate = (QuaternionStamped(), Vector3Stamped())
        # their parts, looked up once (the messages are filled in place, never replaced);
        # the pair shares one stamp object (publish serialises each message at once)
        rate.header.stamp = att.header.stamp
        self._out = (att.header, rate.header, att.header.stamp, att.quaternion, rate.vector)
        self._frames = ['', '']         # frame ids of the published pair
        # real time: newest truth (stamp ns, parts, monotonic arrival ns), the truth stamp
        # sampled by the last tick, the timer's last tick (monotonic ns), and statistics
        self._latest = None
        self._sampled_ns = None
        self._truth_dt = 0              # real time: interval of the last truth arrivals
        self._truths = 0                # real time: truth samples received
        self._tick_ns = None
        self._next_call = None          # real time: the timer's next call (node clock ns)
        self._tick_jitter = RollingStats()
        self._truth_age = RollingStats()
        self.timing = TimingRecord(v['timing_record_path'])
        # lockstep: the first estimate goes out again to controllers matched after it
        self.startup = StartupRepeater(self, self._send_cache, self._lockstep)
        pub = self.startup.create_publisher
        self._pub_att = pub(QuaternionStamped, 'estimate/attitude', qos.LOOP)
        self._pub_rate = pub(Vector3Stamped, 'estimate/angular_velocity', qos.LOOP)
        # every truth message is checked first (NaN/Inf, quaternion norm, stamps)
        self.guard = InputGuard(self, self._h, self._lockstep)
        # lockstep: each truth pair is estimated as it completes; real time: kept for the
        # sampling timer
        self.guard.subscribe_synced('truth', STATE_TOPICS,
                                    self._process if self._lockstep else self._on_truth,
                                    qos.reader(self._lockstep, sensor=True))
        self._truth_timeout_ns = int(v['truth_timeout'] * 1e9)
        self._misaligned = 0
        self._align_pending = False
        if not self._lockstep:
            self._timer = self.create_timer(self._h, self._on_tick)
            self._aligner = None
            self._align_pending = True          # align to the truth arrivals once
        publish_periodically(self, self._diagnostics)

    # -- parameters ---------------------------------------------------------------------
    @staticmethod
    def _build(v):
        entry = BACKENDS.get(v['mode'])
        if entry is None:
            raise ValueError('mode must be one of %s, got %r' % (', '.join(BACKENDS),
                                                                 v['mode']))
        return entry[0](v)

    def _apply(self, v, changed):
        self._truth_timeout_ns = int(v['truth_timeout'] * 1e9)
        if changed & ({'mode', 'attitude_noise_std', 'rate_noise_std', 'seed'}
                      | {spec.name for spec in _MEKF_SPECS}):
            self._backend = self._build(v)
            self.get_logger().info('estimator reset (mode %s)' % v['mode'])

    # -- loop ---------------------------------------------------------------------------
    def _on_truth(self, ns, parts):
        """Keep the newest truth for the next tick (real time)."""
        now = time.monotonic_ns()
        if self._latest is not None:
            self._truth_dt = now - self._latest[2]
        self._latest = (ns, parts, now)
        self._truths += 1
        # (not on the very first arrivals: they are late while the processes start)
        if self._align_pending and self._truths > ALIGN_AFTER and self._aligner is None:
            # sample half a period after this arrival from now on: a one-shot timer
            # restarts the periodic one then (rcl timers keep the phase of their start)
            self._aligner = self.create_timer(0.5 * self._h, self._on_align)

    def _on_align(self):
        self._aligner.cancel()
        self.destroy_timer(self._aligner)
        self._aligner = None
        self._timer.cancel()
        self.destroy_timer(self._timer)
        self._timer = self.create_timer(self._h, self._on_tick)
        self.counters['realigned'] += 1
        self._misaligned = 0
        self._align_pending = False
        self._tick_ns = None                # this tick's interval is not a timer period
        self._next_call = None
        self._on_tick()

    def _on_tick(self):
        """
        Sample the newest truth now and publish its estimate (real time).

        Real time: sample the newest truth now; the estimate is stamped with the
        sample time (node clock).
        """
        now = time.monotonic_ns()              # the timer's own period, for diagnostics
        stamp = self.get_clock().now().nanoseconds
        p = self._h_ns
        if self._tick_ns is not None:
            self._tick_jitter.add(abs(now - self._tick_ns - p))
        self._tick_ns = now
        # rcl moves a timer's next call time on by whole periods and skips the periods a
        # callback more than one period late has missed: count those (a late tick that
        # still ran is jitter, not a missed period)
        until = self._timer.time_until_next_call()
        if until is not None:
            next_call = stamp + until
            if self._next_call is not None:
                self.counters['missed_ticks'] += skipped_periods(self._next_call,
                                                                 next_call, p)
            self._next_call = next_call
        if self._latest is None:
            self.counters['idle_ticks'] += 1
            return
        truth_ns, parts, arrived = self._latest
        if now - arrived > self._truth_timeout_ns:
            self.counters['truth_timeouts'] += 1
            return
        # phase: the newest truth should have arrived about half a period ago; after
        # ALIGN_AFTER ticks in a row outside [h/4, 3h/4] the sample clock is realigned
        if off_phase(now - arrived, self._truth_dt, p):
            self._misaligned += 1
            if self._misaligned >= ALIGN_AFTER:
                self._align_pending = True
        else:
            self._misaligned = 0
        if truth_ns == self._sampled_ns:
            self.counters['truth_repeats'] += 1
        self._sampled_ns = truth_ns
        self._truth_age.add(stamp - truth_ns)
        self._process(stamp, parts)

    def _process(self, ns, parts):
        """Estimate the truth ``parts`` and publish it stamped ``ns``."""
        if self._last_ns is not None:
            if ns == self._last_ns:         # the plant published the state again
                self.counters['repeated'] += 1
                self._pub_att.publish(self._cache[0])
                self._pub_rate.publish(self._cache[1])
                return
            if ns < self._last_ns:
                self.counters['out_of_order'] += 1
                return
        (att_in, q), (rate_in, omega) = parts     # components as the guard checked them
        try:
            sigma = to_mrp_t(q)
        except ValueError:
            self.counters['bad_truth'] += 1
            return
        if self._t0_ns is None:         # estimator time 0 = first truth sample
            self._t0_ns = ns
        t = grid_seconds(ns - self._t0_ns, self._h_ns, self._h)
        s_est, w_est = self._backend.estimate_t(t, sigma, omega)
        # the published pair is filled in place (publish serialises it at once); it is
        # also the cache a repeated truth stamp is answered with
        att, rate = self._msgs
        att_header, rate_header, stamp, att_q, rate_v = self._out
        set_stamp(stamp, ns)
        frames = self._frames
        frame = att_in.header.frame_id
        if frame != frames[0]:
            att_header.frame_id = frames[0] = frame
        frame = rate_in.header.frame_id
        if frame != frames[1]:
            rate_header.frame_id = frames[1] = frame
        sigma_to_quat_msg(s_est, att_q)
        vec_to_msg(w_est, rate_v)
        self._last_ns = ns
        self._cache = (att, rate)
        self.counters['estimates'] += 1
        self._pub_att.publish(att)
        self._pub_rate.publish(rate)
        self.timing.add(ns)
        if self.startup.active:
            self.startup.sample()

    def _send_cache(self, key):
        """Publish the first estimate again on publisher ``key`` (0, 1; None: both)."""
        self.counters['startup_repeats'] += 1
        for i, pub in enumerate((self._pub_att, self._pub_rate)):
            if key is None or key == i:
                pub.publish(self._cache[i])

    def _timer_figures(self):
        """
        Return the timer's jitter and sampled truth age figures (real time).

        Real time: |period - 1/rate_hz| of the timer (timer_jitter_*) and the age of
        the truth each tick sampled (truth_age_*), p50 / p99 / max in ms over the last
        6000 ticks.
        """
        if not self._tick_jitter:
            return {}
        out = {'timer_ticks': len(self._tick_jitter)}
        out.update(self._tick_jitter.values('timer_jitter'))
        out.update(self._truth_age.values('truth_age'))
        return out

    def _diagnostics(self):
        extra = self._timer_figures()
        status = getattr(self._backend, 'status', None)
        warning = ''
        if status is not None and self._params.values['mode'] != 'noise':
            st = dict(status())
            warning = st.pop('warning', '')       # the filter's own state, e.g. acquiring
            extra.update({'filter_' + k: v for k, v in st.items() if k != 'mode'})
        inputs, recent = self.guard.diagnostic_values()
        extra.update(inputs)
        message = '; '.join(m for m in (
            'rejected %d malformed inputs in the last period' % recent if recent else '',
            warning) if m) or 'running'
        return (WARN if recent or warning else OK, message,
                dict(self.counters, mode=self._params.values['mode'], **extra))

    def close(self):
        """Write the timing record (called once before the node is destroyed)."""
        self.timing.write()


def main(args=None):
    return run([Estimator], args)


if __name__ == '__main__':
    import sys
    sys.exit(main())

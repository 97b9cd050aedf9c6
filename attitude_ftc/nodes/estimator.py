"""``estimator``: the on-board state estimate the controller sees.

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

lockstep = true: exactly one estimate per truth sample, immediately (a repeated truth
stamp gets the same estimate again, older stamps are ignored). lockstep = false: a
timer at rate_hz on the node clock publishes the estimate of the newest truth sample
(ticks without a new sample are counted as ``idle_ticks``).
"""
from geometry_msgs.msg import QuaternionStamped, Vector3Stamped
from rclpy.node import Node

from ..estimators import PaperNoiseEstimator
from . import qos
from .conversions import (grid_seconds, msg_to_vec, period_ns, quat_msg_to_sigma,
                          sigma_to_quat_msg, vec_to_msg)
from .defaults import DEFAULTS
from .diagnostics import OK, publish_periodically
from .entry import run
from .params import INF, ParamGlue, Spec, lockstep_spec
from .sync import STATE_TOPICS, subscribe_synced

_D = DEFAULTS['estimator']


def _noise_backend(v):
    """The paper's noise model (the core object the headless simulator uses too)."""
    return PaperNoiseEstimator(v['attitude_noise_std'], v['rate_noise_std'], v['seed'])


# mode name -> (factory(values) -> backend, extra parameter specs)
BACKENDS = {'noise': (_noise_backend, ())}


def register_backend(name, factory, specs=()):
    """Make ``mode: <name>`` available (call before the node is created)."""
    BACKENDS[name] = (factory, tuple(specs))


def _specs():
    return [
        Spec('mode', _D['mode'],
             'Estimator: "noise" = truth + measurement noise (Fig. 4 model)'),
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
                      'owns time); false: timer at rate_hz'),
    ] + [spec for _, extra in BACKENDS.values() for spec in extra]


class Estimator(Node):
    """kwargs go to rclpy.node.Node (context, parameter_overrides, cli_args, ...)."""

    def __init__(self, **kwargs):
        super().__init__('estimator', **kwargs)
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
                         'idle_ticks': 0}
        self._last_ns = None            # stamp of the last estimate
        self._cache = None              # (att, rate) messages of the last estimate
        self._latest = None             # newest truth (real-time mode)
        self._pub_att = self.create_publisher(QuaternionStamped, 'estimate/attitude',
                                              qos.LOOP)
        self._pub_rate = self.create_publisher(Vector3Stamped, 'estimate/angular_velocity',
                                               qos.LOOP)
        subscribe_synced(self, 'truth', STATE_TOPICS, self._on_truth, qos.LOOP)
        if not self._lockstep:
            self.create_timer(1.0 / v['rate_hz'], self._on_tick)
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
        if changed & {'mode', 'attitude_noise_std', 'rate_noise_std', 'seed'}:
            self._backend = self._build(v)
            self.get_logger().info('estimator reset (mode %s)' % v['mode'])

    # -- loop ---------------------------------------------------------------------------
    def _on_truth(self, ns, parts):
        if not self._lockstep:
            self._latest = (ns, parts)
            return
        self._process(ns, parts)

    def _on_tick(self):
        if self._latest is None or self._latest[0] == self._last_ns:
            self.counters['idle_ticks'] += 1
            return
        self._process(*self._latest)

    def _process(self, ns, parts):
        if self._last_ns is not None:
            if ns == self._last_ns:         # the plant published the state again
                self.counters['repeated'] += 1
                self._pub_att.publish(self._cache[0])
                self._pub_rate.publish(self._cache[1])
                return
            if ns < self._last_ns:
                self.counters['out_of_order'] += 1
                return
        att_in, rate_in = parts
        att = QuaternionStamped()
        att.header = att_in.header
        rate = Vector3Stamped()
        rate.header = rate_in.header
        try:
            sigma = quat_msg_to_sigma(att_in.quaternion)
            omega = msg_to_vec(rate_in.vector)
        except ValueError:
            self.counters['bad_truth'] += 1
            return
        if self._t0_ns is None:         # estimator time 0 = first truth sample
            self._t0_ns = ns
        t = grid_seconds(ns - self._t0_ns, self._h_ns, self._h)
        s_est, w_est = self._backend.estimate_t(t, sigma, omega)
        sigma_to_quat_msg(s_est, att.quaternion)
        vec_to_msg(w_est, rate.vector)
        self._last_ns = ns
        self._cache = (att, rate)
        self.counters['estimates'] += 1
        self._pub_att.publish(att)
        self._pub_rate.publish(rate)

    def _diagnostics(self):
        return OK, 'running', dict(self.counters, mode=self._params.values['mode'])


def main(args=None):
    return run([Estimator], args)


if __name__ == '__main__':
    import sys
    sys.exit(main())

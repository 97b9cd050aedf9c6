"""
The controller's plottable signals (attitude_ftc.nodes.signals) against the core.

A lockstep Fig. 1 loop runs in one process with a probe subscribed to every signal
topic; each received value must equal the core's ControlOutput of the same update in
the headless sampled run (the lockstep loop is bit-identical to it, test_ros_loop.py).
"""
from pathlib import Path

from attitude_ftc.control import FiniteTimeController
from attitude_ftc.nodes import qos
from attitude_ftc.nodes.controller import Controller
from attitude_ftc.nodes.conversions import stamp_ns
from attitude_ftc.nodes.estimator import Estimator
from attitude_ftc.nodes.plant import Plant
from attitude_ftc.nodes.reference import Reference
from attitude_ftc.nodes.signals import FLAGS, SCALARS, TOPICS, VECTORS
from attitude_ftc.scenarios import SCENARIOS
from attitude_ftc.simulate import simulate_sampled
from geometry_msgs.msg import Vector3Stamped
import numpy as np
import pytest
from rclpy.node import Node
from std_msgs.msg import Bool, Float64, String

pytestmark = pytest.mark.ros

CONFIG = Path(__file__).resolve().parents[1] / 'config'


class RecordingController(FiniteTimeController):
    """The core controller, keeping every ControlOutput."""

    def __init__(self, config):
        super().__init__(config)
        self.outputs = []

    def update_t(self, t, sigma, omega, ref=None):
        out = super().update_t(t, sigma, omega, ref)
        self.outputs.append(out)
        return out


def headless(scn):
    """Run the scenario without ROS, sampled; return the core controller and its outputs."""
    core = RecordingController(scn.controller.replace(control_period=scn.h))
    res = simulate_sampled(scn, controller=core)
    assert res.diverged is None
    return core


class Probe(Node):
    """Subscribes to every signal topic of /controller."""

    def __init__(self, ctx):
        super().__init__('signal_probe', context=ctx)
        self.got = {t: [] for t in TOPICS}
        self.subs = {}
        for rows, msg_type in ((SCALARS, Float64), (FLAGS, Bool), (VECTORS, Vector3Stamped)):
            for topic, _ in rows:
                self.subs[topic] = self.create_subscription(
                    msg_type, '/controller/' + topic, self._collector(topic), qos.RECORD)
        self.subs['cap_reason'] = self.create_subscription(
            String, '/controller/cap_reason', self._collector('cap_reason'), qos.RECORD)

    def _collector(self, topic):
        into = self.got[topic]
        if topic in dict(VECTORS):
            return lambda m: into.append((stamp_ns(m.header.stamp), m.header.frame_id,
                                          (m.vector.x, m.vector.y, m.vector.z)))
        return lambda m: into.append(m.data)


def run_with_probe(ros, *params):
    """
    Run Fig. 1 in lockstep with ``-p`` overrides and a signal probe.

    The probe is matched before the loop starts; returns (executor, probe, controller,
    plant) once the signals of every control update arrived.
    """
    args = ['--ros-args', '--params-file', str(CONFIG / 'fig1_regulation.yaml')]
    for p in params:
        args += ['-p', p]
    ctx = ros.context(args)
    ex = ros.executor(ctx)
    ctl = ros.add(ex, Controller(context=ctx))
    assert ctl.signals.subscribed_topics() == (), 'signals published with no subscriber'
    probe = ros.add(ex, Probe(ctx))
    signal_topics = set(TOPICS) - {'cap_reason'}
    ros.spin_until(ex, lambda: set(ctl.signals.subscribed_topics()) == signal_topics,
                   timeout=60.0, what='the controller matching every signal subscription')
    plant = ros.add(ex, Plant(context=ctx))
    ros.add(ex, Estimator(context=ctx))
    ros.add(ex, Reference(context=ctx))
    ros.wait(ex, plant.done, timeout=600.0)
    n = ctl.counters['updates']
    ros.spin_until(ex, lambda: all(len(probe.got[t]) >= n for t in signal_topics),
                   what='every signal of all %d control updates' % n)
    return ex, probe, ctl, plant


def check_against_core(probe, ctl, outputs, h_ns):
    n = ctl.counters['updates']
    outputs = outputs[:n]
    assert len(outputs) == n
    got = probe.got
    for topic, attr in SCALARS + FLAGS:
        assert len(got[topic]) == n, topic
        assert got[topic] == [getattr(o, attr) for o in outputs], topic
    for topic, attr in VECTORS:
        assert [s for s, _, _ in got[topic]] == [i * h_ns for i in range(n)], topic
        assert {f for _, f, _ in got[topic]} == {'body'}
        assert [v for _, _, v in got[topic]] == [tuple(getattr(o, attr)) for o in outputs]
    # on change only: the core's cap reasons with consecutive repeats collapsed
    changes = [r for i, r in enumerate(o.cap_reason for o in outputs)
               if r != (outputs[i - 1].cap_reason if i else '')]
    assert got['cap_reason'] == changes


def test_fig1_signals_equal_the_core(ros):
    """
    Fig. 1 as configured: every signal equals the core's value of the same update.

    With the sampled-data guard on (the params file): V >= 0 and non-increasing (Eq.
    31's V decreases along the closed loop; the sampled loop keeps that on Fig. 1); no
    torque limit, so never saturated; mu is capped once, by the guard (at 26.9 s), and
    cap_reason says so exactly once.
    """
    scn = SCENARIOS['fig1_regulation']
    _, probe, ctl, plant = run_with_probe(ros)
    assert plant.k == 3000                      # 30 s at 100 Hz
    core = headless(scn)
    check_against_core(probe, ctl, core.outputs, 10_000_000)
    got = probe.got
    V = np.array(got['lyapunov'])
    assert np.all(V >= 0.0) and np.all(np.diff(V) <= 0.0)
    assert V[-1] < 1e-6 * V[0]
    assert not any(got['saturated'])
    assert got['cap_reason'] == ['guard']
    first = got['mu_capped'].index(True)
    assert all(got['mu_capped'][first:])
    assert first * 0.01 == pytest.approx(core.cap_time, abs=1e-9)
    t_go = np.array(got['t_go'])
    np.testing.assert_allclose(t_go, 30.0 - 0.01 * np.arange(3000), atol=1e-9)
    assert got['torque_norm'][0] > 0.0


def test_kappa_cap_reported_once_and_unsubscribed_topics_stop(ros):
    """
    Without the guard, mu is capped by kappa at maneuver time kappa t_f (Eq. 52).

    cap_reason 'kappa' comes once, at the first sample with tau >= kappa t_f, where mu
    reaches 1/(1 - kappa); a topic whose subscriber leaves is no longer published. A short
    maneuver (t_f = 2 s, kappa = 0.9: the mu of kappa = 0.995 at h = 0.01 s without the
    guard destabilises the sampled loop, the reason for the guard).
    """
    t_f, kappa, duration = 2.0, 0.9, 2.0
    scn = SCENARIOS['fig1_regulation']
    scn = scn.replace(duration=duration, controller=scn.controller.replace(
        t_f=t_f, kappa=kappa, guard=False))
    ex, probe, ctl, plant = run_with_probe(ros, 't_f:=%r' % t_f, 'kappa:=%r' % kappa,
                                           'duration:=%r' % duration, 'guard:=false')
    assert plant.k == 200
    check_against_core(probe, ctl, headless(scn).outputs, 10_000_000)
    got = probe.got
    assert got['cap_reason'] == ['kappa']
    first = got['mu_capped'].index(True)
    assert (first - 1) * 0.01 < kappa * t_f <= first * 0.01 + 1e-12
    assert got['mu'][first] == pytest.approx(1.0 / (1.0 - kappa), rel=1e-12)
    probe.destroy_subscription(probe.subs['mu'])
    ros.spin_until(ex, lambda: 'mu' not in
                   ctl.signals.subscribed_topics(), timeout=60.0,
                   what='the controller seeing the mu subscriber leave')

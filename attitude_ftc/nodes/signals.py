"""
The controller's plottable signals: one typed topic per quantity.

What they are and how to plot them: docs/ROS.md, "Plotting the controller".

rqt_plot, PlotJuggler and Foxglove plot numeric message fields, not JSON text, so each
quantity of a control update has its own topic under the controller's private namespace
(``/controller/mu`` etc.; rqt_plot path ``/controller/mu/data``):

* std_msgs/Float64: ``mu``, ``mu_dot`` (1/s), ``t_go`` (s, t_f - maneuver time),
  ``lyapunov`` (V of Eq. 31), ``attitude_error_norm`` (|delta sigma|),
  ``rate_error_norm`` (|delta omega|, rad/s), ``torque_norm`` (|u|, N m);
* std_msgs/Bool: ``saturated`` (|u| was limited), ``mu_capped``;
* geometry_msgs/Vector3Stamped: ``attitude_error`` (delta sigma, MRP) and ``rate_error``
  (delta omega, rad/s), body frame, stamped with the estimate's stamp: the time base
  to plot the unstamped scalars against;
* std_msgs/String ``cap_reason``: why mu stopped growing (kappa, guard, fft; '' again
  after a re-arm), published only when it changes.

Every value is an attribute of the core's ControlOutput of that update; nothing is
recomputed here. One message per topic per control update (not for a repeated
estimate, nor for the watchdog's zero torque, which ``~/status`` reports).

Cost: a topic is published only while it has a matched subscription. The count per
topic is kept by the publisher's matched event (no per-update graph query) and read
again from the graph (``get_subscription_count``) at every (re)arming, so a subscriber
that matched just before a maneuver starts gets it from its first update even if its
matched event has not been dispatched yet. Publishing the first updates of a maneuver
to nobody would not help a tool that subscribes later: the topics are volatile (what
``ros2 topic echo`` and ``ros2 bag record`` ask for), and the samples before the match
never reach it. With no subscriber an update costs one attribute test.

QoS: the monitoring profile (qos.MONITOR: RELIABLE, VOLATILE, KEEP_LAST 10, rclpy's
default), except ``cap_reason``: it is sent on change only, so it is TRANSIENT_LOCAL
depth 1 and sent whether or not anyone listens, so that a tool subscribing later still
gets the current reason (a volatile subscriber is compatible with it).
"""
from geometry_msgs.msg import Vector3Stamped
from rclpy.event_handler import PublisherEventCallbacks
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import Bool, Float64, String

from . import qos
from .conversions import ns_to_stamp, vec_to_msg

# topic (under ~/) -> ControlOutput attribute, per message type
SCALARS = (('mu', 'mu'), ('mu_dot', 'mu_dot'), ('t_go', 't_go'), ('lyapunov', 'V'),
           ('attitude_error_norm', 'delta_sigma_norm'),
           ('rate_error_norm', 'delta_omega_norm'), ('torque_norm', 'u_norm'))
FLAGS = (('saturated', 'saturated'), ('mu_capped', 'mu_capped'))
VECTORS = (('attitude_error', 'delta_sigma'), ('rate_error', 'delta_omega'))
TOPICS = tuple(t for t, _ in SCALARS + FLAGS + VECTORS) + ('cap_reason',)

ON_CHANGE_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                           reliability=ReliabilityPolicy.RELIABLE,
                           durability=DurabilityPolicy.TRANSIENT_LOCAL)

_FLOAT, _BOOL, _VECTOR = range(3)


class ControllerSignals:
    """The signal publishers of one controller node (see the module docstring)."""

    def __init__(self, node, frame_id='body'):
        self._frame_id = frame_id
        self._pubs = []                 # (publisher, kind, ControlOutput attribute)
        self._topics = []               # their topic names (as in TOPICS)
        self._counts = []               # matched subscriptions per publisher
        for rows, kind, msg_type in ((SCALARS, _FLOAT, Float64), (FLAGS, _BOOL, Bool),
                                     (VECTORS, _VECTOR, Vector3Stamped)):
            for topic, attr in rows:
                i = len(self._pubs)
                pub = node.create_publisher(
                    msg_type, '~/' + topic, qos.MONITOR,
                    event_callbacks=PublisherEventCallbacks(
                        matched=lambda info, i=i: self._on_matched(i, info.current_count)))
                self._pubs.append((pub, kind, attr))
                self._topics.append(topic)
                self._counts.append(0)
        self._active = ()               # the rows with a subscriber
        self._cap_pub = node.create_publisher(String, '~/cap_reason', ON_CHANGE_QOS)
        self._cap_reason = ''

    def _on_matched(self, i, count):
        self._counts[i] = count
        self._active = tuple(p for p, n in zip(self._pubs, self._counts) if n > 0)

    def subscribed_topics(self):
        """Return the signal topics (names as in TOPICS) with a subscriber: published."""
        return tuple(t for t, n in zip(self._topics, self._counts) if n > 0)

    def armed(self):
        """Re-read the subscription counts from the graph (a maneuver (re)starts)."""
        for i, (pub, _, _) in enumerate(self._pubs):
            self._on_matched(i, pub.get_subscription_count())

    def publish(self, ns, out):
        """Publish the ControlOutput ``out`` of the update of the estimate stamped ``ns``."""
        reason = out.cap_reason
        if reason != self._cap_reason:
            self._cap_reason = reason
            self._cap_pub.publish(String(data=reason))
        if not self._active:
            return
        stamp = None
        for pub, kind, attr in self._active:
            value = getattr(out, attr)
            if kind == _FLOAT:
                pub.publish(Float64(data=float(value)))
            elif kind == _BOOL:
                pub.publish(Bool(data=bool(value)))
            else:
                msg = Vector3Stamped()
                if stamp is None:
                    stamp = ns_to_stamp(ns)
                msg.header.stamp = stamp
                msg.header.frame_id = self._frame_id
                vec_to_msg(value, msg.vector)
                pub.publish(msg)

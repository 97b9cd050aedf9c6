"""
QoS profiles of the loop (the table of every topic is in docs/ROS.md, section QoS).

Subscriptions never ask for TRANSIENT_LOCAL: a subscription that does refuses every
VOLATILE publisher (rclpy's default QoS, ``ros2 topic pub``), so a node of the loop
could not be replaced by one written the usual way. Every loop input (truth/*,
estimate/*, reference/*, cmd/torque, the reference's /clock) is VOLATILE and accepts
publishers with rclpy's default QoS (RELIABLE, VOLATILE, depth 10):

* lockstep: RELIABLE (:data:`INPUT`): the loop waits on every sample;
* real time: the sensor-type inputs, truth/* (the estimator samples the newest plant
  state) and estimate/* (the controller acts on the newest estimate), are BEST_EFFORT
  (:data:`SENSOR_INPUT`): a sample is worth something only until the next one a period
  later, so a retransmitted one would arrive stale; a BEST_EFFORT subscription accepts
  RELIABLE and BEST_EFFORT publishers. The command and set-point inputs (cmd/torque,
  reference/*) stay RELIABLE.

Publishers (:data:`LOOP`) are RELIABLE and TRANSIENT_LOCAL with a history of
:data:`LOOP_HISTORY` samples: compatible with ``ros2 topic echo`` and ``ros2 bag
record`` whatever they ask for (a TRANSIENT_LOCAL writer serves VOLATILE and
TRANSIENT_LOCAL readers), and a late TRANSIENT_LOCAL reader such as a bag recorder still
gets the start of a run. /clock (:data:`CLOCK`) keeps one sample: a late reader gets the
current time only.

With VOLATILE subscriptions a sample published before a subscription is matched never
reaches it (separate processes start in any order); lockstep start-up is covered by
:class:`~.startup.StartupRepeater`, not by durability.

Monitoring topics (status, /diagnostics) are reliable volatile with a deeper queue.
"""
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

LOOP_HISTORY = 1000
# Reader queue of a loop input (every one is checked by the input guard): with KEEP_LAST 1
# a burst of rejected messages (a rogue publisher) would displace the real sample from the
# queue before the guard sees it.
INPUT_DEPTH = 16

LOOP = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=LOOP_HISTORY,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)

CLOCK = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)

INPUT = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=INPUT_DEPTH,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)

SENSOR_INPUT = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=INPUT_DEPTH,
    reliability=ReliabilityPolicy.BEST_EFFORT,
    durability=DurabilityPolicy.VOLATILE,
)


def reader(lockstep, sensor=False):
    """
    Return the subscription QoS of a loop input.

    :data:`SENSOR_INPUT` for a sensor-type input (truth/*, estimate/*) in real time,
    :data:`INPUT` otherwise.
    """
    return SENSOR_INPUT if sensor and not lockstep else INPUT


MONITOR = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=10,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)

# A passive listener (recorder, tests) keeps a long reader queue so that a short stall
# of its process does not drop samples it has already received. Volatile: compatible
# with both the loop topics and the monitoring topics.
RECORD = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1000,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)

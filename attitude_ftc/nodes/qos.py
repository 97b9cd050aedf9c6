"""QoS profiles of the loop (documented in README.md).

Loop topics (truth/*, estimate/*, reference/*, cmd/torque) and /clock are RELIABLE,
KEEP_LAST with a small depth and TRANSIENT_LOCAL durability: in lockstep every topic
carries at most one new sample per control period and the next one is only published
after the loop has closed, so depth 1 loses nothing; transient-local lets a node that
joins late (separate processes start in any order) still receive the sample the loop
is waiting on, so start-up needs no timeout. Subscribers that ask for VOLATILE
(e.g. ``ros2 topic echo`` by default, rclpy's own /clock subscription) stay compatible.

Monitoring topics (status, /diagnostics) are reliable volatile with a deeper queue.
"""
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

LOOP_DEPTH = 1

LOOP = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=LOOP_DEPTH,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)

CLOCK = LOOP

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

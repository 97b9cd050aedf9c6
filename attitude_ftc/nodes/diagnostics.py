"""/diagnostics (diagnostic_msgs/DiagnosticArray) publication shared by the nodes."""
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.clock import Clock, ClockType

from . import qos

OK = DiagnosticStatus.OK
WARN = DiagnosticStatus.WARN


def diagnostic_status(node, level, message, values):
    """DiagnosticStatus named after the node's fully qualified name."""
    st = DiagnosticStatus()
    st.level = level
    st.name = node.get_fully_qualified_name()
    st.message = message
    st.hardware_id = 'attitude_ftc'
    st.values = [KeyValue(key=str(k), value=_fmt(v)) for k, v in values.items()]
    return st


def _fmt(v):
    if isinstance(v, bool):
        return 'true' if v else 'false'
    if isinstance(v, float):
        return repr(v)
    return str(v)


def publish_periodically(node, report, period=1.0):
    """Publish ``report() -> (level, message, values)`` on /diagnostics every ``period``
    seconds of wall (steady) time, also while sim time is paused."""
    pub = node.create_publisher(DiagnosticArray, '/diagnostics', qos.MONITOR)

    def tick():
        level, message, values = report()
        msg = DiagnosticArray()
        msg.header.stamp = node.get_clock().now().to_msg()
        msg.status = [diagnostic_status(node, level, message, values)]
        pub.publish(msg)

    return node.create_timer(period, tick, clock=Clock(clock_type=ClockType.STEADY_TIME))

"""
Message <-> core conversions and stamp arithmetic.

Frames and units (docs/REFERENCE.md): attitudes are geometry_msgs/Quaternion (x, y, z, w)
of the body frame with respect to the inertial frame; angular velocities, angular
accelerations and torques are body-frame components in rad/s, rad/s^2 and N m. Stamps
are the time of the state a message carries, as integer nanoseconds.
"""
from builtin_interfaces.msg import Time as TimeMsg

from ..quaternion import from_mrp_t

NS_PER_S = 1_000_000_000


def stamp_ns(stamp):
    """builtin_interfaces/Time -> integer nanoseconds."""
    return stamp.sec * NS_PER_S + stamp.nanosec


def ns_to_stamp(ns):
    msg = TimeMsg()
    msg.sec, msg.nanosec = divmod(int(ns), NS_PER_S)
    return msg


def set_stamp(msg, ns):
    """Set a builtin_interfaces/Time message in place to integer nanoseconds."""
    msg.sec, msg.nanosec = divmod(int(ns), NS_PER_S)
    return msg


def ns_to_sec(ns):
    """Integer nanoseconds -> float seconds (the time the core is given)."""
    return ns / NS_PER_S


def sec_to_ns(t):
    """Float seconds -> nearest integer nanoseconds."""
    return int(round(t * NS_PER_S))


def period_ns(period_s):
    """Return a control period in integer nanoseconds (> 0)."""
    ns = sec_to_ns(period_s)
    if ns <= 0:
        raise ValueError('period must be at least 1 ns')
    return ns


def sigma_to_quat_msg(sigma, msg):
    """
    Fill a geometry_msgs/Quaternion from an MRP.

    Fill a geometry_msgs/Quaternion from an MRP (the core's from_mrp_t kernel, the
    same conversion the headless simulator applies: ``quaternion.wire_t``).
    """
    q = from_mrp_t((float(sigma[0]), float(sigma[1]), float(sigma[2])))
    msg.x, msg.y, msg.z, msg.w = q
    return msg


def grid_seconds(delta_ns, h_ns, h):
    """
    Seconds of an integer-ns time difference for the core.

    On the control grid (a multiple of the period h_ns) this is i * h, exactly the float the
    headless simulator uses for sample i; off the grid (real-time jitter) delta_ns / 1e9.
    """
    i, rest = divmod(delta_ns, h_ns)
    if rest == 0:
        return i * h
    return delta_ns / NS_PER_S


def vec_to_msg(v, msg):
    msg.x, msg.y, msg.z = float(v[0]), float(v[1]), float(v[2])
    return msg


def time_text(ns, sim_time):
    """
    Return a log line's time of a stamp: ``t=12.340 s`` (sim time) or the ROS time.

    Real time: ``ROS time 2026-12-23T17:19:33.285Z`` (UTC), not bare epoch seconds.
    """
    if sim_time:
        return 't=%.3f s' % (ns / NS_PER_S)
    import datetime
    when = datetime.datetime.fromtimestamp(ns // 1_000_000 / 1000.0, datetime.timezone.utc)
    return 'ROS time %s.%03dZ' % (when.strftime('%Y-%m-%dT%H:%M:%S'), when.microsecond // 1000)

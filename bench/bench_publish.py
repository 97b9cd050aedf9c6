"""
Measure what one rclpy publish costs after the process was idle.

That cost is the floor under the real-time latency on this machine.

Run from the repository root after ``. scripts/bootstrap``::

    python bench/bench_publish.py [--n 200]

One process, one ``Vector3Stamped`` publisher with no subscriber (so no transport and no
other process is involved), QoS as the loop's. For each idle gap (sleep between two
publishes: 0, 1, 3, 10, 30 ms) it prints the median / p99 time of ``publish()`` and of a
fixed pure-Python loop run right after it, and the minor page faults per iteration. A
100 Hz node is idle about 10 ms between callbacks, so the 10 ms row is what each
publish in the real-time loop pays; the lockstep loop (no idle time) pays the 0 ms row.
"""
import argparse
import os
import resource
import time

from benchlib import header, loadavg
import numpy as np

os.environ.setdefault('ROS_DOMAIN_ID', str(201 + os.getpid() % 31))
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'

GAPS_S = (0.0, 0.001, 0.003, 0.01, 0.03)


def python_work():
    s = 0.0
    for i in range(200):
        s += i * 0.5
    return s


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    ap.add_argument('--n', type=int, default=200, help='publishes per idle gap')
    a = ap.parse_args(argv)
    import rclpy
    from geometry_msgs.msg import Vector3Stamped
    from importlib.metadata import version
    from rclpy.context import Context
    from rclpy.node import Node

    from attitude_ftc.nodes import qos
    header(['rclpy %s' % version('ros-jazzy-rclpy'),
            os.environ.get('RMW_IMPLEMENTATION', 'default rmw')])
    ctx = Context()
    rclpy.init(args=['bench_publish'], context=ctx)
    node = Node('bench_publish', context=ctx)
    pub = node.create_publisher(Vector3Stamped, 'bench_publish', qos.LOOP)
    msg = Vector3Stamped()
    try:
        print('\nidle gap | publish() p50 / p99 | python loop p50 | minor faults per '
              'iteration')
        for gap in GAPS_S:
            t_pub, t_py = [], []
            f0 = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
            for _ in range(a.n):
                if gap:
                    time.sleep(gap)
                t0 = time.perf_counter_ns()
                pub.publish(msg)
                t1 = time.perf_counter_ns()
                python_work()
                t2 = time.perf_counter_ns()
                t_pub.append(t1 - t0)
                t_py.append(t2 - t1)
            faults = (resource.getrusage(resource.RUSAGE_SELF).ru_minflt - f0) / a.n
            p = np.array(t_pub[a.n // 10:]) / 1e3
            w = np.array(t_py[a.n // 10:]) / 1e3
            print('%5.0f ms | %7.1f / %7.1f us | %6.1f us | %.2f' % (
                gap * 1e3, np.median(p), np.percentile(p, 99), np.median(w), faults))
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
    print('\nload average at the end: %s' % loadavg())


if __name__ == '__main__':
    main()

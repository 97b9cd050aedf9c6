"""
Ctrl-C ends a busy process quietly: exit status 0, no error, no stack.

A lockstep ``sim`` running forever (duration 0) publishes from its callbacks all the
time. With rclpy's own signal handlers, SIGINT shut the context down under a callback
that was publishing, and the EventsExecutor logged "Failed to publish: publisher's
context is invalid" with a C++ stack (attitude_ftc.nodes.entry explains the handling).
"""
import signal
import subprocess
import time

import pytest

pytestmark = [pytest.mark.ros]

TROUBLE = ('Traceback', 'FATAL', 'ERROR', 'context is invalid', 'Error occurred at')


def _wait_for_line(procs, p, text, timeout=120.0):
    deadline = time.monotonic() + timeout
    while text not in procs.log(p):
        assert p.poll() is None, procs.logs()
        assert time.monotonic() < deadline, 'never logged %r:\n%s' % (text, procs.logs())
        time.sleep(0.05)


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM])
def test_stop_signal_ends_a_busy_lockstep_sim_quietly(ros_processes, sig):
    p = ros_processes.start('sim', '--ros-args', '--params-file',
                            ros_processes.install.config('fig1_regulation'),
                            '-p', 'duration:=0.0')
    _wait_for_line(ros_processes, p, 'maneuver armed')
    p.send_signal(sig)
    try:
        rc = p.wait(60.0)
    except subprocess.TimeoutExpired:
        pytest.fail('sim did not end within 60 s of %s:\n%s'
                    % (sig.name, ros_processes.logs()))
    log = ros_processes.log(p)
    assert rc == 0, log
    assert not [t for t in TROUBLE if t in log], log


def test_a_second_ctrl_c_while_ending_changes_nothing(ros_processes):
    p = ros_processes.start('sim', '--ros-args', '--params-file',
                            ros_processes.install.config('fig1_regulation'),
                            '-p', 'duration:=0.0')
    _wait_for_line(ros_processes, p, 'maneuver armed')
    p.send_signal(signal.SIGINT)
    p.send_signal(signal.SIGINT)
    rc = p.wait(60.0)
    log = ros_processes.log(p)
    assert rc == 0, log
    assert not [t for t in TROUBLE if t in log], log

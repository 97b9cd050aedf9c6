"""
rosbag2 bags of the loop: the ``recorder`` process and ``simulate --bag``.

One Fig. 1 lockstep run through separate processes of the installed executables
(recorder, estimator, controller, plant) and one headless Fig. 1 run with ``--bag`` are
shared by the assertions. Both bags are read back with mcap-ros2-support's decoder (on
the mcap reader), a different library than the writer (rosbags).
"""
import collections
import json
import math
import os
from pathlib import Path
import signal
import subprocess
import sys
import time

from attitude_ftc.bag import BY_NAME
from attitude_ftc.nodes import launch_plan
from attitude_ftc.quaternion import from_mrp_t
from attitude_ftc.scenarios import SCENARIOS
from attitude_ftc.simulate import simulate
from conftest import Processes
import numpy as np
import pytest
import yaml

pytestmark = [pytest.mark.ros, pytest.mark.slow]

REPO = Path(__file__).resolve().parents[1]
H_NS = 10_000_000                   # config/fig1_regulation.yaml: control_period 0.01 s
N = 3000                            # its duration 30 s / h
LOOP = ('/truth/attitude', '/truth/angular_velocity', '/estimate/attitude',
        '/estimate/angular_velocity', '/cmd/torque')


def read_bag(folder):
    """(metadata dict, {topic: [(log_time, schema name, message)]}) of a bag folder."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    meta = yaml.safe_load((Path(folder) / 'metadata.yaml').read_text())
    info = meta['rosbag2_bagfile_information']
    assert len(info['relative_file_paths']) == 1
    msgs = collections.defaultdict(list)
    with open(Path(folder) / info['relative_file_paths'][0], 'rb') as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for schema, channel, message, msg in reader.iter_decoded_messages():
            msgs[channel.topic].append((message.log_time, schema.name, msg))
    return info, msgs


def stamp(msg):
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


def wait_for(what, done, timeout, procs=None):
    deadline = time.monotonic() + timeout
    while not done():
        assert time.monotonic() < deadline, 'gave up waiting for %s after %.0f s\n%s' % (
            what, timeout, procs.logs() if procs else '')
        time.sleep(0.05)


@pytest.fixture(scope='module')
def runs(ros_install, tmp_path_factory):
    """
    Run Fig. 1 in lockstep, recorded by the recorder process, and headless with --bag.

    Yields the exit statuses, logs, the plant's record and both bags as read back.
    """
    d = tmp_path_factory.mktemp('bags')
    procs = Processes(ros_install, d)
    try:
        # The start gate (what the launch file does with record:=): the plant publishes
        # its initial state only once truth/attitude has 2 readers (the estimator and
        # the recorder), and the recorder reads truth/attitude only once it has matched
        # a publisher of every other topic of the loop. The plant starts first, the
        # recorder last: whatever the order and however slow discovery is, the bag has
        # the run from t = 0.
        args = ['--ros-args', '--params-file', ros_install.config('fig1_regulation')]
        record = str(d / 'plant.npz')
        loop = [procs.start('plant', *(args + ['-p', 'record_path:=%s' % record,
                                               '-p', 'start_subscribers:=2'])),
                procs.start('controller', *args),
                procs.start('estimator', *args)]
        wait = '[%s]' % ', '.join("'%s'" % t for t in launch_plan.published_topics('regulate'))
        rec = procs.start('recorder', '--ros-args', '-p', 'path:=%s' % (d / 'ros'),
                          '-p', 'use_sim_time:=true', '-p', 'wait_for:=%s' % wait)
        wait_for('the recorder to exit after the plant', lambda: rec.poll() is not None,
                 300.0, procs)
        plant_rc = loop[0].wait(60)
        for p in loop[1:]:
            procs.stop(p)
        log = procs.log(rec)
        headless = subprocess.run(
            [sys.executable, '-m', 'attitude_ftc.simulate', '--scenario', 'fig1_regulation',
             '--bag', str(d / 'headless'), '--no-plot'], cwd=str(d), capture_output=True,
            text=True, timeout=300, env=dict(os.environ, PYTHONPATH=str(REPO)))
        yield {'rec_rc': rec.returncode, 'rec_log': log, 'plant_rc': plant_rc,
               'plant': dict(np.load(record)), 'ros': read_bag(d / 'ros'),
               'headless_run': headless, 'headless': read_bag(d / 'headless'),
               'res': simulate(SCENARIOS['fig1_regulation'], sampled=True),
               'logs': procs.logs(), 'plant_log': procs.log(loop[0])}
    finally:
        procs.stop_all()


def test_processes_exit_by_themselves(runs):
    assert runs['plant_rc'] == 0, runs['logs']
    assert runs['rec_rc'] == 0, runs['logs']
    assert 'Traceback' not in runs['logs']
    summary = [line for line in runs['rec_log'].splitlines() if line.startswith('recorder: bag ')]
    assert len(summary) == 1 and '/truth/attitude' in summary[0], runs['rec_log']


def test_start_gate_is_logged_once(runs):
    plant, rec = runs['plant_log'], runs['rec_log']
    assert plant.count('waiting for 2 subscribers on /truth/attitude') == 1, plant
    assert plant.count('subscribers on /truth/attitude: starting at t=0') == 1, plant
    assert rec.count('waiting for a publisher on each of truth/angular_velocity, /clock, '
                     'estimate/attitude, estimate/angular_velocity, cmd/torque before '
                     'subscribing to truth/attitude') == 1, rec
    assert rec.count('subscribing to truth/attitude') == 2, rec     # the wait and its end


def test_headless_bag_is_the_lockstep_loop_on_the_wire(runs):
    r = runs['headless_run']
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip().splitlines()[-1].startswith('bag ')
    info, msgs = runs['headless']
    res = runs['res']
    assert info['version'] == 9 and info['storage_identifier'] == 'mcap'
    want = ('/clock',) + LOOP
    assert sorted(msgs) == sorted(want)
    counts = {t['topic_metadata']['name']: t['message_count']
              for t in info['topics_with_message_count']}
    assert counts == {t: N + 1 for t in want}
    for topic in want:
        assert {s for _, s, _ in msgs[topic]} == {BY_NAME[topic.lstrip('/')
                                                          if topic != '/clock' else topic]
                                                  .msgtype}
        times = [t for t, _, _ in msgs[topic]]
        assert times == [k * H_NS for k in range(N + 1)]
    for k, (t, _, m) in enumerate(msgs['/truth/attitude']):
        assert stamp(m) == t and m.header.frame_id == 'inertial'
        q = m.quaternion
        assert (q.x, q.y, q.z, q.w) == from_mrp_t(tuple(float(x) for x in res.sigma[k]))
    for k, (t, _, m) in enumerate(msgs['/cmd/torque']):
        assert stamp(m) == t and m.header.frame_id == 'body'
        assert (m.vector.x, m.vector.y, m.vector.z) == tuple(res.u[k])
    for k, (t, _, m) in enumerate(msgs['/clock']):
        assert m.clock.sec * 1_000_000_000 + m.clock.nanosec == t


def _by_stamp(entries):
    """
    Return {stamp: message} and the number of repeated stamps after t = 0.

    A republished sample is the same message again (checked); the bag timestamp is
    checked to be the header stamp. Copies of the t = 0 sample are not counted: every
    node repeats its first sample to each subscription matched after it went out, until
    the loop answers it (attitude_ftc/nodes/startup.py), and a recorder reading the
    loop's history (TRANSIENT_LOCAL) then has it from the history and from the repeat.
    """
    out = {}
    repeats = 0
    for t, _, m in entries:
        assert stamp(m) == t            # the bag timestamp is the header stamp
        if t in out:
            assert m == out[t], (t, m, out[t])
            repeats += t != 0
        else:
            out[t] = m
    return out, repeats


def test_ros_bag_topics_types_metadata(runs):
    info, msgs = runs['ros']
    assert info['version'] == 9 and info['storage_identifier'] == 'mcap'
    for topic in LOOP + ('/clock', '/controller/status'):
        assert topic in msgs, sorted(msgs)
    meta = {t['topic_metadata']['name']: t for t in info['topics_with_message_count']}
    assert set(meta) == set(msgs)
    for topic, entries in msgs.items():
        name = topic if topic in ('/clock', '/diagnostics') else topic.lstrip('/')
        assert {s for _, s, _ in entries} == {BY_NAME[name].msgtype}
        assert meta[topic]['topic_metadata']['type'] == BY_NAME[name].msgtype
        assert meta[topic]['message_count'] == len(entries)
    for topic in LOOP:       # what the loop's publishers offer: reliable
        offered = meta[topic]['topic_metadata']['offered_qos_profiles']
        assert offered and all(q['reliability'] == 'reliable' for q in offered), offered
    # the bag spans the run's sim time (0 .. N h), /diagnostics (wall-clock header
    # stamps) included: it is at its receive time on the recorder's sim clock
    times = [t for entries in msgs.values() for t, _, _ in entries]
    assert 0 <= min(times) and max(times) <= N * H_NS, (min(times), max(times))
    assert info['duration']['nanoseconds'] <= N * H_NS, info['duration']


def test_ros_bag_has_every_topic_the_foxglove_layout_plots(runs):
    from attitude_ftc import foxglove_layout
    _, msgs = runs['ros']
    for topic, _ in foxglove_layout.message_paths():
        assert msgs.get(topic), '%s: not in the bag of the lockstep loop' % topic


def test_ros_bag_is_the_whole_run(runs):
    """
    Every step of the run is in the bag, none lost (a deep reliable queue).

    Each equals the headless bag's sample of the same stamp to the tolerance
    test_ros_loop holds lockstep to (1e-9 relative); the samples the plant published
    again while the loop was held are there once more.
    """
    _, ros = runs['ros']
    _, headless = runs['headless']
    # samples the plant published again after a torque_timeout (and the answers to them)
    republished = int(runs['plant']['republished'])
    first = {}
    for topic in LOOP:
        got, repeats = _by_stamp(ros[topic])
        ref, _ = _by_stamp(headless[topic])
        stamps = sorted(got)
        assert stamps[-1] == N * H_NS, (topic, stamps[-1])
        k0 = stamps[0] // H_NS
        assert stamps == [k * H_NS for k in range(k0, N + 1)], topic      # no gap
        assert repeats <= republished, (topic, repeats, republished)
        first[topic] = k0
        if topic.endswith('attitude'):
            a = np.array([[got[s].quaternion.x, got[s].quaternion.y, got[s].quaternion.z,
                           got[s].quaternion.w] for s in stamps])
            b = np.array([[ref[s].quaternion.x, ref[s].quaternion.y, ref[s].quaternion.z,
                           ref[s].quaternion.w] for s in stamps])
        else:
            a = np.array([[got[s].vector.x, got[s].vector.y, got[s].vector.z]
                          for s in stamps])
            b = np.array([[ref[s].vector.x, ref[s].vector.y, ref[s].vector.z]
                          for s in stamps])
        err = np.max(np.abs(a - b)) / np.max(np.abs(b))
        assert err <= 1e-9, (topic, err)
    assert first == dict.fromkeys(LOOP, 0), first    # the loop was held until then
    clocks = [m.clock.sec * 1_000_000_000 + m.clock.nanosec for _, _, m in ros['/clock']]
    assert [t for t, _, _ in ros['/clock']] == clocks
    assert sorted(set(clocks)) == [k * H_NS for k in range(N + 1)]


def test_ros_bag_truth_agrees_with_the_plant_record(runs):
    _, ros = runs['ros']
    got, _ = _by_stamp(ros['/truth/angular_velocity'])
    rec = runs['plant']
    t_ns = rec['t_ns']
    for s, m in got.items():
        k = int(np.searchsorted(t_ns, s))
        assert t_ns[k] == s
        assert (m.vector.x, m.vector.y, m.vector.z) == tuple(rec['omega'][k])


def test_ros_bag_status_is_the_controllers_json(runs):
    _, ros = runs['ros']
    st = [(t, json.loads(m.data)) for t, _, m in ros['/controller/status']]
    assert st and all(math.isfinite(d['mu']) for _, d in st)
    ts = [d['t'] for _, d in st]
    assert ts == sorted(ts) and ts[-1] == pytest.approx(N * H_NS / 1e9)


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM], ids=['SIGINT', 'SIGTERM'])
def test_signal_closes_a_readable_bag(ros_install, ros_processes, ros, tmp_path, sig):
    from geometry_msgs.msg import Vector3Stamped
    from attitude_ftc.nodes import qos
    bag = tmp_path / 'bag'
    rec = ros_processes.start('recorder', '--ros-args', '-p', 'path:=%s' % bag)
    ctx = ros.context()
    ex = ros.executor(ctx)
    from rclpy.node import Node
    node = ros.add(ex, Node('torque_source', context=ctx))
    pub = node.create_publisher(Vector3Stamped, 'cmd/torque', qos.LOOP)
    wait_for('the recorder to match cmd/torque', lambda: pub.get_subscription_count() >= 1,
             120.0, ros_processes)
    for k in range(1, 6):
        msg = Vector3Stamped()
        msg.header.stamp.sec = k
        msg.vector.x = float(k)
        pub.publish(msg)
    rec.send_signal(sig)
    rec.wait(60)
    log = ros_processes.log(rec)
    assert rec.returncode == 0, log
    assert 'Traceback' not in log
    assert [line for line in log.splitlines() if line.startswith('recorder: bag %s' % bag)]
    info, msgs = read_bag(bag)
    assert info['version'] == 9
    got = [(t, m.vector.x) for t, _, m in msgs.get('/cmd/torque', [])]
    # what arrived before the signal, in order (how much did is up to the scheduler)
    assert got == [(k * 1_000_000_000, float(k)) for k in range(1, len(got) + 1)]


def _one_line_exit_2(r):
    assert r.returncode == 2, (r.returncode, r.stdout, r.stderr)
    assert 'Traceback' not in r.stdout + r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.stderr
    return lines[0]


@pytest.mark.parametrize('case', ['non-empty', 'file', 'missing'])
def test_recorder_refuses_a_bad_path(ros_install, tmp_path, case):
    if case == 'non-empty':
        path = tmp_path / 'old'
        path.mkdir()
        (path / 'keep.txt').write_text('x')
    elif case == 'file':
        path = tmp_path / 'file.txt'
        path.write_text('x')
    args = ['--ros-args'] + ([] if case == 'missing' else ['-p', 'path:=%s' % path])
    r = subprocess.run([ros_install.exe('recorder')] + args, env=ros_install.env,
                       capture_output=True, text=True, timeout=120, stdin=subprocess.DEVNULL)
    line = _one_line_exit_2(r)
    assert line.startswith('recorder: invalid parameters: ')
    assert {'non-empty': 'exists and is not empty', 'file': 'is not a folder',
            'missing': 'path is required'}[case] in line
    if case == 'non-empty':
        assert os.listdir(path) == ['keep.txt']


@pytest.mark.parametrize('case', ['non-empty', 'under-a-file'])
def test_simulate_bag_refuses_a_bad_path_before_the_run(tmp_path, case):
    if case == 'non-empty':
        path = tmp_path / 'old'
        path.mkdir()
        (path / 'keep.txt').write_text('x')
    else:
        (tmp_path / 'file.txt').write_text('x')
        path = tmp_path / 'file.txt' / 'bag'
    r = subprocess.run([sys.executable, '-m', 'attitude_ftc.simulate', '--bag', str(path),
                        '--no-plot'], capture_output=True, text=True, timeout=120,
                       cwd=str(tmp_path), env=dict(os.environ, PYTHONPATH=str(REPO)))
    line = _one_line_exit_2(r)
    assert line.startswith('python -m attitude_ftc.simulate: error: --bag: ')
    assert r.stdout == ''               # refused before the run


def test_plant_start_gate_holds_t0_until_the_second_subscriber(
        ros_install, ros_processes, ros):
    """
    A plant with start_subscribers=2 and only the estimator reading truth/attitude.

    It publishes nothing (so no state beyond t = 0) however long the rest of the loop is
    up: checked once every other publisher of the loop has matched this test's readers
    and the plant has since reported twice on /diagnostics that it is waiting. A second
    truth/attitude reader then opens the gate and the whole run follows, from t = 0.
    """
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import QuaternionStamped, Vector3Stamped
    from rclpy.node import Node
    from rosgraph_msgs.msg import Clock
    from attitude_ftc.nodes import qos
    from attitude_ftc.nodes.recorder import QUEUE
    n = 100                             # duration 1 s / h (config/fig1_regulation.yaml)
    args = ['--ros-args', '--params-file', ros_install.config('fig1_regulation')]
    plant = ros_processes.start('plant', *(args + ['-p', 'start_subscribers:=2',
                                                   '-p', 'duration:=1.0']))
    ros_processes.start('estimator', *args)
    ros_processes.start('controller', *args)
    ctx = ros.context()
    ex = ros.executor(ctx)
    node = ros.add(ex, Node('gate_probe', context=ctx))
    got = collections.defaultdict(list)

    def keep(topic):
        return lambda m: got[topic].append(
            m.clock.sec * 1_000_000_000 + m.clock.nanosec if topic == '/clock'
            else stamp(m))

    subs = [node.create_subscription(Vector3Stamped, t, keep(t), QUEUE)
            for t in ('truth/angular_velocity', 'estimate/angular_velocity', 'cmd/torque')]
    subs += [node.create_subscription(QuaternionStamped, 'estimate/attitude',
                                      keep('estimate/attitude'), QUEUE),
             node.create_subscription(Clock, '/clock', keep('/clock'), QUEUE)]
    waiting = []

    def on_diag(msg):
        for st in msg.status:
            if st.name == '/plant':
                v = {kv.key: kv.value for kv in st.values}
                waiting.append((v['waiting_subscribers'], v['steps'], v['t']))

    node.create_subscription(DiagnosticArray, '/diagnostics', on_diag, qos.MONITOR)
    ros.spin_until(ex, lambda: all(s.get_publisher_count() >= 1 for s in subs)
                   and node.count_subscribers('/truth/attitude') == 1, 120.0,
                   'every loop publisher to match and the estimator to read truth/attitude')
    del waiting[:]
    # (or, should the gate leak, the loop stepping or the plant exiting: failed at once)
    ros.spin_until(ex, lambda: len(waiting) >= 2 or plant.poll() is not None or any(
        s > 0 for stamps in got.values() for s in stamps), 120.0,
        'two /diagnostics reports of the waiting plant')
    assert plant.poll() is None, ros_processes.logs()
    assert all(w == ('true', '0', '0.000000') for w in waiting), waiting
    # nothing beyond t = 0 went out (in fact nothing at all: the gate is closed)
    assert all(s == 0 for stamps in got.values() for s in stamps), dict(got)
    assert 'waiting for 2 subscribers on /truth/attitude' in ros_processes.log(plant)

    node.create_subscription(QuaternionStamped, 'truth/attitude',
                             keep('truth/attitude'), QUEUE)
    ros.spin_until(ex, lambda: n * H_NS in got['cmd/torque'] or plant.poll() is not None,
                   300.0, 'the loop to run to its duration once the gate opened')
    assert plant.wait(60) == 0, ros_processes.logs()
    ros.spin_until(ex, lambda: n * H_NS in got['truth/attitude'], 60.0,
                   'the final state on truth/attitude')
    for topic in ('truth/attitude', 'truth/angular_velocity', 'estimate/attitude', '/clock'):
        assert sorted(set(got[topic])) == [k * H_NS for k in range(n + 1)], topic
    assert ros_processes.log(plant).count('starting at t=0') == 1

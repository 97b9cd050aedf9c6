"""
Shared fixtures.

ROS isolation comes first: before anything imports rclpy, every test run gets a private DDS domain
(unless ROS_DOMAIN_ID is already set) and discovery restricted to this machine's loopback. The
domain is one of 1..101 (the ids whose DDS ports stay below Linux's ephemeral port range) that no
other test run on this machine holds: each run keeps an exclusive lock on
``<tmp>/attitude_ftc_ros_domain_<id>.lock`` for its lifetime, so two runs at once (several
worktrees, CI beside a developer) never share a domain.

ROS fixtures:
* ``ros_context``   -- a fresh rclpy Context per test, always shut down afterwards.
* ``ros_install``   -- session-wide ``colcon build`` of the package into a temp
  workspace; ``.env`` is the environment colcon's setup script would give
  (PYTHONPATH -> install site-packages, AMENT_PREFIX_PATH), without the source tree.
* ``ros_processes`` -- starts installed executables, and stops (SIGINT, then SIGKILL)
  every one of them when the test ends, passed or failed.
"""
import atexit
import fcntl
import gc
import os
from pathlib import Path
import shutil
import signal
import subprocess
import sys
import tempfile
import time

from hypothesis import settings as hypothesis_settings
import pytest

# Property tests: no example database and the same examples on every run (a failure
# reproduces; nothing depends on the draw). The cache Hypothesis keeps besides (the
# constants it collects from the code under test, ./.hypothesis by default) goes to a
# temporary directory of this run, removed at exit: nothing is written in the checkout.
_HYPOTHESIS_DIR = tempfile.mkdtemp(prefix='attitude_ftc_hypothesis_')
os.environ.setdefault('HYPOTHESIS_STORAGE_DIRECTORY', _HYPOTHESIS_DIR)
atexit.register(shutil.rmtree, _HYPOTHESIS_DIR, True)
# The compiled Monte Carlo kernel's numba cache (attitude_ftc.floatjit, ~/.cache by
# default) goes to a temporary directory of this run too, removed at exit: the first
# compiled batch of the run compiles it, the worker processes the tests start load it.
_NUMBA_DIR = tempfile.mkdtemp(prefix='attitude_ftc_numba_')
os.environ.setdefault('NUMBA_CACHE_DIR', _NUMBA_DIR)
atexit.register(shutil.rmtree, _NUMBA_DIR, True)
hypothesis_settings.register_profile('attitude_ftc', database=None, derandomize=True)
hypothesis_settings.load_profile('attitude_ftc')

DOMAINS = range(1, 102)     # 0..101 keep clear of the ephemeral ports; 0 is everyone's


def _claim_domain():
    """
    Claim a free domain id, searched from one derived from the pid.

    A free domain id (searched from one derived from the pid) and the open lock file
    that holds it, or (an id from the pid, None) if all are held.
    """
    first = os.getpid() % len(DOMAINS)
    for i in range(len(DOMAINS)):
        domain = DOMAINS[(first + i) % len(DOMAINS)]
        path = os.path.join(tempfile.gettempdir(), 'attitude_ftc_ros_domain_%d.lock' % domain)
        f = open(path, 'a')
        try:
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            f.close()
            continue
        return domain, f
    return DOMAINS[first], None


if not os.environ.get('ROS_DOMAIN_ID'):
    _DOMAIN, _DOMAIN_LOCK = _claim_domain()     # the lock lives as long as this process
    os.environ['ROS_DOMAIN_ID'] = str(_DOMAIN)
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ.setdefault('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp')

REPO = Path(__file__).resolve().parents[1]
EXECUTABLES = ('plant', 'estimator', 'controller', 'reference', 'sim')


class RosSession:
    """
    Hold the rclpy objects of one test, all torn down by :meth:`close`.

    rclpy objects of one test: contexts, executors and nodes, all torn down by
    :meth:`close` (executors shut down, nodes destroyed, contexts shut down).
    """

    def __init__(self):
        self.contexts = []
        self.executors = []
        self.nodes = []

    def context(self, args=None):
        """
        Return a fresh, initialised Context.

        A fresh, initialised Context; ``args`` are command-line style arguments after
        the program name, e.g. ['--ros-args', '--params-file', path].
        """
        import rclpy
        from rclpy.context import Context
        ctx = Context()
        rclpy.init(args=['test'] + list(args or []), context=ctx)
        self.contexts.append(ctx)
        return ctx

    def executor(self, ctx):
        from attitude_ftc.nodes.entry import make_executor
        ex = make_executor(ctx)
        self.executors.append(ex)
        return ex

    def add(self, executor, node):
        self.nodes.append(node)
        executor.add_node(node)
        return node

    def spin_until(self, executor, done, timeout=120.0, what='the condition'):
        """
        Spin until ``done()`` is true, or fail naming ``what`` never happened.

        Spin until ``done()`` is true (a guard against hangs, not a timing check);
        fail naming ``what`` never happened.
        """
        deadline = time.monotonic() + timeout
        while not done():
            if time.monotonic() > deadline:
                raise AssertionError('gave up waiting for %s after %.0f s' % (what, timeout))
            executor.spin_once(timeout_sec=0.05)

    def wait(self, executor, future, timeout=120.0):
        executor.spin_until_future_complete(future, timeout_sec=timeout)
        if not future.done():
            raise AssertionError('gave up waiting after %.0f s' % timeout)
        return future.result()

    def dispose(self, ctx):
        """
        Tear down ``ctx`` with its executors and nodes now (as :meth:`close` does).

        E.g. a finished loop whose nodes must not answer the samples of the next loop of
        the same test.
        """
        executors = [e for e in self.executors if e.context is ctx]
        nodes = [n for n in self.nodes if n.context is ctx]
        self.executors = [e for e in self.executors if e not in executors]
        self.nodes = [n for n in self.nodes if n not in nodes]
        self.contexts.remove(ctx)
        _tear_down(executors, nodes, [ctx])

    def close(self):
        """Tear everything down now, the DDS participants included (:func:`_tear_down`)."""
        executors, nodes, contexts = self.executors, self.nodes, self.contexts
        self.executors, self.nodes, self.contexts = [], [], []
        _tear_down(executors, nodes, contexts)


def _tear_down(executors, nodes, contexts):
    """
    Shut down ``executors``, destroy ``nodes``, shut down ``contexts``, then collect.

    rclpy destroys a node's handle (and with a context's last node its DDS participant)
    only once nothing uses it: an executor keeps its nodes in use until it is garbage.
    So the nodes leave their executors first and every object is dropped and collected
    here: no participant of a finished test lives on to be destroyed by the garbage
    collector in the middle of a later test (Fast DDS 2.14 can deadlock destroying a
    participant while its discovery listener runs, more likely the more participants
    announce themselves meanwhile).
    """
    import rclpy
    for ex in executors:
        for node in list(ex.get_nodes()):
            ex.remove_node(node)
        ex.shutdown()
    for node in nodes:
        node.destroy_node()
    for ctx in contexts:
        rclpy.try_shutdown(context=ctx)
    del executors[:], nodes[:], contexts[:]
    gc.collect()


@pytest.fixture
def ros():
    session = RosSession()
    try:
        yield session
    finally:
        session.close()


@pytest.fixture
def ros_context(ros):
    """One initialised Context, shut down after the test."""
    return ros.context()


class ParamClient:
    """The rcl_interfaces services ``ros2 param`` uses, on a target node."""

    def __init__(self, ros, executor, ctx, target):
        from rcl_interfaces.srv import (DescribeParameters, GetParameters, ListParameters,
                                        SetParameters, SetParametersAtomically)
        from rclpy.node import Node
        self.ros = ros
        self.executor = executor
        self.target = target
        self.node = ros.add(executor, Node('param_client_%d' % len(ros.nodes), context=ctx))
        self.types = {'describe_parameters': DescribeParameters,
                      'get_parameters': GetParameters, 'list_parameters': ListParameters,
                      'set_parameters': SetParameters,
                      'set_parameters_atomically': SetParametersAtomically}
        self.clients = {n: self.node.create_client(t, '%s/%s' % (target, n))
                        for n, t in self.types.items()}

    def call(self, service, **fields):
        client = self.clients[service]
        deadline = time.monotonic() + 60.0
        while not client.service_is_ready():
            if time.monotonic() > deadline:
                raise AssertionError('service %s/%s not available' % (self.target, service))
            self.executor.spin_once(timeout_sec=0.05)
        req = self.types[service].Request(**fields)
        return self.ros.wait(self.executor, client.call_async(req), timeout=60.0)

    def list(self):  # noqa: A003 (the ros2 param verb, as ParamClient's other methods)
        return list(self.call('list_parameters').result.names)

    def get(self, names):
        """{name: python value} through get_parameters."""
        from rclpy.parameter import parameter_value_to_python
        res = self.call('get_parameters', names=list(names))
        return {n: _plain(parameter_value_to_python(v)) for n, v in zip(names, res.values)}

    def describe(self, names):
        return {d.name: d for d in self.call('describe_parameters',
                                             names=list(names)).descriptors}

    def set(self, **values):  # noqa: A003 (the ros2 param verb)
        """set_parameters, one result per parameter."""
        return list(self.call('set_parameters', parameters=_msgs(values)).results)

    def set_atomically(self, **values):
        return self.call('set_parameters_atomically', parameters=_msgs(values)).result

    def dump(self):
        """Return the YAML document ``ros2 param dump <target>`` writes."""
        import yaml
        names = sorted(self.list())
        values = self.get(names)
        params = {}
        for name in names:          # dotted names nest, as ros2param's dump does
            d = params
            parts = name.split('.')
            for part in parts[:-1]:
                d = d.setdefault(part, {})
            d[parts[-1]] = values[name]
        return yaml.dump({self.target: {'ros__parameters': params}}, default_flow_style=False)


def _plain(v):
    if isinstance(v, (list, tuple)) or type(v).__name__ == 'array':
        return list(v)
    return v


def _msgs(values):
    from rclpy.parameter import Parameter
    return [Parameter(k, value=v).to_parameter_msg() for k, v in values.items()]


@pytest.fixture
def param_client(ros):
    """Return a factory of ParamClients, called as (executor, ctx, '/controller')."""
    return lambda executor, ctx, target: ParamClient(ros, executor, ctx, target)


class Install:
    """A colcon install space of attitude_ftc."""

    def __init__(self, root):
        self.root = Path(root)
        self.prefix = self.root / 'install' / 'attitude_ftc'
        self.lib = self.prefix / 'lib' / 'attitude_ftc'
        self.share = self.prefix / 'share' / 'attitude_ftc'
        self.site = self.prefix / 'lib' / ('python%d.%d' % sys.version_info[:2]) / \
            'site-packages'
        env = dict(os.environ)
        # What `. install/setup.bash` does (hook/pythonpath.dsv, ament_prefix_path.dsv),
        # minus the source tree that scripts/bootstrap puts on PYTHONPATH.
        old = [p for p in env.get('PYTHONPATH', '').split(os.pathsep)
               if p and Path(p).resolve() != REPO]
        env['PYTHONPATH'] = os.pathsep.join([str(self.site)] + old)
        env['AMENT_PREFIX_PATH'] = os.pathsep.join(
            [str(self.prefix)] + [p for p in env.get('AMENT_PREFIX_PATH', '').split(
                os.pathsep) if p])
        env['PYTHONUNBUFFERED'] = '1'
        env['RCUTILS_COLORIZED_OUTPUT'] = '0'
        self.env = env

    def exe(self, name):
        return str(self.lib / name)

    def config(self, name):
        return str(self.share / 'config' / (name + '.yaml'))


def colcon_build(root):
    """Run colcon build of the repo into ``root``/{build,install,log}; return the result."""
    root = Path(root)
    colcon = str(Path(sys.executable).with_name('colcon'))
    cmd = [colcon, '--log-base', str(root / 'log'), 'build',
           '--base-paths', str(REPO),
           '--build-base', str(root / 'build'),
           '--install-base', str(root / 'install'),
           '--event-handlers', 'console_direct-', 'desktop_notification-']
    env = dict(os.environ)
    env.pop('COLCON_DEFAULTS_FILE', None)
    return subprocess.run(cmd, cwd=str(root), env=env, capture_output=True, text=True,
                          timeout=600)


@pytest.fixture(scope='session')
def ros_install(tmp_path_factory):
    root = tmp_path_factory.mktemp('colcon_ws')
    result = colcon_build(root)
    if result.returncode != 0:
        pytest.fail('colcon build failed:\n%s\n%s' % (
            result.stdout[-4000:], result.stderr[-4000:]))
    inst = Install(root)
    inst.build_output = result.stdout + result.stderr
    return inst


class Processes:
    """Installed executables started by one test; all stopped at the end."""

    def __init__(self, install, log_dir):
        self.install = install
        self.log_dir = Path(log_dir)
        self.procs = []

    def start(self, exe, *args, name=None):
        name = name or exe
        out = open(self.log_dir / (name + '.log'), 'w')
        p = subprocess.Popen([self.install.exe(exe)] + list(args), env=self.install.env,
                             stdout=out, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL)
        p.log_path = self.log_dir / (name + '.log')
        p.log_file = out
        p.name = name
        self.procs.append(p)
        return p

    def log(self, p):
        if not p.log_file.closed:
            p.log_file.flush()
        return p.log_path.read_text()

    def wait_exit(self, p, timeout=300.0):
        """Wait until ``p`` exits by itself (bounded: a guard against hangs); return its log."""
        try:
            p.wait(timeout)
        except subprocess.TimeoutExpired:
            raise AssertionError('%s never exited:\n%s' % (p.name, self.logs())) from None
        return self.log(p)

    def stop(self, p, timeout=10.0):
        """SIGINT (rclpy shuts down cleanly), then SIGKILL. Returns the exit status."""
        if p.poll() is None:
            p.send_signal(signal.SIGINT)
            try:
                p.wait(timeout)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait(timeout)
        p.log_file.close()
        return p.returncode

    def stop_all(self):
        for p in reversed(self.procs):
            if p.poll() is None:
                p.send_signal(signal.SIGINT)
        deadline = time.monotonic() + 10.0
        for p in self.procs:
            try:
                p.wait(max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
            if not p.log_file.closed:
                p.log_file.close()

    def logs(self):
        out = []
        for p in self.procs:
            if not p.log_file.closed:
                p.log_file.flush()
            out.append('--- %s (rc=%s) ---\n%s' % (
                p.name, p.poll(), p.log_path.read_text()[-3000:]))
        return '\n'.join(out)


@pytest.fixture
def ros_processes(ros_install, tmp_path):
    procs = Processes(ros_install, tmp_path)
    try:
        yield procs
    finally:
        procs.stop_all()

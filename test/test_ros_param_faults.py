"""
Every parameter of every node refuses bad values with a reason.

Every parameter of every node refuses wrong types, NaN, +-Inf and out-of-range values
with a reason: at start-up (overrides and params files, in process for all of them,
through the installed executables for NaN / Inf of each) and at run time through the
rcl_interfaces parameter services (nothing changes); a rejected atomic multi-parameter
set changes nothing on any node.
"""
import math

from attitude_ftc.nodes import controller, estimator, plant, reference
from attitude_ftc.nodes.params import StartupError
from attitude_ftc.nodes.sim import NODE_CLASSES
from fault_matrix import record
import pytest
from rcl_interfaces.msg import ParameterType
from rclpy.node import Node
from rclpy.parameter import Parameter
import yaml

pytestmark = pytest.mark.ros

SPECS = {'plant': plant.SPECS, 'estimator': estimator._specs(),
         'controller': controller.SPECS, 'reference': reference.SPECS}
CLASSES = {cls.__name__.lower(): cls for cls in NODE_CLASSES}


def bad_values(spec):
    """(kind, value) pairs ``spec`` must refuse."""
    t = spec.type
    out = []
    if t == ParameterType.PARAMETER_DOUBLE:
        out += [('type', 'fast'), ('type', True), ('type', 3)]
        out += [('nan', math.nan), ('inf', math.inf), ('inf', -math.inf)]
        if spec.range is not None:
            lo, hi = spec.range
            out.append(('range', lo - 1.0))
            if math.isfinite(hi):
                out.append(('range', hi + 1.0))
    elif t == ParameterType.PARAMETER_INTEGER:
        out += [('type', 2.5), ('type', 'x'), ('type', True)]
        lo, hi = spec.range
        out.append(('range', lo - 1))
        if hi < 2 ** 63 - 1:
            out.append(('range', hi + 1))
    elif t == ParameterType.PARAMETER_BOOL:
        out += [('type', 'yes'), ('type', 1), ('type', 1.0)]
    elif t == ParameterType.PARAMETER_STRING:
        out += [('type', 1.0), ('type', True), ('type', [1.0, 2.0])]
        if spec.choices or spec.name == 'mode':
            out.append(('range', 'no-such-choice'))
    elif t == ParameterType.PARAMETER_DOUBLE_ARRAY:
        n = spec.length or len(spec.default) or 3     # an unset array: a wheel's row
        out += [('type', ['a'] * n), ('type', 1.0), ('type', [1] * n)]
        out += [('nan', [math.nan] * n), ('inf', [1.0] * (n - 1) + [math.inf])]
        if spec.length is not None:
            out.append(('range', [0.0] * (n + 1)))
    assert out, spec
    return out


CASES = [(node, spec.name, kind, value) for node, specs in SPECS.items()
         for spec in specs for kind, value in bad_values(spec)]


def test_every_parameter_has_bad_values():
    names = {(n, s) for n, s, _, _ in CASES}
    assert names == {(n, s.name) for n, specs in SPECS.items() for s in specs}
    kinds = {(n, s): {k for nn, ss, k, _ in CASES if (nn, ss) == (n, s)} for n, s in names}
    for (n, s), k in kinds.items():
        assert 'type' in k, (n, s)


class _Probing:
    """Mixin: a node whose constructor fails is destroyed before the error goes on."""

    def __init__(self, **kwargs):
        try:
            super().__init__(**kwargs)
        except StartupError:
            self.destroy_node()
            raise


@pytest.mark.parametrize('node', list(SPECS))
def test_startup_refuses_every_bad_value(ros, node):
    """
    At start-up every bad value is refused, naming the parameter.

    Start-up: each bad value as a parameter override (what a params file or -p gives
    the node) raises StartupError with a reason naming the parameter.
    """
    ctx = ros.context()
    # A node that lives through the loop: else each failing probe is the context's only
    # node, and rmw_fastrtps destroys and re-creates the context's DDS participant with
    # it (some 30 times here); Fast DDS 2.14 can deadlock destroying a participant while
    # its discovery listener runs (rmw destroy_participant spinning in set_listener).
    ros.nodes.append(Node('probe_keeper', context=ctx))
    cls = type('Probe' + node, (_Probing, CLASSES[node]), {})
    n = 0
    for name, kind, value in [(s, k, v) for nd, s, k, v in CASES if nd == node]:
        with pytest.raises(StartupError) as err:
            cls(context=ctx, parameter_overrides=[Parameter(name, value=value)])
        assert name in str(err.value), (name, kind, value, str(err.value))
        n += 1
    record('params_startup_' + node, 'every parameter of /%s given a wrong type, NaN, '
           '+-Inf or an out-of-range value as a start-up override (%d cases)' % (node, n),
           'refused, one-line reason naming the parameter (StartupError: exit status 2)',
           {}, cases=n)


@pytest.mark.parametrize('node', list(SPECS))
def test_runtime_refuses_every_bad_value_and_changes_nothing(ros, param_client, node):
    """
    At run time every bad value is refused and changes nothing.

    Run time, through /<node>/set_parameters: every bad value is refused with a
    reason; get_parameters and the node's own values are unchanged afterwards.
    """
    ctx = ros.context()
    ex = ros.executor(ctx)
    target = ros.add(ex, CLASSES[node](context=ctx))
    pc = param_client(ex, ctx, '/' + node)
    names = [s.name for s in SPECS[node]]
    before = pc.get(names)
    # The values the node runs on (its parameter glue's, read by its callbacks): a
    # refused set that reached them would change what the node does while
    # get_parameters still showed the old value; no public interface shows them.
    internal = dict(target._params.values)
    cases = [(s, k, v) for nd, s, k, v in CASES if nd == node]
    reasons = {}
    # one service call per round: each parameter at most once per call
    rounds = []
    for name, kind, value in cases:
        for r in rounds:
            if name not in r:
                r[name] = (kind, value)
                break
        else:
            rounds.append({name: (kind, value)})
    for r in rounds:
        results = pc.set(**{n: v for n, (k, v) in r.items()})
        for (name, (kind, value)), res in zip(r.items(), results):
            assert not res.successful, (node, name, kind, value)
            assert res.reason, (node, name, kind, value)
            reasons.setdefault(kind, res.reason)
    assert pc.get(names) == before
    assert target._params.values == internal
    record('params_runtime_' + node, 'set_parameters on /%s: every parameter with a wrong '
           'type, NaN, +-Inf, out of range, bad choice or wrong length (%d cases)' % (
               node, len(cases)), 'all refused with a reason, nothing changed', {},
           cases=len(cases), sample_reasons=reasons)


ATOMIC = {
    'plant': {'disturbance': [1.0, 1.0, 1.0], 'substeps': 4, 'torque_limit': math.nan},
    'estimator': {'rate_noise_std': 0.002, 'seed': 5, 'attitude_noise_std': -1.0},
    'controller': {'t_f': 20.0, 'k': 2.0, 'torque_limit': 10.0, 'kappa': math.inf},
    'reference': {'hold': False, 'omega_d0': [0.1, 0.1, 0.1],
                  'sigma_d0': [0.0, math.nan, 0.0]},
}


@pytest.mark.parametrize('node', list(SPECS))
def test_rejected_atomic_set_changes_nothing(ros, param_client, node):
    """
    A rejected atomic set changes nothing.

    set_parameters_atomically with good values and one bad one: refused with the bad
    one's reason, no value changes, the node applies nothing (same core objects).
    """
    ctx = ros.context()
    ex = ros.executor(ctx)
    target = ros.add(ex, CLASSES[node](context=ctx))
    pc = param_client(ex, ctx, '/' + node)
    values = ATOMIC[node]
    before = pc.get(list(values))
    # what the node runs on (see above) and the core objects it builds from it: no
    # public interface shows that a refused set changed or rebuilt none of them
    internal = dict(target._params.values)
    objects = {k: v for k, v in vars(target).items() if k in (
        'config', '_ctrl', '_backend', '_ref', '_body')}
    res = pc.set_atomically(**values)
    bad = list(values)[-1]
    assert not res.successful and bad in res.reason, res.reason
    assert pc.get(list(values)) == before
    assert target._params.values == internal
    for k, v in objects.items():
        assert getattr(target, k) is v, k
    # the same set without the bad value goes through
    good = {k: v for k, v in values.items() if k != bad}
    assert pc.set_atomically(**good).successful
    assert pc.get(list(good)) == good
    record('params_atomic_' + node, 'set_parameters_atomically on /%s: %s valid + %s bad'
           % (node, ', '.join(list(good)), bad), 'refused (%s); nothing changed, nothing '
           're-applied' % res.reason, {})


def _run(install, exe, *args):
    import subprocess
    return subprocess.run([install.exe(exe)] + list(args), env=install.env,
                          capture_output=True, text=True, timeout=120,
                          stdin=subprocess.DEVNULL)


@pytest.mark.parametrize('exe,content,word', [
    ('plant', {'/plant': {'torque_timeout': '.nan'}}, 'torque_timeout'),
    ('plant', {'/plant': {'torque_limit': '.inf'}}, 'torque_limit'),
    ('estimator', {'/estimator': {'rate_noise_std': '.inf'}}, 'rate_noise_std'),
    ('estimator', {'/estimator': {'attitude_noise_std': '.nan'}}, 'attitude_noise_std'),
    ('controller', {'/controller': {'t_f': '.nan'}}, 't_f'),
    ('controller', {'/controller': {'k': '.inf'}}, 'k'),
    ('controller', {'/controller': {'stale_timeout': '-.inf'}}, 'stale_timeout'),
    ('reference', {'/reference': {'sigma_d0': '[0.0, .nan, 0.0]'}}, 'sigma_d0'),
    ('reference', {'/reference': {'omega_d0': '[.inf, 0.0, 0.0]'}}, 'omega_d0'),
    ('sim', {'/controller': {'kappa': '.nan'}}, 'kappa'),
], ids=lambda v: v if isinstance(v, str) else '')
def test_nan_inf_params_file_exits_with_a_clear_message(ros_install, tmp_path, exe,
                                                        content, word):
    """
    A params file with NaN / Inf exits with a clear one-line message.

    The installed executables: a params file with NaN / Inf exits with status 2 and
    one line naming the parameter, no traceback.
    """
    (node, params), = content.items()
    text = '%s:\n  ros__parameters:\n%s' % (node, ''.join(
        '    %s: %s\n' % kv for kv in params.items()))
    yaml.safe_load(text)                   # it is YAML (the rcl parser reads .nan / .inf)
    path = tmp_path / 'bad.yaml'
    path.write_text(text)
    out = _run(ros_install, exe, '--ros-args', '--params-file', str(path))
    assert out.returncode == 2, (out.returncode, out.stdout, out.stderr)
    assert 'Traceback' not in out.stderr + out.stdout
    line = out.stderr.strip().splitlines()[-1]
    assert 'invalid parameters' in line and word in line, line
    record('params_file_%s_%s' % (exe, word), 'installed `%s --ros-args --params-file` '
           'with %s: %s' % (exe, word, list(params.values())[0]), 'exit 2: %s' % line, {})

"""
Keep docs/REFERENCE.md and the nodes' TOPICS tables from drifting.

Every node, started in-process over real DDS, has exactly the publishers and
subscriptions its table lists, and the file is what ``attitude_ftc.nodes.reference_doc``
generates.
"""
import importlib
from pathlib import Path
import time

from attitude_ftc.nodes import reference_doc
import pytest

pytestmark = pytest.mark.ros

ROOT = Path(__file__).resolve().parents[1]
# Relative names must follow the namespace. One namespace per case: a node of the same
# name that an earlier case destroyed can stay in this process's graph cache for a while
# (its participant's removal is asynchronous), and a graph query by node name may answer
# for it (a lifecycle node that shut down keeps only ~/transition_event until destroyed).
NAMESPACE = '/sat1'


def _graph(node):
    name, ns = node.get_name(), node.get_namespace()
    pubs = {(t, ty) for t, types in node.get_publisher_names_and_types_by_node(name, ns)
            for ty in types if t not in reference_doc.INFRASTRUCTURE}
    subs = {(t, ty) for t, types in node.get_subscriber_names_and_types_by_node(name, ns)
            for ty in types}
    return pubs, subs


def _rows(node, topics, lockstep, wheels=False):
    """Return (resolved name, type, direction, QoS profile) of the rows in effect."""
    rows = []
    for name, msg_type, direction, qos_field, when, _ in topics:
        assert when in ('', 'lockstep', 'real time', 'wheels', 'no wheels'), (name, when)
        assert direction in ('pub', 'sub'), (name, direction)
        if when == 'lockstep' and not lockstep or when == 'real time' and lockstep:
            continue
        if when == 'wheels' and not wheels or when == 'no wheels' and wheels:
            continue
        profile = reference_doc.qos_profile(reference_doc.qos_name(qos_field, lockstep))
        rows.append((node.resolve_topic_name(name), msg_type, direction, profile))
    return rows


def _expected(rows):
    return ({(t, ty) for t, ty, d, _ in rows if d == 'pub'},
            {(t, ty) for t, ty, d, _ in rows if d == 'sub'})


def _check_qos(node, rows):
    """Check the reliability and durability of the node's endpoints against the table."""
    for topic, _, direction, profile in rows:
        infos = (node.get_publishers_info_by_topic(topic) if direction == 'pub'
                 else node.get_subscriptions_info_by_topic(topic))
        mine = [i for i in infos if i.node_name == node.get_name()
                and i.node_namespace == node.get_namespace()]
        assert mine, (topic, direction)
        for info in mine:
            got = (info.qos_profile.reliability, info.qos_profile.durability)
            assert got == (profile.reliability, profile.durability), (
                '%s %s of %s: QoS %s, the table says %s' % (
                    direction, topic, node.get_name(), got,
                    (profile.reliability, profile.durability)))


def _cases():
    """Yield (module, class, executable, wheels): with wheels for the nodes that have them."""
    for mod_name, class_name, exe in reference_doc.NODE_MODULES:
        yield pytest.param(mod_name, class_name, exe, False, id=exe)
        names = {s.name for s in reference_doc.node_specs(reference_doc.node_module(mod_name))}
        if 'wheel_axes' in names:
            yield pytest.param(mod_name, class_name, exe, True, id=exe + '-wheels')


@pytest.mark.parametrize('lockstep', [True, False], ids=['lockstep', 'realtime'])
@pytest.mark.parametrize('mod_name,class_name,exe,wheels', list(_cases()))
def test_live_topics_equal_the_table(ros, tmp_path, mod_name, class_name, exe, wheels,
                                     lockstep):
    namespace = '%s_%s%s_%s' % (NAMESPACE, exe, '_wheels' if wheels else '',
                                'lockstep' if lockstep else 'realtime')
    from rclpy.parameter import Parameter
    module = importlib.import_module('attitude_ftc.nodes.' + mod_name)
    ctx = ros.context()
    ex = ros.executor(ctx)
    names = {s.name for s in reference_doc.node_specs(module)}
    overrides = [Parameter('lockstep', value=lockstep)] if 'lockstep' in names else []
    if wheels:                          # the 4-wheel pyramid of config/rw_slew.yaml
        from attitude_ftc.constants import PYRAMID_AXES
        overrides.append(Parameter('wheel_axes', value=[x for row in PYRAMID_AXES
                                                        for x in row]))
    if 'path' in names:                 # the recorder's required bag folder
        overrides.append(Parameter('path', value=str(tmp_path / 'bag')))
    node = ros.add(ex, getattr(module, class_name)(
        context=ctx, namespace=namespace, parameter_overrides=overrides))
    assert node.get_fully_qualified_name() == '%s/%s' % (namespace, exe)
    rows = _rows(node, module.TOPICS, lockstep, wheels)
    want = _expected(rows)
    deadline = time.monotonic() + 30.0
    got = _graph(node)
    while got != want and time.monotonic() < deadline:
        ex.spin_once(timeout_sec=0.05)
        got = _graph(node)
    assert got[0] == want[0], ('publishers of %s differ from %s.TOPICS: extra %s, missing %s'
                               % (exe, mod_name, got[0] - want[0], want[0] - got[0]))
    assert got[1] == want[1], ('subscriptions of %s differ from %s.TOPICS: extra %s, '
                               'missing %s' % (exe, mod_name, got[1] - want[1],
                                               want[1] - got[1]))
    _check_qos(node, rows)


def test_reference_doc_is_generated():
    path = ROOT / 'docs' / 'REFERENCE.md'
    assert path.read_text() == reference_doc.render(), (
        'docs/REFERENCE.md is out of date; run: %s' % reference_doc.COMMAND)


def test_reference_doc_check_command(tmp_path):
    stale = tmp_path / 'REFERENCE.md'
    stale.write_text('old\n')
    assert reference_doc.main(['--check', str(stale)]) == 1
    assert reference_doc.main(['--write', str(stale)]) == 0
    assert reference_doc.main(['--check', str(stale)]) == 0
    assert reference_doc.main(['--check', str(tmp_path / 'missing.md')]) == 2

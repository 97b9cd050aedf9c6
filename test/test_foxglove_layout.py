"""
The Foxglove layout (config/foxglove/attitude_loop.json) plots what a bag holds.

The file is what attitude_ftc.foxglove_layout generates; every message path names a
topic the recorder writes (attitude_ftc.bag.TOPICS, as the absolute name of a loop in the
global namespace) and a numeric field of that topic's message type, looked up in the
ROS message classes (the same type support rclpy publishes with); the colcon install has
the file under share/attitude_ftc/foxglove. That a recorded bag carries every topic the
layout plots is test_ros_bag's.
"""
import importlib
import json
from pathlib import Path

from attitude_ftc import bag, foxglove_layout
import pytest

ROOT = Path(__file__).resolve().parents[1]
FILE = ROOT / 'config' / 'foxglove' / 'attitude_loop.json'
NUMERIC = ('double', 'float', 'boolean', 'int32', 'uint32', 'int64', 'uint64')


def _message_class(type_name):
    package, _, name = type_name.split('/')
    return getattr(importlib.import_module(package + '.msg'), name)


def _field_type(cls, path):
    """Return the type name of ``path`` (a.b.c) in message class ``cls``."""
    kind = None
    for part in path.split('.'):
        fields = cls.get_fields_and_field_types()
        assert part in fields, '%s has no field %r' % (cls.__name__, part)
        kind = fields[part]
        if '/' in kind:                 # a nested message
            pkg, name = kind.split('/')
            cls = getattr(importlib.import_module(pkg + '.msg'), name)
    return kind


def test_file_is_the_generated_layout():
    assert FILE.read_text() == foxglove_layout.text()
    data = json.loads(FILE.read_text())
    ids = set(data['configById'])
    grid = data['layout']
    assert {grid['first']['first'], grid['first']['second'], grid['second']['first'],
            grid['second']['second']} == ids == {p[0] for p in foxglove_layout.PANELS}
    assert all(pid.startswith('Plot!') for pid in ids)


def test_every_path_is_a_recorded_topic_and_a_numeric_field():
    recorded = {('/' + t.name.lstrip('/')): t.msgtype for t in bag.TOPICS}
    paths = foxglove_layout.message_paths()
    assert {t for t, _ in paths} >= {'/truth/attitude', '/truth/angular_velocity',
                                     '/cmd/torque', '/controller/mu'}
    for topic, field in paths:
        assert topic in recorded, '%s is not a topic the recorder writes' % topic
        kind = _field_type(_message_class(recorded[topic]), field)
        assert kind in NUMERIC, (topic, field, kind)


@pytest.mark.ros
def test_install_has_the_layout(ros_install):
    installed = ros_install.share / 'foxglove' / 'attitude_loop.json'
    assert installed.read_text() == FILE.read_text()

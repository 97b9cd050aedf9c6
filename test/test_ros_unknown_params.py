"""
Unknown parameters (a params file entry or ``-p`` no node declares): one warning line.

The nodes run in this process; rclpy's console log goes to this process's stderr (file
descriptor 2), which pytest's ``capfd`` captures.
"""
from attitude_ftc.nodes.controller import Controller
from attitude_ftc.nodes.estimator import Estimator
import pytest
import yaml

pytestmark = pytest.mark.ros


def write_params(tmp_path, sections):
    path = tmp_path / 'params.yaml'
    path.write_text(yaml.safe_dump({name: {'ros__parameters': params}
                                    for name, params in sections.items()}))
    return str(path)


def start(ros, capfd, args, *classes):
    """Create the nodes in one context; return them and the lines they logged."""
    capfd.readouterr()
    ctx = ros.context(['--ros-args'] + args)
    ex = ros.executor(ctx)
    nodes = [ros.add(ex, cls(context=ctx)) for cls in classes]
    return nodes, capfd.readouterr().err.splitlines()


def unknown_lines(lines, node=None):
    return [line for line in lines if 'unknown parameter' in line and
            (node is None or '[%s]' % node in line)]


def test_misspelt_entry_warns_once_with_the_closest_name(ros, capfd, tmp_path):
    """
    A misspelt controller entry gives one warning naming it and the closest name.

    The node still starts, with the correctly spelt entries of the file applied, and the
    unknown name is not left declared.
    """
    path = write_params(tmp_path, {'/controller': {'kapa': 0.9, 't_f': 20.0}})
    (ctl,), lines = start(ros, capfd, ['--params-file', path], Controller)
    warned = unknown_lines(lines)
    assert len(warned) == 1, lines
    assert '[controller]' in warned[0] and 'WARN' in warned[0]
    assert warned[0].endswith("unknown parameter 'kapa' (did you mean 'kappa'?) in the "
                              'params file or -p arguments; ignored'), warned[0]
    assert ctl._params.unknown == ['kapa']
    assert not ctl.has_parameter('kapa')
    assert ctl.get_parameter('t_f').value == 20.0 and ctl.config.t_f == 20.0
    assert ctl.get_parameter('kappa').value == 0.995    # the default: kapa is ignored
    desc = ctl.describe_parameter('t_f')                # declared again with its descriptor
    assert 'convergence time' in desc.description


def test_other_nodes_sections_do_not_warn_the_controller(ros, capfd, tmp_path):
    """
    A /plant section and a /controller section of known names: no warning.

    rclpy's own parameters (use_sim_time, a qos_overrides entry, which rclpy reads when
    an entity asks for it) are known too and stay declared.
    """
    qos_name = 'qos_overrides./controller/mu.publisher.depth'
    path = write_params(tmp_path, {
        '/plant': {'duration': 5.0, 'torque_timeout': 0.5, 'substeps': 1},
        '/controller': {'kappa': 0.9, 'use_sim_time': True,
                        'qos_overrides': {'/controller/mu': {'publisher': {'depth': 5}}}}})
    (ctl,), lines = start(ros, capfd, ['--params-file', path], Controller)
    assert unknown_lines(lines) == [], lines
    assert ctl.get_parameter('kappa').value == 0.9
    assert ctl.get_parameter('use_sim_time').value is True
    assert ctl.get_parameter(qos_name).value == 5


def test_wildcard_section(ros, capfd, tmp_path):
    """
    ``/**`` entries reach every node: only a name no node declares is reported.

    ``duration`` (the plant's) and ``control_period`` (not the estimator's) are meant
    for other nodes; ``kapa`` is unknown to all, reported once by each node, with a hint
    where the node has a close name. The controller's own section still wins.
    """
    path = write_params(tmp_path, {
        '/**': {'use_sim_time': True, 'duration': 5.0, 'control_period': 0.01,
                'kapa': 0.9, 'kappa': 0.8},
        '/controller': {'kappa': 0.9}})
    (ctl, est), lines = start(ros, capfd, ['--params-file', path], Controller, Estimator)
    assert unknown_lines(lines, 'controller') == [
        line for line in lines if "[controller]: unknown parameter 'kapa' (did you mean "
        "'kappa'?)" in line], lines
    assert len(unknown_lines(lines, 'controller')) == 1, lines
    est_lines = unknown_lines(lines, 'estimator')
    assert len(est_lines) == 1 and "'kapa'" in est_lines[0], lines
    assert ctl.get_parameter('kappa').value == 0.9
    assert est.get_parameter('use_sim_time').value is True


def test_command_line_parameter(ros, capfd):
    """``-p kapa:=0.9`` is reported the same way; ``-p t_f:=20.0`` is not."""
    (ctl,), lines = start(ros, capfd, ['-p', 'kapa:=0.9', '-p', 't_f:=20.0'], Controller)
    warned = unknown_lines(lines)
    assert len(warned) == 1 and "'kapa' (did you mean 'kappa'?)" in warned[0], lines
    assert ctl.config.t_f == 20.0

"""
launch/attitude_loop.launch.py without the launch package (it is not on PyPI).

The plan (attitude_ftc.nodes.launch_plan) is checked as data: its arguments and
defaults, the nodes per scenario and per argument value, that every executable it starts
is a console script of setup.py and of the colcon install, that every params file it
names is installed; the launch file's source (parsed with ast) declares exactly the
plan's arguments with the plan's defaults. A real ``launch`` run of the file happens
only where the launch package is importable.
"""
import ast
import json
import os
from pathlib import Path
import re
import subprocess
import sys

from attitude_ftc.nodes import launch_plan
from attitude_ftc.nodes.defaults import CONFIG_FILES
import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]
LAUNCH = ROOT / 'launch' / 'attitude_loop.launch.py'


def _console_scripts():
    text = (ROOT / 'setup.py').read_text()
    return dict(re.findall(r"'(\w+) = (attitude_ftc\.nodes\.\w+:main)'", text))


def test_arguments_and_defaults():
    assert [a.name for a in launch_plan.ARGUMENTS] == [
        'scenario', 'params_file', 'duration', 'overrides', 'namespace', 'realtime', 'record']
    assert launch_plan.DEFAULTS == {'scenario': 'fig4_noise_fft', 'params_file': '',
                                    'duration': '', 'overrides': '', 'namespace': '',
                                    'realtime': 'false', 'record': ''}
    for a in launch_plan.ARGUMENTS:
        assert a.description


def test_default_plan_is_the_lockstep_regulation_loop():
    nodes = launch_plan.plan()
    assert [n.executable for n in nodes] == ['plant', 'estimator', 'controller']
    assert [n.ends_launch for n in nodes] == [True, False, False]
    for n in nodes:
        assert n.params_file == 'fig4_noise_fft.yaml' and n.overrides == {}
        assert n.namespace == ''


@pytest.mark.parametrize('scenario', sorted(CONFIG_FILES))
def test_reference_only_for_tracking(scenario):
    names = [n.executable for n in launch_plan.plan(scenario)]
    assert ('reference' in names) == (scenario in ('fig3_tracking', 'rw_slew'))


def test_realtime_namespace_and_record(tmp_path):
    bag = tmp_path / 'run1'
    nodes = launch_plan.plan('fig3_tracking', namespace='sc1', realtime='true',
                             record=str(bag))
    assert [n.executable for n in nodes] == ['recorder', 'plant', 'estimator',
                                             'controller', 'reference']
    for n in nodes[1:]:
        assert n.overrides == {'lockstep': False, 'use_sim_time': False}
    assert all(n.namespace == 'sc1' for n in nodes)
    rec = nodes[0]
    assert rec.params_file is None
    # real time: no start gate (the plant's clock runs whoever listens)
    assert rec.overrides == {'path': str(bag), 'use_sim_time': False}
    assert launch_plan.plan(record=str(bag))[0].overrides['use_sim_time'] is True
    assert not bag.exists()             # the plan only checks the path


def _loop_publications(executables, wheels=False):
    """
    Return the loop and /clock topics the nodes' TOPICS tables say they publish.

    ``wheels``: with the wheel topics (the nodes publish them with wheel_axes set).
    """
    import importlib
    out = set()
    for exe in executables:
        for name, _, way, profile, when, _ in importlib.import_module(
                'attitude_ftc.nodes.' + exe).TOPICS:
            if way == 'pub' and profile in ('LOOP', 'CLOCK') and (
                    when != 'wheels' or wheels):
                out.add(name)
    return out


@pytest.mark.parametrize('scenario', ['fig1_regulation', 'fig3_tracking', 'rw_slew'])
def test_lockstep_record_gates_the_start_on_the_recorder(tmp_path, scenario):
    nodes = launch_plan.plan(scenario, record=str(tmp_path / 'run1'))
    by_exe = {n.executable: n for n in nodes}
    # the plant starts once the estimator and the recorder read truth/attitude
    assert by_exe['plant'].overrides == {'start_subscribers': 2}
    for exe in set(by_exe) - {'plant', 'recorder'}:
        assert by_exe[exe].overrides == {}
    rec = by_exe['recorder'].overrides
    # ... and the recorder subscribes truth/attitude once it has matched every other
    # publisher of the loop the launch starts
    wheels = scenario == 'rw_slew'
    want = _loop_publications(set(by_exe) - {'recorder'}, wheels) - {'truth/attitude'}
    assert set(rec['wait_for']) == want and len(rec['wait_for']) == len(want)
    assert ('reference/attitude' in want) == (scenario in ('fig3_tracking', 'rw_slew'))
    assert ('wheels/state' in want and 'cmd/wheel_torque' in want) == wheels
    assert {'truth/angular_velocity', '/clock', 'estimate/attitude',
            'estimate/angular_velocity', 'cmd/torque'} <= want
    assert rec['use_sim_time'] is True


@pytest.mark.parametrize('values, says', [
    ({'scenario': 'fig4'}, "unknown scenario 'fig4'; choose from: " + ', '.join(CONFIG_FILES)),
    ({'realtime': 'maybe'}, 'launch argument realtime must be true or false'),
    ({'duration': '-1'}, 'launch argument duration must be a number of seconds >= 0'),
    ({'duration': 'five'}, 'launch argument duration must be a number of seconds >= 0'),
    ({'overrides': '{controler.t_f: 20.0}'},
     "launch argument overrides: no node 'controler' in this launch (did you mean "
     "'controller'?)"),
    ({'overrides': '{controller.tf: 20.0}'},
     "launch argument overrides: node controller has no parameter 'tf' (did you mean "
     "'t_f'?)"),
    ({'overrides': '{reference.hold: true}'},
     "launch argument overrides: no node 'reference' in this launch (it starts only in "
     'track mode)'),
    ({'overrides': 'controller.t_f'}, 'launch argument overrides must be a mapping'),
    ({'overrides': '{t_f: 20.0}'}, "launch argument overrides: 't_f' is not "
     '<node>.<parameter>'),
    ({'overrides': '{a: [}'}, 'launch argument overrides is not YAML'),
    ({'params_file': '/nonexistent/my.yaml'},
     'launch argument params_file: cannot read /nonexistent/my.yaml'),
], ids=['scenario', 'realtime', 'duration<0', 'duration', 'node', 'parameter',
        'reference', 'not-a-mapping', 'no-node', 'yaml', 'params_file'])
def test_bad_arguments_are_one_line_errors(values, says):
    with pytest.raises(ValueError) as err:
        launch_plan.plan(**values)
    assert str(err.value).startswith(says) and '\n' not in str(err.value)


def test_duration_and_overrides_go_on_top_of_the_params_file():
    nodes = {n.name: n for n in launch_plan.plan(
        'fig1_regulation', duration='5', realtime='true', overrides=(
            '{controller.t_f: 20, plant: {disturbance: [0, 0, 1], duration: 7.5}, '
            'estimator.seed: 3, controller.qos_overrides./cmd/torque.publisher.depth: 5}'))}
    # duration:= first, then the overrides (applied last); integers for doubles are
    # doubles; the realtime overrides stay
    assert nodes['plant'].overrides == {'lockstep': False, 'use_sim_time': False,
                                        'duration': 7.5, 'disturbance': [0.0, 0.0, 1.0]}
    assert nodes['controller'].overrides == {
        'lockstep': False, 'use_sim_time': False, 't_f': 20.0,
        'qos_overrides./cmd/torque.publisher.depth': 5}
    assert type(nodes['controller'].overrides['t_f']) is float
    assert nodes['estimator'].overrides['seed'] == 3        # an integer parameter
    assert launch_plan.plan(duration='5')[0].overrides == {'duration': 5.0}
    # the mode of an override decides the nodes
    names = [n.name for n in launch_plan.plan('fig1_regulation',
                                              overrides='{controller.mode: track}')]
    assert names == ['plant', 'estimator', 'controller', 'reference']


def test_params_file_replaces_the_scenario(tmp_path):
    path = tmp_path / 'mine.yaml'
    path.write_text(yaml.safe_dump({
        '/**': {'ros__parameters': {'use_sim_time': True}},
        'controller': {'ros__parameters': {'mode': 'track', 't_f': 12.0}},
        '/plant': {'ros__parameters': {'duration': 3.0}}}))
    nodes = launch_plan.plan(params_file=str(path), namespace='sat1')
    assert [n.name for n in nodes] == ['plant', 'estimator', 'controller', 'reference']
    assert {n.params_file for n in nodes} == {str(path)}
    sections = {n.name: yaml.safe_load(launch_plan.params_text(n, '/nowhere'))
                for n in nodes}
    assert sections['controller'] == {'/**/controller': {'ros__parameters': {
        'use_sim_time': True, 'mode': 'track', 't_f': 12.0}}}
    assert sections['plant'] == {'/**/plant': {'ros__parameters': {
        'use_sim_time': True, 'duration': 3.0}}}
    assert sections['estimator'] == {'/**/estimator': {'ros__parameters': {
        'use_sim_time': True}}}
    path.write_text('- a list\n')
    with pytest.raises(ValueError, match='is not a params file'):
        launch_plan.plan(params_file=str(path))


def test_existing_bag_folder_is_refused(tmp_path):
    (tmp_path / 'run1').mkdir()
    (tmp_path / 'run1' / 'x').write_text('')
    with pytest.raises(ValueError, match='record: .* exists and is not empty'):
        launch_plan.plan(record=str(tmp_path / 'run1'))


@pytest.mark.parametrize('scenario', sorted(CONFIG_FILES))
def test_params_text_is_the_nodes_section_for_any_namespace(scenario):
    file_data = yaml.safe_load((ROOT / 'config' / launch_plan.config_file(scenario))
                               .read_text())
    for n in launch_plan.plan(scenario, namespace='sat1', record='bag'):
        text = launch_plan.params_text(n, str(ROOT / 'config'))
        if n.params_file is None:
            assert text is None and n.executable == 'recorder'
            continue
        assert yaml.safe_load(text) == {'/**/' + n.name: file_data['/' + n.name]}


@pytest.mark.ros
def test_params_text_reaches_a_node_in_a_namespace(ros, tmp_path):
    from attitude_ftc.nodes.plant import Plant
    # fig2_disturbance's plant: d = [1, 1, 1] N m (config/fig2_disturbance.yaml), not
    # the default zero disturbance
    plant_plan, = [n for n in launch_plan.plan('fig2_disturbance', namespace='sat1')
                   if n.name == 'plant']
    path = tmp_path / 'plant.yaml'
    path.write_text(launch_plan.params_text(plant_plan, str(ROOT / 'config')))
    ctx = ros.context(['--ros-args', '--params-file', str(path), '-r', '__ns:=/sat1'])
    plant = ros.add(ros.executor(ctx), Plant(context=ctx))
    assert plant.get_fully_qualified_name() == '/sat1/plant'
    assert list(plant.get_parameter('disturbance').value) == [1.0, 1.0, 1.0]
    assert plant.get_parameter('use_sim_time').value is True


def test_every_executable_is_a_console_script():
    scripts = _console_scripts()
    plans = [launch_plan.plan(s, record='') for s in CONFIG_FILES]
    started = {n.executable for p in plans for n in p} | {'recorder'}
    assert started <= set(scripts), started - set(scripts)


def _declarations(tree):
    """Return the DeclareLaunchArgument calls of a file: (call, enclosing comprehension)."""
    parents = {child: node for node in ast.walk(tree) for child in ast.iter_child_nodes(node)}
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Call) and getattr(node.func, 'id', None) == \
                'DeclareLaunchArgument':
            comp = parents.get(node)
            out.append((node, comp if isinstance(comp, ast.ListComp) else None))
    return out


def test_launch_file_declares_exactly_the_plans_arguments():
    """One DeclareLaunchArgument per row of launch_plan.ARGUMENTS: name, default, text."""
    tree = ast.parse(LAUNCH.read_text())
    (call, comp), = _declarations(tree)
    assert comp is not None, 'DeclareLaunchArgument outside a comprehension over ARGUMENTS'
    gen, = comp.generators
    assert ast.unparse(gen.iter) == 'launch_plan.ARGUMENTS' and not gen.ifs
    var = gen.target.id
    assert [ast.unparse(a) for a in call.args] == ['%s.name' % var]
    assert {k.arg: ast.unparse(k.value) for k in call.keywords} == {
        'default_value': '%s.default' % var, 'description': '%s.description' % var}
    defs = [n.name for n in tree.body if isinstance(n, ast.FunctionDef)]
    assert 'generate_launch_description' in defs


@pytest.mark.ros
def test_install_has_the_launch_file_executables_and_params(ros_install):
    assert (ros_install.share / 'launch' / LAUNCH.name).read_text() == LAUNCH.read_text()
    for scenario in CONFIG_FILES:
        for n in launch_plan.plan(scenario):
            exe = ros_install.lib / n.executable
            assert exe.is_file() and os.access(exe, os.X_OK), exe
            if n.params_file:
                assert (ros_install.share / 'config' / n.params_file).is_file()
    assert (ros_install.lib / 'recorder').is_file()


@pytest.mark.ros
@pytest.mark.slow
def test_real_launch_of_fig3_tracking_ends_with_the_plant(ros_install, tmp_path):
    # (a module of the package, not just the name: the repo's launch/ folder is one too)
    pytest.importorskip('launch_ros.actions',
                        reason='the ROS 2 launch and launch_ros packages are not on PyPI')
    code = ('import sys, launch; from launch.actions import IncludeLaunchDescription; '
            'from launch.launch_description_sources import PythonLaunchDescriptionSource; '
            'ls = launch.LaunchService(); ls.include_launch_description('
            'IncludeLaunchDescription(PythonLaunchDescriptionSource(sys.argv[1]), '
            'launch_arguments={"scenario": "fig3_tracking", "namespace": "sat1", '
            '"record": sys.argv[2]}.items()));'
            ' sys.exit(ls.run())')
    bag = tmp_path / 'bag'
    r = subprocess.run([sys.executable, '-c', code,
                        str(ros_install.share / 'launch' / LAUNCH.name), str(bag)],
                       env=ros_install.env, cwd=str(tmp_path), capture_output=True,
                       text=True, timeout=600)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    assert 'duration reached at t=30.000' in r.stdout + r.stderr
    assert (bag / 'metadata.yaml').is_file()
    # in the namespace, every node has its section of config/fig3_tracking.yaml: the
    # controller tracks (its default mode is not track)
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    with open(bag / 'bag.mcap', 'rb') as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        modes = {json.loads(msg.data)['mode'] for _, _, _, msg in
                 reader.iter_decoded_messages(topics=['/sat1/controller/status'])}
    assert modes == {'track'}, modes


def _start_plan(ros_processes, nodes, config_dir, tmp_path):
    """
    Start a plan's nodes as the launch file does: one process each, in the plan's order.

    Each gets its section of the params file and its overrides as a ``/**`` params file
    (what launch_ros writes for a dict of parameters), its name and namespace.
    """
    procs = {}
    for n in nodes:
        args = ['--ros-args', '-r', '__node:=' + n.name]
        if n.namespace:
            args += ['-r', '__ns:=/' + n.namespace]
        text = launch_plan.params_text(n, config_dir)
        if text is not None:
            path = tmp_path / ('%s.yaml' % n.name)
            path.write_text(text)
            args += ['--params-file', str(path)]
        if n.overrides:
            path = tmp_path / ('%s_overrides.yaml' % n.name)
            path.write_text(yaml.safe_dump({'/**': {'ros__parameters': n.overrides}}))
            args += ['--params-file', str(path)]
        procs[n.name] = ros_processes.start(n.executable, *args)
    return procs


def _warnings(text):
    """
    Return the WARN / ERROR lines of a process's output (and any traceback).

    But the plant's report of a stall of the running loop (no torque for a state after
    t = 0 within torque_timeout, 0.5 s of wall time): the machine stalling the loop is
    not the launch's doing, and a loaded machine may.
    """
    stall = re.compile(r'\[WARN\].*\[plant\]: no cmd/torque stamped t=(\d+\.\d+) s')
    out = []
    for line in text.splitlines():
        m = stall.search(line)
        if m and float(m.group(1)) > 0.0:
            continue
        if '[WARN]' in line or '[ERROR]' in line or 'Traceback' in line:
            out.append(line)
    return out


@pytest.mark.ros
@pytest.mark.parametrize('scenario, record', [('fig1_regulation', False),
                                              ('fig3_tracking', True)])
def test_clean_launch_logs_no_warning_and_one_summary(ros_processes, tmp_path, scenario,
                                                      record):
    """
    The launch's processes, as the plan starts them (duration:=5), on a loaded machine.

    No process logs a WARN or ERROR line (nor a traceback); the plant prints the
    convergence summary once and exits 0 at t = 5 s; the others end quietly on SIGINT,
    as the launch's shutdown sends it.
    """
    install = ros_processes.install
    nodes = launch_plan.plan(scenario, duration='5', namespace='sat1',
                             record=str(tmp_path / 'bag') if record else '')
    procs = _start_plan(ros_processes, nodes, str(install.share / 'config'), tmp_path)
    plant = procs['plant']
    ros_processes.wait_exit(plant)
    assert plant.returncode == 0, ros_processes.logs()
    for name, p in procs.items():
        if name != 'plant':
            if name == 'recorder':      # it ends by itself once the plant is gone
                p.wait(60)
            assert ros_processes.stop(p) == 0, ros_processes.logs()
    logs = {name: ros_processes.log(p) for name, p in procs.items()}
    for name, text in logs.items():
        assert _warnings(text) == [], '%s:\n%s' % (name, text)
        assert text.count('t [s]') == (name == 'plant'), '%s:\n%s' % (name, text)
    assert 'duration reached at t=5.000 s after 500 steps' in logs['plant']
    assert 'maneuver armed at t=0.000 s (first estimate)' in logs['controller']
    if record:
        assert (tmp_path / 'bag' / 'metadata.yaml').is_file()

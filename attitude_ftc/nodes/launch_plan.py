"""
What launch/attitude_loop.launch.py starts, as plain data (no ``launch`` import).

The launch file declares :data:`ARGUMENTS`, calls :func:`plan` with their values and
turns each :class:`NodePlan` into a ``launch_ros.actions.Node``; the plant's exit (at
its duration) ends the launch. Keeping the decisions here lets them be tested without
the ``launch`` package, which is not on PyPI.

The launch arguments (strings, as launch passes them):

* ``scenario``: a params file config/<scenario>.yaml (a name of
  :data:`attitude_ftc.nodes.defaults.CONFIG_FILES`); default fig4_noise_fft.
* ``params_file``: a user's params file instead of the scenario's (sections ``/plant``,
  ``plant``, ``/**/plant``, ... and ``/**`` for every node, as ``ros2 param dump`` or the
  config files write them); default empty: the scenario's.
* ``duration``: the plant's duration (s of simulated time, 0 = run forever); default
  empty: the params file's.
* ``overrides``: any node parameter, a YAML mapping ``{controller.t_f: 20.0,
  plant: {disturbance: [0.1, 0.0, 0.0]}}`` (node.parameter or node: {parameter: value});
  integers given for a double parameter are taken as doubles; an unknown node or
  parameter is a one-line error naming the closest one. Applied last (over duration).
* ``namespace``: the nodes' namespace (default empty: the global one).
* ``realtime``: false (default) runs lockstep sim time; true sets lockstep:=false and
  use_sim_time:=false on every node.
* ``record``: a bag path (a new folder): the ``recorder`` is started first, writing it;
  empty: no bag. In lockstep the start is gated so that the bag has the run from t = 0:
  the plant gets ``start_subscribers`` = :data:`START_SUBSCRIBERS` (the estimator and
  the recorder read truth/attitude) and the recorder ``wait_for`` = every other topic
  the launched nodes publish (:func:`published_topics`): it reads truth/attitude, which
  opens the gate, only once it has matched all their publishers.

Nodes: plant, estimator, controller, and the reference only when the scenario's
controller mode is 'track'.

Parameters: the config files name the nodes /plant, /estimator, ... (the global
namespace, as ``ros2 run`` and ``sim`` use them), a key rcl does not match for a node in
a namespace (/sat1/plant). The launch hands each node :func:`params_text` instead: its
section of the file under the key ``/**/<name>``, which matches the node in any
namespace.
"""
from dataclasses import dataclass, field
import os

from .defaults import CONFIG_FILES, DEFAULTS as NODE_DEFAULTS, scenario_params
from ..bag import check_path
from ..scenarios import SCENARIOS

PACKAGE = 'attitude_ftc'
#: the plant's start_subscribers when recording: the estimator and the recorder
START_SUBSCRIBERS = 2
#: what the plant (but truth/attitude), the estimator and the controller publish
PUBLISHED = ('truth/angular_velocity', '/clock', 'estimate/attitude',
             'estimate/angular_velocity', 'cmd/torque')
#: what the reference node publishes (track mode)
REFERENCE_TOPICS = ('reference/attitude', 'reference/angular_velocity',
                    'reference/angular_acceleration')
#: what the plant and the controller publish with reaction wheels (wheel_axes set)
WHEEL_TOPICS = ('wheels/state', 'cmd/wheel_torque')


@dataclass(frozen=True)
class Argument:
    """A launch argument: name, default value (a string, as launch passes it), text."""

    name: str
    default: str
    description: str


ARGUMENTS = (
    Argument('scenario', 'fig4_noise_fft',
             'Scenario (params file config/<scenario>.yaml): one of '
             + ', '.join(CONFIG_FILES)),
    Argument('params_file', '',
             "A params file of your own instead of the scenario's (sections /plant, "
             '/estimator, /controller, /reference or /** as ros2 param dump writes them); '
             "empty: the scenario's"),
    Argument('duration', '',
             'Simulated seconds after which the plant stops and the launch ends, with the '
             "convergence summary (0 = run until Ctrl-C); empty: the params file's"),
    Argument('overrides', '',
             'Any node parameter, as a YAML mapping: "{controller.t_f: 20.0, '
             'plant: {disturbance: [0.1, 0.0, 0.0]}}"; applied last'),
    Argument('namespace', '', 'Namespace of every node (empty: the global namespace)'),
    Argument('realtime', 'false',
             'false: lockstep sim time (the plant owns /clock); true: real time, '
             'lockstep:=false and use_sim_time:=false on every node'),
    Argument('record', '',
             'If not empty: a new folder for a rosbag2 bag (MCAP) of the loop, written by '
             'the recorder node'),
)

DEFAULTS = {a.name: a.default for a in ARGUMENTS}
#: the controller's mode when a params file does not set it
CONTROLLER_MODE = NODE_DEFAULTS['controller']['mode']


@dataclass(frozen=True)
class NodePlan:
    """
    One node process of the launch.

    ``executable`` a console script of the package, ``params_file`` the file name under
    share/attitude_ftc/config (or None), ``overrides`` parameters set on top of it,
    ``ends_launch``: the launch shuts down when this process exits.
    """

    executable: str
    name: str
    namespace: str = ''
    params_file: str = None
    overrides: dict = field(default_factory=dict)
    ends_launch: bool = False


def _flag(name, text):
    value = str(text).strip().lower()
    if value in ('true', '1', 'yes', 'on'):
        return True
    if value in ('false', '0', 'no', 'off', ''):
        return False
    raise ValueError('launch argument %s must be true or false, got %r' % (name, text))


def config_file(scenario):
    """Return the params file name of ``scenario`` (ValueError listing the valid ones)."""
    if scenario not in CONFIG_FILES:
        raise ValueError('unknown scenario %r; choose from: %s' % (
            scenario, ', '.join(CONFIG_FILES)))
    return scenario + '.yaml'


def _load_params(path):
    """Return the YAML mapping of a params file; ValueError (one line) if it is none."""
    import yaml
    try:
        with open(path) as f:
            data = yaml.safe_load(f)
    except OSError as exc:
        raise ValueError('launch argument params_file: cannot read %s (%s)' % (
            path, exc.strerror or exc)) from None
    except yaml.YAMLError as exc:
        raise ValueError('launch argument params_file: %s is not YAML (%s)' % (
            path, str(exc).splitlines()[0])) from None
    if not isinstance(data, dict):
        raise ValueError('launch argument params_file: %s is not a params file (a mapping '
                         'of node names to ros__parameters)' % path)
    return data


def file_section(data, name):
    """
    Return the parameters of node ``name`` in a params file's mapping.

    Those of ``/**``, then ``/**/<name>``, ``<name>``, ``/<name>`` (later ones win).
    """
    out = {}
    for key in ('/**', '/**/' + name, name, '/' + name):
        section = data.get(key)
        if isinstance(section, dict):
            out.update(section.get('ros__parameters') or {})
    return out


def params_text(node, config_dir):
    """
    Return the params file (YAML text) of ``node``, None if it has no params file.

    ``node``'s section of ``node.params_file`` (a name under ``config_dir`` or an
    absolute path), keyed ``/**/<name>``.
    """
    if not node.params_file:
        return None
    import yaml
    data = _load_params(os.path.join(config_dir, node.params_file))
    section = file_section(data, node.name)
    return yaml.safe_dump({'/**/' + node.name: {'ros__parameters': section}})


def _duration(text):
    import math
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and value >= 0.0):
        raise ValueError('launch argument duration must be a number of seconds >= 0 '
                         '(0 = run forever), got %r' % text)
    return value


def plan(scenario=DEFAULTS['scenario'], namespace=DEFAULTS['namespace'],
         realtime=DEFAULTS['realtime'], record=DEFAULTS['record'],
         params_file=DEFAULTS['params_file'], duration=DEFAULTS['duration'],
         overrides=DEFAULTS['overrides']):
    """Return the NodePlans of a launch with these argument values (strings)."""
    from .overrides import parse_overrides
    lockstep = not _flag('realtime', realtime)
    user = parse_overrides(overrides)
    if params_file:
        params = os.path.abspath(os.path.expanduser(params_file))
        data = _load_params(params)
        file_mode = file_section(data, 'controller').get('mode')
        file_wheels = file_section(data, 'plant').get('wheel_axes')
    else:
        params = config_file(scenario)
        values = scenario_params(SCENARIOS[scenario])
        file_mode = values['controller']['mode']
        file_wheels = values['plant'].get('wheel_axes')
    mode = user.get('controller', {}).get('mode', file_mode or CONTROLLER_MODE)
    wheels = bool(user.get('plant', {}).get('wheel_axes', file_wheels))
    overrides = {} if lockstep else {'lockstep': False, 'use_sim_time': False}
    names = ['plant', 'estimator', 'controller'] + (['reference'] if mode == 'track'
                                                    else [])
    nodes = [NodePlan(n, n, namespace, params, dict(overrides), ends_launch=n == 'plant')
             for n in names]
    if duration != '':
        nodes[0].overrides['duration'] = _duration(duration)
    if record:
        reason = check_path(record)
        if reason:
            raise ValueError('launch argument record: %s' % reason)
        recorder = {'path': os.path.abspath(os.path.expanduser(record)),
                    'use_sim_time': lockstep}
        if lockstep:    # the start gate: the loop starts once the recorder is matched
            nodes[0].overrides['start_subscribers'] = START_SUBSCRIBERS
            recorder['wait_for'] = list(published_topics(mode, wheels))
        nodes.insert(0, NodePlan('recorder', 'recorder', namespace, None, recorder))
    apply_overrides(nodes, user)
    return nodes


def apply_overrides(nodes, user):
    """Put the user's overrides {node: {parameter: value}} on top of the NodePlans."""
    from .overrides import check_overrides
    by_name = {n.name: n for n in nodes}
    for name, values in check_overrides(user, by_name).items():
        by_name[name].overrides.update(values)


def published_topics(mode, wheels=False):
    """
    Return the loop topics the launched nodes publish, but truth/attitude.

    ``wheels``: the plant flies reaction wheels (its wheel_axes set). The recorder of a
    lockstep launch waits for a publisher on each before it subscribes to
    truth/attitude, which opens the plant's start gate, and reads each of them with
    their publishers' history (TRANSIENT_LOCAL): none misses the start of the run.
    """
    return (PUBLISHED + (REFERENCE_TOPICS if mode == 'track' else ())
            + (WHEEL_TOPICS if wheels else ()))

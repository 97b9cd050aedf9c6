r"""
Parameter overrides from the launch command line (``overrides:=``).

    ros2 launch attitude_ftc attitude_loop.launch.py \\
        overrides:="{controller.t_f: 20.0, plant: {disturbance: [0.1, 0.0, 0.0]}}"

The text is one YAML mapping; a key is ``<node>.<parameter>`` (the parameter name may
itself contain dots) or ``<node>`` with a mapping of parameters. Values are YAML values,
as in a params file. :func:`check_overrides` then checks them against the nodes the
launch starts and the parameters each declares (its ``Spec`` rows, the tables
docs/REFERENCE.md is generated from, and rclpy's own ``use_sim_time``): an unknown node
or parameter is a one-line ``ValueError`` naming the closest one. An integer given for a
double (or a list of integers for a double array) becomes a double, as a user means
``t_f: 20``; any other type mismatch or range error is the node's to report (one line on
its stderr, exit status 2, which ends the launch).
"""
import difflib

from rcl_interfaces.msg import ParameterType

from .params import RCLPY_PARAMETERS


def parse_overrides(text):
    """Return {node: {parameter: value}} of an ``overrides`` argument ('' -> {})."""
    if not str(text).strip():
        return {}
    import yaml
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ValueError('launch argument overrides is not YAML: %s' % (
            str(exc).splitlines()[0])) from None
    if not isinstance(data, dict):
        raise ValueError('launch argument overrides must be a mapping such as '
                         '"{controller.t_f: 20.0}", got %r' % text)
    out = {}
    for key, value in data.items():
        key = str(key)
        if isinstance(value, dict) and '.' not in key:
            out.setdefault(key, {}).update({str(k): v for k, v in value.items()})
            continue
        node, dot, name = key.partition('.')
        if not dot or not name:
            raise ValueError('launch argument overrides: %r is not <node>.<parameter> '
                             '(e.g. controller.t_f)' % key)
        out.setdefault(node, {})[name] = value
    return out


def _specs(node):
    from .reference_doc import node_module, node_specs
    return {s.name: s for s in node_specs(node_module(node))}


def _closest(name, names):
    close = difflib.get_close_matches(name, sorted(names), n=1)
    return " (did you mean '%s'?)" % close[0] if close else ''


def _coerce(spec, value):
    if spec is None or isinstance(value, bool):
        return value
    if spec.type == ParameterType.PARAMETER_DOUBLE and isinstance(value, int):
        return float(value)
    if spec.type == ParameterType.PARAMETER_DOUBLE_ARRAY and isinstance(value, list) and \
            all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in value):
        return [float(x) for x in value]
    return value


def check_overrides(user, nodes):
    """
    Return ``user`` checked against ``nodes`` (names of the nodes launched), coerced.

    ValueError (one line) for a node not launched or a parameter it does not declare.
    """
    out = {}
    for node, values in user.items():
        if node not in nodes:
            why = ' (it starts only in track mode)' if node == 'reference' else ''
            raise ValueError('launch argument overrides: no node %r in this launch%s%s; it '
                             'starts %s' % (node, why, _closest(node, nodes),
                                            ', '.join(sorted(nodes))))
        specs = _specs(node)
        known = set(specs) | set(RCLPY_PARAMETERS)
        for name in values:
            if name not in known and not name.startswith('qos_overrides.'):
                raise ValueError('launch argument overrides: node %s has no parameter '
                                 '%r%s' % (node, name, _closest(name, known)))
        out[node] = {name: _coerce(specs.get(name), v) for name, v in values.items()}
    return out

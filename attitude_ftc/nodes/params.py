"""
Parameter declaration and validation shared by the nodes.

Every node lists its parameters as :class:`Spec` rows. :class:`ParamGlue` declares them
with a ``ParameterDescriptor`` (description with units, FloatingPointRange /
IntegerRange where a range exists, the allowed choices in ``additional_constraints``),
checks the start-up values, and installs the two callbacks:

* ``add_on_set_parameters_callback``: validation only, no side effects. The whole
  request (one parameter for ``set_parameters``, all of them for
  ``set_parameters_atomically``) is merged into a copy of the current values, each value
  is checked (finite, length, choice), and the node's ``build`` function constructs the
  candidate core object (e.g. a ``ControllerConfig``, then ``validate()``): any
  ``ValueError`` rejects the request with its message as the reason. Parameters the node
  does not own (``use_sim_time``, ...) are never rejected here.
* ``add_post_set_parameters_callback``: the node's ``apply(values, changed)``.

Unknown parameters: an override (params file entry for the node, ``/**`` wildcard
entry, ``-p name:=value``) that no node of the package declares is reported at start-up
as one warning line per name, with the closest declared name of this node, e.g.
``unknown parameter 'kapa' (did you mean 'kappa'?) in the params file or -p arguments;
ignored``. A name another node of the package declares is not reported: wildcard
sections and ``-p`` apply to every node, so ``duration`` (the plant's) reaching the
controller that way is no typo (the cost: such a name misplaced in the controller's own
section is not reported either). The nodes are created with :func:`node_options`.

Type mismatches (a string for a double, an integer for a double) and range violations
are rejected by rclpy itself before the callback, with its standard reasons
("Wrong parameter type, expected 'Type.DOUBLE' ...", "Parameter kappa out of range ...").
"""
from dataclasses import dataclass
import difflib
import functools
import math

from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                ParameterType, SetParametersResult)
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.parameter import Parameter

INF = math.inf

# Parameters rclpy itself declares on every node: overrides of them are never unknown.
RCLPY_PARAMETERS = ('use_sim_time', 'start_type_description_service')
# qos_overrides.<topic>.<entity>.<policy>: rclpy reads these (declared already or not)
# when an entity is created with QoSOverridingOptions; they are left declared for it.
QOS_OVERRIDES_PREFIX = 'qos_overrides.'
# The declared value of a double-array parameter whose default is none (Spec.unset_default),
# and how rcl reads YAML's null in a params file (as a string), also none
NONE = ''
NULLS = ('null', '~', 'Null', 'NULL')


def node_options(kwargs):
    """
    Return the rclpy Node keyword arguments of a package node.

    ``kwargs`` plus ``automatically_declare_parameters_from_overrides=True``, which
    :class:`ParamGlue` relies on to see the node's overrides (see :func:`take_overrides`).
    """
    return dict({'automatically_declare_parameters_from_overrides': True}, **kwargs)


def empty_list_error(exc):
    """
    Return a :class:`StartupError` for rclpy's ValueError on an override without a value.

    rcl reads an empty list (``[]`` in a params file or a ``-p``) as an override without a
    value, and rclpy's automatic declaration of the overrides (:func:`node_options`) then
    raises a ValueError; None for any other ValueError.
    """
    if 'PARAMETER_NOT_SET' not in str(exc):
        return None
    return StartupError('a parameter is set to an empty list ([]), which rcl reads as no '
                        "value: leave it out (or write '' for none)")


def take_overrides(node):
    """
    Return {name: value} of the node's parameter overrides and undeclare them again.

    Why this route: rclpy has no public accessor for a node's overrides
    (``Node._parameter_overrides`` is private, a Context keeps no argv), and reading the
    ``--params-file`` paths again with ``rclpy.parameter.parameter_dict_from_yaml_file``
    would need the arguments and would duplicate rcl's matching of node names,
    namespaces, remappings and wildcards. A node created with
    ``automatically_declare_parameters_from_overrides=True`` (:func:`node_options`) has
    every override declared by rclpy with rcl's own matching (params files, ``/**``,
    ``-p``, the ``parameter_overrides`` argument), readable through public API. They are
    read here and undeclared, so that the Specs declare them again with their
    descriptors (the override still applies) and an unknown one does not stay
    declared. rclpy's own parameters (``use_sim_time``, ..., ``qos_overrides.*``) stay
    as they are. A side effect: the node's first /parameter_events message lists the
    overrides as new parameters, an unknown one included (no event for undeclaring).
    """
    found = {}
    for name in node.list_parameters([], 0).names:
        if name in RCLPY_PARAMETERS or name.startswith(QOS_OVERRIDES_PREFIX):
            continue
        found[name] = node.get_parameter(name).value
        node.undeclare_parameter(name)
    return found


@functools.lru_cache(maxsize=1)
def package_parameter_names():
    """Return the names of all parameters the nodes of the package declare."""
    # imported here: the node modules import this one
    from . import controller, estimator, plant, reference
    specs = controller.SPECS + plant.SPECS + reference.SPECS + estimator._specs()
    return frozenset(s.name for s in specs)


def report_unknown(node, overrides, own_names):
    """
    Warn once per override that no node of the package declares; return their names.

    The hint is the closest of ``own_names`` (difflib), if any is close.
    """
    known = set(own_names) | set(RCLPY_PARAMETERS) | package_parameter_names()
    unknown = sorted(n for n in overrides if n not in known)
    for name in unknown:
        close = difflib.get_close_matches(name, sorted(own_names), n=1)
        hint = " (did you mean '%s'?)" % close[0] if close else ''
        node.get_logger().warning("unknown parameter '%s'%s in the params file or -p "
                                  'arguments; ignored' % (name, hint))
    return unknown


class StartupError(Exception):
    """Bad parameters at start-up: reported as one line, the process exits non-zero."""


@dataclass(frozen=True)
class Spec:
    """
    One parameter: name, default, description, range, choices, length, read-only.

    One parameter: name, default (its Python type fixes the ROS type), description
    (with units), inclusive range (lo, hi) or None, allowed string choices, exact array
    length, and whether it is read-only.
    """

    name: str
    default: object
    description: str
    range: tuple = None  # noqa: A003 (the field name the descriptor speaks of)
    choices: tuple = ()
    length: int = None
    read_only: bool = False

    @property
    def type(self):  # noqa: A003 (the ROS parameter type)
        d = self.default
        if isinstance(d, bool):
            return ParameterType.PARAMETER_BOOL
        if isinstance(d, int):
            return ParameterType.PARAMETER_INTEGER
        if isinstance(d, float):
            return ParameterType.PARAMETER_DOUBLE
        if isinstance(d, str):
            return ParameterType.PARAMETER_STRING
        if isinstance(d, (tuple, list)) and all(isinstance(x, float) for x in d):
            return ParameterType.PARAMETER_DOUBLE_ARRAY
        raise TypeError('unsupported default for %s: %r' % (self.name, d))

    def constraints(self):
        """Human text of what is allowed (shown by ``ros2 param describe``)."""
        t = self.type
        parts = []
        if self.choices:
            parts.append('one of: ' + ', '.join(self.choices))
        if t == ParameterType.PARAMETER_DOUBLE:
            parts.append('finite double')
        if t == ParameterType.PARAMETER_DOUBLE_ARRAY:
            parts.append('%d finite doubles' % self.length if self.length else 'finite doubles')
            if self.unset_default:
                parts.append("'' = none (the default)")
        if self.range is not None:
            lo, hi = self.range
            parts.append('in [%s, %s]' % (lo, hi))
        return '; '.join(parts)

    def descriptor(self, extra=''):
        d = ParameterDescriptor(name=self.name, type=self.type, description=self.description,
                                read_only=self.read_only, dynamic_typing=self.unset_default)
        text = self.constraints()
        if extra:
            text = (text + '; ' if text else '') + extra
        d.additional_constraints = text
        if self.range is not None:
            lo, hi = self.range
            if d.type == ParameterType.PARAMETER_DOUBLE:
                d.floating_point_range = [FloatingPointRange(
                    from_value=float(lo), to_value=float(hi), step=0.0)]
            elif d.type == ParameterType.PARAMETER_INTEGER:
                d.integer_range = [IntegerRange(from_value=int(lo), to_value=int(hi), step=0)]
        return d

    @property
    def unset_default(self):
        """
        Whether the default is an empty double array ("none": declared as :data:`NONE`).

        rclpy cannot declare an empty double array (it types [] as a byte array), and
        rcl reads an empty YAML list as no value at all, which rclpy then refuses to
        declare; so such a parameter is dynamically typed, '' (or YAML's null) meaning
        none, and a value is a list of doubles. ``ros2 param dump`` writes '' and
        loads back.
        """
        return self.type == ParameterType.PARAMETER_DOUBLE_ARRAY and not len(self.default)

    def normalize(self, value):
        """Return a plain Python value (rclpy hands out array.array for arrays)."""
        if self.type == ParameterType.PARAMETER_DOUBLE_ARRAY:
            if self.unset_default and (value is None or value in (NONE,) + NULLS):
                return ()
            if isinstance(value, (str, bool, int, float)):
                return value            # not an array: check() rejects it
            return tuple(float(x) if isinstance(x, float) else x for x in value)
        return value

    def check(self, value):
        """Reason why ``value`` is not allowed (beyond rclpy's type/range checks), or ''."""
        t = self.type
        if t == ParameterType.PARAMETER_DOUBLE:
            if not math.isfinite(value):
                return '%s must be a finite double, got %r' % (self.name, value)
        elif t == ParameterType.PARAMETER_DOUBLE_ARRAY:
            if not isinstance(value, tuple) or not all(isinstance(x, float) for x in value):
                return '%s must be a list of doubles%s, got %r' % (
                    self.name, " or '' (none)" if self.unset_default else '', value)
            if self.length is not None and len(value) != self.length:
                return '%s must have exactly %d elements, got %d' % (
                    self.name, self.length, len(value))
            if not all(math.isfinite(x) for x in value):
                return '%s must contain finite doubles only, got %r' % (self.name, list(value))
        elif self.choices and value not in self.choices:
            return '%s must be one of %s, got %r' % (self.name, ', '.join(self.choices), value)
        if self.range is not None and t in (ParameterType.PARAMETER_DOUBLE,
                                            ParameterType.PARAMETER_INTEGER):
            lo, hi = self.range
            if not lo <= value <= hi:
                return '%s must be in [%s, %s], got %r' % (self.name, lo, hi, value)
        return ''


def _type_name(t):
    return Parameter.Type(t).name.lower()


class ParamGlue:
    """
    Declares, validates and applies a node's parameters.

    Declares ``specs`` on ``node``; validates with ``build(values)`` (raise ValueError
    to reject) and applies with ``apply(values, changed_names)``.

    ``values`` is a dict name -> plain value of the node's own parameters. Raises
    :class:`StartupError` when the start-up values (defaults + overrides from the
    command line / params file) are not valid.
    """

    def __init__(self, node, specs, build, apply, extra_constraints=None):
        self.node = node
        self.specs = {s.name: s for s in specs}
        self._build = build
        self._apply = apply
        extra = extra_constraints or {}
        overrides = take_overrides(node)
        self.unknown = report_unknown(node, overrides, self.specs)
        for s in specs:
            default = NONE if s.unset_default else s.default
            try:
                node.declare_parameter(s.name, default, s.descriptor(extra.get(s.name, '')))
            except InvalidParameterTypeException:   # e.g. `t_f: 30` for a double
                value = overrides.get(s.name, '?')
                hint = ''
                if s.type == ParameterType.PARAMETER_DOUBLE and isinstance(value, int):
                    hint = '; write %r' % float(value)
                raise StartupError('parameter %r: %r has type %s, expected %s (%s%s)' % (
                    s.name, value, type(value).__name__, _type_name(s.type),
                    s.constraints() or 'see its description', hint)) from None
            except InvalidParameterValueException as exc:   # out of the declared range
                raise StartupError('parameter %r: %s (allowed: %s)' % (
                    s.name, str(exc).split('Reason: ', 1)[-1].rsplit(': ', 1)[0],
                    s.constraints())) from None
        self.values = {n: s.normalize(node.get_parameter(n).value)
                       for n, s in self.specs.items()}
        reason = self.check(self.values)
        if reason:
            raise StartupError(reason)
        node.add_on_set_parameters_callback(self._on_set)
        node.add_post_set_parameters_callback(self._post_set)

    def check(self, values):
        """'' if ``values`` is valid, else the reason."""
        for n, v in values.items():
            reason = self.specs[n].check(v)
            if reason:
                return reason
        try:
            self._build(values)
        except ValueError as exc:
            return str(exc)
        return ''

    def _owned(self, params):
        return [p for p in params if p.name in self.specs]

    def _on_set(self, params):
        owned = self._owned(params)
        if not owned:
            return SetParametersResult(successful=True)
        candidate = dict(self.values)
        for p in owned:
            candidate[p.name] = self.specs[p.name].normalize(p.value)
        reason = self.check(candidate)
        if reason:
            return SetParametersResult(successful=False, reason=reason)
        return SetParametersResult(successful=True)

    def _post_set(self, params):
        owned = self._owned(params)
        if not owned:
            return
        changed = set()
        for p in owned:
            self.values[p.name] = self.specs[p.name].normalize(p.value)
            changed.add(p.name)
        self._apply(dict(self.values), changed)


# -- rows several nodes share -------------------------------------------------------------

def inertia_spec(default, whose):
    return Spec('inertia', default,
                'Inertia tensor J %s (kg m^2, body frame), 9 doubles row-major; symmetric '
                'positive definite' % whose, length=9)


def control_period_spec(default, role):
    return Spec('control_period', default,
                'Control period h (s): %s. Start-up only' % role, range=(1e-6, 3600.0),
                read_only=True)


def timing_record_spec(event):
    return Spec('timing_record_path', '',
                'If not empty: record (stamp, CLOCK_MONOTONIC time) of every %s and write '
                "them to this .npz file when the node shuts down (join the nodes' records "
                'by stamp for per-sample latencies; the last 360000 kept). Start-up only'
                % event, read_only=True)


def lockstep_spec(default, role):
    return Spec('lockstep', default, '%s. Start-up only' % role, read_only=True)

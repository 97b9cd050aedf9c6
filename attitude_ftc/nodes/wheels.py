"""
Reaction wheels on the ROS loop: parameters, ``wheels/state`` and ``cmd/wheel_torque``.

With ``wheel_axes`` set (3N doubles, one spin axis per wheel) the plant flies the core's
hub + wheels body (:class:`attitude_ftc.wheels.WheeledBody`) instead of the ideal torque
actuator, and the controller allocates its body torque to the wheels
(:class:`attitude_ftc.allocation.Allocator`). Without it (the default) neither node
creates anything of this module: the ideal-actuator loop is the one it always was.

Topics (sensor_msgs/JointState, names ``wheel_1`` .. ``wheel_N`` in the order of
``wheel_axes``):

* ``wheels/state`` (plant -> controller), stamped like truth/*: ``velocity`` the wheel
  speeds Omega relative to the body (rad/s, what a tachometer reads) of the state at the
  stamp, ``effort`` the motor torques (N m) the wheels applied over the step that ended at
  the stamp (zero at t = 0), i.e. after the wheels' own torque and speed limits.
* ``cmd/wheel_torque`` (controller -> plant), stamped like cmd/torque (the estimate's
  stamp t_i): ``effort`` the motor torque commands (N m) the plant holds over
  [t_i, t_i + h). In lockstep the plant advances one step per wheel torque stamped with
  its current time, exactly as it does per cmd/torque without wheels; it no longer
  subscribes cmd/torque, which the controller still publishes (the body torque the law
  asks, before allocation).

Per sample, in the order of the headless loop (:mod:`attitude_ftc.wheel_loop`): the
controller waits for the wheel state of the estimate's stamp (lockstep; real time: the
newest), forms h_w = :meth:`~attitude_ftc.wheels.WheelArray.momentum_t` of those speeds and
the estimated rate, computes the law with h_w, allocates the body torque over the same
speeds and publishes the wheel torques; the plant applies them within the motor limits
(:meth:`~attitude_ftc.wheels.WheeledBody.step_t`). The same objects as the headless run, so
the lockstep loop reproduces it bit for bit.

Both topics are checked by the node's :class:`~.input_guard.InputGuard` (stamp rules, one
finite value per wheel, names empty or the wheels'; ``bad_shape``, ``non_finite``, ...):
a rejected message is logged (throttled) and counted, and never reaches the wheels.

Feasibility at arming: when a maneuver is armed the controller runs the core's
:func:`attitude_ftc.plan.check_arming` on the state, the wheel speeds and the maneuver; in
``track`` mode it reads the reference node's parameters (its parameter service, once per
arming) to rebuild the same reference the node flies, so the check sees the whole path.
An infeasible maneuver is one WARNING line per arming (counted: ``infeasible_armings``).
"""
from rclpy.parameter import parameter_value_to_python
from sensor_msgs.msg import JointState

from . import qos
from .conversions import set_stamp
from .params import INF, Spec
from ..allocation import Allocator
from ..constants import HR16_MAX_SPEED, HR16_MAX_TORQUE, HR16_SPIN_INERTIA
from ..wheels import WheelArray, WheeledBody

STATE_TOPIC = 'wheels/state'
COMMAND_TOPIC = 'cmd/wheel_torque'


def _axes_spec():
    return Spec('wheel_axes', (),
                'Reaction wheel spin axes g_i (unit vectors, body frame), one row of 3 per '
                "wheel (3N doubles; they must span the body). '' (the default) or null: no "
                'wheels, the ideal torque actuator (cmd/torque). Start-up only',
                read_only=True)


def _common_specs(whose):
    return [
        _axes_spec(),
        Spec('wheel_inertia', HR16_SPIN_INERTIA,
             'Spin inertia J_s of each wheel about its axis (kg m^2) %s, > 0; the body '
             "inertia is then the spacecraft's without it. Start-up only" % whose,
             range=(0.0, INF), read_only=True),
        Spec('wheel_max_torque', HR16_MAX_TORQUE,
             'Motor torque limit of each wheel (N m) %s; 0 = none. Start-up only' % whose,
             range=(0.0, INF), read_only=True),
        Spec('wheel_max_speed', HR16_MAX_SPEED,
             'Speed limit of each wheel relative to the body (rad/s) %s: at it a wheel '
             'takes no torque that speeds it up; 0 = none. Start-up only' % whose,
             range=(0.0, INF), read_only=True),
    ]


def plant_specs():
    """Return the wheel parameter rows of the plant."""
    return _common_specs('(the plant applies it)') + [
        Spec('wheel_friction', 0.0,
             'Viscous friction b of each wheel (N m s/rad): the net wheel torque is '
             'u_s - b Omega. Start-up only', range=(0.0, INF), read_only=True),
        Spec('wheel_speeds0', (),
             "Initial wheel speeds relative to the body (rad/s), one per wheel; '' (the "
             'default): all zero. Start-up only', read_only=True),
    ]


def controller_specs():
    """Return the wheel parameter rows of the controller (the array it allocates to)."""
    return _common_specs('(the allocation and the arming check assume it)')


CONTROLLER_NAMES = frozenset(s.name for s in controller_specs())


def array_of(v):
    """Return the :class:`WheelArray` of the parameter values, None without wheel_axes."""
    if not v['wheel_axes']:
        return None
    wheels = WheelArray(v['wheel_axes'], v['wheel_inertia'], v['wheel_max_torque'],
                        v['wheel_max_speed'], v.get('wheel_friction', 0.0))
    speeds0 = v.get('wheel_speeds0', ())
    if speeds0 and len(speeds0) != wheels.n:
        raise ValueError('wheel_speeds0 must have one speed per wheel (%d), got %d'
                         % (wheels.n, len(speeds0)))
    return wheels


def _joint_state(wheels, frame):
    msg = JointState()
    msg.header.frame_id = frame
    msg.name = list(wheels.names)
    return msg


class PlantWheels:
    """
    The plant's wheels: their state h_s, the wheeled body, ``wheels/state``.

    ``key`` is the index of the wheels/state publisher in the plant's start-up repeater.
    """

    def __init__(self, plant, wheels, inertia, omega0, speeds0, key):
        self.wheels = wheels
        self.body = WheeledBody(inertia, wheels)
        zero = (0.0,) * wheels.n
        self.zero = zero
        self.hs = wheels.absolute_t(tuple(speeds0) or zero, tuple(omega0))
        self.applied = zero
        self.command = zero
        self.key = key
        self.pub = plant.startup.create_publisher(JointState, STATE_TOPIC, qos.LOOP)
        self.msg = _joint_state(wheels, 'body')
        self.speeds = ()
        self.history = []               # per state: (speeds, h_s)
        self.u_history = []             # per step: (command, applied)

    def rebuild(self, inertia):
        """Take a new body inertia: the same wheels and wheel state."""
        body = WheeledBody(inertia, self.wheels)
        body.n_steps, body.n_torque_limited, body.n_speed_limited = (
            self.body.n_steps, self.body.n_torque_limited, self.body.n_speed_limited)
        self.body = body

    def step_t(self, sigma, omega, command, d, h, substeps, keep):
        """Apply ``command`` (within the wheels' limits) over h: the new (sigma, omega)."""
        sigma, omega, self.hs, self.applied = self.body.step_t(sigma, omega, self.hs, command,
                                                               d, h, substeps)
        self.command = command
        if keep:
            self.u_history.append((command, self.applied))
        return sigma, omega

    def body_torque(self):
        """Return -G_s u_s of the torques applied over the last step (N m, body frame)."""
        b = self.wheels.body_t(self.applied)
        return (-b[0], -b[1], -b[2])

    def publish(self, stamp, omega, keep):
        """Publish the wheel state of the current state (``stamp``: the truth's stamp object)."""
        msg = self.msg
        msg.header.stamp = stamp
        self.speeds = self.wheels.speeds_t(self.hs, omega)
        msg.velocity = self.speeds
        msg.effort = self.applied
        if keep:
            self.history.append((self.speeds, self.hs))
        self.pub.publish(msg)

    def counters(self):
        b = self.body
        return {'wheel_torque_limited': b.n_torque_limited,
                'wheel_speed_limited': b.n_speed_limited}

    def trajectory(self, np):
        """Arrays of the record: speeds and momenta per state, commands and torques per step."""
        n = self.wheels.n
        S = [s for s, _ in self.history]
        H = [h for _, h in self.history]
        C = [c for c, _ in self.u_history]
        U = [u for _, u in self.u_history]
        arr = lambda x: np.array(x, dtype=float).reshape(-1, n)   # noqa: E731
        return {'wheel_speed': arr(S), 'wheel_momentum': arr(H), 'wheel_command': arr(C),
                'wheel_torque': arr(U), 'wheel_axes': np.array(self.wheels.axes),
                'wheel_max_torque': np.array(self.wheels.u_max),
                'wheel_max_speed': np.array(self.wheels.speed_max)}


class _SampleReference:
    """The reference sample at arming, held: what is known without the reference node."""

    def __init__(self, ref):
        self.ref = ref

    def state_t(self, t):
        return self.ref


class ControllerWheels:
    """
    The controller's wheels: ``wheels/state`` in, allocation, ``cmd/wheel_torque`` out.

    ``compute(ns, sigma, omega, ref)`` is the controller's update, called again once the
    wheel state of a parked estimate's stamp arrives (lockstep).
    """

    def __init__(self, node, wheels, lockstep, compute, key):
        self.node = node
        self.wheels = wheels
        self.allocator = Allocator(wheels)
        self.lockstep = lockstep
        self._compute = compute
        self.key = key
        self.names = tuple(wheels.names)
        self.pub = node.startup.create_publisher(JointState, COMMAND_TOPIC, qos.LOOP)
        self.msg = _joint_state(wheels, 'body')
        self._speeds = {}               # lockstep: ns -> speeds of the wheel state
        self._latest = None             # real time: the newest speeds
        self._parked = None             # lockstep: (ns, sigma, omega, ref) waiting for them
        self.speeds = None              # the speeds of the update in progress
        self.last = None                # the Allocation of the last update
        self.counters = {'bad_wheel_states': 0, 'no_wheel_state': 0,
                         'infeasible_armings': 0, 'arming_check_errors': 0}
        self.feasibility = ''           # the last arming check's message ('' = feasible)
        self._check_pending = None
        self._param_client = None
        node.create_subscription(JointState, STATE_TOPIC, self._on_state,
                                 qos.reader(lockstep, sensor=True))

    # -- inputs -------------------------------------------------------------------------
    def _on_state(self, msg):
        verdict, ns, v = self.node.guard.check_joint_ns(STATE_TOPIC, msg, 'velocity',
                                                        self.names)
        if not verdict:
            self.counters['bad_wheel_states'] += 1
            return
        if not self.lockstep:
            self._latest = v
            return
        if verdict == 'duplicate':
            return
        speeds = self._speeds
        speeds[ns] = v
        while len(speeds) > 8:
            del speeds[min(speeds)]
        parked = self._parked
        if parked is not None and parked[0] == ns:
            self._parked = None
            self._compute(*parked)

    def momentum(self, ns, sigma, omega, ref):
        """
        Return h_w for the update of stamp ``ns``, or None to wait for its wheel state.

        Lockstep: the wheel state of the same stamp (the update is parked until it
        arrives); real time: the newest one (none yet: the update is skipped, counted).
        """
        if self.lockstep:
            speeds = self._speeds.get(ns)
            if speeds is None:
                self._parked = (ns, sigma, omega, ref)
                return None
            for old in [s for s in self._speeds if s < ns]:
                del self._speeds[old]
        else:
            speeds = self._latest
            if speeds is None:
                self.counters['no_wheel_state'] += 1
                return None
        self.speeds = speeds
        return self.wheels.momentum_t(speeds, omega)

    # -- output -------------------------------------------------------------------------
    def publish(self, ns, u):
        """Allocate the body torque ``u`` over the update's speeds; publish the wheel torques."""
        a = self.allocator.allocate_t(u, self.speeds)
        self.last = a
        msg = self.msg
        set_stamp(msg.header.stamp, ns)
        msg.effort = a.u_s
        self.pub.publish(msg)

    def republish(self):
        """Publish the last wheel torques again (a repeated estimate, the start-up repeater)."""
        if self.last is not None:
            self.pub.publish(self.msg)

    def publish_zero(self, ns):
        """Zero wheel torques stamped ``ns`` (the real-time stale watchdog)."""
        msg = _joint_state(self.wheels, 'body')
        set_stamp(msg.header.stamp, ns)
        msg.effort = (0.0,) * self.wheels.n
        self.msg = msg
        self.pub.publish(msg)

    def status(self):
        """Return the wheel part of the controller's status."""
        a = self.last
        d = dict(self.allocator.status(), **self.counters)
        d.update({'wheel_torque': list(a.u_s) if a is not None else None,
                  'torque_saturated': bool(a.torque_saturated) if a is not None else False,
                  'speed_saturated': bool(a.speed_saturated) if a is not None else False,
                  'binding_wheel': (self.names[a.wheel] if a is not None and a.wheel
                                    is not None and (a.torque_saturated or a.speed_saturated)
                                    else None),
                  'feasible': not self.feasibility, 'feasibility': self.feasibility})
        return d

    # -- feasibility at arming ----------------------------------------------------------
    def armed(self, config, ns, sigma, omega, ref):
        """Check the maneuver armed at stamp ``ns`` (see the module docstring)."""
        self.feasibility = ''
        speeds = self.speeds
        if config.mode != 'track' or ref is None:
            self._check(config, ns, sigma, omega, speeds, None, 0.0)
            return
        if self.lockstep:
            client = self._client()
            if client.services_are_ready():
                self._check_pending = ns
                from .reference import SPECS
                names = [s.name for s in SPECS if s.name != 'lockstep']
                future = client.get_parameters(names)
                future.add_done_callback(lambda f: self._on_reference_params(
                    f, names, config, ns, sigma, omega, speeds, ref))
                return
        # no reference parameters (real time, or no reference node): the sample at arming
        self._check(config, ns, sigma, omega, speeds, _SampleReference(ref), 0.0)

    def _client(self):
        if self._param_client is None:
            from rclpy.parameter_client import AsyncParameterClient
            ns = self.node.get_namespace().rstrip('/')
            self._param_client = AsyncParameterClient(self.node, ns + '/reference')
        return self._param_client

    def _on_reference_params(self, future, names, config, ns, sigma, omega, speeds, ref):
        if self._check_pending != ns:           # re-armed meanwhile
            return
        self._check_pending = None
        reference = _SampleReference(ref)
        t0 = 0.0
        try:
            values = future.result().values
            from .reference import _build, SPECS
            specs = {s.name: s for s in SPECS}
            v = {n: specs[n].normalize(parameter_value_to_python(x))
                 for n, x in zip(names, values)}
            reference = _build(v)
            t0 = ns / 1e9       # lockstep: the reference's time 0 is the plant's
        except Exception as exc:  # noqa: B902 (an answer that cannot be used: the sample)
            self.node.get_logger().info("arming check without the reference node's "
                                        'parameters (%s): the sample at arming only' % exc)
        self._check(config, ns, sigma, omega, speeds, reference, t0)

    def _check(self, config, ns, sigma, omega, speeds, reference, t0):
        from ..plan import check_arming
        try:
            ok, message = check_arming(config, self.wheels, sigma, omega, speeds, reference,
                                       t0)
        except (ValueError, FloatingPointError) as exc:    # no verdict: said, not counted
            self.counters['arming_check_errors'] += 1
            self.node.get_logger().warning('maneuver armed at t=%.3f s: the arming check '
                                           'could not run: %s' % (ns / 1e9, exc))
            return
        if ok:
            return
        self.feasibility = message
        self.counters['infeasible_armings'] += 1
        self.node.get_logger().warning('maneuver armed at t=%.3f s: %s' % (ns / 1e9, message))

"""
Managed (lifecycle) nodes: rclpy.lifecycle with an ``autostart`` parameter.

A :class:`ManagedNode` is an ``rclpy.lifecycle.LifecycleNode``: it has the standard
lifecycle services ``~/change_state``, ``~/get_state``, ``~/get_available_states``,
``~/get_available_transitions``, ``~/get_transition_graph`` and the
``~/transition_event`` topic that ``ros2 lifecycle get|set|list|nodes`` use. A node
built on it splits its set-up in two:

* ``__init__``: the parameters only (declared and checked as every node of the package
  does, :class:`attitude_ftc.nodes.params.ParamGlue`), then :meth:`ManagedNode.autostart`;
* ``configure_node()``: everything else (publishers, subscriptions, timers, services,
  the core objects), called by the configure transition. It raises ``ValueError`` to
  refuse a configuration (the transition fails, the node stays unconfigured).

Every entity (publisher, subscription, timer, service, client, guard condition,
waitable) the node creates during ``configure_node`` is recorded and destroyed again by
cleanup and shutdown, whatever module created it (the input guard, the diagnostics, the
start-up repeater), so a cleaned-up node holds nothing but its parameters and the
lifecycle interface, and a second configure starts afresh.

Transitions and hooks (all optional but ``configure_node``):

=============  ===================================================================
configure      ``configure_node()``; a ValueError -> FAILURE, logged, all undone
activate       ``activate_node()``
deactivate     ``deactivate_node()``
cleanup        ``release_node()``, then the configured entities are destroyed
shutdown       from active: ``deactivate_node()`` first; then as cleanup
=============  ===================================================================

``autostart`` (bool, default true, read-only): the node configures and activates itself
at the end of its constructor, so ``ros2 run``, ``sim``, the launch file and the demo
need no extra step; a configuration refused then is a :class:`StartupError` (one line,
exit status 2), as before. With ``autostart:=false`` the node waits unconfigured for
``ros2 lifecycle set <node> configure`` / ``activate``.

The node goes through shutdown when it is closed (:meth:`ManagedNode.close`, called by
the process entry point) or destroyed: nothing stays configured.
"""
from rclpy.lifecycle import LifecycleNode, TransitionCallbackReturn

from .params import Spec, StartupError

SUCCESS = TransitionCallbackReturn.SUCCESS
FAILURE = TransitionCallbackReturn.FAILURE

# (the Node property listing them, the Node method destroying one); publishers and
# subscriptions first: destroying them also removes their event handlers (waitables)
_ENTITIES = (('publishers', 'destroy_publisher'), ('subscriptions', 'destroy_subscription'),
             ('timers', 'destroy_timer'), ('services', 'destroy_service'),
             ('clients', 'destroy_client'), ('guards', 'destroy_guard_condition'),
             ('waitables', 'remove_waitable'))


def autostart_spec():
    """Return the ``autostart`` parameter row of a managed node."""
    return Spec('autostart', True,
                'Lifecycle: configure and activate the node when it starts; false: it '
                'waits unconfigured for `ros2 lifecycle set <node> configure` and '
                '`activate`. Start-up only', read_only=True)


class ManagedNode(LifecycleNode):
    """A lifecycle node whose configured entities are released by cleanup / shutdown."""

    def __init__(self, node_name, **kwargs):
        super().__init__(node_name, **kwargs)
        self.lifecycle_state = 'unconfigured'   # primary state, as `ros2 lifecycle get`
        self.configure_error = ''       # why the last configure failed
        self._configured = None         # ids of the entities made by configure_node
        self._autostarting = False
        self.shutting_down = False      # in the shutdown transition

    # -- what a node provides -------------------------------------------------------
    def configure_node(self):
        """Create the node's entities and objects; raise ValueError to refuse."""
        raise NotImplementedError

    def activate_node(self):
        """Start the node's work (the configured entities exist)."""

    def deactivate_node(self):
        """Stop the node's work (the configured entities still exist)."""

    def release_node(self):
        """Release what the node holds beyond its entities (before they are destroyed)."""

    # -- state ----------------------------------------------------------------------
    @property
    def configured(self):
        """Return whether the node is inactive or active."""
        return self.lifecycle_state in ('inactive', 'active')

    @property
    def active(self):
        return self.lifecycle_state == 'active'

    def autostart(self):
        """Configure and activate if the ``autostart`` parameter is true (constructor end)."""
        if not self.get_parameter('autostart').value:
            self.get_logger().info('autostart is false: unconfigured; waiting for `ros2 '
                                   'lifecycle set %s configure`'
                                   % self.get_fully_qualified_name())
            return
        self._autostarting = True
        try:
            if self.trigger_configure() != SUCCESS:
                raise StartupError(self.configure_error or 'configure failed')
            if self.trigger_activate() != SUCCESS:
                raise StartupError('activate failed')
        finally:
            self._autostarting = False

    # -- transitions ----------------------------------------------------------------
    def _entity_ids(self):
        return {id(e) for prop, _ in _ENTITIES for e in getattr(self, prop)}

    def on_configure(self, state):
        before = self._entity_ids()
        try:
            self.configure_node()
        except ValueError as exc:
            self.configure_error = str(exc).strip().splitlines()[0] if str(exc) else 'invalid'
            self._configured = before
            self._destroy_configured()
            if not self._autostarting:
                self.get_logger().error('configure failed: %s' % self.configure_error)
            return FAILURE
        self._configured = before
        self.configure_error = ''
        self.lifecycle_state = 'inactive'
        if not self._autostarting:
            self.get_logger().info('configured (inactive)')
        return SUCCESS

    def on_activate(self, state):
        self.lifecycle_state = 'active'
        self.activate_node()
        return SUCCESS

    def on_deactivate(self, state):
        self.lifecycle_state = 'inactive'
        self.deactivate_node()
        return SUCCESS

    def on_cleanup(self, state):
        self._release()
        self.lifecycle_state = 'unconfigured'
        self.get_logger().info('cleaned up (unconfigured)')
        return SUCCESS

    def on_shutdown(self, state):
        self.shutting_down = True
        if self.lifecycle_state == 'active':
            self.lifecycle_state = 'inactive'
            self.deactivate_node()
        if self.configured:
            self._release()
        self.lifecycle_state = 'finalized'
        return SUCCESS

    def on_error(self, state):
        # a hook raised (rclpy then calls this): release and stay unconfigured
        self.get_logger().error('lifecycle transition from %s failed; the node is '
                                'unconfigured' % state.label)
        if self._configured is not None:
            self._release()
        self.lifecycle_state = 'unconfigured'
        return SUCCESS

    def _release(self):
        self.release_node()
        self._destroy_configured()

    def _destroy_configured(self):
        keep = self._configured or set()
        for prop, destroy in _ENTITIES:
            for entity in [e for e in getattr(self, prop) if id(e) not in keep]:
                getattr(self, destroy)(entity)
        self._configured = None

    # -- end of the node --------------------------------------------------------------
    def close(self):
        """Go through shutdown (deactivate, release) unless finalized already."""
        if self.lifecycle_state != 'finalized' and self.context.ok():
            self.trigger_shutdown()

    def destroy_node(self):
        self.close()
        super().destroy_node()

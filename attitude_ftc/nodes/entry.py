"""
Process entry points: rclpy.init / spin / try_shutdown around one or more nodes.

Start-up errors (a params file that cannot be parsed, a parameter of the wrong type or
out of range, a configuration the core rejects) are reported as one line on stderr,
without a traceback, and the process exits with status 2.

Ctrl-C (SIGINT) and SIGTERM end the process quietly with status 0. The process handles
them itself instead of with rclpy's signal handlers, which shut the context down at
once, while a callback may still be publishing: the EventsExecutor then logs "Failed to
publish: publisher's context is invalid" with a C++ stack. Here a signal only ends the
spin; the executor stops between two callbacks, then the nodes are destroyed and the
context is shut down. Further signals while the process ends are ignored.

Once the nodes are made, the process collects its start-up garbage and freezes what is
left (``gc.freeze``: the modules, the nodes and the core's tables are never garbage), so
that a full collection while the loop runs scans only the objects made since, not the
whole start-up heap (about 10 ms a collection, one per 30 s lockstep run of Fig. 4).
"""
import gc
import os
import signal
import sys

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.signals import SignalHandlerOptions
from rclpy.task import Future

from .params import empty_list_error, StartupError

EXIT_BAD_PARAMS = 2
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)


def make_executor(context=None):
    """
    Return rclpy's EventsExecutor, unless ATTITUDE_FTC_EXECUTOR=single.

    rclpy's EventsExecutor (several times cheaper per lockstep step than the
    SingleThreadedExecutor), unless ATTITUDE_FTC_EXECUTOR=single.
    """
    if os.environ.get('ATTITUDE_FTC_EXECUTOR', 'events') != 'single':
        try:
            from rclpy.experimental import EventsExecutor
            return EventsExecutor(context=context)
        except ImportError:  # pragma: no cover - older rclpy
            pass
    return SingleThreadedExecutor(context=context)


def spin(executor, future=None, period=1.0):
    """
    Spin until ``future`` completes (never, if None) or the context shuts down.

    Always with a finite timeout: with the rclpy 7.1.6 wheels, EventsExecutor.spin() and
    spin_until_future_complete() without a timeout busy-wait in C++ without ever
    dispatching a callback (and ignore SIGINT); bounded waits work.
    """
    future = future if future is not None else Future()
    glitches = 0
    while executor.context.ok() and not future.done():
        try:
            executor.spin_until_future_complete(future, timeout_sec=period)
            glitches = 0
        except RuntimeError as exc:
            # SIGINT shuts the context down between two callbacks or during one: a
            # callback then fails to publish ("publisher's context is invalid", an
            # RCLError), or the 7.1.6 EventsExecutor fails to hand an event to Python
            # ("Unable to convert call argument"). Either way the process is stopping.
            # Anything else, or the latter repeating while the context stays up, is a
            # real error.
            if not executor.context.ok():
                break
            glitches += 1
            if 'Unable to convert call argument' not in str(exc) or glitches > 100:
                raise


def _stop_on_signals(end):
    """Complete ``end`` on the first SIGINT / SIGTERM and ignore the ones after it."""
    def handler(signum, frame):
        for sig in STOP_SIGNALS:
            signal.signal(sig, signal.SIG_IGN)
        if not end.done():
            end.set_result(signum)
    for sig in STOP_SIGNALS:
        signal.signal(sig, handler)


def _fail(prog, what, exc):
    text = str(exc).strip().splitlines()
    print('%s: %s: %s' % (prog, what, text[0] if text else type(exc).__name__),
          file=sys.stderr)
    return EXIT_BAD_PARAMS


def run(factories, args=None, prog=None, until=None):
    """
    Create ``factories`` in one process and spin the nodes on one executor.

    ``factories`` are callables returning a node, or None for none. ``until(nodes)`` may
    return a Future: the process then exits when it completes (e.g. the plant's ``done``
    in ``sim``). Returns the exit status.
    """
    prog = prog or os.path.basename(sys.argv[0] or 'attitude_ftc')
    try:
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    except Exception as exc:  # rcl argument / params-file parse errors
        return _fail(prog, 'cannot start (bad --ros-args or params file?)', exc)
    nodes = []
    executor = None
    status = 0
    end = Future()              # completed by a stop signal or by ``until``
    _stop_on_signals(end)       # before the nodes exist: a signal during start-up too
    try:
        for factory in factories:
            try:
                node = factory()
            except ValueError as exc:   # rclpy's: an override without a value
                error = empty_list_error(exc)
                if error is None:
                    raise
                raise error from None
            if node is not None:        # a factory may decline (e.g. sim's reference)
                nodes.append(node)
        executor = make_executor()
        for node in nodes:
            executor.add_node(node)
        future = until(nodes) if until is not None else None
        if future is not None:
            future.add_done_callback(lambda f: end.done() or end.set_result(None))
        gc.collect()
        gc.freeze()
        spin(executor, end, period=0.25)
        # a node that ended its run as a failure (the plant whose state diverged)
        status = max([0] + [getattr(n, 'exit_status', 0) for n in nodes])
    except StartupError as exc:
        status = _fail(prog, 'invalid parameters', exc)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        for node in nodes:
            close = getattr(node, 'close', None)
            if close is not None:
                close()
        if executor is not None:
            executor.shutdown()
        for node in nodes:
            node.destroy_node()
        rclpy.try_shutdown()
    return status

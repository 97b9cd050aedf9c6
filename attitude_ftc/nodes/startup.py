"""
Lockstep start-up without TRANSIENT_LOCAL subscriptions.

The loop's subscriptions are VOLATILE (see :mod:`.qos`): a sample published before a
subscription is matched never reaches it. Separate processes start in any order, so the
plant's initial state (or the estimate answering it, or the reference of t = 0) may go
out before its reader exists, and a lockstep loop would then wait forever.

A :class:`StartupRepeater` publishes a node's newest sample again (the node's
``resend``) until the loop has answered it, i.e. until the node produces its second
sample:

* on the topic of one of the node's publishers that matches a subscription after the
  sample went out (the publisher's matched event: more subscriptions than it had
  then), so a subscription matched before gets no second copy;
* with ``retry`` (the plant, which owns time), on all its topics: on a steady-clock
  timer, 50 ms after the sample, then after 100, 200 and every 250 ms, whether or not a
  match was seen (a match may be seen late, or a sample may have been lost meanwhile).

Every receiver takes a repeated stamp idempotently (the estimator, the controller and
the reference answer it with their cached answer, the plant ignores a repeated torque),
so a repeat never advances the loop and the run stays bit-identical to the headless one.
"""
import time

from rclpy.clock import Clock, ClockType
from rclpy.event_handler import PublisherEventCallbacks

RETRY_FIRST_S = 0.05
RETRY_LONGEST_S = 0.25


class StartupRepeater:
    """
    Repeats ``resend(key)`` (the node publishing its newest sample again) at start-up.

    ``key`` is the index of the publisher, in the order in which they were created with
    :meth:`create_publisher` (None: on every publisher). Until the node's second
    sample; a no-op when ``enabled`` is false (real time).
    """

    def __init__(self, node, resend, enabled=True, retry=False):
        self.node = node
        self.resend = resend
        self.active = bool(enabled)
        self.repeats = []               # per publisher: times its sample went out again
        self._pubs = []
        self._samples = 0
        self._at_sample = []            # per publisher: subscriptions when the sample went out
        self._due = None                # monotonic time of the next retry
        self._delay = RETRY_FIRST_S
        self._timer = None
        if self.active and retry:
            self._timer = node.create_timer(RETRY_FIRST_S, self._on_timer,
                                            clock=Clock(clock_type=ClockType.STEADY_TIME))

    def create_publisher(self, msg_type, topic, qos_profile):
        """Create a loop publisher of the node, watched for new subscriptions if enabled."""
        if not self.active:
            return self.node.create_publisher(msg_type, topic, qos_profile)
        key = len(self._pubs)
        pub = self.node.create_publisher(msg_type, topic, qos_profile,
                                         event_callbacks=PublisherEventCallbacks(
                                             matched=lambda info: self._on_matched(key, info)))
        self._pubs.append(pub)
        self.repeats.append(0)
        self._at_sample.append(0)
        return pub

    def sample(self):
        """
        Note that the node has published a new sample.

        The first one is repeated from now on; the second one means the loop has
        answered the first, and ends the repetition.
        """
        if not self.active:
            return
        self._samples += 1
        if self._samples > 1:
            self.stop()
            return
        self._at_sample = [p.get_subscription_count() for p in self._pubs]
        self._delay = RETRY_FIRST_S
        self._due = time.monotonic() + self._delay

    def stop(self):
        """End the repetition (idempotent)."""
        self.active = False
        if self._timer is not None:
            self._timer.cancel()
            self.node.destroy_timer(self._timer)
            self._timer = None

    def _on_matched(self, key, info):
        # more subscriptions than when the sample went out: one joined since (one that
        # left and another that joined between two events are the retry's business)
        if self.active and self._samples and info.current_count > self._at_sample[key]:
            self._at_sample[key] = info.current_count
            self.repeats[key] += 1
            self.resend(key)

    def _on_timer(self):
        if not self.active or not self._samples or time.monotonic() < self._due:
            return
        self._delay = min(2.0 * self._delay, RETRY_LONGEST_S)
        self._due = time.monotonic() + self._delay
        self.repeats = [n + 1 for n in self.repeats]
        self.resend(None)

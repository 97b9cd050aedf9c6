"""
Gyro health checks of the MEKF: a stuck (frozen) output, per axis.

ROS-free (standard library only). :class:`~attitude_ftc.mekf.Mekf` asks
:class:`StuckDetector` about every gyro sample that its fast path does not take, and treats
an axis it calls stuck like any other reading it does not use (replaced by the rate model,
the attitude covariance raised, counted as ``gyro_stuck``).

The test: exact repeats. A reading is the true rate plus white noise of 1-sigma
``sigma_n = sqrt(sigma_v^2 / dt + sigma_u^2 dt / 12)`` per sample (the Farrenkopf model of
:mod:`attitude_ftc.sensors`, 8.7e-6 rad/s for the default gyro at 100 Hz), reported with a
resolution ``q`` (the output's quantum; for an unquantised floating-point output, the
spacing of float64 at the reading, at most 2.2e-16 rad/s below 1 rad/s). Whatever the true
rate and the earlier readings, the next reading lands in one given quantum with probability
at most the peak density of its noise times the quantum::

    P_repeat <= q / (sqrt(2 pi) sigma_n)

and ``n`` readings in a row equal to the one before with probability at most
``P_repeat^n``. An axis is declared stuck at the ``n``-th repeat in a row, ``n`` the least
integer with ``P_repeat^n <= p_axis`` (the per-axis false-alarm probability of the gyro
tests, ``1 - (1 - gyro_gate_false_alarm)^(1/3)``, 3.3e-7 by default). For the default gyro,
``P_repeat <= 1e-11`` and one repeat is enough: a frozen output is flagged at its first
frozen sample, a stuck-at-zero output at its second (the first is new; the rate test may
catch it). A gyro whose noise cannot tell (``P_repeat >= 1``: no noise, or a quantum of
``sqrt(2 pi) sigma_n`` or more) is never declared stuck.

Why not a variance test over a window: a stuck output is exactly constant, and the repeat
test needs one sample to see it; a test of a window's variance needs the window, and its
lower-tail threshold rests on ``sigma_n`` being right (a datasheet noise set above the real
one, the usual margin, would raise false alarms). The repeat test uses ``sigma_n`` only in
``P_repeat``, which for a floating-point output is so small that a noise overstated a
thousandfold still leaves a chance of 1e-8 per sample; for a quantised output set
``gyro_resolution`` to its LSB.
"""
from __future__ import annotations

import math

__all__ = ['StuckDetector', 'repeat_probability', 'repeats_to_stuck']

_SQRT_2PI = math.sqrt(2.0 * math.pi)


def repeat_probability(quantum, sigma_n):
    """Bound on the chance that a reading repeats the one before: ``q / (sqrt(2 pi) sigma_n)``."""
    if not sigma_n > 0.0:
        return 1.0
    return min(1.0, quantum / (_SQRT_2PI * sigma_n))


def repeats_to_stuck(p_repeat, p_false_alarm):
    """
    Return the repeats in a row that declare an axis stuck (``math.inf``: never).

    The least ``n >= 1`` with ``p_repeat ** n <= p_false_alarm``.
    """
    if p_repeat >= 1.0:
        return math.inf
    if p_repeat <= 0.0:
        return 1
    return max(1, math.ceil(math.log(p_false_alarm) / math.log(p_repeat) - 1e-12))


class StuckDetector:
    """
    Exact-repeat test per axis (see the module docstring).

    ``resolution``: the gyro output's quantum, rad/s (0: an unquantised floating-point
    output, whose quantum is the float64 spacing at the reading); ``p_axis``: the per-axis
    false-alarm probability per sample.
    """

    __slots__ = ('resolution', 'p_axis', '_prev', '_runs')

    def __init__(self, resolution=0.0, p_axis=1e-6):
        self.resolution = float(resolution)
        self.p_axis = float(p_axis)
        self._prev = [math.nan] * 3      # the previous reading per axis
        self._runs = [0, 0, 0]           # repeats in a row ending at it

    def resync(self, reading):
        """Take ``reading`` (3 floats, all new) as the previous one, no repeats running."""
        self._prev = list(reading)
        self._runs = [0, 0, 0]

    def check(self, w, sigma_n2):
        """
        Test the reading ``w`` (3 floats) that follows the previous one.

        ``sigma_n2``: the white-noise variance of one sample. Returns a list of 3 bools,
        True where the axis is stuck.
        """
        out = [False, False, False]
        prev, runs = self._prev, self._runs
        for i in range(3):
            x = w[i]
            if x == prev[i]:                         # false for nan
                runs[i] += 1
                q = max(self.resolution, math.ulp(x))
                n = repeats_to_stuck(repeat_probability(q, math.sqrt(sigma_n2)), self.p_axis)
                out[i] = runs[i] >= n
            else:
                runs[i] = 0
                prev[i] = x
        return out

    @property
    def repeats(self):
        """Repeats in a row per axis, ending at the last reading checked."""
        return tuple(self._runs)

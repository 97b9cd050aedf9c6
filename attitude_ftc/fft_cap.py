"""
FFT noise heuristic of the paper's "Practical Considerations".

Once the state has reached the residual set that measurement noise allows, the measured
angular velocity (delta-omega when tracking) is dominated by noise, i.e. by high
frequencies. The detector keeps the last ``window`` samples of |omega| taken at the
control rate fs and, every sample once the window is full, compares the spectral energy
above ``split_hz`` with the energy at or below it:

    X = rfft(x - mean(x))                 (rectangular window)
    E_low  = sum |X_f|^2,  0 < f <= split_hz     (DC, f = 0, is excluded: the mean of
    E_high = sum |X_f|^2,  f > split_hz           |omega| is not a frequency component)

The first time E_high > E_low it fires; the controller then caps mu at its current value.
Paper values: window = 256 samples at 100 Hz (2.56 s), split = 10 Hz.

A single run first tries a bound that needs no transform. For the window x (mean removed,
as transformed), with X_k its DFT, Parseval gives N sum x^2 = |X_0|^2 + 2 (E_low + E_high)
- |X_(N/2)|^2 (the Nyquist bin, even N only, is counted once in E_high), and the circular
first difference d_n = x_n - x_(n-1) has |D_k|^2 = 4 sin^2(pi k / N) |X_k|^2, so

    N sum d^2 >= 8 s^2 E_high,   s^2 = min(sin^2(pi k_h / N), 1/2)

with k_h the lowest bin of the high band. While N sum d^2 <= 2 s^2 (N sum x^2 - |X_0|^2)
(1 - QUIET_MARGIN), E_high <= (1 - QUIET_MARGIN) (E_low + E_high) / 2: E_low exceeds
E_high by QUIET_MARGIN of the band energy, far more than the transform's round-off (a
relative 1e-14 here), so the transform could not fire and is not computed. The bound is
only used while |X_0|^2 (round-off, the mean being removed) is at most half of
N sum x^2, so that the band energy is not itself round-off (a constant window goes to the
transform). A smooth
|omega| (the maneuver, before noise dominates) passes this test most of the time (for
Fig. 4 about 85 % of the updates with a full window); the decisions are those of the
transform (test/test_fft_cap.py compares them sample by sample, and a batch, which
always transforms, fires where its single runs do).

One detector serves one run or a batch of ``runs`` (one window per run, one rfft over the
rows of the runs still listening). A single run takes a cheaper path through the same
arithmetic: a 1-D window, the mean as the sum over the window divided by its length (what
``mean`` computes), one rfft into preallocated arrays and the two bands as contiguous
slices of the power spectrum (the band masks select contiguous bins, so a slice sums the
same elements in the same order). A run of a batch therefore fires exactly when its single
run does, with the same energies.
"""
import math

import numpy as np

# Share of the band energy by which the quiet-window bound must clear E_low > E_high
# before the transform is skipped (see the module docstring).
QUIET_MARGIN = 0.1


class FFTCapDetector:
    """Detects when noise dominates |omega|; :meth:`update` says which runs fire."""

    def __init__(self, window=256, split_hz=10.0, sample_rate_hz=100.0, runs=None):
        window = int(window)
        if window < 8:
            raise ValueError('fft_window must be >= 8 samples')
        if not (0.0 < split_hz < 0.5 * sample_rate_hz):
            raise ValueError('fft_split_hz must be in (0, %g) Hz (the Nyquist frequency)'
                             % (0.5 * sample_rate_hz))
        self.window = window
        self.split_hz = float(split_hz)
        self.fs = float(sample_rate_hz)
        self.runs = runs
        freqs = np.fft.rfftfreq(window, d=1.0 / self.fs)
        self._low = (freqs > 0.0) & (freqs <= self.split_hz)
        self._high = freqs > self.split_hz
        self._lo_band = _band(self._low)
        self._hi_band = _band(self._high)
        k_h = self._hi_band.start if self._hi_band.stop > self._hi_band.start else window
        self._s2 = min(math.sin(math.pi * k_h / window) ** 2, 0.5)
        self.reset()

    def reset(self):
        rows = 1 if self.runs is None else int(self.runs)
        self.buf = np.zeros((rows, self.window))   # ring buffer per run
        self.fired = np.zeros(rows, bool)
        self._listening = np.arange(rows)           # runs that have not fired
        self._count = 0          # samples of every run, while all runs got every sample
        self.n = None            # samples per run, once some run skipped one
        if rows == 1:            # single-run path: the window and the spectrum, preallocated
            self._ring = self.buf[0]
            self._x = np.empty(self.window)
            self._spec = np.empty(self.window // 2 + 1, complex)
            self._power = np.empty(self.window // 2 + 1)
            self._p_lo = self._power[self._lo_band]
            self._p_hi = self._power[self._hi_band]
            self._d = np.empty(self.window)          # circular first difference
            self._d_tail, self._x_tail, self._x_head = (self._d[1:], self._x[1:],
                                                        self._x[:-1])
        self.skipped = 0         # single run: full-window updates decided by the bound
        self._work = None        # fires()'s arrays, allocated on first use

    def update(self, value, valid=True):
        """
        Add one |omega| sample per run to the runs where ``valid``.

        The sample is a float for one run, an array for a batch; ``valid`` is True or a bool
        array. Returns None when no run fires now, else True (one run) or the bool array of the
        runs that fired.
        """
        if self.runs is None:
            return self._update_one(value, valid)
        W = self.window
        if valid is True and self.n is None:
            self.buf[:, self._count % W] = value
            self._count += 1
            if self._count < W:
                return None
            cand = self._listening
        else:
            if self.n is None:
                self.n = np.full(len(self.fired), self._count)
            rows = np.nonzero(np.broadcast_to(valid, self.fired.shape))[0]
            self.buf[rows, self.n[rows] % W] = np.broadcast_to(value, self.fired.shape)[rows]
            self.n[rows] += 1
            ok = np.zeros(len(self.fired), bool)
            ok[rows] = True
            cand = np.nonzero(ok & ~self.fired & (self.n >= W))[0]
        if cand.size == 0:
            return None
        fire = self.fires(cand)
        if fire.size == 0:
            return None
        self.fired[fire] = True
        self._listening = np.nonzero(~self.fired)[0]
        if self.runs is None:
            return True
        mask = np.zeros(len(self.fired), bool)
        mask[fire] = True
        return mask

    def fires(self, cand):
        """
        Return the rows of ``cand`` (indices of runs) whose window has E_high > E_low.

        The transform of a batch, on the windows in ``buf`` as they are; it changes no state.
        """
        n = cand.size
        if self._work is None:
            self._work = _Workspace(len(self.fired), self.window, self._lo_band,
                                    self._hi_band)
        w = self._work
        x = w.x[:n]
        if n == len(self.fired):
            np.copyto(x, self.buf)
        else:
            np.take(self.buf, cand, axis=0, out=x)
        # order within the window does not change |X|
        np.subtract(x, x.mean(axis=1, keepdims=True, out=w.mean[:n]), out=x)
        p = np.abs(np.fft.rfft(x, axis=1, out=w.spec[:n]), out=w.power[:n])
        np.square(p, out=p)
        lo, hi = w.lo[:n], w.hi[:n]
        np.copyto(lo, p[:, self._lo_band])
        np.copyto(hi, p[:, self._hi_band])
        return cand[np.add.reduce(hi, axis=1, out=w.e_hi[:n])
                    > np.add.reduce(lo, axis=1, out=w.e_lo[:n])]

    def _update_one(self, value, valid):
        """:meth:`update` of a single run (``runs=None``): the same numbers, less overhead."""
        if valid is not True and not np.all(valid):
            return None
        count = self._count
        W = self.window
        self._ring[count % W] = value
        self._count = count + 1
        if count + 1 < W or self.fired[0]:
            return None
        ring = self._ring
        x = np.subtract(ring, np.add.reduce(ring) / W, out=self._x)
        if self._quiet(x):
            self.skipped += 1
            return None
        p = np.abs(np.fft.rfft(x, out=self._spec), out=self._power)
        np.square(p, out=p)
        if not np.add.reduce(self._p_hi) > np.add.reduce(self._p_lo):
            return None
        self.fired[0] = True
        self._listening = self._listening[:0]
        return True

    def _quiet(self, x):
        """Whether the bound of the module docstring rules out E_high > E_low for ``x``."""
        d = self._d
        np.subtract(self._x_tail, self._x_head, out=self._d_tail)
        d[0] = x[0] - x[-1]
        dd = float(np.dot(d, d))
        e = float(np.dot(x, x))
        z = float(np.add.reduce(x))
        n = self.window
        # the mean is removed, so |X_0|^2 = z^2 is round-off; a window that is almost all
        # offset (a constant |omega|) goes to the transform, whose round-off then decides
        return (z * z <= 0.5 * n * e
                and n * dd <= 2.0 * self._s2 * (n * e - z * z) * (1.0 - QUIET_MARGIN))


class _Workspace:
    """
    The arrays :meth:`FFTCapDetector.fires` transforms in, allocated once per detector.

    A batch tests windows at every sample; fresh temporaries of that size would cost a
    memory map and its page faults per sample where the allocator returns them to the
    system at once (a Dask worker sets MALLOC_TRIM_THRESHOLD_, which does that).
    """

    def __init__(self, rows, window, lo_band, hi_band):
        bins = window // 2 + 1
        self.x = np.empty((rows, window))
        self.mean = np.empty((rows, 1))
        self.spec = np.empty((rows, bins), complex)
        self.power = np.empty((rows, bins))
        self.lo = np.empty((rows, lo_band.stop - lo_band.start))
        self.hi = np.empty((rows, hi_band.stop - hi_band.start))
        self.e_lo = np.empty(rows)
        self.e_hi = np.empty(rows)


def _band(mask):
    """Return the slice of the contiguous run of True in ``mask`` (empty if none)."""
    idx = np.flatnonzero(mask)
    if idx.size == 0:
        return slice(0, 0)
    if idx[-1] - idx[0] + 1 != idx.size:
        raise AssertionError('FFT band is not contiguous')
    return slice(int(idx[0]), int(idx[-1]) + 1)

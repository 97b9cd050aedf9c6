"""FFT noise heuristic of the paper's "Practical Considerations".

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
"""
import numpy as np


class FFTCapDetector:
    """Detects when noise dominates |omega|; ``update`` returns True the first time."""

    def __init__(self, window=256, split_hz=10.0, sample_rate_hz=100.0):
        window = int(window)
        if window < 8:
            raise ValueError('fft_window must be >= 8 samples')
        if not (0.0 < split_hz < 0.5 * sample_rate_hz):
            raise ValueError('fft_split_hz must be in (0, %g) Hz (the Nyquist frequency)'
                             % (0.5 * sample_rate_hz))
        self.window = window
        self.split_hz = float(split_hz)
        self.fs = float(sample_rate_hz)
        freqs = np.fft.rfftfreq(window, d=1.0 / self.fs)
        self._low = (freqs > 0.0) & (freqs <= self.split_hz)
        self._high = freqs > self.split_hz
        self.reset()

    def reset(self):
        self.buf = np.zeros(self.window)
        self.n = 0
        self.fired = False
        self.ratio = 0.0            # E_high / E_low of the last full window

    def update(self, value):
        """Add one |omega| sample; True exactly once, when high frequencies first dominate."""
        self.buf[self.n % self.window] = value
        self.n += 1
        if self.fired or self.n < self.window:
            return False
        x = self.buf - self.buf.mean()       # order within the window does not change |X|
        p = np.abs(np.fft.rfft(x)) ** 2
        lo = float(p[self._low].sum())
        hi = float(p[self._high].sum())
        self.ratio = hi / lo if lo > 0.0 else (np.inf if hi > 0.0 else 0.0)
        if hi > lo:
            self.fired = True
            return True
        return False

"""The FFT noise detector against the formula of its docstring, decision by decision."""
from attitude_ftc.fft_cap import FFTCapDetector, QUIET_MARGIN
import numpy as np
import pytest


class Reference:
    """The detector's formula written out plainly: ring window, boolean band masks."""

    def __init__(self, window, split_hz, fs):
        self.window = window
        self.ring = np.zeros(window)
        self.n = 0
        self.fired = False
        freqs = np.fft.rfftfreq(window, d=1.0 / fs)
        self.low = (freqs > 0.0) & (freqs <= split_hz)
        self.high = freqs > split_hz

    def update(self, value, valid=True):
        if not valid:
            return None
        self.ring[self.n % self.window] = value
        self.n += 1
        if self.n < self.window or self.fired:
            return None
        x = self.ring
        p = np.abs(np.fft.rfft(x - x.mean())) ** 2
        if p[self.high].sum() > p[self.low].sum():
            self.fired = True
            return True
        return None


def signals(rng, n, fs):
    """Yield inputs of the kinds the detector meets: white, decaying, tones, growing noise."""
    t = np.arange(n) / fs
    yield rng.random(n)
    yield np.abs(0.1 * np.exp(-0.5 * t) + 0.002 * rng.standard_normal(n))
    yield np.abs(np.sin(2 * np.pi * rng.uniform(0.1, 0.49 * fs) * t)
                 + rng.uniform(0.0, 2.0) * rng.standard_normal(n))
    # a component near the Nyquist frequency that grows out of a slow one
    yield np.abs(2.0 + np.sin(2 * np.pi * 0.2 * t)
                 + np.linspace(0.0, 3.0, n) * (-1.0) ** np.arange(n) * rng.random(n))
    # noise that only grows to dominate late in the window
    yield np.abs(np.cos(2 * np.pi * 0.3 * t) + np.linspace(0.0, 3.0, n) * rng.standard_normal(n))


@pytest.mark.parametrize('window,split_hz', [(8, 10.0), (31, 3.0), (64, 10.0), (256, 10.0),
                                             (256, 0.2), (100, 45.0)])
def test_single_run_matches_the_formula_sample_by_sample(window, split_hz):
    fs = 100.0
    rng = np.random.default_rng(window * 1000 + int(split_hz * 10))
    fired = 0
    for trial in range(6):
        for x in signals(rng, 5 * window, fs):
            det, ref = FFTCapDetector(window, split_hz, fs), Reference(window, split_hz, fs)
            skip = rng.random(x.size) < 0.05        # a few samples not valid
            for i, v in enumerate(x):
                valid = not skip[i]
                got, want = det.update(float(v), valid), ref.update(float(v), valid)
                assert got == want, 'sample %d (trial %d): %r != %r' % (i, trial, got, want)
            fired += ref.fired
            assert bool(det.fired[0]) == ref.fired
    assert fired > 0        # the comparison covered firing samples


def test_batch_rows_fire_where_their_single_runs_fire():
    fs, window, runs, n = 100.0, 64, 5, 400
    rng = np.random.default_rng(7)
    t = np.arange(n) / fs
    x = np.abs(np.sin(2 * np.pi * 0.5 * t)[:, None]
               + np.linspace(0.0, 1.0, n)[:, None] * rng.uniform(0.2, 3.0, runs)
               * rng.standard_normal((n, runs)))
    batch = FFTCapDetector(window, 10.0, fs, runs=runs)
    singles = [FFTCapDetector(window, 10.0, fs) for _ in range(runs)]
    first = np.full(runs, -1)
    for i in range(n):
        got = batch.update(x[i])
        want = np.array([s.update(float(x[i, j])) is True for j, s in enumerate(singles)])
        np.testing.assert_array_equal(got if got is not None else np.zeros(runs, bool), want)
        first[want] = i
    assert (first > 0).all()
    assert len(set(first.tolist())) > 1     # the runs fired at different samples


def test_reset_starts_a_fresh_window():
    det = FFTCapDetector(8, 10.0, 100.0)
    white = np.random.default_rng(1).random(8)
    assert [det.update(float(v)) for v in white][-1] is True
    det.reset()
    assert not det.fired[0]
    assert [det.update(float(v)) for v in white] == [None] * 7 + [True]


def smooth_windows(rng, window, fs, count):
    """Yield |omega|-like windows: slow trends with noise from none to dominant, offsets."""
    t = np.arange(window) / fs
    for i in range(count):
        trend = (rng.uniform(0.0, 0.2) * np.exp(-rng.uniform(0.0, 2.0) * t)
                 + rng.uniform(0.0, 0.05) * np.sin(2 * np.pi * rng.uniform(0.0, 2.0) * t))
        offset = 10.0 ** rng.uniform(-6, 1) if i % 3 else 0.0
        noise = 10.0 ** rng.uniform(-9, -1) * rng.standard_normal(window)
        yield np.abs(offset + trend + noise)
    # degenerate windows: constant, one ulp apart, all zero, a huge offset
    yield np.full(window, 0.05)
    yield 0.05 + np.spacing(0.05) * rng.integers(0, 2, window)
    yield np.zeros(window)
    yield 1e6 + 1e-9 * rng.standard_normal(window)


@pytest.mark.parametrize('window,split_hz', [(256, 10.0), (64, 10.0), (31, 3.0),
                                             (100, 45.0), (256, 0.2)])
def test_quiet_window_bound_decides_as_the_transform(window, split_hz):
    """
    Windows the bound skips are windows the transform would not fire on, by a margin.

    For each window the detector's single-run path (with the bound) and the plain formula
    decide alike, and wherever the bound skipped the transform, the transform's own band
    energies put E_low above E_high by at least most of QUIET_MARGIN of their sum.
    """
    fs = 100.0
    rng = np.random.default_rng(window + int(10 * split_hz))
    ref = Reference(window, split_hz, fs)
    skipped = 0
    for x in smooth_windows(rng, window, fs, 300):
        det = FFTCapDetector(window, split_hz, fs)
        ref.ring[:], ref.n, ref.fired = 0.0, 0, False
        for v in x:
            assert det.update(float(v)) == ref.update(float(v))
        if det.skipped:
            skipped += 1
            p = np.abs(np.fft.rfft(x - x.mean())) ** 2
            lo, hi = p[ref.low].sum(), p[ref.high].sum()
            assert lo - hi >= 0.5 * QUIET_MARGIN * (lo + hi), (lo, hi)
    if ref.low.any():           # the bound was exercised (smooth windows are common)
        assert skipped >= 30, skipped
    else:                       # no low band (split below the first bin): every window
        assert skipped <= 1     # with energy can fire; only the all-zero one is skipped

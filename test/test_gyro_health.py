"""
The stuck-gyro test of attitude_ftc.gyro_health: its threshold against the noise model.

The bound ``P_repeat <= q / (sqrt(2 pi) sigma_n)`` and the count of repeats it gives are
checked against seeded quantised noise (the chance of a repeat, and of a run of repeats
long enough to be called stuck, measured over 10^6 samples), and the default gyro's
figures are worked out.
"""
import math

from attitude_ftc.gyro_health import repeat_probability, repeats_to_stuck, StuckDetector
from attitude_ftc.mekf import Mekf, MekfConfig
from attitude_ftc.sensors import GyroConfig
import numpy as np
import pytest

DT = 0.01


def test_default_gyro_is_called_stuck_at_its_first_repeat():
    g = GyroConfig()
    sigma_n = g.rate_noise_sigma(DT)
    assert sigma_n == pytest.approx(8.73e-6, rel=1e-3)
    p_axis = -math.expm1(math.log1p(-MekfConfig().gyro_gate_false_alarm) / 3.0)
    # an unquantised float output: the quantum is the float64 spacing, at most at the range
    p = repeat_probability(math.ulp(g.range_rad_s), sigma_n)
    assert p < 1e-10 and repeats_to_stuck(p, p_axis) == 1


@pytest.mark.parametrize('q_over_sigma, p_false', [(1.0, 1e-3), (0.3, 1e-4), (2.0, 1e-2)])
def test_the_repeat_bound_holds_for_quantised_noise(q_over_sigma, p_false):
    """
    The bound holds for quantised noise: repeats and stuck runs no likelier than it says.

    A constant rate at a random offset within the quantum plus white noise, quantised:
    the measured chance of a repeat is below the bound, and a run of ``n`` repeats (the
    count for ``p_false``) happens at most at ``p_false`` per sample (with a 5-sigma
    binomial margin).
    """
    rng = np.random.default_rng(7)
    sigma, n_samples = 1.0, 1_000_000
    q = q_over_sigma * sigma
    x = np.round((0.37 * q + sigma * rng.standard_normal(n_samples)) / q) * q
    rep = x[1:] == x[:-1]
    bound = repeat_probability(q, sigma)
    assert rep.mean() < bound
    n = repeats_to_stuck(bound, p_false)
    assert bound ** n <= p_false < bound ** (n - 1)
    # repeats in a row ending at each sample (vectorised), checked against the detector
    idx = np.arange(1, n_samples)
    runs = idx - np.maximum.accumulate(np.where(rep, 0, idx))
    calls = runs >= n
    det = StuckDetector(q, p_false)
    got = [det.check([v, 0.5, -0.5], sigma ** 2)[0] for v in x[:20000]]
    assert got[1:] == calls[:19999].tolist()
    margin = 5.0 * math.sqrt(p_false / n_samples)
    assert calls.mean() <= p_false + margin


def test_no_noise_or_a_coarse_quantum_turns_the_test_off():
    assert repeats_to_stuck(repeat_probability(1e-16, 0.0), 1e-6) == math.inf
    assert repeats_to_stuck(repeat_probability(3.0, 1.0), 1e-6) == math.inf
    det = StuckDetector(0.0, 1e-6)
    for _ in range(5):
        assert det.check([0.1, 0.2, 0.3], 0.0) == [False] * 3
    # a noise-free gyro on a body at rest repeats exactly, and is not called stuck
    f = Mekf(MekfConfig(sigma_v=0.0, sigma_u=0.0))
    f.initialize([0.0, 0.0, 0.0, 1.0])
    assert all(f.propagate([0.0, 0.0, 0.0], DT) for _ in range(10))
    assert f.stats.gyro_stuck == 0


def test_repeats_are_counted_per_axis_and_nan_never_repeats():
    det = StuckDetector(0.0, 1e-6)
    s2 = 1e-10
    assert det.check([0.1, 0.2, math.nan], s2) == [False] * 3
    assert det.check([0.1, 0.21, math.nan], s2) == [True, False, False]
    assert det.check([0.1, 0.21, math.nan], s2) == [True, True, False]
    assert det.repeats == (2, 1, 0)
    assert det.check([0.11, 0.21, 0.0], s2) == [False, True, False]
    det.resync([0.11, 0.3, 0.0])
    assert det.repeats == (0, 0, 0)
    assert det.check([0.12, 0.31, 0.0], s2) == [False, False, True]

"""Online estimators in the closed loop: the paper's noise model and the MEKF."""
import numpy as np
import pytest

from attitude_ftc.estimators import MekfEstimator, PaperNoiseEstimator, make_estimator
from attitude_ftc.simulate import simulate
from attitude_ftc.sensors import StarTrackerConfig


def test_paper_noise_estimator_equals_the_simulators_noise_path():
    a = simulate('fig4_noise_fft', seed=5)
    b = simulate('fig4_noise_fft', seed=5, estimator=PaperNoiseEstimator(seed=5))
    np.testing.assert_array_equal(a.sigma, b.sigma)
    np.testing.assert_array_equal(a.u, b.u)


@pytest.fixture(scope='module')
def loops():
    out = []
    for seed in range(5):
        out.append((simulate('fig4_noise_fft', seed=seed).summary(),
                    simulate('fig4_noise_fft', seed=seed,
                             estimator=MekfEstimator(seed=seed)).summary()))
    return out


def test_mekf_closed_loop_beats_the_paper_noise_model(loops):
    for noise, mekf in loops:
        # a navigation-grade gyro is ~200x quieter than the paper's 0.002 rad/s
        assert mekf['rms_domega_last'] < 0.1 * noise['rms_domega_last']
        assert mekf['rms_dsigma_last'] < noise['rms_dsigma_last']
        assert mekf['mean_torque_last'] < 0.1 * noise['mean_torque_last']
        assert mekf['cap_reason'] == 'fft'


def test_mekf_loop_survives_star_tracker_dropout_and_initial_error():
    est = MekfEstimator(star=StarTrackerConfig(dropout_windows=((12.0, 17.0),)), seed=3,
                        initial_error_rad=np.radians(30.0))
    r = simulate('fig4_noise_fft', seed=3, estimator=est)
    ns, nw, nu = r.norms()
    assert np.all(np.isfinite(nu))
    assert est.filter.stats.acquired >= 1
    assert est.filter.stats.max_gap == pytest.approx(5.1, abs=0.15)
    assert ns[-1] < 1e-4 and nw[-1] < 1e-3


def test_estimator_factory():
    assert make_estimator('noise').mode == 'noise'
    assert make_estimator('mekf').mode == 'mekf'
    with pytest.raises(ValueError, match='noise'):
        make_estimator('kalman')

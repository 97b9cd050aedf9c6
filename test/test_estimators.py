"""Online estimators in the closed loop: the paper's noise model and the MEKF."""
from attitude_ftc import quaternion as quat
from attitude_ftc import sensor_stream as sg
from attitude_ftc.estimators import make_estimator, MekfEstimator, PaperNoiseEstimator
from attitude_ftc.mekf import FAULT_COUNTERS
from attitude_ftc.sensors import AttitudeError, GyroConfig, GyroFault, StarTrackerConfig
from attitude_ftc.simulate import simulate
import numpy as np
import pytest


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


def test_mekf_loop_rides_out_sensor_faults(loops):
    """
    The Fig. 4 loop with MEKF rides out gyro and star-tracker faults.

    The Fig. 4 loop with a 0.3 s NaN gyro burst at 12 s, one gyro sample stuck at
    0.1 rad/s at 14 s, a first star fix 10 deg off and 3 s of a tracker 8 deg off at
    8 s: the filter rejects them all (counted), never resets on a wrong fix, and the
    loop's figures over the last 10 s stay within 25 % of the fault-free loop's (same
    seed and draws; measured: within 10 %).
    """
    seed = 3
    gyro = GyroConfig(faults=(GyroFault(12.0, 12.3, 'nan'),
                              GyroFault(14.0, 14.005, 'stuck', (0.1, 0.1, 0.1))))
    star = StarTrackerConfig(errors=(AttitudeError(0.0, 0.05, (0.17, 0.0, 0.0)),
                                     AttitudeError(8.0, 11.0, (0.1, 0.1, 0.0))))
    est = MekfEstimator(star=star, gyro=gyro, seed=seed)
    r = simulate('fig4_noise_fft', seed=seed, estimator=est).summary()
    st = est.filter.stats
    assert st.gyro_nonfinite == 30 and st.gyro_implausible == 1
    assert st.rejected_gate == 30 and st.lost_lock == 0 and st.acquired == 1
    nominal = loops[seed][1]
    assert r['cap_reason'] == 'fft'
    for k in ('mean_torque_last', 'rms_dsigma_last', 'rms_domega_last'):
        assert abs(r[k] / nominal[k] - 1) < 0.25, (k, r[k], nominal[k])


def test_estimator_factory():
    assert make_estimator('noise').mode == 'noise'
    assert make_estimator('mekf').mode == 'mekf'
    with pytest.raises(ValueError, match='noise'):
        make_estimator('kalman')


def test_mekf_warning_names_every_fault_counter_that_moved():
    """
    The MEKF estimator's warning names the counters that moved since the last report.

    Before any gyro sample it says so (not "0 non-finite, 0 saturated, 0 implausible");
    a frozen gyro (2 s from 3 s) is named as the cause (stuck) and by its counter while it
    lasts; a report after it names the counter once more, the next one nothing; a
    rejected dt is named too. Every counter of the filter's stats is either a fault
    counter (named when it moves) or one of normal operation.
    """
    truth = sg.Truth.torque_free((0.1, -0.2, 0.3, 0.9), (0.02, -0.03, 0.01), 7.0, 0.01)
    est = MekfEstimator(gyro=GyroConfig(faults=(GyroFault(3.0, 5.0, 'frozen'),)), seed=1)
    first = est.status()['warning']
    assert 'no gyro sample yet' in first and 'non-finite' not in first
    reports = {}
    for k in range(len(truth.q)):
        est.estimate_t(k * 0.01, tuple(quat.to_mrp(truth.q[k])), tuple(truth.w[k]))
        if k in (250, 400, 550, 560):       # 2.5 s, 4 s, 5.5 s, 5.6 s
            reports[k] = est.status()
    assert 'gyro_stuck' not in reports[250]['warning']
    assert 'rejected_acquiring' in reports[250]['warning']    # moved since the first report
    w = reports[400]['warning']
    # samples ending at 3.00 ... 4.00 s: 101, of 200 in all
    assert 'gyro reading not used (stuck)' in w and 'gyro_stuck +101 (101 in all)' in w
    assert 'rejected_acquiring' not in w
    w = reports[550]['warning']
    assert 'gyro_stuck +99 (200 in all)' in w and 'not used' not in w
    assert reports[560]['warning'] == ''
    est.filter.propagate(tuple(truth.w[-1]), float('nan'))
    assert est.status()['warning'] == 'since the last report: dt_rejected +1 (1 in all)'
    normal = {'propagated', 'gyro_replaced', 'consecutive_replaced', 'accepted', 'acquired',
              'consecutive_gated', 'max_gap'}
    assert set(est.filter.stats.as_dict()) == normal | set(FAULT_COUNTERS)

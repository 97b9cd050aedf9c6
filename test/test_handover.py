"""
The optional hand-over to the PD law once in the residual set.

The paper's Practical
Considerations: ControllerConfig.pd_handover, off by default.
"""
import dataclasses

from attitude_ftc import scenarios
from attitude_ftc.control import ControllerConfig, FiniteTimeController
from attitude_ftc.laws import pd_torque_t
from attitude_ftc.simulate import simulate
import numpy as np
import pytest


def test_off_by_default():
    """
    The hand-over to PD is off by default.

    Fig. 4 FKM (kappa t_f = 25.5 s) with a controller configured without mentioning
    pd_handover against one with pd_handover on: bit for bit the same run until the
    hand-over time, different from it on (were the default on, the two would be one
    run).
    """
    scn = scenarios.get('fig4_noise_fkm')
    given = {f.name: getattr(scn.controller, f.name) for f in dataclasses.fields(
        ControllerConfig) if f.name != 'pd_handover'}
    default = simulate(scn.replace(controller=ControllerConfig(**given)), sampled=True)
    on = simulate(scn.replace(controller=ControllerConfig(**given, pd_handover=True)),
                  sampled=True)
    t_h = scn.controller.kappa * scn.controller.t_f
    before = default.t < t_h - 1e-9
    assert before.sum() == round(t_h / scn.h)
    assert np.array_equal(default.u[before], on.u[before])
    assert np.array_equal(default.sigma[default.t <= t_h + 1e-9],
                          on.sigma[on.t <= t_h + 1e-9])
    differs = np.any(default.u != on.u, axis=1)
    assert default.t[np.argmax(differs)] == pytest.approx(t_h)      # from the switch on
    assert np.all(differs[~before])


def test_switches_to_pd_at_kappa_t_f_and_stays_there():
    cfg = ControllerConfig(kappa=0.9, pd_handover=True, control_period=0.01)
    ctl = FiniteTimeController(cfg)
    s, w = (0.01, -0.02, 0.005), (0.001, 0.0, -0.002)
    before = ctl.update_t(26.99, s, w)          # tau < kappa t_f = 27 s (armed at 26.99)
    assert before.mode == 'regulate' and ctl.handover_time is None
    ctl.arm(0.0)
    assert ctl.update_t(26.99, s, w).mode == 'regulate'
    out = ctl.update_t(27.0, s, w)
    assert out.mode == 'pd' and ctl.handover_time == 27.0
    J = ctl.gains.J
    np.testing.assert_array_equal(out.u, pd_torque_t(J, cfg.pd_K, cfg.pd_P, s, w, w))
    assert ctl.update_t(40.0, s, w).mode == 'pd'
    assert ctl.status()['handover_time'] == 27.0
    ctl.arm(40.0)                                # a new maneuver: the finite-time law again
    assert ctl.update_t(40.0, s, w).mode == 'regulate' and ctl.handover_time is None


def test_fft_cap_triggers_the_handover_and_noise_stays_bounded():
    """
    The FFT cap triggers the hand-over, and with noise the PD law stays bounded.

    Fig. 4 with the FFT cap: the switch comes when the FFT heuristic fires; with noise
    the PD law then holds a residual set (finite, small) for 3 t_f.
    """
    scn = scenarios.get('fig4_noise_fft')
    ctl_cfg = scn.controller.replace(pd_handover=True, control_period=scn.h, guard=True)
    ctl = FiniteTimeController(ctl_cfg)
    r = simulate(scn.replace(duration=90.0), sampled=True, controller=ctl)
    assert ctl.fft_time is not None
    assert ctl.handover_time == pytest.approx(ctl.fft_time + scn.h)
    ns, nw, nu = r.norms()
    late = r.t > 40.0
    assert np.all(np.isfinite(nu))
    assert ns[late].max() < 1e-2 and nw[late].max() < 1e-2
    # the PD torque on the same noise is far below the capped finite-time law's
    base = simulate(scn.replace(duration=90.0), sampled=True)
    assert nu[late].max() < base.norms()[2][late].max()


def test_validate_rejects_a_non_bool():
    with pytest.raises(ValueError, match='pd_handover'):
        ControllerConfig(pd_handover=1).validate()
    for flag in (True, False):
        assert ControllerConfig(pd_handover=flag).validate().pd_handover is flag

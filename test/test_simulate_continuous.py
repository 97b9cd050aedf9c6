"""
The continuous-time simulator splits its integration at the mu cap kappa t_f.

The continuous-time simulator (the paper's figures) runs for every (t_f, kappa,
output step h): its integration is split at the mu cap kappa t_f, every output time is
evaluated once, in the segment that holds it (also when i h lands an ulp above or below
kappa t_f, e.g. 1990 * 0.01 = 19.900000000000002 for t_f = 20, kappa = 0.995), and the
state is carried across the split.
"""
from attitude_ftc import scenarios as S
from attitude_ftc.simulate import simulate_continuous
import numpy as np
import pytest

KAPPAS = (0.85, 0.9, 0.95, 0.99, 0.995)
FIG1 = S.get('fig1_regulation')


def _scenario(t_f, kappa, h, **changes):
    return FIG1.replace(controller=FIG1.controller.replace(t_f=float(t_f), kappa=kappa),
                        h=h, duration=float(t_f), **changes)


def _near_the_cap(t_f, kappa, h):
    """Return some output time i h within 1e-12 s of kappa t_f but not equal to it."""
    t = np.arange(int(round(t_f / h)) + 1) * h
    d = np.abs(t - kappa * t_f)
    return bool(np.any((d > 0.0) & (d <= 1e-12)))


def test_every_output_time_is_split_at_the_cap():
    """
    Every output time is evaluated once, in the segment split at the cap.

    At rest (sigma0 = omega0 = 0, no disturbance) the law gives u = 0 and the state
    stays 0, so the integrator's work is trivial and the grid cheap: whole t_f in 5..60 s
    x the five kappas x output steps 0.01 and 0.05 s (560 runs). Each returns all
    samples (NaN marks one no segment evaluated), split at kappa t_f, with mu of every
    sample the schedule's mu at its own time (the cap from kappa t_f on).
    """
    near = {0.01: 0, 0.05: 0}
    for h in (0.01, 0.05):
        for t_f in range(5, 61):
            for kappa in KAPPAS:
                scn = _scenario(t_f, kappa, h, sigma0=(0.0, 0.0, 0.0),
                                omega0=(0.0, 0.0, 0.0))
                r = simulate_continuous(scn, rtol=1e-3, atol=1e-9)
                near[h] += _near_the_cap(t_f, kappa, h)
                t_cap = kappa * float(t_f)
                assert r.breaks == [0.0, t_cap, r.t[-1]], (t_f, kappa, h)
                assert r.t.size == int(round(t_f / h)) + 1
                assert np.all(r.sigma == 0.0) and np.all(r.omega == 0.0)
                assert np.all(r.u == 0.0)
                capped = r.t >= t_cap
                assert np.all(r.mu[capped] == 1.0 / (1.0 - kappa)), (t_f, kappa, h)
                np.testing.assert_array_equal(r.mu[~capped],
                                              float(t_f) / (float(t_f) - r.t[~capped]))
    # the grid holds the cases where an output time lands within 1e-12 s of the cap (a
    # split on a tolerance once raised "Values in t_eval are not within t_span" for all
    # of them): 68 of the 280 (t_f, kappa) at h = 0.01 s
    assert near[0.01] == 68 and near[0.05] > 0


@pytest.mark.parametrize('t_f, kappa', [(6, 0.85), (9, 0.85), (7, 0.95)])
def test_the_state_is_carried_across_the_cap(t_f, kappa):
    """
    The state is carried across the cap.

    Fig. 1 with t_f where 100 Hz output times land an ulp from kappa t_f: the run
    agrees at the common times with the same run sampled every 0.03 s (no output near
    the cap), and the loop converges.
    """
    assert _near_the_cap(t_f, kappa, 0.01) and not _near_the_cap(t_f, kappa, 0.03)
    fine = simulate_continuous(_scenario(t_f, kappa, 0.01), rtol=1e-10, atol=1e-14)
    coarse = simulate_continuous(_scenario(t_f, kappa, 0.03), rtol=1e-10, atol=1e-14)
    x = np.hstack([fine.sigma, fine.omega])[::3]
    np.testing.assert_allclose(x, np.hstack([coarse.sigma, coarse.omega]),
                               rtol=0, atol=1e-8)
    ns = np.linalg.norm(fine.sigma, axis=1)
    assert np.all(np.isfinite(ns)) and ns[-1] < 1e-6 * ns[0]

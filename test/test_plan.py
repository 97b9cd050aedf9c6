"""
The maneuver planner (attitude_ftc.plan) and rw_slew, flown by the headless 100 Hz loop.

The planner's maneuver hits no wheel limit and lands by t_f; the same maneuver 10 % faster
(t_f and profile scaled) hits wheel_1's motor torque limit; a t_f far too short (10 s)
saturates without NaN or divergence and is flagged at arming. The arming check and the
command line are checked too.
"""
from attitude_ftc import plan, scenarios
from attitude_ftc.simulate import reference_of, simulate_sampled
import numpy as np
import pytest

RW = scenarios.get('rw_slew')


def _arming(scn):
    return plan.check_arming(scn.controller, scn.wheels, scn.sigma0, scn.omega0,
                             scn.initial_wheel_speeds, reference_of(scn))


def test_rw_slew_is_the_planners_maneuver():
    p = plan.plan_slew(RW)
    assert p.T == scenarios.RW_SLEW_TIME == RW.slew_time == RW.controller.t_f
    assert p.scenario == RW
    assert (p.demand.name, p.demand.limit) == ('wheel_1', 'motor torque')
    assert 0.89 < p.demand.use <= 0.9
    assert np.all(p.demand.speed_use < 0.2)        # momentum is far from binding


@pytest.fixture(scope='module')
def flown():
    return simulate_sampled(RW)


def test_the_planned_maneuver_hits_no_limit_and_lands_by_t_f(flown):
    w = flown.wheels
    peak_u, peak_speed = w.peaks()
    assert np.all(peak_u < 0.9 * RW.wheel_max_torque + 1e-4)
    assert np.all(peak_speed < 0.2 * RW.wheel_max_speed)
    assert w.n_torque_saturated == w.n_speed_saturated == w.n_plant_limited == 0
    assert w.binding == ''
    assert flown.diverged is None
    assert np.linalg.norm(flown.sigma[flown.at(RW.controller.t_f)]) <= 1e-10
    # it tracked the slew all the way (Eq. 51 from zero tracking error)
    assert np.nanmax(np.linalg.norm(flown.dsigma, axis=1)) < 1e-5
    assert _arming(RW) == (True, '')


def test_ten_percent_faster_hits_wheel_1s_motor_torque_limit():
    fast = plan.scaled(RW, RW.slew_time / 1.1)
    ok, message = _arming(fast)
    assert not ok and 'wheel_1' in message and 'motor torque' in message
    r = simulate_sampled(fast)
    w = r.wheels
    assert w.n_torque_saturated > 0 and w.binding == 'wheel_1'
    assert np.nanmax(np.abs(w.torque)) == RW.wheel_max_torque     # at the limit, not over
    assert w.n_plant_limited == 0          # the allocator kept every command within limits
    assert np.all(np.isfinite(r.sigma))


@pytest.mark.parametrize('case', ['slew', 'regulate'])
def test_t_f_far_too_short_saturates_without_nan_or_divergence(case):
    if case == 'slew':
        scn = plan.scaled(RW, 10.0, settle=50.0)
    else:
        scn = RW.replace(controller=RW.controller.replace(t_f=10.0, mode='regulate'),
                         slew_time=0.0, duration=60.0)
    ok, message = _arming(scn)
    assert not ok and message.startswith('infeasible maneuver') and '\n' not in message
    r = simulate_sampled(scn)
    w = r.wheels
    assert r.diverged is None
    for x in (r.sigma, r.omega, r.u, w.speeds[:-1], w.torque[:-1]):
        assert np.all(np.isfinite(x))
    assert w.n_torque_saturated > 0.9 * len(r.t)       # counted: saturated nearly always
    assert np.nanmax(np.abs(w.torque)) <= RW.wheel_max_torque
    assert np.nanmax(np.abs(w.speeds)) < RW.wheel_max_speed
    # bounded: the body turns no faster than the wheels' momentum allows, and keeps turning
    # toward the target (the error at the end is below the initial 180 deg)
    assert np.abs(r.omega).max() < 0.1
    assert np.linalg.norm(r.sigma[-1]) < 0.5 * np.linalg.norm(r.sigma[0])


def test_planner_command_line(capsys):
    assert plan.main(['--scenario', 'rw_slew', '--no-fly']) == 0
    out = capsys.readouterr().out
    assert 't_f = slew time = 108.17 s' in out
    assert 'binding: wheel_1 motor torque at 90.0 % of its limit' in out
    assert 'lambda = 8, k = 1 /s' in out
    for argv, words in ((['--scenario', 'fig1_regulation'], 'no reaction wheels'),
                        (['--scenario', 'rw_slew', '--utilization', '0'], 'utilization'),
                        (['--scenario', 'nope'], 'nope')):
        with pytest.raises(SystemExit) as e:
            plan.main(argv)
        assert e.value.code == 2
        err = capsys.readouterr().err.strip()
        assert words in err and len(err.splitlines()) == 1, err


def test_a_tumbling_start_is_refused_by_the_planner():
    with pytest.raises(ValueError, match='rest-to-rest'):
        plan.plan_slew(RW.replace(omega0=scenarios.OMEGA0))

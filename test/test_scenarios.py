"""
A scenario states the plant's J, the controller's J and the reference body's J.

The plant's J, the J the controller assumes and the reference body's
J: equal unless a mismatch is asked for, used where they belong, shown in the summary.
"""
from attitude_ftc import scenarios as S
from attitude_ftc.constants import PAPER_INERTIA
from attitude_ftc.control import FiniteTimeController
from attitude_ftc.dynamics import RigidBody
from attitude_ftc.nodes.defaults import scenario_params
from attitude_ftc.reference import TorqueFreeReference
from attitude_ftc.simulate import simulate_sampled
from attitude_ftc.vec3 import mat_as_tuple
import numpy as np
import pytest

J0 = mat_as_tuple(PAPER_INERTIA)
J2 = mat_as_tuple(np.diag([60.0, 80.0, 70.0]))


def test_the_three_inertias_are_the_papers_by_default():
    for scn in S.SCENARIOS.values():
        assert scn.plant_inertia == scn.controller_inertia == scn.reference_body_inertia == J0


def test_a_mismatch_only_when_asked_for():
    fig1 = S.get('fig1_regulation')
    with pytest.raises(ValueError, match='inertia_mismatch'):
        fig1.replace(inertia=J2)             # the plant alone: refused, not silently kept
    with pytest.raises(ValueError, match='reference_inertia'):
        S.get('fig3_tracking').replace(reference_inertia=J2)
    other = fig1.with_inertia(J2)            # another spacecraft: all three follow
    assert other.plant_inertia == other.controller_inertia == other.reference_body_inertia \
        == J2
    model_error = fig1.replace(inertia=J2, inertia_mismatch=True)
    assert (model_error.plant_inertia, model_error.controller_inertia) == (J2, J0)


def _summary_line(res):
    return [x for x in res.format_summary().splitlines() if x.startswith('inertia')][0]


def test_plant_controller_and_reference_use_their_own_inertia():
    """
    Plant, controller and reference each use their own inertia.

    Tracking Fig. 3 for 2 s with plant J2, controller J0 and reference body J2: the
    plant steps as RigidBody(J2), the controller computes with J0 (its torques differ
    from those of a controller told J2), the reference is the torque-free motion of J2,
    and the summary says so.
    """
    fig3 = S.get('fig3_tracking').replace(duration=2.0)
    mixed = fig3.replace(inertia=J2, reference_inertia=J2, inertia_mismatch=True)
    ctl = FiniteTimeController(mixed.controller.replace(control_period=mixed.h))
    r = simulate_sampled(mixed, controller=ctl)
    assert ctl.gains.J == J0
    for i in (0, 100):
        s, w = RigidBody(J2).step_t(tuple(r.sigma[i]), tuple(r.omega[i]), tuple(r.u[i]),
                                    mixed.h, 1)
        np.testing.assert_array_equal(r.sigma[i + 1], s)
        np.testing.assert_array_equal(r.omega[i + 1], w)
    ref = TorqueFreeReference(J2, *mixed.reference, h=mixed.h)
    np.testing.assert_array_equal(r.sigma_d[-1], ref.state(2.0)[0])
    same = simulate_sampled(fig3.with_inertia(J2))
    np.testing.assert_array_equal(same.sigma_d, r.sigma_d)      # the same reference
    assert not np.array_equal(r.u[0], same.u[0])                # another controller model
    line = _summary_line(r)
    assert 'mismatch' in line and 'plant [[60, 0, 0]' in line and 'controller [[95' in line
    assert 'reference [[60' in line
    line = _summary_line(simulate_sampled(fig3.replace(duration=0.05)))
    assert line == ('inertia [kg m^2]: plant = controller = reference = [[95, -0.69, 0.18], '
                    '[-0.69, 190, 0.12], [0.18, 0.12, 142.5]]')


def test_the_ros_parameters_carry_each_inertia_to_its_node():
    scn = S.get('fig3_tracking').replace(inertia=J2, reference_inertia=J0,
                                         inertia_mismatch=True)
    p = scenario_params(scn)
    assert p['plant']['inertia'] == J2
    assert p['controller']['inertia'] == p['reference']['inertia'] == J0

"""
The PD baseline of the fault tests, computed by Basilisk.

Basilisk (``bsk`` 2.12.1 from PyPI, "Basilisk: an Astrodynamics Simulation Framework") is
an implementation independent of the package: its flight-software module
``Basilisk.fswAlgorithms.mrpFeedback``
(src/fswAlgorithms/attControl/mrpFeedback/mrpFeedback.c) closes the Fig. 1 loop at
100 Hz in place of the package's PD law.

MRP_Feedback computes L_r = K sigma_BR + P omega_BR + P K_i z - [v x]([I] omega_BN)
+ [I](omega_BN x omega_RN - d omega_RN/dt) + L and commands -L_r. With the integral
term off (K_i < 0), no known torque L, a reference at rest (omega_RN = 0) and
``controlLawType = 1`` (v = omega_BN; type 0, the module's default, takes v = omega_RN +
K_i z, which is zero here: no gyroscopic term) it is the package's PD law
u = -K sigma - P omega + omega x J omega. The plant between the samples is the
package's RigidBody (the same in both loops): what this checks is the control law.

The gains are the package's PD defaults (K = 30 N m, P = 75.5 N m s), the inertia the
paper's Eq. 53; the attitude the module gets is the MRP after the same quaternion round
trip the package's loop gives its controller.
"""
import functools

from attitude_ftc import scenarios
from attitude_ftc.control import ControllerConfig
from attitude_ftc.dynamics import RigidBody
from attitude_ftc.simulate import wire_t
import numpy as np

BASILISK = 'bsk 2.12.1, Basilisk.fswAlgorithms.mrpFeedback (controlLawType 1, Ki < 0)'
# bsk has no rosdep key (package.xml says so): rosdep install does not bring it
NEEDS_BSK = ('Basilisk is missing: the tests using test/basilisk_pd.py need the PyPI package '
             'bsk==2.12.1 (no rosdep key): pip install --no-deps -r requirements-nodeps.txt')


@functools.lru_cache(maxsize=None)
def fig1_pd():
    """
    Run Fig. 1 under Basilisk's MRP_Feedback: (t, sigma, omega, u) arrays.

    The paper's initial state, 30 s at 100 Hz, zero-order hold; u[i] is the torque at t[i]
    (held until t[i + 1]).
    """
    try:
        from Basilisk.architecture import messaging
        from Basilisk.fswAlgorithms import mrpFeedback
    except ImportError as exc:
        raise ImportError(NEEDS_BSK) from exc

    scn = scenarios.get('fig1_regulation')
    cfg = ControllerConfig()
    J = np.asarray(scn.plant_inertia, dtype=float).reshape(3, 3)
    ctl = mrpFeedback.mrpFeedback()
    ctl.K, ctl.P, ctl.Ki = cfg.pd_K, cfg.pd_P, -1.0
    ctl.controlLawType = 1
    veh = messaging.VehicleConfigMsgPayload()
    veh.ISCPntB_B = J.ravel().tolist()
    veh_msg = messaging.VehicleConfigMsg().write(veh)
    guid_msg = messaging.AttGuidMsg()
    guid_msg.write(messaging.AttGuidMsgPayload())
    ctl.guidInMsg.subscribeTo(guid_msg)
    ctl.vehConfigInMsg.subscribeTo(veh_msg)
    ctl.SelfInit()
    ctl.Reset(0)
    body = RigidBody(scn.plant_inertia)
    h = scn.h
    n = int(round(scn.duration / h))
    s, w = tuple(scn.sigma0), tuple(scn.omega0)
    S, W, U = [], [], []
    for i in range(n + 1):
        now = int(round(i * h * 1e9))
        guid = messaging.AttGuidMsgPayload()
        guid.sigma_BR = list(wire_t(s))
        guid.omega_BR_B = list(w)
        guid.omega_RN_B = [0.0, 0.0, 0.0]
        guid.domega_RN_B = [0.0, 0.0, 0.0]
        guid_msg.write(guid, now)
        ctl.UpdateState(now)
        u = tuple(ctl.cmdTorqueOutMsg.read().torqueRequestBody)
        S.append(s)
        W.append(w)
        U.append(u)
        if i < n:
            s, w = body.step_t(s, w, u, h, scn.substeps)
    return np.arange(n + 1) * h, np.array(S), np.array(W), np.array(U)


def sigma_30():
    """|sigma(30 s)| of Basilisk's PD on Fig. 1."""
    return float(np.linalg.norm(fig1_pd()[1][-1]))


def peak_torque():
    """Return the largest |u| (N m) Basilisk's PD commands on Fig. 1."""
    return float(np.linalg.norm(fig1_pd()[3], axis=1).max())

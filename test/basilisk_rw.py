"""
A reaction-wheel spacecraft and its MRP PD loop, computed by Basilisk.

Basilisk (``bsk`` 2.12.1 from PyPI, "Basilisk: an Astrodynamics Simulation Framework") is an
implementation independent of the package: its ``spacecraft`` hub with a
``reactionWheelStateEffector`` (balanced wheels) integrates the hub + wheels equations with
its own RK4 on its own states (sigma_BN, omega_BN, the wheel speeds Omega relative to the
body), and its flight software ``mrpFeedback`` + ``rwMotorTorque`` close a PD loop on them.

Conventions matched here: Basilisk's balanced-wheel effector adds no inertia of its own (the
hub inertia IHubPntBc_B is the whole spacecraft's, spin inertia included), so the hub gets
J + sum J_s g g^T for the package's J (which leaves the spin inertia out); the wheels sit at
the hub's centre of mass (rWB_B = 0), without friction, and the motor torque command is
held over each control period (the message is written once per period).
"""
import numpy as np

from basilisk_pd import NEEDS_BSK

BASILISK_RW = ('bsk 2.12.1, Basilisk.simulation.spacecraft + reactionWheelStateEffector '
               '(BalancedWheels), rwFactory Honeywell_HR16 values')


def _modules():
    try:
        from Basilisk.architecture import messaging
        from Basilisk.simulation import reactionWheelStateEffector, spacecraft
        from Basilisk.utilities import macros, SimulationBaseClass, simIncludeRW
    except ImportError as exc:
        raise ImportError(NEEDS_BSK + '; its SimulationBaseClass also needs colorama'
                          ) from exc
    return messaging, reactionWheelStateEffector, spacecraft, macros, SimulationBaseClass, \
        simIncludeRW


class Spacecraft:
    """A Basilisk hub + wheels for the package's (J, WheelArray), stepped period by period."""

    def __init__(self, inertia, wheels, sigma0, omega0, speeds0, dt, max_torque=True):
        messaging, rwse, spacecraft, macros, SBC, simIncludeRW = _modules()
        self.messaging = messaging
        self.macros = macros
        self.sim = SBC.SimBaseClass()
        proc = self.sim.CreateNewProcess('dyn')
        self.dt_ns = macros.sec2nano(dt)
        proc.addTask(self.sim.CreateNewTask('dyn_task', self.dt_ns))
        sc = spacecraft.Spacecraft()
        sc.ModelTag = 'hub'
        J = np.asarray(inertia, dtype=float).reshape(3, 3)
        spin = sum(js * np.outer(g, g) for js, g in zip(wheels.Js, wheels.axes))
        sc.hub.mHub = 750.0
        sc.hub.r_BcB_B = [[0.0], [0.0], [0.0]]
        sc.hub.IHubPntBc_B = (J + spin).tolist()
        sc.hub.sigma_BNInit = [[float(x)] for x in sigma0]
        sc.hub.omega_BN_BInit = [[float(x)] for x in omega0]
        fac = simIncludeRW.rwFactory()
        rpm = 60.0 / (2.0 * np.pi)            # rwFactory takes Omega in rpm
        for i, g in enumerate(wheels.axes):
            rw = fac.create('Honeywell_HR16', [float(x) for x in g], maxMomentum=50.0,
                            Omega=float(speeds0[i]) * rpm, RWModel=messaging.BalancedWheels,
                            useRWfriction=False, useMaxTorque=max_torque)
            rw.Js = float(wheels.Js[i])
        self.rw = rwse.ReactionWheelStateEffector()
        fac.addToSpacecraft('wheels', self.rw, sc)
        self.sim.AddModelToTask('dyn_task', self.rw, 2)
        self.sim.AddModelToTask('dyn_task', sc, 1)
        self.n = wheels.n
        self.cmd_msg = messaging.ArrayMotorTorqueMsg()
        self.write([0.0] * self.n)
        self.rw.rwMotorCmdInMsg.subscribeTo(self.cmd_msg)
        self.sc = sc
        self.fac = fac
        self.t_ns = 0
        self.sim.InitializeSimulation()

    def write(self, u_s):
        cmd = self.messaging.ArrayMotorTorqueMsgPayload()
        cmd.motorTorque = [float(x) for x in u_s] + [0.0] * (36 - self.n)
        self.cmd_msg.write(cmd)

    def state(self):
        """(sigma_BN, omega_BN_B, wheel speeds) now."""
        st = self.sc.scStateOutMsg.read()
        sp = self.rw.rwSpeedOutMsg.read()
        return (np.array(st.sigma_BN), np.array(st.omega_BN_B),
                np.array(sp.wheelSpeeds[:self.n]))

    def advance(self, h):
        """Run Basilisk over the next h seconds with the command last written held."""
        self.t_ns += self.macros.sec2nano(h)
        self.sim.ConfigureStopTime(self.t_ns)
        self.sim.ExecuteSimulation()


def drive(inertia, wheels, sigma0, omega0, speeds0, torques, h, substeps=1):
    """
    Drive the Basilisk spacecraft with the motor torque history ``torques`` (n, N).

    Row i is held over [i h, (i + 1) h); Basilisk's dynamics step is h / substeps. Returns
    (sigma, omega, speeds) at t = 0, h, ..., n h as (n + 1, .) arrays.
    """
    craft = Spacecraft(inertia, wheels, sigma0, omega0, speeds0, h / substeps,
                       max_torque=False)
    S, W, O = [], [], []
    for u in torques:
        s, w, o = craft.state()
        S.append(s)
        W.append(w)
        O.append(o)
        craft.write(u)
        craft.advance(h)
    s, w, o = craft.state()
    S.append(s)
    W.append(w)
    O.append(o)
    return np.array(S), np.array(W), np.array(O)


def pd_loop(scn, K, P, duration, h=None):
    """
    Basilisk's PD on a wheel scenario: mrpFeedback (with the wheels) + rwMotorTorque.

    Regulation to sigma = 0 from the scenario's state at 100 Hz (h = scn.h), the wheels'
    motor torque limit applied by the effector (rwFactory's u_max), the attitude and rate
    fed to the controller perfect. Returns dict of arrays t, sigma, omega, speeds, u_s
    (the commanded motor torques, row i held over [t_i, t_i+1)).
    """
    messaging = _modules()[0]
    from Basilisk.fswAlgorithms import mrpFeedback, rwMotorTorque
    h = scn.h if h is None else h
    wh = scn.wheels
    craft = Spacecraft(scn.plant_inertia, wh, scn.sigma0, scn.omega0,
                       scn.initial_wheel_speeds, h / scn.substeps)
    J = np.asarray(scn.plant_inertia, dtype=float).reshape(3, 3)
    spin = sum(js * np.outer(g, g) for js, g in zip(wh.Js, wh.axes))
    veh = messaging.VehicleConfigMsgPayload()
    veh.ISCPntB_B = (J + spin).ravel().tolist()
    veh_msg = messaging.VehicleConfigMsg().write(veh)
    rw_params = messaging.RWArrayConfigMsgPayload()
    rw_params.GsMatrix_B = wh.axes.ravel().tolist()
    rw_params.JsList = list(wh.Js)
    rw_params.uMax = list(wh.u_max)
    rw_params.numRW = wh.n
    rw_msg = messaging.RWArrayConfigMsg().write(rw_params)
    ctl = mrpFeedback.mrpFeedback()
    ctl.K, ctl.P, ctl.Ki = float(K), float(P), -1.0
    ctl.controlLawType = 1
    guid_msg = messaging.AttGuidMsg()
    guid_msg.write(messaging.AttGuidMsgPayload())
    speed_msg = messaging.RWSpeedMsg()
    speed_msg.write(messaging.RWSpeedMsgPayload())
    ctl.guidInMsg.subscribeTo(guid_msg)
    ctl.vehConfigInMsg.subscribeTo(veh_msg)
    ctl.rwParamsInMsg.subscribeTo(rw_msg)
    ctl.rwSpeedsInMsg.subscribeTo(speed_msg)
    alloc = rwMotorTorque.rwMotorTorque()
    alloc.controlAxes_B = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
    alloc.vehControlInMsg.subscribeTo(ctl.cmdTorqueOutMsg)
    alloc.rwParamsInMsg.subscribeTo(rw_msg)
    for m in (ctl, alloc):
        m.SelfInit()
        m.Reset(0)
    n = int(round(duration / h))
    S, W, O, U = [], [], [], []
    for i in range(n + 1):
        now = int(round(i * h * 1e9))
        s, w, o = craft.state()
        guid = messaging.AttGuidMsgPayload()
        guid.sigma_BR = s.tolist()
        guid.omega_BR_B = w.tolist()
        guid_msg.write(guid, now)
        sp = messaging.RWSpeedMsgPayload()
        sp.wheelSpeeds = o.tolist() + [0.0] * (36 - wh.n)
        speed_msg.write(sp, now)
        ctl.UpdateState(now)
        alloc.UpdateState(now)
        u = np.array(alloc.rwMotorTorqueOutMsg.read().motorTorque[:wh.n])
        S.append(s)
        W.append(w)
        O.append(o)
        U.append(u)
        if i < n:
            craft.write(u)
            craft.advance(h)
    return {'t': np.arange(n + 1) * h, 'sigma': np.array(S), 'omega': np.array(W),
            'speeds': np.array(O), 'u_s': np.array(U)}

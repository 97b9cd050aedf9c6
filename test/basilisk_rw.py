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
from basilisk_pd import NEEDS_BSK
import numpy as np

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
        self.started = False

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

    def start(self):
        """Initialize the simulation (once, after every module is added)."""
        if not self.started:
            self.sim.InitializeSimulation()
            self.started = True

    def advance(self, h):
        """Run Basilisk over the next h seconds with the command last written held."""
        self.start()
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
    craft.start()
    S, W, R = [], [], []
    for u in list(torques) + [None]:
        s, w, r = craft.state()
        S.append(s)
        W.append(w)
        R.append(r)
        if u is not None:
            craft.write(u)
            craft.advance(h)
    return np.array(S), np.array(W), np.array(R)


def pd_loop(scn, K, P, duration):
    """
    Basilisk's own PD loop on a wheel scenario, all inside Basilisk at the scenario's rate.

    simpleNav (no noise) -> inertial3D (target sigma_RN = 0) -> attTrackingError ->
    mrpFeedback (K, P, no integral, controlLawType 1, with the wheels' speeds and
    parameters) -> rwMotorTorque (all three axes) -> the reactionWheelStateEffector, whose
    rwFactory HR16 values clip each wheel at u_max; a flight-software task at 1 / h, the
    dynamics at h / substeps. Returns dict of arrays t, sigma, omega, speeds, u_s at
    t_i = i h, i = 0..n - 1 (n = duration / h), u_s[i] the command computed from the state
    at t_i and applied over [t_i, t_i+1).

    Timing: in each tick the flight software runs first and reads the state the dynamics
    wrote at the previous tick; the effector then reads the new command and the hub is
    integrated over the step just ended. So the command the flight software computes at
    tick i + 1 is the one for the state at t_i, applied over [t_i, t_i+1) (the package's
    zero-order hold without delay), and what the recorders (flight-software task) see at
    tick i + 1 is the state at t_i: the rows are shifted by one tick here.
    """
    messaging = _modules()[0]
    from Basilisk.fswAlgorithms import (attTrackingError, inertial3D, mrpFeedback,
                                        rwMotorTorque)
    from Basilisk.simulation import simpleNav
    h = scn.h
    wh = scn.wheels
    craft = Spacecraft(scn.plant_inertia, wh, scn.sigma0, scn.omega0,
                       scn.initial_wheel_speeds, h / scn.substeps)
    sim = craft.sim
    ns = craft.macros.sec2nano(h)
    sim.fswProc = sim.CreateNewProcess('fsw', 10)      # before the dynamics in each tick
    sim.fswProc.addTask(sim.CreateNewTask('fsw_task', ns))
    nav = simpleNav.SimpleNav()
    nav.scStateInMsg.subscribeTo(craft.sc.scStateOutMsg)
    target = inertial3D.inertial3D()
    target.sigma_R0N = [0.0, 0.0, 0.0]
    err = attTrackingError.attTrackingError()
    err.attNavInMsg.subscribeTo(nav.attOutMsg)
    err.attRefInMsg.subscribeTo(target.attRefOutMsg)
    J = np.asarray(scn.plant_inertia, dtype=float).reshape(3, 3)
    spin = sum(js * np.outer(g, g) for js, g in zip(wh.Js, wh.axes))
    veh = messaging.VehicleConfigMsgPayload()
    veh.ISCPntB_B = (J + spin).ravel().tolist()
    veh_msg = messaging.VehicleConfigMsg().write(veh)
    rw_msg = craft.fac.getConfigMessage()
    ctl = mrpFeedback.mrpFeedback()
    ctl.K, ctl.P, ctl.Ki = float(K), float(P), -1.0
    ctl.controlLawType = 1
    ctl.guidInMsg.subscribeTo(err.attGuidOutMsg)
    ctl.vehConfigInMsg.subscribeTo(veh_msg)
    ctl.rwParamsInMsg.subscribeTo(rw_msg)
    ctl.rwSpeedsInMsg.subscribeTo(craft.rw.rwSpeedOutMsg)
    alloc = rwMotorTorque.rwMotorTorque()
    alloc.controlAxes_B = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
    alloc.vehControlInMsg.subscribeTo(ctl.cmdTorqueOutMsg)
    alloc.rwParamsInMsg.subscribeTo(rw_msg)
    craft.rw.rwMotorCmdInMsg.subscribeTo(alloc.rwMotorTorqueOutMsg)
    for prio, m in enumerate((alloc, ctl, err, target, nav)):
        sim.AddModelToTask('fsw_task', m, prio + 1)
    recs = (craft.sc.scStateOutMsg.recorder(ns), craft.rw.rwSpeedOutMsg.recorder(ns),
            alloc.rwMotorTorqueOutMsg.recorder(ns))
    for r in recs:
        sim.AddModelToTask('fsw_task', r)
    craft.start()
    sim.ConfigureStopTime(craft.macros.sec2nano(duration))
    sim.ExecuteSimulation()
    st, sp, cmd = recs
    return {'t': np.asarray(st.times())[1:] * 1e-9 - h,
            'sigma': np.asarray(st.sigma_BN)[1:], 'omega': np.asarray(st.omega_BN_B)[1:],
            'speeds': np.asarray(sp.wheelSpeeds)[1:, :wh.n],
            'u_s': np.asarray(cmd.motorTorque)[1:, :wh.n]}

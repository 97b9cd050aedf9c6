"""
The paper's simulation scenarios (section "Simulation Results", Figs. 1-4).

Common to all: t_f = 30 s; J of Eq. 53; sigma(0) = e tan(pi/4) = e for a rotation of
pi about e = [1, 1, 1]/sqrt(3) (Eq. 1; |sigma(0)| = 1, on the shadow-set boundary);
omega(0) = [-0.03, 0.04, -0.05] rad/s; control period h = 0.01 s (100 Hz) for the sampled
loop. Gains: the paper prints lambda = 8 only for Fig. 2 and never prints k; we use
lambda = 8 and k = 1 /s everywhere (lambda = 8 is the value that also rejects
disturbances; k = 1 brings Fig. 1 to machine zero just after 20 s as the paper's plot
shows, and gives |sigma(t_f)| = 5.9e-12 in Fig. 2 where the paper reports 3.62e-12).

* fig1_regulation   regulation, perfect measurements, kappa = 0.995.
* fig2_disturbance  as fig1_regulation with the constant disturbance d = [1, 1, 1] N m.
* fig3_tracking     tracking the torque-free tumbling reference of Eq. 54 from the printed
                    sigma_d(0) = -[1, 1, 1]/sqrt(3), omega_d(0) = [0.01, 0.01, 0.01] rad/s.
                    (sigma_d(0) is the shadow set of sigma(0): the initial attitude error
                    is zero, Eq. 5's denominator vanishes there and :func:`mrp.compose_t`
                    handles it.)
* fig4_noise_fkm    noisy 100 Hz measurements (2 arcsec, 0.002 rad/s), fixed kappa = 0.85.
* fig4_noise_fft    the same noise, mu capped by the FFT heuristic (256 samples, 10 Hz).
* rw_slew           beyond the paper: the same J and sigma(0) at rest, turned by four HR16-class
                    reaction wheels (attitude_ftc.wheels) along the planner's slew
                    (attitude_ftc.plan), tracked with Eq. 51; docs/WHEELS.md.

These names are the only names of the scenarios: the params files config/<name>.yaml, the
launch file, scripts/demo, simulate, montecarlo and sweep all take them.

Three inertias, equal unless a mismatch is asked for: the J the controller assumes
(``controller.inertia``), the plant's (``inertia``, None: the controller's) and the J of
the reference body of Eq. 54 (``reference_inertia``, None: the controller's, the model the
on-board guidance knows). A scenario whose plant or reference J differs from the
controller's is refused unless ``inertia_mismatch`` is True (a deliberate model error,
e.g. the dispersed plants of a Monte Carlo campaign); :meth:`Scenario.with_inertia`
changes all three together.
"""
from dataclasses import dataclass, replace
import math

from .constants import (HR16_MAX_SPEED, HR16_MAX_TORQUE, HR16_SPIN_INERTIA,
                        PAPER_ATTITUDE_STD, PAPER_RATE_STD, PYRAMID_AXES)
from .control import ControllerConfig
from .vec3 import mat_as_tuple

_E = 1.0 / math.sqrt(3.0)
SIGMA0 = (math.tan(math.pi / 4.0) * _E,) * 3          # Eq. 1 with psi = pi
OMEGA0 = (-0.03, 0.04, -0.05)
SIGMA_D0 = (-_E, -_E, -_E)                           # Eq. 54 initial state as printed
OMEGA_D0 = (0.01, 0.01, 0.01)


@dataclass
class Scenario:
    name: str
    description: str
    controller: ControllerConfig                 # its inertia: the J the controller assumes
    inertia: tuple = None                        # [kg m^2] the plant's J; None: the controller's
    sigma0: tuple = SIGMA0
    omega0: tuple = OMEGA0
    disturbance: tuple = (0.0, 0.0, 0.0)         # [N m] constant, body frame
    reference: tuple = None                      # (sigma_d0, omega_d0) for Eq. 54, or None
    attitude_std: float = 0.0                    # [rad] per axis, 1-sigma
    rate_std: float = 0.0                        # [rad/s] per axis, 1-sigma
    seed: int = 0
    duration: float = 30.0                       # [s]
    h: float = 0.01                              # [s] control period
    substeps: int = 1                            # RK4 steps per control period
    reference_inertia: tuple = None              # [kg m^2] Eq. 54 body; None: the controller's
    inertia_mismatch: bool = False               # True: plant / reference J may differ
    # Reaction wheels (attitude_ftc.wheels); no axes: the ideal torque actuator. With
    # wheels, inertia is the spacecraft's without the wheels' spin inertia about their axes.
    wheel_axes: tuple = ()                       # [-] N unit spin axes, one row of 3 per wheel
    wheel_inertia: float = 0.0                   # [kg m^2] spin inertia J_s of each wheel
    wheel_max_torque: float = 0.0                # [N m] motor torque limit; 0: none
    wheel_max_speed: float = 0.0                 # [rad/s] speed limit (relative); 0: none
    wheel_friction: float = 0.0                  # [N m s/rad] viscous friction; 0: none
    wheel_speeds0: tuple = ()                    # [rad/s] initial speeds; (): all 0
    slew_time: float = 0.0                       # [s] > 0: track the planned eigen-axis slew
    #                                              (attitude_ftc.plan.SlewReference) to 0

    def __post_init__(self):
        if self.wheel_axes:                     # a bad wheel array fails here, in one line
            n = self.wheels.n
            if self.wheel_speeds0 and len(self.wheel_speeds0) != n:
                raise ValueError('scenario %r: %d initial wheel speeds for %d wheels'
                                 % (self.name, len(self.wheel_speeds0), n))
        if self.inertia_mismatch:
            return
        want = mat_as_tuple(self.controller.inertia)
        for name, J in (('plant inertia', self.inertia),
                        ('reference_inertia', self.reference_inertia)):
            if J is not None and mat_as_tuple(J) != want:
                raise ValueError(
                    'scenario %r: the %s differs from the J the controller assumes '
                    '(controller.inertia); use with_inertia(J) to change both, or set '
                    'inertia_mismatch=True for a deliberate model error' % (self.name, name))

    @property
    def plant_inertia(self):
        """Return the plant's J (9 floats, row major)."""
        return mat_as_tuple(self.controller.inertia if self.inertia is None else self.inertia)

    @property
    def controller_inertia(self):
        """Return the J the controller assumes (9 floats, row major)."""
        return mat_as_tuple(self.controller.inertia)

    @property
    def reference_body_inertia(self):
        """Return the J of the reference body of Eq. 54 (9 floats, row major)."""
        J = self.reference_inertia
        return mat_as_tuple(self.controller.inertia if J is None else J)

    def with_inertia(self, inertia):
        """Return the scenario for a spacecraft of inertia J: plant, controller and reference."""
        return self.replace(controller=self.controller.replace(inertia=inertia),
                            inertia=None, reference_inertia=None, inertia_mismatch=False)

    @property
    def wheels(self):
        """Return the :class:`~attitude_ftc.wheels.WheelArray`, or None (ideal actuator)."""
        if not self.wheel_axes:
            return None
        from .wheels import WheelArray
        return WheelArray(self.wheel_axes, self.wheel_inertia, self.wheel_max_torque,
                          self.wheel_max_speed, self.wheel_friction)

    @property
    def initial_wheel_speeds(self):
        """Return the wheels' initial speeds [rad/s] (N floats; () without wheels)."""
        if not self.wheel_axes:
            return ()
        return tuple(float(x) for x in self.wheel_speeds0) or (0.0,) * len(self.wheel_axes)

    @property
    def tracking(self):
        """Return True if the scenario tracks a reference (Eq. 54 or a planned slew)."""
        return self.reference is not None or self.slew_time > 0.0

    @property
    def noisy(self):
        return self.attitude_std > 0.0 or self.rate_std > 0.0

    def replace(self, **changes):
        return replace(self, **changes)


def _ctl(**kw):
    return ControllerConfig(t_f=30.0, lam=8.0, k=1.0, **kw)


#: [s] the planner's slew time (and t_f) for rw_slew at 90 % wheel utilization
RW_SLEW_TIME = 108.17

SCENARIOS = {
    'fig1_regulation': Scenario(
        'fig1_regulation', 'Fig. 1: regulation, perfect measurements, kappa = 0.995',
        _ctl(kappa=0.995)),
    'fig2_disturbance': Scenario(
        'fig2_disturbance', 'Fig. 2: regulation with d = [1, 1, 1] N m, lambda = 8',
        _ctl(kappa=0.995), disturbance=(1.0, 1.0, 1.0)),
    'fig3_tracking': Scenario(
        'fig3_tracking', 'Fig. 3: tracking the torque-free reference of Eq. 54',
        _ctl(kappa=0.995, mode='track'), reference=(SIGMA_D0, OMEGA_D0)),
    'fig4_noise_fkm': Scenario(
        'fig4_noise_fkm', 'Fig. 4 (FKM): noisy measurements, fixed kappa = 0.85',
        _ctl(kappa=0.85), attitude_std=PAPER_ATTITUDE_STD, rate_std=PAPER_RATE_STD),
    'fig4_noise_fft': Scenario(
        'fig4_noise_fft', 'Fig. 4 (FFT): noisy measurements, FFT mu cap',
        _ctl(kappa=0.995, mu_cap='fft'), attitude_std=PAPER_ATTITUDE_STD,
        rate_std=PAPER_RATE_STD),
    # A reaction-wheel spacecraft: the paper's J and initial attitude, at rest, four HR16-50
    # wheels in a pyramid; the planner's maneuver (python -m attitude_ftc.plan): a cycloidal
    # eigen-axis slew of slew_time = t_f tracked with Eq. 51 (test_plan checks the numbers).
    'rw_slew': Scenario(
        'rw_slew', 'RW slew: pi about [1, 1, 1]/sqrt(3), 4 HR16 wheels, planned slew',
        ControllerConfig(t_f=RW_SLEW_TIME, lam=8.0, k=1.0, kappa=0.995, mode='track'),
        omega0=(0.0, 0.0, 0.0), duration=RW_SLEW_TIME + 10.0, slew_time=RW_SLEW_TIME,
        wheel_axes=PYRAMID_AXES, wheel_inertia=HR16_SPIN_INERTIA,
        wheel_max_torque=HR16_MAX_TORQUE, wheel_max_speed=HR16_MAX_SPEED),
}


def get(name):
    try:
        return SCENARIOS[name]
    except KeyError:
        raise KeyError('unknown scenario %r; choose from %s' % (name, sorted(SCENARIOS)))


__all__ = ['SCENARIOS', 'Scenario', 'get', 'SIGMA0', 'OMEGA0', 'SIGMA_D0', 'OMEGA_D0']

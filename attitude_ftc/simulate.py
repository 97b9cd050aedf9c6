"""
Headless closed-loop simulator (no ROS) and its command line.

The sampled loop and the continuous-time loop of the paper, and their command line.

Two ways to close the loop:

* ``sampled`` (the ROS loop's semantics, :func:`closed_loop`): every h seconds the
  estimator samples the truth, the controller computes one torque, and the plant
  integrates [t_i, t_i + h) with that torque held (zero-order hold, no extra delay).
  Attitudes go through the same quaternion round trip as on the ROS wire (plant ->
  estimator -> controller, reference -> controller), so the ROS loop in lockstep
  reproduces this trajectory to round-off. :func:`simulate_sampled` runs it for one run
  (Python floats); :func:`attitude_ftc.montecarlo.simulate_batch` runs the very same loop
  for a batch of runs (numpy arrays over the runs), bit-identical run by run.
* ``continuous`` (as the paper computed its figures, :mod:`attitude_ftc.continuous`): the
  law is evaluated inside an adaptive integrator (scipy DOP853, implicit Radau once mu is
  capped at kappa t_f), sigma switches to its shadow set where |sigma| crosses 1 as in the
  sampled loop, and the results are sampled every h, at t_f and at kappa t_f for output.
  Perfect measurements only; the guard is off (there is no sample period).

``python -m attitude_ftc.simulate --scenario fig2_disturbance`` runs a scenario, prints a summary
table and writes log-scale plots of the errors and |u| (PNG); see :data:`USAGE`.
"""
import math
import os
import sys

import numpy as np

from . import bag as bag_mod
from . import cli
from . import scenarios as scen_mod
from .constants import MACHINE_ZERO
from .continuous import simulate_continuous
from .control import FiniteTimeController
from .dynamics import RigidBody
from .estimators import PaperNoiseEstimator
from .laws import tracking_errors_t
from .quaternion import wire_t
from .reference import TorqueFreeReference
from .schedule import CAP_REASONS
from .vec3 import as_tuple


def closed_loop(n, h, substeps, plant, controller, sigma, omega, disturbance, estimator,
                reference, record):
    """
    Run the sampled-data loop over the samples i = 0..n at t = i h.

    See the module docstring. For one run (every component a float) or a batch (arrays over
    the runs, with a batch ``controller`` and ``plant``, and a batch ``estimator`` if any).

    ``plant`` a :class:`RigidBody`, ``controller`` a :class:`FiniteTimeController`,
    (``sigma``, ``omega``) the plant's initial state, ``disturbance`` the constant body
    torque (or a callable t -> body torque, held over [t, t + h) at its value at t + h/2),
    ``estimator`` an object with ``estimate_t(t, sigma, omega)`` fed the decoded
    truth (None: perfect measurements), ``reference`` one with ``state_t(t)`` (None:
    regulation). ``record(sigma, omega, out, ds, dw, sigma_d)`` sees every sample in
    turn: the true state, the :class:`~attitude_ftc.control.ControlOutput`, the true
    tracking errors (the state itself without a reference) and the reference attitude
    (or None). Returns the time at which the state became non-finite (every run's), or
    None.
    """
    d = disturbance
    varying = callable(d)
    update = controller.update_t
    step = plant.step_t
    estimate = estimator.estimate_t if estimator is not None else None
    one = not isinstance(sigma[0], np.ndarray)      # one run: floats
    sd = None
    for i in range(n + 1):
        t = i * h
        sm, wm = wire_t(sigma), omega                # the estimator decodes the truth
        if estimate is not None:
            sm, wm = estimate(t, sm, wm)
        sm = wire_t(sm)                              # the controller decodes the estimate
        if reference is not None:
            sd, wd, wdd = reference.state_t(t)
            out = update(t, sm, wm, (wire_t(sd), wd, wdd))
            ds, dw, _ = tracking_errors_t(sigma, omega, sd, wd)
        else:
            out = update(t, sm, wm, None)
            ds, dw = sigma, omega
        record(sigma, omega, out, ds, dw, sd)
        if i < n:
            u = out.u
            if varying:
                d = disturbance(t + 0.5 * h)     # its mean over the period, O(h^2)
            sigma, omega = step(sigma, omega, (u[0] + d[0], u[1] + d[1], u[2] + d[2]), h,
                                substeps)
            tot = sigma[0] + sigma[1] + sigma[2] + omega[0] + omega[1] + omega[2]
            if not (math.isfinite(tot) if one else np.isfinite(tot).any()):
                return t + h      # e.g. no guard at 100 Hz: the rest is undefined
    return None


def reference_of(scn):
    """Return the scenario's reference trajectory (Eq. 54, its own J), or None."""
    if scn.reference is None:
        return None
    return TorqueFreeReference(scn.reference_body_inertia, scn.reference[0],
                               scn.reference[1], scn.h, scn.substeps)


def _format_inertia(J):
    return '[%s]' % ', '.join('[%s]' % ', '.join('%.6g' % x for x in J[i:i + 3])
                              for i in (0, 3, 6))


def error_names(tracking):
    """
    Return the names of the attitude and rate errors.

    |sigma|, |omega| when regulating, |delta sigma|, |delta omega| when tracking (tables and
    plots alike).
    """
    if tracking:
        return '|delta sigma|', '|delta omega| [rad/s]'
    return '|sigma|', '|omega| [rad/s]'


def table_times(end, rows=8):
    """
    Return the times for a summary table of a run ending at ``end`` [s].

    0, then steps of a round size (1, 2 or 5 x 10^k s) with at most ``rows`` steps, and the
    end.
    """
    if end <= 0.0:
        return (0.0,)
    step = 10.0 ** math.floor(math.log10(end / rows))
    for m in (1.0, 2.0, 5.0, 10.0):
        if end / (m * step) <= rows + 1e-9:
            step *= m
            break
    n = int(math.floor(end / step + 1e-9))
    times = [round(i * step, 12) for i in range(n + 1)]
    if end - times[-1] > 1e-9:
        times.append(end)
    return tuple(times)


class Result:
    """Time histories of one run (arrays over the sample times t)."""

    def __init__(self, scenario, mode, t, sigma, omega, u, mu, V, dsigma, domega,
                 sigma_d=None, cap_time=None, cap_reason='', fft_time=None, guard=None):
        self.scenario = scenario
        self.mode = mode
        self.t = t
        self.sigma = sigma
        self.omega = omega
        self.u = u
        self.mu = mu
        self.V = V
        self.dsigma = dsigma
        self.domega = domega
        self.sigma_d = sigma_d
        self.cap_time = cap_time
        self.cap_reason = cap_reason
        self.fft_time = fft_time
        self.guard = guard
        self.diverged = None
        self.handover_time = None      # maneuver time of the switch to PD (pd_handover)

    def norms(self):
        return (np.linalg.norm(self.dsigma, axis=1), np.linalg.norm(self.domega, axis=1),
                np.linalg.norm(self.u, axis=1))

    def at(self, time):
        """Index of the sample nearest ``time``."""
        return int(np.argmin(np.abs(self.t - time)))

    def first_below(self, tol):
        """First time after which |ds| and |dw| both stay below tol (None if never)."""
        ns, nw, _ = self.norms()
        bad = np.nonzero((ns >= tol) | (nw >= tol))[0]
        if bad.size == 0:
            return float(self.t[0])
        if bad[-1] + 1 >= self.t.size:
            return None
        return float(self.t[bad[-1] + 1])

    def tracking(self):
        """Return True when the errors are tracking errors (delta sigma, delta omega)."""
        return self.scenario.reference is not None

    def summary(self, times=None, last=10.0):
        """
        Return rows (t, |ds|, |dw|, |u|, mu) at ``times`` and statistics.

        ``times`` defaults to :func:`table_times`; times past the end are left out. The tail
        statistics cover the last ``last`` seconds, or the whole run if it is shorter
        (``tail_from`` says from when).
        """
        ns, nw, nu = self.norms()
        end = float(self.t[-1])
        if times is None:
            times = table_times(end)
        rows = []
        for tt in times:
            if tt <= end + 1e-9:
                i = self.at(tt)
                rows.append((float(self.t[i]), ns[i], nw[i], nu[i], float(self.mu[i])))
        tail_from = max(float(self.t[0]), end - last)
        tail = self.t >= tail_from - 1e-9
        return {
            'rows': rows,
            'peak_torque': float(nu.max()),
            'mean_torque': float(nu.mean()),
            'tail_from': tail_from,
            'end': end,
            'mean_torque_last': float(nu[tail].mean()),
            'rms_dsigma_last': float(np.sqrt(np.mean(ns[tail] ** 2))),
            'rms_domega_last': float(np.sqrt(np.mean(nw[tail] ** 2))),
            'cap_time': self.cap_time,
            'cap_reason': self.cap_reason,
            'below_1e-14': self.first_below(1e-14),
        }

    def format_summary(self, times=None):
        s = self.summary(times=times)
        sig, om = error_names(self.tracking())
        lines = ['%s [%s]' % (self.scenario.description, self.mode),
                 '%8s %15s %22s %12s %10s' % ('t [s]', sig, om, '|u| [N m]', 'mu')]
        for t, a, b, c, m in s['rows']:
            lines.append('%8.2f %15.4e %22.4e %12.4e %10.4g' % (t, a, b, c, m))
        scn = self.scenario
        Jp, Jc, Jr = scn.plant_inertia, scn.controller_inertia, scn.reference_body_inertia
        tracked = self.tracking()
        if Jp == Jc and (Jr == Jc or not tracked):
            lines.append('inertia [kg m^2]: plant = controller%s = %s' % (
                ' = reference' if tracked else '', _format_inertia(Jp)))
        else:
            lines.append('inertia [kg m^2] (model mismatch): plant %s, controller %s%s' % (
                _format_inertia(Jp), _format_inertia(Jc),
                ', reference %s' % _format_inertia(Jr) if tracked else ''))
        if s['cap_time'] is None:
            lines.append('mu never capped')
        else:
            lines.append('mu capped at t = %.3f s (%s)' % (s['cap_time'], s['cap_reason']))
        if self.guard is not None:
            lines.append('sampled-data guard: mu_critical = %.4g, cap = %.4g (h = %g s)'
                         % (self.guard.mu_critical, self.guard.mu_cap, self.guard.h))
        end = float(self.t[-1])
        window = ('t = %g s (the only sample)' % end if s['tail_from'] >= end
                  else 't = %g..%g s%s' % (s['tail_from'], end,
                                           ' (the whole run)' if s['tail_from'] <= self.t[0]
                                           else ''))
        lines.append('peak |u| = %.4g N m, mean |u| = %.4g N m' % (s['peak_torque'],
                                                                   s['mean_torque']))
        lines.append('over %s: mean |u| = %.4g N m, rms %s = %.3e, rms %s = %.3e rad/s'
                     % (window, s['mean_torque_last'], sig, s['rms_dsigma_last'],
                        om.replace(' [rad/s]', ''), s['rms_domega_last']))
        b = s['below_1e-14']
        pair = '%s and %s' % (sig, om.replace(' [rad/s]', ''))
        if b is None:
            lines.append('%s never stayed below 1e-14 up to t = %g s' % (pair, end))
        else:
            lines.append('%s below 1e-14 from t = %.2f s on' % (pair, b))
        return '\n'.join(lines)


def scenario_estimator(scn, seed=None):
    """Return the scenario's own noise model (seed: override), None if it is noise-free."""
    if not scn.noisy:
        return None
    return PaperNoiseEstimator(scn.attitude_std, scn.rate_std,
                               scn.seed if seed is None else seed)


def simulate_sampled(scn, seed=None, guard=True, controller=None, estimator=None,
                     disturbance=None):
    """
    One run of the sampled-data loop at h = scn.h (:func:`closed_loop`).

    ``seed`` overrides the scenario's noise seed; ``controller`` a fresh
    :class:`FiniteTimeController` to use (e.g. to read its state afterwards);
    ``estimator``: None for the scenario's own noise model (or perfect measurements), or
    an object with ``estimate_t(t, sigma, omega)`` from :mod:`attitude_ftc.estimators`
    (e.g. the MEKF), fed the decoded truth every sample. ``disturbance``: None for the
    scenario's constant d, or a callable t -> body torque [N m] (see :func:`closed_loop`).
    """
    if not (scn.duration >= 0.0 and math.isfinite(scn.duration)):
        # 0 and anything below h/2 run: the one sample at t = 0
        raise ValueError('duration must be a finite number >= 0 s, got %r' % scn.duration)
    cfg = scn.controller.replace(control_period=scn.h, guard=guard)
    ctl = controller or FiniteTimeController(cfg)
    if estimator is None:
        estimator = scenario_estimator(scn, seed)
    n = int(round(scn.duration / scn.h))
    h = scn.h
    # The samples are appended to lists as they come and turned into arrays once at the
    # end (a numpy row assignment per quantity and step cost more than the loop's
    # arithmetic; a new tuple per sample would cost the garbage collector).
    S, W, U, MU, V, DS, DW, SD = ([] for _ in range(8))
    tracking = scn.reference is not None

    def record(sigma, omega, out, ds, dw, sd):
        S.append(sigma)
        W.append(omega)
        U.append(out.u)
        MU.append(out.mu)
        V.append(out.V)
        if tracking:
            DS.append(ds)
            DW.append(dw)
            SD.append(sd)

    diverged = closed_loop(n, h, scn.substeps, RigidBody(scn.plant_inertia), ctl,
                           wire_t(as_tuple(scn.sigma0)),   # the plant's state is what it
                           as_tuple(scn.omega0),           # publishes
                           as_tuple(scn.disturbance) if disturbance is None else disturbance,
                           estimator, reference_of(scn), record)
    fill = [(np.nan,) * 3] * (n + 1 - len(S))           # NaN after a divergence
    nans = [np.nan] * len(fill)
    S, W, U = (np.array(x + fill, dtype=float) for x in (S, W, U))
    MU, V = (np.array(x + nans, dtype=float) for x in (MU, V))
    if tracking:
        DS, DW, SD = (np.array(x + fill, dtype=float) for x in (DS, DW, SD))
    else:
        DS, DW, SD = S.copy(), W.copy(), None
    t = np.arange(n + 1) * h
    res = Result(scn, 'sampled %g Hz%s' % (1.0 / h, ', guard' if guard else ''), t, S, W,
                 U, MU, V, DS, DW, SD, ctl.cap_time, CAP_REASONS[ctl.cap_code], ctl.fft_time,
                 ctl.guard_result)
    res.diverged = diverged        # time at which the state became non-finite, or None
    res.handover_time = ctl.handover_time
    return res


def simulate(scenario, sampled=True, seed=None, guard=True, **kw):
    """Run a scenario (a :class:`Scenario` or its name) and return a :class:`Result`."""
    scn = scen_mod.get(scenario) if isinstance(scenario, str) else scenario
    if sampled:
        return simulate_sampled(scn, seed=seed, guard=guard, **kw)
    return simulate_continuous(scn, **kw)


def _short_name(scn):
    """
    Return the short name of a scenario from its description.

    'Fig. 4 (FKM)' of 'Fig. 4 (FKM): noisy measurements, ...' (the scenario's name if its
    description has no colon).
    """
    head, colon, _ = scn.description.partition(':')
    return head if colon else scn.name


def run_labels(results):
    """
    Return the legend labels of the results.

    The mode when every result is of one scenario, else scenario and mode.
    """
    if len({r.scenario.name for r in results}) == 1:
        return [r.mode for r in results]
    return ['%s, %s' % (_short_name(r.scenario), r.mode) for r in results]


def figure(results, title=None):
    """
    Draw the paper-style figure of one or more runs on the same axes (a matplotlib Figure).

    Log panels of the attitude error, the rate error and |u| (|sigma|, |omega| when
    regulating, |delta sigma|, |delta omega| when tracking), one colour per run; each run's
    mu-cap time as a dashed vertical line of its colour; values below machine zero
    (2.2e-16, constants.MACHINE_ZERO) drawn on a dotted floor line, so that they read as
    zero rather than as missing data. When a scenario has a disturbance, a fourth panel
    shows the torque components u_x, u_y, u_z (symmetric log scale) beside -d, the value
    they must reach (Fig. 2). The title is the scenarios' descriptions.
    """
    from matplotlib.figure import Figure
    disturbed = [r for r in results if any(x != 0.0 for x in r.scenario.disturbance)]
    rows = 4 if disturbed else 3
    fig = Figure(figsize=(7.5, 2.4 * rows + 0.9), layout='constrained')
    axes = fig.subplots(rows, 1, sharex=True)
    tracking = {r.tracking() for r in results}
    names = [error_names(t) for t in sorted(tracking)]
    ylabels = (' / '.join(n[0] for n in names), ' / '.join(n[1] for n in names), '|u| [N m]')
    labels = run_labels(results)
    colors = ['C%d' % (i % 10) for i in range(len(results))]
    floor_label = 'machine zero %.1e: smaller values drawn on it' % MACHINE_ZERO
    for k, (ax, ylabel) in enumerate(zip(axes, ylabels)):
        below = False
        for res, label, color in zip(results, labels, colors):
            y = res.norms()[k]
            with np.errstate(invalid='ignore'):
                below = below or bool(np.any(y < MACHINE_ZERO))
                yy = np.maximum(y, MACHINE_ZERO)
            ax.semilogy(res.t, yy, lw=1.0, color=color, label=label)
        if below:
            ax.axhline(MACHINE_ZERO, color='0.4', ls=':', lw=1.0, label=floor_label)
            ax.set_ylim(bottom=MACHINE_ZERO / 30.0)
        ax.set_ylabel(ylabel)
        ax.grid(True, which='major', alpha=0.3)
    if disturbed:
        ax = axes[3]
        styles = ('-', '--', '-.', ':')
        for j, res in enumerate(disturbed):
            ls = styles[j % len(styles)]
            for c, comp in enumerate('xyz'):
                ax.plot(res.t, res.u[:, c], lw=1.0, ls=ls, color='C%d' % (c + 3),
                        label='u_%s' % comp if j == 0 else None)
        if len(disturbed) > 1:          # which line style is which run
            for j, res in enumerate(disturbed):
                ax.plot([], [], color='0.3', lw=1.0, ls=styles[j % len(styles)],
                        label=labels[results.index(res)])
        for d in sorted({x for r in disturbed for x in r.scenario.disturbance}):
            ax.axhline(-d, color='k', ls=':', lw=1.0, label='-d = %g N m' % -d)
        ax.set_yscale('symlog', linthresh=1.0)
        ax.set_ylabel('torque components [N m]')
        ax.grid(True, which='major', alpha=0.3)
        ax.legend(fontsize=7, ncol=2, loc='upper right')
    several = len({r.scenario.name for r in results}) > 1
    for res, color in zip(results, colors):
        if res.cap_time is not None:
            cap = '%smu capped at %.2f s (%s)' % (
                _short_name(res.scenario) + ': ' if several else '', res.cap_time,
                res.cap_reason)
            for k, ax in enumerate(axes):
                ax.axvline(res.cap_time, color=color, ls='--', lw=0.8,
                           label=cap if k == 0 else None)
    axes[-1].set_xlabel('t [s]')
    axes[0].legend(fontsize=7, loc='upper right')
    for ax in axes[1:3]:
        if any(line.get_label() == floor_label for line in ax.get_lines()) \
                and not any(line.get_label() == floor_label for line in axes[0].get_lines()):
            ax.legend(handles=[line for line in ax.get_lines()
                               if line.get_label() == floor_label], fontsize=7,
                      loc='upper right')
            break
    descriptions = list(dict.fromkeys(r.scenario.description for r in results))
    fig.suptitle(title or '\n'.join(descriptions), fontsize=10)
    return fig


def plot(results, path, title=None):
    """Write :func:`figure` of ``results`` to the PNG ``path``; returns the path."""
    figure(results, title).savefig(path, dpi=110)
    return path


USAGE = """Run a scenario of the paper through the headless closed loop (no ROS).

Prints a summary per run: errors, |u| and mu at round times, the inertias, when (and
why) mu was capped, peak and mean |u|, rms errors over the last 10 s (or the whole run
if shorter) and when the errors stayed below 1e-14. Draws |sigma|, |omega| and |u|
(|delta sigma|, |delta omega| when tracking) on log axes, the mu-cap times as dashed
lines, a floor line at machine zero (2.2e-16) on which smaller values are drawn, and the
torque components beside -d when the scenario has a disturbance (Fig. 2).

Default: the sampled 100 Hz loop of the ROS nodes, with the sampled-data guard.
--continuous: the law inside an adaptive integrator, as the paper computed its figures.
"""


def build_parser():
    p = cli.Parser(
        prog='python -m attitude_ftc.simulate', description=USAGE,
        epilog=cli.scenarios_epilog() + '\n\nexamples:\n'
        '  python -m attitude_ftc.simulate --scenario fig2_disturbance\n'
        '  python -m attitude_ftc.simulate --scenario fig1_regulation --both\n'
        '  python -m attitude_ftc.simulate --scenario fig4_noise_fkm --compare fig4_noise_fft'
        "\n      (the paper's Fig. 4: FKM and FFT on the same axes, cap times marked)")
    cli.add_scenario_argument(p, 'fig1_regulation')
    p.add_argument('--compare', type=cli.scenario, default=None, metavar='NAME',
                   help='a second scenario, run with the same options, summarised after the '
                        'first and drawn on the same axes (plot <scenario>_vs_<NAME>.png)')
    p.add_argument('--continuous', action='store_true',
                   help='law inside an adaptive integrator (as the paper); default sampled; '
                        'perfect measurements only (a noisy scenario runs sampled, with a '
                        'note)')
    p.add_argument('--both', action='store_true', help='continuous and sampled side by side')
    p.add_argument('--no-guard', action='store_true', help='disable the sampled-data mu cap')
    cli.add_observer_arguments(p)
    p.add_argument('--seed', type=cli.integer(lo=0), default=None,
                   help='noise seed of the noisy scenarios (integer >= 0)')
    p.add_argument('--duration', type=cli.number(lo=0.0, hi=MAX_DURATION, lo_open=True,
                                                 unit='s'), default=None,
                   help="[s] simulated time, > 0 and <= %g (default: the scenario's, 30 s)"
                        % MAX_DURATION)
    p.add_argument('--out', default='out', metavar='DIR',
                   help='directory for the PNG plot (made if missing; default out)')
    p.add_argument('--times', type=cli.number_list(lo=0.0, unit='s', distinct=False),
                   default=None, help='comma-separated times [s] for the summary table, '
                                      'within the duration (default: 0 to the end in round '
                                      'steps)')
    p.add_argument('--no-plot', action='store_true', help='summary only, no PNG')
    p.add_argument('--bag', default=None, metavar='DIR',
                   help='also write the run as a rosbag2 bag (MCAP) in the new folder DIR: '
                        'the topics, types and stamps the ROS loop publishes in lockstep '
                        '(one sampled run: not with --compare, --continuous, --both)')
    return p


#: [s] the longest --duration (3.6e5 samples at 100 Hz, about 3 min on one core)
MAX_DURATION = 3600.0


def main(argv=None):
    p = build_parser()
    a = p.parse_args(argv)
    names = [a.scenario] + ([a.compare] if a.compare else [])
    scns = [scen_mod.get(n) for n in names]
    if a.duration is not None:
        scns = [s.replace(duration=a.duration) for s in scns]
    if a.disturbance_observer and (a.continuous or a.both):
        p.error('--disturbance-observer is a sampled-data design: not with --continuous or '
                '--both')
    scns = [cli.with_observer_arguments(p, a, s) for s in scns]
    short = [s for s in scns if s.duration < s.h]
    if short:
        p.error('--duration %g s is shorter than one control period (h = %g s)'
                % (a.duration, short[0].h))
    end = min(s.duration for s in scns)
    if a.times and max(a.times) > end + 1e-9:
        p.error('--times %g is after the end of the run (t = %g s)' % (max(a.times), end))
    if a.bag is not None:
        if a.compare or a.continuous or a.both:
            p.error('--bag writes one sampled run: not with --compare, --continuous or '
                    '--both')
        reason = bag_mod.check_path(a.bag)
        if reason:
            p.error('--bag: %s' % reason)
    if not a.no_plot:
        try:
            cli.output_dir(a.out)
        except ValueError as e:
            p.error('--out: %s' % e)
    runs = []
    for scn in scns:
        sampled = a.both or not a.continuous
        if a.both or a.continuous:
            if not scn.noisy:
                runs.append(simulate(scn, sampled=False))
            elif sampled:
                print('note: %s is noisy; continuous mode needs perfect measurements, only '
                      'the sampled loop is run' % scn.name, file=sys.stderr)
            else:
                print('note: %s is noisy; continuous mode needs perfect measurements, the '
                      'sampled loop is run instead' % scn.name, file=sys.stderr)
                sampled = True
        if sampled:
            tap = bag_mod.EstimateTap(scenario_estimator(scn, a.seed)) if a.bag else None
            runs.append(simulate(scn, sampled=True, seed=a.seed, guard=not a.no_guard,
                                 estimator=tap))
    for r in runs:
        print(r.format_summary(a.times))
        print()
    if a.bag is not None:
        print(bag_mod.write_run(a.bag, runs[0], tap.samples, reference_of(scns[0])).summary())
    if not a.no_plot:
        path = plot(runs, os.path.join(a.out, '_vs_'.join(names) + '.png'))
        print('plot: %s' % path)
    return 0


if __name__ == '__main__':
    sys.exit(main())

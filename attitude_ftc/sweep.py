r"""
Parameter sweep on the Monte Carlo API.

Terminal error and peak torque over a grid of (t_f, k, kappa).

Every grid point is a :class:`attitude_ftc.montecarlo.Campaign` of ``--runs`` dispersed
runs with the same campaign seed, so run i starts from the same dispersed initial state,
inertia, disturbance and noise seed at every point (common random numbers: differences
between points come from the gains, not from the draws). The simulated time is
``--duration-factor`` x t_f, so "terminal" means at t_f by default.

    python -m attitude_ftc.sweep --scenario fig4_noise_fkm --t-f 20,30,45 --k 0.5,1,2 \
        --kappa 0.8,0.85,0.9,0.95 --runs 32 --out out/sweep

writes ``<out>/sweep_<scenario>.csv`` (one row per grid point: percentiles of the terminal
errors (|sigma|, |omega| regulating, |delta sigma|, |delta omega| tracking), peak and mean
|u|, mu cap time, fraction within tolerance, diverged runs) and
``<out>/sweep_<scenario>.png`` (heat maps over k x kappa, one column per t_f: median
terminal attitude error and median peak |u|).
"""
import itertools
import math
import os
import sys
import textwrap

import numpy as np

from . import cli
from . import montecarlo as mc
from . import scenarios as scen_mod
from .simulate import error_names

COLUMNS = ('t_f', 'k', 'kappa', 'runs', 'terminal_sigma_p50', 'terminal_sigma_p95',
           'terminal_omega_p50', 'terminal_omega_p95', 'peak_torque_p50',
           'peak_torque_p95', 'mean_torque_p50', 'cap_time_p50', 'fraction_met',
           'diverged')


def grid_campaigns(scn, t_fs, ks, kappas, runs, seed, dispersion, tolerance,
                   duration_factor=1.0, guard=True):
    """One Campaign per (t_f, k, kappa), in itertools.product order."""
    out = []
    for t_f, k, kappa in itertools.product(t_fs, ks, kappas):
        ctl = scn.controller.replace(t_f=float(t_f), k=float(k), kappa=float(kappa))
        s = scn.replace(controller=ctl, duration=duration_factor * float(t_f),
                        name='%s_tf%g_k%g_kappa%g' % (scn.name, t_f, k, kappa))
        out.append(mc.Campaign(s, runs, seed, dispersion, tolerance, guard))
    return out


def point_row(res):
    """Return the CSV row of one grid point."""
    c = res.campaign.scenario.controller

    def p(m, q):
        return float(res.percentiles(m, (q,))[0])

    return {'t_f': c.t_f, 'k': c.k, 'kappa': c.kappa, 'runs': res.runs,
            'terminal_sigma_p50': p('terminal_sigma', 50),
            'terminal_sigma_p95': p('terminal_sigma', 95),
            'terminal_omega_p50': p('terminal_omega', 50),
            'terminal_omega_p95': p('terminal_omega', 95),
            'peak_torque_p50': p('peak_torque', 50), 'peak_torque_p95': p('peak_torque', 95),
            'mean_torque_p50': p('mean_torque', 50), 'cap_time_p50': p('cap_time', 50),
            'fraction_met': res.fraction_met(), 'diverged': int(res.stats['diverged'].sum())}


def sweep(scn, t_fs, ks, kappas, runs=32, seed=0, dispersion=mc.Dispersion(),
          tolerance=(1e-4, 1e-3), duration_factor=1.0, guard=True, workers=1,
          engine='local', scheduler=None, progress=None):
    """
    Run the grid; returns (rows, results) in itertools.product(t_fs, ks, kappas) order.

    ``progress``: as for :func:`attitude_ftc.montecarlo.run_campaigns`.
    """
    camps = grid_campaigns(scn, t_fs, ks, kappas, runs, seed, dispersion, tolerance,
                           duration_factor, guard)
    results = mc.run_campaigns(camps, workers, None, engine, scheduler, progress=progress)
    return [point_row(r) for r in results], results


def write_csv(rows, path):
    with open(path, 'w') as f:
        f.write(','.join(COLUMNS) + '\n')
        for r in rows:
            f.write(','.join('%.10g' % r[c] if isinstance(r[c], float) else str(r[c])
                             for c in COLUMNS) + '\n')
    return path


def fixed_text(scn):
    """Say what a sweep of ``scn`` keeps fixed, in words (everything but t_f, k and kappa)."""
    c = scn.controller
    parts = ['lambda = %g' % c.lam, 'h = %g s' % scn.h]
    if scn.noisy:
        parts.append('noisy measurements (1-sigma %g rad, %g rad/s)'
                     % (scn.attitude_std, scn.rate_std))
    else:
        parts.append('perfect measurements')
    if any(x != 0.0 for x in scn.disturbance):
        parts.append('d = [%s] N m' % ', '.join('%g' % x for x in scn.disturbance))
    parts.append('tracking Eq. 54' if scn.reference is not None else 'regulation')
    if c.disturbance_observer:
        parts.append('disturbance observer (%g rad/s)' % c.observer_bandwidth)
    parts.append('mu capped by the FFT heuristic (or at kappa t_f)' if c.mu_cap == 'fft'
                 else 'mu capped at kappa t_f')
    return ', '.join(parts)


def swept_text(t_fs, ks, kappas):
    """Say the grid in words, e.g. 't_f = 20, 30 s x k = 1 1/s x kappa = 0.8, 0.9'."""

    def j(v):
        return ', '.join('%g' % x for x in v)

    return 't_f = %s s x k = %s 1/s x kappa = %s' % (j(t_fs), j(ks), j(kappas))


def plot(rows, path, title, tracking=False):
    """Write :func:`figure` of ``rows`` to the PNG ``path``; returns the path."""
    figure(rows, title, tracking).savefig(path, dpi=110)
    return path


def figure(rows, title, tracking=False):
    """
    Draw heat maps over (k, kappa), one column per t_f (a matplotlib Figure).

    Log10 median terminal |sigma| (|delta sigma| when ``tracking``; top) and median peak |u|
    (bottom), each cell annotated.
    """
    from matplotlib.figure import Figure
    t_fs = sorted({r['t_f'] for r in rows})
    ks = sorted({r['k'] for r in rows})
    kappas = sorted({r['kappa'] for r in rows})
    sig = error_names(tracking)[0]
    metrics = (('terminal_sigma_p50', 'log10 median terminal %s' % sig, True),
               ('peak_torque_p50', 'median peak |u| [N m]', False))
    fig = Figure(layout='constrained',
                 figsize=(3.3 * len(t_fs) + 1.2, 2.9 * len(metrics) + 0.9))
    axes = fig.subplots(len(metrics), len(t_fs), squeeze=False)
    for row, (key, label, log) in enumerate(metrics):
        Z = np.full((len(ks), len(kappas), len(t_fs)), np.nan)
        for r in rows:
            v = r[key]
            Z[ks.index(r['k']), kappas.index(r['kappa']), t_fs.index(r['t_f'])] = (
                math.log10(v) if log and v > 0 else v)
        finite = Z[np.isfinite(Z)]
        vmin, vmax = (finite.min(), finite.max()) if finite.size else (0.0, 1.0)
        for col, t_f in enumerate(t_fs):
            ax = axes[row][col]
            im = ax.imshow(Z[:, :, col], origin='lower', aspect='auto', vmin=vmin,
                           vmax=vmax, cmap='viridis')
            for (i, j), v in np.ndenumerate(Z[:, :, col]):
                ax.text(j, i, '-' if not np.isfinite(v) else '%.2f' % v if log
                        else '%.3g' % v, ha='center', va='center', fontsize=7,
                        color='w' if np.isfinite(v) and v < 0.5 * (vmin + vmax) else 'k')
            ax.set_xticks(range(len(kappas)), ['%g' % x for x in kappas], fontsize=7)
            ax.set_yticks(range(len(ks)), ['%g' % x for x in ks], fontsize=7)
            ax.set_xlabel('kappa', fontsize=8)
            if col == 0:
                ax.set_ylabel('k [1/s]', fontsize=8)
            ax.set_title('t_f = %g s' % t_f, fontsize=8)
        fig.colorbar(im, ax=list(axes[row]), shrink=0.9).set_label(label, fontsize=8)
    width = int(12 * fig.get_figwidth())          # characters of a 9 pt line
    fig.suptitle('\n'.join(textwrap.fill(line, width) for line in title.split('\n')),
                 fontsize=9)
    return fig


USAGE = """Parameter sweep: a Monte Carlo campaign at every point of a (t_f, k, kappa) grid.

Every point runs --runs dispersed runs with the same campaign seed (common random
numbers: run i has the same draws at every point), simulated for --duration-factor x t_f
seconds. The other settings (lambda, noise, disturbance, mu-cap rule) are the base
scenario's and are printed as fixed. Prints one row per point (median terminal errors,
median peak |u|, fraction within --tolerance) and writes <out>/sweep_<scenario>.csv and
<out>/sweep_<scenario>.png (heat maps over k x kappa, one column per t_f). A progress bar
runs on stderr when it is a terminal (not with --quiet).

example:
  python -m attitude_ftc.sweep --scenario fig4_noise_fkm --t-f 20,30,45 --k 0.5,1,2 \\
      --kappa 0.8,0.85,0.9,0.95 --runs 32 --out out/sweep
"""


def build_parser():
    p = cli.Parser(prog='python -m attitude_ftc.sweep', description=USAGE,
                   epilog=cli.scenarios_epilog())
    p.add_argument('--t-f', type=cli.number_list(lo=0.0, lo_open=True, unit='s'),
                   default=[20.0, 30.0, 45.0], metavar='LIST',
                   help='[s] prescribed times, comma-separated, each > 0 (default 20,30,45)')
    p.add_argument('--k', type=cli.number_list(lo=0.0, lo_open=True, unit='1/s'),
                   default=[0.5, 1.0, 2.0], metavar='LIST',
                   help='[1/s] decay gains, comma-separated, each > 0 (default 0.5,1,2)')
    p.add_argument('--kappa', type=cli.number_list(lo=0.0, hi=1.0, lo_open=True,
                                                   hi_open=True),
                   default=[0.8, 0.85, 0.9, 0.95], metavar='LIST',
                   help='mu caps, comma-separated, each in (0, 1) (default 0.8,0.85,0.9,0.95)')
    p.add_argument('--runs', type=cli.integer(lo=1), default=32,
                   help='runs per grid point, >= 1 (default %(default)s)')
    p.add_argument('--duration-factor', type=cli.number(lo=0.0, lo_open=True), default=1.0,
                   help='simulated time = factor x t_f, > 0 (default 1: terminal = at t_f)')
    p.add_argument('--out', default='out', metavar='DIR',
                   help='directory for the CSV and PNG (made if missing; default out)')
    mc.add_campaign_arguments(p, 'fig4_noise_fkm')
    return p


def main(argv=None):
    p = build_parser()
    a = p.parse_args(argv)
    mc.check_campaign_arguments(p, a)
    if a.duration is not None:
        p.error('--duration does not apply to a sweep; use --duration-factor')
    longest = a.duration_factor * max(a.t_f)
    if longest > mc.MAX_DURATION:
        p.error('--duration-factor x t_f = %g s is longer than %g s'
                % (longest, mc.MAX_DURATION))
    scn = cli.with_observer_arguments(p, a, scen_mod.get(a.scenario))
    shortest = a.duration_factor * min(a.t_f)
    if shortest < scn.h:
        p.error('--duration-factor x t_f = %g s is shorter than one control period '
                '(h = %g s)' % (shortest, scn.h))
    try:
        cli.output_dir(a.out)
    except ValueError as e:
        p.error('--out: %s' % e)
    points = len(a.t_f) * len(a.k) * len(a.kappa)
    name = '%s (%s)' % (scn.description.partition(':')[0], scn.name)
    print('sweep of %s over %s: %d grid points x %d runs, seed %d'
          % (name, swept_text(a.t_f, a.k, a.kappa), points, a.runs, a.seed))
    print('fixed: %s; simulated for %g x t_f' % (fixed_text(scn), a.duration_factor))
    sys.stdout.flush()

    def work(progress):
        return sweep(scn, a.t_f, a.k, a.kappa, a.runs, a.seed, mc.dispersion_from_args(a),
                     a.tolerance, a.duration_factor, not a.no_guard, a.workers, a.engine,
                     a.scheduler, progress=progress)
    rows, results = mc.run_with_progress(p, a, points * a.runs, 'sweep', work)
    print('%s engine, %d worker(s): %.2f s wall' % (a.engine, a.workers, results[0].wall))
    sig, om = (x.replace(' [rad/s]', '') for x in error_names(scn.reference is not None))
    head = ('%s(t_f) p50' % sig, '%s(t_f) p50' % om)
    print('%6s %6s %7s %22s %22s %12s %8s' % ('t_f', 'k', 'kappa', head[0], head[1],
                                              'peak|u| p50', 'met'))
    for r in rows:
        print('%6g %6g %7g %22.3e %22.3e %12.4g %7.0f%%' % (
            r['t_f'], r['k'], r['kappa'], r['terminal_sigma_p50'], r['terminal_omega_p50'],
            r['peak_torque_p50'], 100 * r['fraction_met']))
    base = os.path.join(a.out, 'sweep_%s' % scn.name)
    print('csv: %s' % write_csv(rows, base + '.csv'))
    title = ('%s swept over %s\nfixed: %s\nmedians over %d runs per point, seed %d'
             % (name, swept_text(a.t_f, a.k, a.kappa), fixed_text(scn), a.runs, a.seed))
    print('png: %s' % plot(rows, base + '.png', title, scn.reference is not None))
    return 0


if __name__ == '__main__':
    sys.exit(main())

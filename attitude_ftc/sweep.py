"""Parameter sweep on the Monte Carlo API: terminal error and peak torque over a grid of
(t_f, k, kappa).

Every grid point is a :class:`attitude_ftc.montecarlo.Campaign` of ``--runs`` dispersed
runs with the same campaign seed, so run i starts from the same dispersed initial state,
inertia, disturbance and noise seed at every point (common random numbers: differences
between points come from the gains, not from the draws). The simulated time is
``--duration-factor`` x t_f, so "terminal" means at t_f by default.

    python -m attitude_ftc.sweep --scenario fig4_noise_fkm --t-f 20,30,45 --k 0.5,1,2 \\
        --kappa 0.8,0.85,0.9,0.95 --runs 32 --out out/sweep

writes ``<out>/sweep_<scenario>.csv`` (one row per grid point: percentiles of terminal
|delta sigma|, |delta omega|, peak and mean |u|, mu cap time, fraction within tolerance,
diverged runs) and ``<out>/sweep_<scenario>.png`` (heat maps over k x kappa, one column
per t_f: median terminal |delta sigma| and median peak |u|).
"""
import argparse
import itertools
import math
import os
import sys

import numpy as np

from . import montecarlo as mc
from . import scenarios as scen_mod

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
    """The CSV row of one grid point."""
    c = res.campaign.scenario.controller
    p = lambda m, q: float(res.percentiles(m, (q,))[0])  # noqa: E731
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
          engine='local', scheduler=None):
    """Run the grid; returns (rows, results) in itertools.product(t_fs, ks, kappas) order."""
    camps = grid_campaigns(scn, t_fs, ks, kappas, runs, seed, dispersion, tolerance,
                           duration_factor, guard)
    results = mc.run_campaigns(camps, workers, None, engine, scheduler)
    return [point_row(r) for r in results], results


def write_csv(rows, path):
    with open(path, 'w') as f:
        f.write(','.join(COLUMNS) + '\n')
        for r in rows:
            f.write(','.join('%.10g' % r[c] if isinstance(r[c], float) else str(r[c])
                             for c in COLUMNS) + '\n')
    return path


def plot(rows, path, title):
    """Heat maps over (k, kappa), one column per t_f: log10 median terminal |delta sigma|
    (top) and median peak |u| (bottom), each cell annotated."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    t_fs = sorted({r['t_f'] for r in rows})
    ks = sorted({r['k'] for r in rows})
    kappas = sorted({r['kappa'] for r in rows})
    metrics = (('terminal_sigma_p50', 'log10 median terminal |delta sigma|', True),
               ('peak_torque_p50', 'median peak |u| [N m]', False))
    fig, axes = plt.subplots(len(metrics), len(t_fs), squeeze=False, layout='constrained',
                             figsize=(3.3 * len(t_fs) + 1.2, 2.9 * len(metrics) + 0.6))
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
    fig.suptitle(title, fontsize=9)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _floats(text):
    try:
        vals = [float(x) for x in text.split(',') if x.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError('expected comma-separated numbers, got %r' % text)
    if not vals:
        raise argparse.ArgumentTypeError('expected at least one number')
    return vals


def main(argv=None):
    p = argparse.ArgumentParser(prog='python -m attitude_ftc.sweep', description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument('--t-f', type=_floats, default=[20.0, 30.0, 45.0], help='[s] list')
    p.add_argument('--k', type=_floats, default=[0.5, 1.0, 2.0], help='[1/s] list')
    p.add_argument('--kappa', type=_floats, default=[0.8, 0.85, 0.9, 0.95], help='list')
    p.add_argument('--runs', type=int, default=32, help='runs per grid point')
    p.add_argument('--duration-factor', type=float, default=1.0,
                   help='simulated time = factor x t_f (default 1: terminal = at t_f)')
    p.add_argument('--out', default='out', help='directory for the CSV and PNG')
    mc.add_campaign_arguments(p)
    p.set_defaults(scenario='fig4_noise_fkm')
    a = p.parse_args(argv)
    if a.duration is not None:
        p.error('--duration does not apply to a sweep; use --duration-factor')
    scn = scen_mod.get(a.scenario)
    try:
        rows, results = sweep(scn, a.t_f, a.k, a.kappa, a.runs, a.seed,
                              mc.dispersion_from_args(a), a.tolerance, a.duration_factor,
                              not a.no_guard, a.workers, a.engine, a.scheduler)
    except ValueError as e:
        p.error(str(e))
    os.makedirs(a.out, exist_ok=True)
    print('%s: %d grid points x %d runs, seed %d, %s engine, %d worker(s): %.2f s wall'
          % (scn.description, len(rows), a.runs, a.seed, a.engine, a.workers,
             results[0].wall))
    print('%6s %6s %7s %14s %14s %12s %8s' % ('t_f', 'k', 'kappa', '|ds(t_f)| p50',
                                              '|dw(t_f)| p50', 'peak|u| p50', 'met'))
    for r in rows:
        print('%6g %6g %7g %14.3e %14.3e %12.4g %7.0f%%' % (
            r['t_f'], r['k'], r['kappa'], r['terminal_sigma_p50'], r['terminal_omega_p50'],
            r['peak_torque_p50'], 100 * r['fraction_met']))
    base = os.path.join(a.out, 'sweep_%s' % scn.name)
    print('csv: %s' % write_csv(rows, base + '.csv'))
    print('png: %s' % plot(rows, base + '.png', 'sweep of %s (t_f, k, kappa; %s): %d runs '
                           'per point, seed %d' % (scn.name, scn.controller.mu_cap, a.runs,
                                                   a.seed)))
    return 0


if __name__ == '__main__':
    sys.exit(main())

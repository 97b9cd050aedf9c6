"""
The figure of a Monte Carlo campaign's report: distributions with their tolerance lines.

One PNG of six panels for a :class:`attitude_ftc.montecarlo.CampaignResult`: histogram
(runs, left axis) and empirical CDF (fraction of runs, right axis) of the settling time,
the terminal attitude and rate errors (log axes), the peak |u| and the mu-cap time, each
with the lines a reader checks it against (the tolerances, t_f, kappa t_f, the torque
limit), and the mu-cap reasons with the fraction of runs that met the tolerance. Written
by ``python -m attitude_ftc.montecarlo ... --report FILE.png`` beside FILE.txt, the text
summary.
"""
import textwrap

import numpy as np

from .schedule import CAP_REASONS
from .simulate import error_names


def _panel(ax, values, label, log, lines, runs, grid=None):
    """
    Draw the histogram and empirical CDF of the finite ``values`` on ``ax``, with ``lines``.

    ``grid``: the values are multiples of it (sample times), so the bins are too.
    """
    v = np.asarray(values, float)
    v = np.sort(v[np.isfinite(v) & ((v > 0.0) if log else True)])
    missing = runs - v.size
    if v.size:
        if log:
            lo, hi = np.log10(v[0]), np.log10(v[-1])
            edges = np.logspace(lo - 0.05, hi + 0.05, 41) if hi > lo else \
                np.array([v[0] / 1.5, v[0] * 1.5])
        elif grid:
            k0, k1 = np.floor(v[0] / grid + 0.5), np.floor(v[-1] / grid + 0.5)
            step = max(1.0, np.ceil((k1 - k0 + 1) / 40.0))
            edges = (np.arange(k0, k1 + step + 1, step) - 0.5) * grid
        else:
            span = v[-1] - v[0]
            edges = (np.linspace(v[0], v[-1], 41) if span > 0
                     else np.array([v[0] - 0.5, v[0] + 0.5]))
        ax.hist(v, bins=edges, color='C0', alpha=0.45)
        cdf = ax.twinx()
        cdf.step(v, np.arange(1, v.size + 1) / runs, where='post', color='C1', lw=1.2)
        cdf.set_ylim(0.0, 1.02)
        cdf.set_ylabel('fraction of runs (CDF)', fontsize=7, color='C1')
        cdf.tick_params(labelsize=7)
    if log:
        ax.set_xscale('log')
    lo, hi = (v[0], v[-1]) if v.size else (-np.inf, np.inf)
    span = (np.log10(hi / lo) if log else hi - lo) if v.size else np.inf
    for x, text, style in lines:
        if x is None or not np.isfinite(x) or (log and x <= 0):
            continue
        far = (np.log10(max(x / hi, lo / x)) if log else max(x - hi, lo - x)) > span
        if far:     # a line far off the data: named, not drawn (it would squash the data)
            ax.plot([], [], color='k', ls=style, lw=1.0,
                    label='%s (%s the axis)' % (text, 'right of' if x > hi else 'left of'))
        else:
            ax.axvline(x, color='k', ls=style, lw=1.0, label=text)
    ax.set_xlabel(label + ('' if not missing else ' (%d of %d runs without one)'
                           % (missing, runs)), fontsize=8)
    ax.set_ylabel('runs', fontsize=8)
    ax.tick_params(labelsize=7)
    if lines:
        ax.legend(fontsize=6, loc='upper left')


def figure(res):
    """Draw the report of the campaign result ``res`` (a matplotlib Figure)."""
    from matplotlib.figure import Figure
    c = res.campaign
    scn = c.scenario
    s = res.stats
    t_f = scn.controller.t_f
    tol_s, tol_w = c.tolerance
    sig, om = error_names(scn.reference is not None)
    limit = scn.controller.torque_limit
    fig = Figure(figsize=(11.0, 6.6), layout='constrained')
    ax = fig.subplots(2, 3)
    runs = res.runs
    h = scn.h
    _panel(ax[0][0], s['settle_time'], 'settling time [s]', False,
           [(t_f, 't_f = %g s' % t_f, '--')], runs, h)
    _panel(ax[0][1], s['terminal_sigma'], 'terminal %s' % sig, True,
           [(tol_s, 'tolerance %g' % tol_s, '--')], runs)
    _panel(ax[0][2], s['terminal_omega'], 'terminal %s' % om, True,
           [(tol_w, 'tolerance %g rad/s' % tol_w, '--')], runs)
    _panel(ax[1][0], s['peak_torque'], 'peak |u| [N m]', False,
           [(limit, 'torque limit %g N m' % limit, '--')] if limit > 0 else [], runs)
    kt = scn.controller.kappa * t_f
    _panel(ax[1][1], s['cap_time'], 'mu-cap time [s]', False,
           [(kt, 'kappa t_f = %g s' % kt, '--'), (t_f, 't_f = %g s' % t_f, ':')], runs, h)
    a = ax[1][2]
    names = [r or 'none' for r in CAP_REASONS]
    counts = [int((s['cap_code'] == k).sum()) for k in range(len(CAP_REASONS))]
    a.bar(names, counts, color='C2', alpha=0.7)
    a.set_ylabel('runs', fontsize=8)
    a.set_xlabel('why mu was capped', fontsize=8)
    a.tick_params(labelsize=7)
    met = int(np.sum(s['met']))
    a.set_title('met tolerance: %.2f %% (%d/%d), diverged: %d'
                % (100.0 * met / runs, met, runs, int(np.sum(s['diverged']))), fontsize=8)
    title = ('%s: %d runs, seed %d; %s; tolerance %s <= %g, %s <= %g rad/s'
             % (scn.description, runs, c.seed, c.dispersion.describe(), sig, tol_s,
                om.replace(' [rad/s]', ''), tol_w))
    fig.suptitle('\n'.join(textwrap.wrap(title, 150)), fontsize=9)
    return fig


def plot(res, path, dpi=80):
    """Write :func:`figure` of ``res`` to the PNG ``path``; returns the path."""
    figure(res).savefig(path, dpi=dpi)
    return path


__all__ = ['figure', 'plot']

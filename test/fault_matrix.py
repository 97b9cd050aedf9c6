"""
Figures of the fault tests for the fault matrix in docs/FAULTS.md.

Each fault test calls :func:`record` with what it injected, what the loop did and the
worst |sigma|, |omega|, |u| it saw. The row is printed (``pytest -s`` shows it) and, only
when ``ATTITUDE_FTC_FAULTS_JSON`` names a file, merged into that JSON file (one entry per
fault id, the latest run wins). ``scripts/fault_table`` sets it to a temporary file when
it runs the fault tests itself and renders the table from it; a plain test run writes
nothing.
"""
import json
import os
from pathlib import Path
import platform

import numpy as np

ENV = 'ATTITUDE_FTC_FAULTS_JSON'


def _path():
    p = os.environ.get(ENV)
    return Path(p) if p else None


def machine():
    """Say the kind of machine the figures come from (no host name, no date)."""
    return '%s, %d cores, python %s' % (platform.machine(), os.cpu_count() or 0,
                                        platform.python_version())


def _plain(v):
    if isinstance(v, dict):
        return {str(k): _plain(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_plain(x) for x in v]
    if isinstance(v, (np.integer,)):
        return int(v)
    if isinstance(v, (np.floating, float)):
        v = float(v)
        return v if np.isfinite(v) else repr(v)
    return v


def worst(traj, start=None, stop=None):
    """
    Return the worst |sigma|, |omega|, |u| of a plant trajectory, and its end.

    max |sigma|, |omega|, |u| of a plant trajectory (dict of arrays with t, sigma,
    omega, u) over start <= t <= stop (s), and |sigma|, |omega| at its end.
    """
    t = np.asarray(traj['t'], dtype=float)
    s = np.linalg.norm(np.asarray(traj['sigma'], dtype=float).reshape(-1, 3), axis=1)
    w = np.linalg.norm(np.asarray(traj['omega'], dtype=float).reshape(-1, 3), axis=1)
    u = np.linalg.norm(np.asarray(traj['u'], dtype=float).reshape(-1, 3), axis=1)
    lo = t[0] if start is None else start
    hi = t[-1] if stop is None else stop
    m = (t >= lo) & (t <= hi)
    mu = m[:len(u)]
    return {'sigma_max': float(s[m].max()), 'omega_max': float(w[m].max()),
            'u_max': float(u[mu].max()) if mu.any() else 0.0,
            'sigma_end': float(s[-1]), 'omega_end': float(w[-1])}


def record(fault, injection, behaviour, figures=None, **extra):
    """
    Record one row of the fault matrix.

    The row is printed, and merged into the file that ``ATTITUDE_FTC_FAULTS_JSON`` names
    (nothing is written when it is unset or empty). ``injection`` says what the test did and
    must not carry figures of the run (it is what ``scripts/fault_table --check`` compares);
    measured figures go to ``behaviour``, ``figures`` and ``extra``.
    """
    path = _path()
    test = os.environ.get('PYTEST_CURRENT_TEST', '').split(' ')[0]
    row = {'fault': fault, 'injection': injection, 'behaviour': behaviour, 'test': test,
           'figures': _plain(figures or {}), 'extra': _plain(extra), 'machine': machine()}
    print('fault %s: %s' % (fault, json.dumps(row['figures'])))
    if path is None:
        return row
    path.parent.mkdir(parents=True, exist_ok=True)
    data = {}
    if path.exists():
        try:
            data = json.loads(path.read_text())
        except ValueError:
            data = {}
    data[fault] = row
    tmp = path.with_suffix('.tmp')
    tmp.write_text(json.dumps(data, indent=1, sort_keys=True))
    os.replace(tmp, path)
    return row

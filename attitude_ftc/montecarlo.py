"""
Monte Carlo campaigns of the sampled 100 Hz loop, vectorised across runs.

A campaign runs ``runs`` dispersed copies of a scenario. Run ``i`` draws its dispersion
and its measurement-noise seed from its own :class:`numpy.random.SeedSequence`
``(campaign seed, spawn_key=(i, 0))`` and ``(campaign seed, spawn_key=(i, 1))``, so a
run's result depends only on (campaign seed, i, scenario, dispersion): the same for any
batch size, number of workers or engine.

Dispersions (:class:`Dispersion`, all 1-sigma, twelve standard normals per run in this
order whatever is enabled, so switching one off does not change the others):
    initial attitude  sigma0 <- d (x) sigma0, d the MRP of a rotation vector N(0, s^2 I)
    initial rate      omega0 <- omega0 + N(0, s^2 I)
    plant inertia     J <- D J0 D, D = diag(sqrt(1 + e)), e ~ N(0, s^2 I): each principal
                      moment scaled by (1 + e_i); a stated model mismatch
                      (``inertia_mismatch``): the controller and the reference body keep
                      the nominal J0
    disturbance       d <- d0 + N(0, s^2 I) (constant body torque)
    noise seed        a fresh measurement-noise seed per run

How it is fast: :func:`simulate_batch` runs :func:`attitude_ftc.simulate.closed_loop`, the
loop of :func:`attitude_ftc.simulate.simulate_sampled`, once for all runs of a batch, with
numpy arrays over the runs as the components of every vector: the same controller
(:class:`~attitude_ftc.control.FiniteTimeController` with ``runs``: schedule, caps, FFT
detector, laws, torque limit, hand-over), the same plant (:class:`RigidBody` of the
stacked inertias), the same noise model, reference and wire round trip. Every operation
is elementwise IEEE arithmetic or a per-element libm call (:mod:`attitude_ftc.vec3`), so
each run of a batch is bit-identical to its single run through ``simulate_sampled``
(test/test_batch_equals_single.py checks it). Batches go to worker processes
(``engine='local'``) or to a Dask cluster (``engine='dask'``).

    python -m attitude_ftc.montecarlo --scenario fig4_noise_fft --runs 1000 --seed 1 --workers 2
"""
import argparse
from dataclasses import dataclass, fields, replace
import math
import os
import sys
import time

import numpy as np

from . import cli
from . import scenarios as scen_mod
from .control import FiniteTimeController
from .dynamics import RigidBody
from .estimators import PaperNoiseEstimator, PerRunEstimators
from .mrp import compose_t, from_rotation_vector_t
from .quaternion import wire_t
from .schedule import CAP_REASONS
from .simulate import closed_loop, error_names, reference_of
from .vec3 import as_tuple, component

METRICS = ('terminal_sigma', 'terminal_omega', 'peak_torque', 'mean_torque', 'cap_time',
           'fft_time', 'handover_time', 'settle_time')


# ---------------------------------------------------------------------------------
# Dispersions and campaigns
# ---------------------------------------------------------------------------------

@dataclass(frozen=True)
class Dispersion:
    """1-sigma dispersions of a campaign (0 switches one off); see the module docstring."""

    attitude_std: float = 0.1        # [rad] per axis, rotation vector
    rate_std: float = 0.01           # [rad/s] per axis
    inertia_std: float = 0.05        # [-] relative, per principal moment
    disturbance_std: float = 0.05    # [N m] per axis
    noise_seed: bool = True          # fresh measurement-noise seed per run

    def validate(self):
        for f in fields(self):
            v = getattr(self, f.name)
            if f.name == 'noise_seed':
                if not isinstance(v, bool):
                    raise ValueError('noise_seed must be a boolean')
            elif not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0.0):
                raise ValueError('%s must be a finite number >= 0' % f.name)
        if self.inertia_std >= 0.3:
            raise ValueError('inertia_std must be < 0.3 (moments are scaled by 1 + e)')
        return self

    def describe(self):
        """Describe the dispersions in words, e.g. for a campaign's header."""
        parts = [('initial attitude %g rad' % self.attitude_std) if self.attitude_std else '',
                 ('initial rate %g rad/s' % self.rate_std) if self.rate_std else '',
                 ('inertia %g %%' % (100.0 * self.inertia_std)) if self.inertia_std else '',
                 ('disturbance %g N m' % self.disturbance_std) if self.disturbance_std
                 else '']
        parts = [x for x in parts if x]
        text = ('1-sigma dispersion of ' + ', '.join(parts)) if parts else 'no dispersion'
        return text + ('; a fresh noise seed per run' if self.noise_seed
                       else "; the scenario's noise seed in every run")


def run_seeds(seed, i):
    """(dispersion, noise) SeedSequences of run i of the campaign with seed ``seed``."""
    return (np.random.SeedSequence(seed, spawn_key=(i, 0)),
            np.random.SeedSequence(seed, spawn_key=(i, 1)))


def disperse(scn, dispersion, seed, i):
    """Scenario of run i: scn with its dispersion drawn from run i's own seed."""
    disp_ss, noise_ss = run_seeds(seed, i)
    r = np.random.default_rng(disp_ss).standard_normal(12).tolist()
    ds = dispersion
    changes = {}
    if ds.attitude_std > 0.0:
        d = from_rotation_vector_t(tuple(ds.attitude_std * x for x in r[0:3]))
        changes['sigma0'] = compose_t(d, as_tuple(scn.sigma0))
    if ds.rate_std > 0.0:
        changes['omega0'] = tuple(w + ds.rate_std * x
                                  for w, x in zip(as_tuple(scn.omega0), r[3:6]))
    if ds.inertia_std > 0.0:
        D = np.diag(np.sqrt(1.0 + ds.inertia_std * np.array(r[6:9])))
        J = D @ np.reshape(scn.plant_inertia, (3, 3)) @ D
        changes['inertia'] = tuple(tuple(float(x) for x in row) for row in J)
        changes['inertia_mismatch'] = True      # the controller keeps its nominal J
    if ds.disturbance_std > 0.0:
        changes['disturbance'] = tuple(a + ds.disturbance_std * x
                                       for a, x in zip(as_tuple(scn.disturbance), r[9:12]))
    if ds.noise_seed:
        a, b = noise_ss.generate_state(2, np.uint64).tolist()
        changes['seed'] = (int(a) << 64) | int(b)
    return scn.replace(name='%s#%d' % (scn.name, i), **changes)


@dataclass(frozen=True)
class Campaign:
    """
    ``runs`` dispersed copies of ``scenario`` for campaign seed ``seed``.

    ``tolerance`` = (|delta sigma| [-], |delta omega| [rad/s]): a run meets it when both
    errors stay within it at every sample from t_f (the controller's) to the end.
    ``kernel``: how each batch steps (:func:`simulate_batch`); the same results.
    """

    scenario: scen_mod.Scenario
    runs: int
    seed: int = 0
    dispersion: Dispersion = Dispersion()
    tolerance: tuple = (1e-4, 1e-3)
    guard: bool = True
    kernel: str = 'auto'

    def validate(self):
        if not (isinstance(self.runs, int) and self.runs >= 1):
            raise ValueError('runs must be an integer >= 1')
        if not (isinstance(self.seed, int) and self.seed >= 0):
            raise ValueError('seed must be an integer >= 0')
        if len(self.tolerance) != 2 or not all(t > 0.0 for t in self.tolerance):
            raise ValueError('tolerance must be two numbers > 0 (sigma, omega)')
        self.dispersion.validate()
        if self.kernel not in KERNELS:
            raise ValueError('kernel must be one of %s' % (KERNELS,))
        return self

    def run_scenario(self, i):
        """Return the dispersed scenario of run i (0 <= i < runs)."""
        return disperse(self.scenario, self.dispersion, self.seed, i)

    def replace(self, **changes):
        return replace(self, **changes)


# ---------------------------------------------------------------------------------
# The batched loop
# ---------------------------------------------------------------------------------

def _norm(v):
    """|v| as numpy's norm(axis=1) computes it: sqrt((v0^2 + v1^2) + v2^2)."""
    return np.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])


# what the runs of a batch must share (the loop's clock, the controller, the noise model
# and the reference are common); they may differ in sigma0, omega0, the plant's inertia,
# the disturbance and the noise seed
_SHARED = ('controller', 'duration', 'h', 'substeps', 'attitude_std', 'rate_std',
           'reference', 'reference_body_inertia')
HISTORIES = ('sigma', 'omega', 'u', 'dsigma', 'domega')


class _BatchRecord:
    """
    The statistics of a batch reduced sample by sample, and with ``histories`` its record.

    Per run: the last sample outside the tolerance, whether a norm went non-finite, the
    peak and the running (sequential) sum of |u| and the last errors: all the statistics
    need, whatever the duration (see :func:`reduce_norms`). With ``histories`` it also
    keeps everything simulate_sampled records, per run.
    """

    def __init__(self, n, runs, histories, tracking, tolerance):
        self.tol = tolerance
        self.i = 0
        self.n = n
        self.last_bad = np.full(runs, -1, np.int64)
        self.bad = np.zeros(runs, bool)
        self.peak = np.full(runs, -math.inf)
        self.usum = np.zeros(runs)
        self.last = (np.full(runs, np.nan), np.full(runs, np.nan))
        self.H = None
        if histories:
            keys = HISTORIES + (('sigma_d',) if tracking else ())
            self.H = {k: np.empty((n + 1, 3, runs)) for k in keys}
            self.H_mu = np.empty((n + 1, runs))
            self.H_V = np.empty((n + 1, runs))

    def finish(self):
        """
        Return the reduced statistics; NaN for the samples after the loop stopped.

        The loop stops once every run of the batch has diverged.
        """
        if self.i < self.n + 1:
            self.bad[:] = True
            self.usum[:] = np.nan
            self.last = (self.last[0] * np.nan, self.last[1] * np.nan)
            if self.H is not None:
                for a in list(self.H.values()) + [self.H_mu, self.H_V]:
                    a[self.i:] = np.nan
        return {'last_bad': self.last_bad, 'bad': self.bad, 'peak': self.peak,
                'usum': self.usum, 'ns_last': self.last[0], 'nw_last': self.last[1],
                'samples': self.n + 1}

    def __call__(self, sigma, omega, out, ds, dw, sd):
        i = self.i
        self.i = i + 1
        u = out.u
        ns, nw, nu = _norm(ds), _norm(dw), _norm(u)
        self.last_bad[~((ns <= self.tol[0]) & (nw <= self.tol[1]))] = i
        self.bad |= ~(np.isfinite(ns) & np.isfinite(nw) & np.isfinite(nu))
        np.maximum(self.peak, nu, out=self.peak)
        self.usum += nu
        self.last = (ns, nw)
        H = self.H
        if H is not None:
            for key, v in (('sigma', sigma), ('omega', omega), ('u', u), ('dsigma', ds),
                           ('domega', dw), ('sigma_d', sd)):
                if key in H:
                    for c in range(3):      # a float (e.g. the shared reference) or per run
                        H[key][i, c] = v[c]
            self.H_mu[i] = out.mu
            self.H_V[i] = out.V


def reduce_norms(ns, nw, nu, tolerance):
    """
    Reduce the (runs, samples) norms |delta sigma|, |delta omega|, |u| as a batch does.

    The same numbers as the batch's sample-by-sample reduction (the sum of |u| in sample
    order, as the batch adds it), for single runs (:func:`result_stats`).
    """
    ok = (ns <= tolerance[0]) & (nw <= tolerance[1])
    m = ns.shape[1]
    bad_rev = (~ok)[:, ::-1]
    last_bad = np.where(bad_rev.any(axis=1), m - 1 - bad_rev.argmax(axis=1), -1)
    bad = ~(np.isfinite(ns).all(axis=1) & np.isfinite(nw).all(axis=1)
            & np.isfinite(nu).all(axis=1))
    return {'last_bad': last_bad, 'bad': bad, 'peak': nu.max(axis=1),
            'usum': np.add.accumulate(nu, axis=1)[:, -1], 'ns_last': ns[:, -1],
            'nw_last': nw[:, -1], 'samples': m}


class BatchResult:
    """
    Per-run outcome of :func:`simulate_batch`.

    Arrays over the runs; NaN where a quantity does not exist: no cap, FFT never fired,
    never settled, diverged. ``kernel``: 'compiled' or 'numpy', the path that ran it.
    """

    def __init__(self, **kw):
        self.__dict__.update(kw)

    def stats(self):
        return {k: getattr(self, k) for k in METRICS + ('cap_code', 'met', 'diverged')}


def _finish(t, k_f, r, cap_time, cap_code, fft_time, handover_time):
    """
    Compute the per-run statistics from the reduced norms ``r`` (see _BatchRecord).

    Shared with :func:`result_stats` so single runs are summarised by the same arithmetic.
    """
    diverged = r['bad']
    last_bad = r['last_bad']
    m = r['samples']
    met = (last_bad < k_f) & ~diverged
    settle = np.where(last_bad < m - 1, t[np.minimum(last_bad + 1, m - 1)], np.nan)
    nan = np.where(diverged, np.nan, 0.0)
    return {'terminal_sigma': r['ns_last'] + nan, 'terminal_omega': r['nw_last'] + nan,
            'peak_torque': r['peak'] + nan, 'mean_torque': r['usum'] / m + nan,
            'cap_time': cap_time + nan, 'cap_code': np.where(diverged, 0, cap_code),
            'fft_time': fft_time + nan, 'handover_time': handover_time + nan,
            'settle_time': settle + nan, 'met': met,
            'diverged': diverged}


def _tf_index(scn, n):
    return min(n, int(math.ceil(scn.controller.t_f / scn.h - 1e-9)))


KERNELS = ('auto', 'compiled', 'numpy')


def simulate_batch(scns, guard=True, tolerance=(1e-4, 1e-3), record=False, estimators=None,
                   progress=None, kernel='auto'):
    """
    Run every scenario of ``scns`` through the sampled loop at once.

    The scenarios may differ in sigma0, omega0, the plant's inertia, disturbance and seed;
    the rest (controller, h, duration, substeps, noise levels, reference) must be equal.
    ``estimators``: None for the scenarios' noise model, or one single-run estimator per
    scenario (e.g. :class:`~attitude_ftc.estimators.MekfEstimator`), each fed its run.
    Run j is bit-identical to ``simulate_sampled(scns[j], guard=guard)`` (with
    ``estimator=estimators[j]``).
    ``kernel``: 'compiled' (:mod:`attitude_ftc.batch_kernel`, numba), 'numpy' (the core
    objects on arrays over the runs) or 'auto' (compiled where
    :func:`attitude_ftc.batch_kernel.supports` the batch, else numpy; and numpy, with a
    warning, if the kernel does not compile); the same bits.
    Returns a :class:`BatchResult`; with ``record`` it also holds the histories
    sigma, omega, u, dsigma, domega (N, n+1, 3), mu and V (N, n+1) and sigma_d (tracking),
    NaN from the sample at which a run's state went non-finite on, as simulate_sampled
    reports them. ``progress``: None, or a callable given the runs simulated since its
    last call (in fractions of a run, about 50 calls adding up to the batch's runs).
    """
    scns = list(scns)
    if not scns:
        raise ValueError('simulate_batch needs at least one scenario')
    if kernel not in KERNELS:
        raise ValueError('kernel must be one of %s' % (KERNELS,))
    s0 = scns[0]
    for s in scns[1:]:
        for name in _SHARED:
            if getattr(s, name) != getattr(s0, name):
                raise ValueError('scenarios of a batch must share %r' % name)
    from . import batch_kernel
    why = batch_kernel.supports(scns, estimators)
    if kernel == 'compiled' and why:
        raise ValueError('kernel compiled: %s' % why)
    compiled = kernel != 'numpy' and not why
    N = len(scns)
    h = s0.h
    n = int(round(s0.duration / h))
    ctl = FiniteTimeController(s0.controller.replace(control_period=h, guard=guard), runs=N)
    plant = RigidBody(np.array([np.reshape(s.plant_inertia, (3, 3)) for s in scns]))
    d = tuple(component(c) for c in zip(*(as_tuple(s.disturbance) for s in scns)))
    sigma = tuple(np.array(c) for c in zip(*(wire_t(as_tuple(s.sigma0)) for s in scns)))
    omega = tuple(np.array(c) for c in zip(*(as_tuple(s.omega0) for s in scns)))
    if estimators is not None:
        if len(estimators) != N:
            raise ValueError('simulate_batch needs one estimator per scenario')
        est = PerRunEstimators(estimators)
    elif s0.noisy:
        est = PaperNoiseEstimator(s0.attitude_std, s0.rate_std, [s.seed for s in scns])
    else:
        est = None
    if compiled:
        try:
            with np.errstate(all='ignore'):
                reduced, H = batch_kernel.run(scns, ctl, plant, d, sigma, omega,
                                              est.noise if est is not None else None,
                                              reference_of(s0), tolerance, record,
                                              progress)
        except Exception as e:
            # the kernel does not compile against the core as it is (e.g. a law's new
            # argument): 'compiled' says so, 'auto' says so once and runs on numpy
            if kernel == 'compiled' or not type(e).__module__.startswith('numba'):
                raise
            _warn_kernel(e)
            return simulate_batch(scns, guard, tolerance, record, estimators, progress,
                                  'numpy')
    else:
        reduced, H = _numpy_batch(s0, n, h, ctl, plant, d, sigma, omega, est, tolerance,
                                  record, progress, N)
    t = np.arange(n + 1) * h
    res = BatchResult(t=t, runs=N, kernel='compiled' if compiled else 'numpy', **_finish(
        t, _tf_index(s0, n), reduced, ctl.cap_time, ctl.cap_code, ctl.fft_time,
        ctl.handover_time))
    if record:
        for key, v in H.items():
            setattr(res, key, v)
        _after_divergence_nan(res, list(H))
    return res


_WARNED = []


def _warn_kernel(e):
    if not _WARNED:
        _WARNED.append(e)
        import warnings
        warnings.warn('the compiled batch kernel failed to compile, batches run on the '
                      'numpy path (the same results, slower): %s'
                      % str(e).strip().splitlines()[0], RuntimeWarning, stacklevel=3)


def _numpy_batch(s0, n, h, ctl, plant, d, sigma, omega, est, tolerance, record, progress,
                 N):
    """closed_loop on the core objects with arrays over the runs: (reduced, histories)."""
    rec = _BatchRecord(n, N, record, s0.reference is not None, tolerance)
    if progress is None:
        sink = rec
    else:
        every = max(1, (n + 1) // 50)
        share = N * every / (n + 1)

        def sink(*sample):
            rec(*sample)
            if rec.i % every == 0:
                progress(share)
    with np.errstate(all='ignore'):     # a diverging run (no guard) is NaN, not a warning
        closed_loop(n, h, s0.substeps, plant, ctl, sigma, omega, d, est, reference_of(s0),
                    sink)
    if progress is not None:
        progress(N - (rec.i // every) * share)
    reduced = rec.finish()
    H = None
    if record:
        H = dict(rec.H, mu=rec.H_mu, V=rec.H_V)
        H = {key: np.ascontiguousarray(np.moveaxis(v, -1, 0)) for key, v in H.items()}
    return reduced, H


def _after_divergence_nan(res, keys):
    """
    Set NaN in every history of a run from its first sample with a non-finite state.

    That is where simulate_sampled stops and fills NaN.
    """
    bad = ~(np.isfinite(res.sigma).all(axis=2) & np.isfinite(res.omega).all(axis=2))
    for j in np.nonzero(bad.any(axis=1))[0]:
        k = int(np.argmax(bad[j]))
        for key in keys:
            getattr(res, key)[j, k:] = np.nan


def result_stats(res, tolerance=(1e-4, 1e-3)):
    """
    Return the statistics of :func:`simulate_batch` for one :class:`simulate.Result`.

    Length-1 arrays, by the same arithmetic. A diverged run (non-finite state, which
    simulate_sampled reports as NaN samples) has NaN statistics.
    """
    with np.errstate(all='ignore'):
        ns, nw, nu = res.norms()
    n = res.t.size - 1
    code = CAP_REASONS.index(res.cap_reason) if res.cap_time is not None else 0

    def one(x):
        return np.array([np.nan if x is None else float(x)])

    return _finish(res.t, _tf_index(res.scenario, n),
                   reduce_norms(ns[None], nw[None], nu[None], tolerance), one(res.cap_time),
                   np.array([code]), one(res.fft_time), one(res.handover_time))


def single_run_stats(scn, guard=True, tolerance=(1e-4, 1e-3)):
    """
    Compute the statistics of one run through :func:`simulate.simulate_sampled`.

    This is the reference the batch is tested against; a run whose state goes non-finite is
    'diverged'.
    """
    from .simulate import simulate_sampled
    return result_stats(simulate_sampled(scn, guard=guard), tolerance)


# ---------------------------------------------------------------------------------
# Campaign runners
# ---------------------------------------------------------------------------------

# In a worker process of run_campaigns: the shared counter of runs simulated (in
# fractions of a run) that its progress report reads, or None.
_RUNS_DONE = None


def _init_worker(counter):
    global _RUNS_DONE
    _RUNS_DONE = counter


def _count_runs(runs):
    with _RUNS_DONE.get_lock():
        _RUNS_DONE.value += runs


def run_chunk(campaign, start, stop, progress=None):
    """
    Run the runs [start, stop) of a campaign as one batch -> (start, stats dict).

    ``progress`` as for :func:`simulate_batch` (in a worker process of :func:`run_campaigns`:
    the shared counter).
    """
    if progress is None and _RUNS_DONE is not None:
        progress = _count_runs
    scns = [campaign.run_scenario(i) for i in range(start, stop)]
    res = simulate_batch(scns, guard=campaign.guard, tolerance=campaign.tolerance,
                         progress=progress, kernel=campaign.kernel)
    return start, res.stats()


def _chunks(runs, batch_size):
    return [(a, min(a + batch_size, runs)) for a in range(0, runs, batch_size)]


def _default_batch(runs, workers):
    return max(1, min(500, -(-runs // max(1, workers))))


def run_campaign(campaign, workers=1, batch_size=None, engine='local', scheduler=None,
                 client=None, progress=None):
    """
    Run a :class:`Campaign`; returns a :class:`CampaignResult`.

    engine 'local': ``workers`` processes (1 = in this process). engine 'dask': the
    batches are tasks on a Dask cluster: ``client`` (a distributed.Client), else
    ``scheduler`` (its address, e.g. 'tcp://10.0.0.5:8786'), else a LocalCluster of
    ``workers`` single-threaded worker processes started and closed here. Results do
    not depend on engine, workers or batch_size. ``progress``: None, or a callable
    given the runs simulated since its last call (e.g. a progress bar's ``update``): in
    fractions of a run as the batches advance (engine local), or a batch's runs as it
    finishes (engine dask).
    """
    return run_campaigns([campaign], workers, batch_size, engine, scheduler, client,
                         progress)[0]


def run_campaigns(campaigns, workers=1, batch_size=None, engine='local', scheduler=None,
                  client=None, progress=None):
    """
    Run several campaigns (e.g. the points of a parameter sweep) as one pool of batches.

    Returns one :class:`CampaignResult` per campaign (``wall`` is the whole pool's).
    ``progress`` as for :func:`run_campaign`.
    """
    campaigns = [c.validate() for c in campaigns]
    if engine not in ('local', 'dask'):
        raise ValueError("engine must be 'local' or 'dask'")
    workers = int(workers)
    if workers < 1:
        raise ValueError('workers must be >= 1')
    if batch_size is not None and int(batch_size) < 1:
        raise ValueError('batch_size must be >= 1')
    sizes = [int(batch_size) if batch_size else _default_batch(c.runs, workers)
             for c in campaigns]
    tasks = [(k, a, b) for k, (c, bs) in enumerate(zip(campaigns, sizes))
             for a, b in _chunks(c.runs, bs)]
    args = ([campaigns[k] for k, _, _ in tasks], [a for _, a, _ in tasks],
            [b for _, _, b in tasks])
    done = progress or (lambda runs: None)
    t_start = time.perf_counter()
    if engine == 'dask':
        parts = _run_dask(args, workers, scheduler, client, done)
    elif workers == 1 or len(tasks) == 1:
        parts = [run_chunk(c, a, b, progress) for c, a, b in zip(*args)]
    else:
        from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
        import multiprocessing
        ctx = multiprocessing.get_context('spawn')
        counter = ctx.Value('d', 0.0)       # runs simulated, reported by the workers
        with ProcessPoolExecutor(min(workers, len(tasks)), mp_context=ctx,
                                 initializer=_init_worker, initargs=(counter,)) as pool:
            futures = {pool.submit(run_chunk, c, a, b): j
                       for j, (c, a, b) in enumerate(zip(*args))}
            parts = [None] * len(futures)
            pending, shown = set(futures), 0.0
            while pending:
                finished, pending = wait(pending, timeout=0.2, return_when=FIRST_COMPLETED)
                for f in finished:
                    parts[futures[f]] = f.result()
                runs = counter.value
                if runs > shown:
                    done(runs - shown)
                    shown = runs
    wall = time.perf_counter() - t_start
    out = []
    for k, (c, bs) in enumerate(zip(campaigns, sizes)):
        mine = sorted((p for (kk, _, _), p in zip(tasks, parts) if kk == k),
                      key=lambda p: p[0])
        stats = {key: np.concatenate([p[1][key] for p in mine]) for key in mine[0][1]}
        out.append(CampaignResult(c, stats, wall, engine, workers, bs))
    return out


def _run_dask(args, workers, scheduler, client, done):
    from dask.distributed import as_completed, Client, LocalCluster
    own = []
    try:
        if client is None:
            if scheduler:
                client = Client(scheduler)
            else:
                cluster = LocalCluster(n_workers=workers, threads_per_worker=1,
                                       processes=True, host='127.0.0.1',
                                       dashboard_address=None)
                own.append(cluster)
                client = Client(cluster)
                client.wait_for_workers(workers)    # else early tasks pile on one worker
            own.insert(0, client)
        futures = client.map(run_chunk, *args, pure=False)
        index = {f.key: j for j, f in enumerate(futures)}
        parts = [None] * len(futures)
        # each batch's statistics are taken as it finishes and its future released, so
        # the workers hold no finished batch (memory independent of the campaign's size)
        for f, part in as_completed(futures, with_results=True):
            j = index[f.key]
            parts[j] = part
            f.release()
            done(args[2][j] - args[1][j])
        return parts
    finally:
        for obj in own:
            obj.close()


PERCENTILES = (0, 5, 25, 50, 75, 95, 99, 100)


class CampaignResult:
    """
    Per-run statistics of a campaign and their distribution.

    ``stats``: arrays over the runs, in run order.
    """

    def __init__(self, campaign, stats, wall, engine, workers, batch_size):
        self.campaign = campaign
        self.stats = stats
        self.wall = wall
        self.engine = engine
        self.workers = workers
        self.batch_size = batch_size

    @property
    def runs(self):
        return self.campaign.runs

    def fraction_met(self):
        return float(np.mean(self.stats['met']))

    def percentiles(self, metric, q=PERCENTILES):
        """Percentiles of a metric over the runs where it exists (NaN if none)."""
        v = self.stats[metric]
        v = v[np.isfinite(v)]
        return np.percentile(v, q) if v.size else np.full(len(q), np.nan)

    def summary(self):
        s = self.stats
        return {
            'runs': self.runs, 'seed': self.campaign.seed,
            'scenario': self.campaign.scenario.name, 'wall_s': self.wall,
            'fraction_met': self.fraction_met(), 'tolerance': tuple(self.campaign.tolerance),
            'diverged': int(s['diverged'].sum()),
            'cap_reasons': {CAP_REASONS[c] or 'none': int((s['cap_code'] == c).sum())
                            for c in range(len(CAP_REASONS))},
            'percentiles': {m: dict(zip(PERCENTILES, self.percentiles(m).tolist()))
                            for m in METRICS},
        }

    def report(self):
        c = self.campaign
        sm = self.summary()
        units = {'terminal_sigma': '[-]', 'terminal_omega': '[rad/s]',
                 'peak_torque': '[N m]', 'mean_torque': '[N m]', 'cap_time': '[s]',
                 'fft_time': '[s]', 'handover_time': '[s]', 'settle_time': '[s]'}
        lines = ['%s: %d runs, seed %d' % (c.scenario.description, c.runs, c.seed),
                 c.dispersion.describe(),
                 'engine %s, %d worker(s), batch %d: %.3f s wall (%.1f runs/s)'
                 % (self.engine, self.workers, self.batch_size, self.wall,
                    self.runs / self.wall if self.wall > 0 else math.inf)]
        ctl = c.scenario.controller
        if ctl.disturbance_observer:
            lines.insert(2, 'disturbance observer on, bandwidth %g rad/s'
                         % ctl.observer_bandwidth)
        names = ['%s %s' % (m, units[m]) for m in METRICS]
        width = max(len(x) for x in names)
        lines.append('%-*s %6s' % (width, 'metric', 'runs') + ''.join(
            '%11s' % ('p%d' % q) for q in PERCENTILES))
        for m, name in zip(METRICS, names):
            n = int(np.isfinite(self.stats[m]).sum())
            lines.append('%-*s %6d' % (width, name, n) + ''.join(
                '%11s' % ('-' if math.isnan(x) else '%.3e' % x)
                for x in self.percentiles(m)))
        t_f = c.scenario.controller.t_f
        sig, om = error_names(c.scenario.reference is not None)
        when = ('from t_f = %g s on' % t_f if t_f <= c.scenario.duration else
                'at the end, t = %g s (the runs stop before t_f = %g s)'
                % (c.scenario.duration, t_f))
        lines.append('met tolerance (%s <= %g, %s <= %g rad/s %s): %.1f %% (%d/%d)'
                     % (sig, c.tolerance[0], om.replace(' [rad/s]', ''), c.tolerance[1],
                        when, 100.0 * sm['fraction_met'], int(self.stats['met'].sum()),
                        self.runs))
        lines.append('mu cap: %s; diverged: %d' % (
            ', '.join('%s %d' % kv for kv in sm['cap_reasons'].items()), sm['diverged']))
        return '\n'.join(lines)

    def table(self):
        """
        Return the per-run results as a pyarrow Table (one row per run).

        Columns: run, the metrics (float64, NaN where a quantity does not exist), cap_reason
        (string), met, diverged; the campaign (scenario, seed, runs, dispersion, tolerance)
        in the schema's metadata.
        """
        import pyarrow as pa
        s = self.stats
        cols = {'run': pa.array(np.arange(self.runs, dtype=np.int64))}
        for m in METRICS:
            cols[m] = pa.array(np.asarray(s[m], dtype=np.float64))
        reasons = np.array([r or 'none' for r in CAP_REASONS])
        cols['cap_reason'] = pa.array(reasons[s['cap_code']].tolist(), pa.string())
        cols['met'] = pa.array(np.asarray(s['met'], bool))
        cols['diverged'] = pa.array(np.asarray(s['diverged'], bool))
        c = self.campaign
        meta = {'scenario': c.scenario.name, 'seed': str(c.seed), 'runs': str(c.runs),
                'dispersion': c.dispersion.describe(),
                'tolerance': '%r,%r' % tuple(c.tolerance), 'guard': str(c.guard)}
        return pa.table(cols, metadata=meta)

    def to_parquet(self, path):
        """Write :meth:`table` to a Parquet file (pandas, polars, DuckDB, Arrow read it)."""
        import pyarrow.parquet as pq
        pq.write_table(self.table(), path)
        return path

    def to_csv(self, path):
        """One row per run: index, the metrics, cap reason, met, diverged."""
        cols = ('run',) + METRICS + ('cap_reason', 'met', 'diverged')
        with open(path, 'w') as f:
            f.write(','.join(cols) + '\n')
            s = self.stats
            for i in range(self.runs):
                f.write(','.join([str(i)] + ['%.17g' % s[m][i] for m in METRICS]
                                 + [CAP_REASONS[s['cap_code'][i]] or 'none',
                                    str(int(s['met'][i])), str(int(s['diverged'][i]))])
                        + '\n')
        return path


# ---------------------------------------------------------------------------------
# Command line
# ---------------------------------------------------------------------------------

def _tolerance(text):
    """S or S,W: the |delta sigma| and |delta omega| tolerances (S,S for one number)."""
    one = cli.number(lo=0.0, lo_open=True)
    try:
        vals = [one(x) for x in text.split(',')]
    except argparse.ArgumentTypeError:
        vals = []
    if len(vals) == 1:
        vals *= 2
    if len(vals) != 2:
        raise argparse.ArgumentTypeError('expected S or S,W with finite numbers > 0 '
                                         '(|delta sigma|, |delta omega| rad/s), got %r' % text)
    return tuple(vals)


def add_campaign_arguments(p, default_scenario='fig4_noise_fft'):
    """Options shared by the montecarlo and sweep commands."""
    d = Dispersion()
    std = cli.number(lo=0.0)
    cli.add_scenario_argument(p, default_scenario,
                              help_text='base scenario (default %(default)s)')
    p.add_argument('--seed', type=cli.integer(lo=0), default=0,
                   help='campaign seed, an integer >= 0 (default 0)')
    p.add_argument('--tolerance', type=_tolerance, default=(1e-4, 1e-3), metavar='S[,W]',
                   help='|delta sigma|[,|delta omega| rad/s] to meet from t_f on '
                        '(default 1e-4,1e-3)')
    p.add_argument('--attitude-std', type=std, default=d.attitude_std, metavar='RAD',
                   help='[rad] 1-sigma initial attitude dispersion, >= 0 (default %(default)g)')
    p.add_argument('--rate-std', type=std, default=d.rate_std, metavar='RAD_S',
                   help='[rad/s] 1-sigma initial rate dispersion, >= 0 (default %(default)g)')
    p.add_argument('--inertia-std', type=cli.number(lo=0.0, hi=0.3, hi_open=True),
                   default=d.inertia_std, metavar='REL',
                   help='[-] 1-sigma relative dispersion of each principal moment, in '
                        '[0, 0.3) (default %(default)g)')
    p.add_argument('--disturbance-std', type=std, default=d.disturbance_std, metavar='NM',
                   help='[N m] 1-sigma dispersion of the constant disturbance, >= 0 '
                        '(default %(default)g)')
    p.add_argument('--same-noise', action='store_true',
                   help="every run uses the scenario's noise seed")
    p.add_argument('--duration', type=cli.number(lo=0.0, hi=MAX_DURATION, lo_open=True,
                                                 unit='s'),
                   default=None, help="[s] simulated time (default: the scenario's)")
    p.add_argument('--no-guard', action='store_true', help='disable the sampled-data mu cap')
    cli.add_observer_arguments(p)
    p.add_argument('--workers', type=cli.integer(lo=1), default=os.cpu_count() or 1,
                   help='worker processes, >= 1 (default: the CPU count, %(default)s)')
    p.add_argument('--batch-size', type=cli.integer(lo=1), default=None,
                   help='runs per batch, >= 1 (default: the runs spread over the workers, '
                        'at most 500)')
    p.add_argument('--engine', choices=('local', 'dask'), default='local',
                   help='local processes or a Dask cluster (default local)')
    p.add_argument('--scheduler', default=None,
                   help='Dask scheduler address (engine dask), e.g. tcp://host:8786; '
                        'default: a LocalCluster of --workers processes')
    cli.add_quiet_argument(p)


def check_campaign_arguments(p, a):
    """Check what needs several options together (argparse has checked each)."""
    if a.scheduler and a.engine != 'dask':
        p.error('--scheduler needs --engine dask')


def run_with_progress(p, a, runs, desc, work):
    """
    Run ``work(progress)`` under a progress bar of ``runs`` runs (see cli.progress).

    A ValueError, or an unreachable --scheduler, is a one-line error of the parser ``p``.
    """
    bar = cli.progress(runs, desc, 'run', a.quiet)
    try:
        return work(bar.update)
    except ValueError as e:
        p.error(str(e))
    except OSError as e:
        if not a.scheduler:
            raise
        p.error('--scheduler %s: %s' % (a.scheduler, e))
    finally:
        bar.close()


def dispersion_from_args(a):
    return Dispersion(a.attitude_std, a.rate_std, a.inertia_std, a.disturbance_std,
                      not a.same_noise)


#: [s] the longest --duration (as for python -m attitude_ftc.simulate)
MAX_DURATION = 3600.0

USAGE = """Monte Carlo campaign of a scenario: dispersed runs of the sampled 100 Hz loop.

Run i of a campaign draws its initial attitude and rate, plant inertia, disturbance and
noise seed from (campaign seed, i) alone, so results do not depend on --workers,
--batch-size or --engine. Prints the percentiles over the runs of the terminal errors,
peak and mean |u|, the mu-cap, FFT, hand-over and settling times, the fraction of runs
within --tolerance from t_f on, and the cap reasons; --csv writes one row per run.
A progress bar runs on stderr when it is a terminal (not with --quiet).

example:
  python -m attitude_ftc.montecarlo --scenario fig4_noise_fft --runs 1000 --seed 1 --workers 2
"""


def build_parser():
    p = cli.Parser(prog='python -m attitude_ftc.montecarlo', description=USAGE,
                   epilog=cli.scenarios_epilog())
    p.add_argument('--runs', type=cli.integer(lo=1), default=100,
                   help='runs of the campaign, >= 1 (default %(default)s)')
    add_campaign_arguments(p)
    p.add_argument('--csv', default=None, metavar='FILE',
                   help='write one row per run to this file (checked before the runs)')
    p.add_argument('--parquet', default=None, metavar='FILE',
                   help='write one row per run to this Parquet file (checked before the runs)')
    p.add_argument('--report', default=None, metavar='FILE.png',
                   help='write the campaign report: histograms and empirical CDFs of the '
                        'settling time, terminal errors, peak |u| and mu-cap time with the '
                        'tolerance lines (PNG), and beside it FILE.txt, the text summary')
    p.add_argument('--kernel', choices=KERNELS, default='auto',
                   help='batch step: compiled (numba), numpy, or auto (compiled where it '
                        'implements the scenario; default); the same results')
    return p


def main(argv=None):
    p = build_parser()
    a = p.parse_args(argv)
    check_campaign_arguments(p, a)
    scn = cli.with_observer_arguments(p, a, scen_mod.get(a.scenario))
    if a.duration is not None:
        scn = scn.replace(duration=a.duration)
        if scn.duration < scn.h:
            p.error('--duration %g s is shorter than one control period (h = %g s)'
                    % (a.duration, scn.h))
    for opt, path in (('--csv', a.csv), ('--parquet', a.parquet), ('--report', a.report)):
        if path:
            try:
                cli.output_file(path)
            except ValueError as e:
                p.error('%s: %s' % (opt, e))
    if a.report and not a.report.endswith('.png'):
        p.error('--report: %r must end in .png' % a.report)
    camp = Campaign(scn, a.runs, a.seed, dispersion_from_args(a), a.tolerance,
                    not a.no_guard, a.kernel)
    res = run_with_progress(p, a, a.runs, scn.name, lambda progress: run_campaign(
        camp, a.workers, a.batch_size, a.engine, a.scheduler, progress=progress))
    text = res.report()
    print(text)
    if a.csv:
        print('per-run csv: %s' % res.to_csv(a.csv))
    if a.parquet:
        print('per-run parquet: %s' % res.to_parquet(a.parquet))
    if a.report:
        from . import campaign_report
        txt = a.report[:-len('.png')] + '.txt'
        with open(txt, 'w') as f:
            f.write(text + '\n')
        print('report: %s, %s' % (campaign_report.plot(res, a.report), txt))
    return 0


if __name__ == '__main__':
    sys.exit(main())

"""Monte Carlo campaigns of the sampled 100 Hz loop, vectorised across runs.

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
                      moment scaled by (1 + e_i); the controller keeps the nominal J0
    disturbance       d <- d0 + N(0, s^2 I) (constant body torque)
    noise seed        a fresh measurement-noise seed per run

How it is fast: :func:`simulate_batch` runs the loop of
:func:`attitude_ftc.simulate.simulate_sampled` once for all runs of a batch, with numpy
arrays as the components of every vector (the :mod:`attitude_ftc.vec3` kernels, the
laws, :meth:`RigidBody.step_t` and the MRP algebra all accept them). The gain schedule,
the FFT noise detector (one batched rfft over the runs whose detector has not fired),
the noise and the torque limit are written here for a batch. Every operation is
elementwise IEEE arithmetic or a per-run libm call (``tan``, ``pow``: numpy's SIMD
versions differ by an ulp), so each run of a batch is bit-identical to its single run
through ``simulate_sampled`` (test/test_montecarlo.py checks it). Batches go to worker
processes (``engine='local'``) or to a Dask cluster (``engine='dask'``).

    python -m attitude_ftc.montecarlo --scenario fig4_noise_fft --runs 1000 --seed 1 --workers 2
"""
import argparse
import math
import os
import sys
import time
from dataclasses import dataclass, fields, replace

import numpy as np

from . import scenarios as scen_mod
from .control import FiniteTimeController
from .dynamics import RigidBody
from .laws import law_t, tracking_errors_t
from .mrp import compose_t, shadow_t, to_quat_t
from .schedule import GainSchedule
from .sensors import NoiseModel, rotation_vector_to_mrp_t
from .simulate import wire_t
from .vec3 import as_tuple

CAP_REASONS = ('', 'kappa', 'guard', 'fft')     # cap_code -> reason ('' = never capped)
METRICS = ('terminal_sigma', 'terminal_omega', 'peak_torque', 'mean_torque', 'cap_time',
           'fft_time', 'settle_time')
_ZERO = (0.0, 0.0, 0.0)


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
        d = rotation_vector_to_mrp_t(tuple(ds.attitude_std * x for x in r[0:3]))
        changes['sigma0'] = compose_t(d, as_tuple(scn.sigma0))
    if ds.rate_std > 0.0:
        changes['omega0'] = tuple(w + ds.rate_std * x
                                  for w, x in zip(as_tuple(scn.omega0), r[3:6]))
    if ds.inertia_std > 0.0:
        D = np.diag(np.sqrt(1.0 + ds.inertia_std * np.array(r[6:9])))
        J = D @ np.asarray(scn.inertia, dtype=float) @ D
        changes['inertia'] = tuple(tuple(float(x) for x in row) for row in J)
    if ds.disturbance_std > 0.0:
        changes['disturbance'] = tuple(a + ds.disturbance_std * x
                                       for a, x in zip(as_tuple(scn.disturbance), r[9:12]))
    if ds.noise_seed:
        a, b = noise_ss.generate_state(2, np.uint64).tolist()
        changes['seed'] = (int(a) << 64) | int(b)
    return scn.replace(name='%s#%d' % (scn.name, i), **changes)


@dataclass(frozen=True)
class Campaign:
    """``runs`` dispersed copies of ``scenario`` for campaign seed ``seed``.

    ``tolerance`` = (|delta sigma| [-], |delta omega| [rad/s]): a run meets it when both
    errors stay within it at every sample from t_f (the controller's) to the end."""
    scenario: scen_mod.Scenario
    runs: int
    seed: int = 0
    dispersion: Dispersion = Dispersion()
    tolerance: tuple = (1e-4, 1e-3)
    guard: bool = True

    def validate(self):
        if not (isinstance(self.runs, int) and self.runs >= 1):
            raise ValueError('runs must be an integer >= 1')
        if not (isinstance(self.seed, int) and self.seed >= 0):
            raise ValueError('seed must be an integer >= 0')
        if len(self.tolerance) != 2 or not all(t > 0.0 for t in self.tolerance):
            raise ValueError('tolerance must be two numbers > 0 (sigma, omega)')
        self.dispersion.validate()
        return self

    def run_scenario(self, i):
        """The dispersed scenario of run i (0 <= i < runs)."""
        return disperse(self.scenario, self.dispersion, self.seed, i)

    def replace(self, **changes):
        return replace(self, **changes)


# ---------------------------------------------------------------------------------
# The batched loop
# ---------------------------------------------------------------------------------

def _component(values):
    """One component over the runs: a float when all runs hold the same bits (cheaper,
    same results), else an array."""
    a = np.array(values, dtype=float)
    return float(a[0]) if np.all(a.view(np.int64) == a.view(np.int64)[0]) else a


class _BatchBody(RigidBody):
    """RigidBody whose inertia components are arrays over the runs (same inverse as each
    run's own RigidBody)."""

    def __init__(self, inertias):   # not super().__init__: that checks one 3x3 J
        bodies = [RigidBody(J) for J in inertias]
        self.J_t = tuple(_component(c) for c in zip(*(b.J_t for b in bodies)))
        self.Jinv_t = tuple(_component(c) for c in zip(*(b.Jinv_t for b in bodies)))


def _wire(sigma):
    """:func:`attitude_ftc.simulate.wire_t` for arrays (from_quat_t without its checks)."""
    x, y, z, w = to_quat_t(sigma)
    n = np.sqrt(x * x + y * y + z * z + w * w)
    n = np.where(w < 0.0, -n, n)
    r = 1.0 / (n + w)
    return (x * r, y * r, z * r)


def _norm(v):
    """|v| as numpy's norm(axis=1) computes it: sqrt((v0^2 + v1^2) + v2^2)."""
    return np.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])


def _noise(scns, n):
    """Per-sample attitude-error MRPs and rate noise of each run, shaped (n+1, 3, N)."""
    s0 = scns[0]
    z = np.stack([NoiseModel(s.attitude_std, s.rate_std, s.seed).block(n + 1)
                  for s in scns], axis=-1)                       # (n+1, 6, N)
    dmrp = None
    if s0.attitude_std > 0.0:
        th = s0.attitude_std * z[:, 0:3, :]
        nn = np.sqrt(th[:, 0] * th[:, 0] + th[:, 1] * th[:, 1] + th[:, 2] * th[:, 2])
        tan = np.fromiter(map(math.tan, (0.25 * nn).ravel().tolist()), float, nn.size)
        with np.errstate(invalid='ignore', divide='ignore'):
            f = tan.reshape(nn.shape) / nn
            dmrp = np.where(nn[:, None, :] == 0.0, 0.0, f[:, None, :] * th)
    dw = s0.rate_std * z[:, 3:6, :] if s0.rate_std > 0.0 else None
    return dmrp, dw


_SHARED = ('controller', 'duration', 'h', 'substeps', 'attitude_std', 'rate_std',
           'reference')


class BatchResult:
    """Per-run outcome of :func:`simulate_batch` (arrays over the runs; NaN where a
    quantity does not exist: no cap, FFT never fired, never settled, diverged)."""

    def __init__(self, **kw):
        self.__dict__.update(kw)

    def stats(self):
        return {k: getattr(self, k) for k in METRICS + ('cap_code', 'met', 'diverged')}


def _finish(t, k_f, tol, ns, nw, nu, cap_time, cap_code, fft_time):
    """Per-run statistics from the (N, n+1) error and torque norms; shared with
    :func:`result_stats` so single runs are summarised by the same arithmetic."""
    ok = (ns <= tol[0]) & (nw <= tol[1])
    diverged = ~(np.isfinite(ns).all(axis=1) & np.isfinite(nw).all(axis=1)
                 & np.isfinite(nu).all(axis=1))
    met = ok[:, k_f:].all(axis=1) & ~diverged
    m = ns.shape[1]
    bad_rev = (~ok)[:, ::-1]
    last_bad = np.where(bad_rev.any(axis=1), m - 1 - bad_rev.argmax(axis=1), -1)
    settle = np.where(last_bad < m - 1, t[np.minimum(last_bad + 1, m - 1)], np.nan)
    nan = np.where(diverged, np.nan, 0.0)
    return dict(terminal_sigma=ns[:, -1] + nan, terminal_omega=nw[:, -1] + nan,
                peak_torque=nu.max(axis=1) + nan, mean_torque=nu.mean(axis=1) + nan,
                cap_time=cap_time + nan, cap_code=np.where(diverged, 0, cap_code),
                fft_time=fft_time + nan, settle_time=settle + nan, met=met,
                diverged=diverged)


def _tf_index(scn, n):
    return min(n, int(math.ceil(scn.controller.t_f / scn.h - 1e-9)))


def simulate_batch(scns, guard=True, tolerance=(1e-4, 1e-3), record=False):
    """Run every scenario of ``scns`` through the sampled loop at once.

    The scenarios may differ in sigma0, omega0, inertia (the plant's), disturbance and
    seed; the rest (controller, h, duration, substeps, noise levels, reference) must be
    equal. Run j is bit-identical to ``simulate_sampled(scns[j], guard=guard)``.
    Returns a :class:`BatchResult`; with ``record`` it also holds the histories
    sigma, omega, u, dsigma, domega (N, n+1, 3), mu (N, n+1) and sigma_d (tracking)."""
    scns = list(scns)
    if not scns:
        raise ValueError('simulate_batch needs at least one scenario')
    s0 = scns[0]
    for s in scns[1:]:
        for name in _SHARED:
            if getattr(s, name) != getattr(s0, name):
                raise ValueError('scenarios of a batch must share %r' % name)
    N = len(scns)
    h = s0.h
    n = int(round(s0.duration / h))
    cfg = s0.controller.replace(control_period=h, guard=guard)
    if cfg.pd_handover:
        raise ValueError('pd_handover is not supported by the batch engine; use '
                         'simulate.simulate_sampled for single runs with the hand-over')
    ctl = FiniteTimeController(cfg)           # validated config, guard, gains, detector
    g = ctl.gains
    mode = cfg.mode
    ceiling = ctl.mu_ceiling
    sched = GainSchedule(cfg.t_f, cfg.kappa, ceiling, 'guard')
    sched_k = GainSchedule(cfg.t_f, cfg.kappa)         # mu before the run-time ceilings
    codes = {r: c for c, r in enumerate(CAP_REASONS)}
    body = _BatchBody([s.inertia for s in scns])
    d = tuple(_component(c) for c in zip(*(as_tuple(s.disturbance) for s in scns)))
    sigma = tuple(np.array(c) for c in zip(*(wire_t(as_tuple(s.sigma0)) for s in scns)))
    omega = tuple(np.array(c) for c in zip(*(as_tuple(s.omega0) for s in scns)))
    dmrp, dwn = _noise(scns, n) if s0.noisy else (None, None)
    tracking_ref = s0.reference is not None
    if tracking_ref:
        ref_s = shadow_t(as_tuple(s0.reference[0]))
        ref_w = as_tuple(s0.reference[1])
        ref_s = tuple(np.full(N, c) for c in ref_s)
        ref_w = tuple(np.full(N, c) for c in ref_w)
        ref_i = 0
    det = ctl.fft
    if det is not None:
        W = det.window
        buf = np.zeros((N, W))
        active = np.ones(N, bool)
        n_fft = 0
    frozen = np.full(N, math.inf)
    any_frozen = False
    fft_time = np.full(N, np.nan)
    cap_time = np.full(N, np.nan)
    cap_code = np.zeros(N, np.int64)
    all_capped = False
    lim = cfg.torque_limit
    NS, NW, NU = (np.empty((n + 1, N)) for _ in range(3))
    if record:
        H = {k: np.empty((n + 1, 3, N)) for k in ('sigma', 'omega', 'u', 'dsigma', 'domega')}
        H_mu = np.empty((n + 1, N))
        if tracking_ref:
            H['sigma_d'] = np.empty((n + 1, 3, N))
    t0 = 0.0
    err = np.errstate(all='ignore')
    err.__enter__()
    try:
        for i in range(n + 1):
            t = i * h
            sm = _wire(sigma)
            wm = omega
            if dmrp is not None:
                sm = compose_t((dmrp[i, 0], dmrp[i, 1], dmrp[i, 2]), sm)
            if dwn is not None:
                wm = (wm[0] + dwn[i, 0], wm[1] + dwn[i, 1], wm[2] + dwn[i, 2])
            sm = _wire(sm)
            if tracking_ref:                    # TorqueFreeReference.state_t, batched
                k_ref = int(round(t / h)) if t > 0.0 else 0
                while ref_i < k_ref:
                    ref_s, ref_w = body.step_t(ref_s, ref_w, _ZERO, h, s0.substeps)
                    ref_i += 1
                ref_wd = body.derivative_t(ref_s, ref_w, _ZERO)[1]
                ref = (_wire(ref_s), ref_w, ref_wd)
            else:
                ref = None
            # -- FiniteTimeController.update_t, batched ------------------------------
            tau = t - t0
            mu, mu_dot, reason = sched.evaluate(tau)
            if any_frozen:
                fz = (sched_k.evaluate(tau)[0] >= frozen) & (frozen <= ceiling)
                mu = np.where(fz, frozen, mu)
                mu_dot = np.where(fz, 0.0, mu_dot)
            if not all_capped:
                capped = fz if any_frozen else np.zeros(N, bool)
                if reason:
                    capped = np.ones(N, bool)
                new = capped & np.isnan(cap_time)
                if new.any():
                    cap_time[new] = tau
                    cap_code[new] = np.where(fz[new], codes['fft'], codes[reason]) \
                        if any_frozen else codes[reason]
                    all_capped = not np.isnan(cap_time).any()
            u, ds, dw = law_t(g, mode, cfg.pd_K, cfg.pd_P, sm, wm, ref, mu, mu_dot)
            if det is not None:
                buf[:, n_fft % W] = _norm(dw)
                n_fft += 1
                if n_fft >= W and active.any():
                    idx = np.nonzero(active)[0]
                    x = buf[idx]
                    x = x - x.mean(axis=1, keepdims=True)
                    p = np.abs(np.fft.rfft(x, axis=1)) ** 2
                    lo = np.ascontiguousarray(p[:, det._low]).sum(axis=1)
                    hi = np.ascontiguousarray(p[:, det._high]).sum(axis=1)
                    fire = idx[hi > lo]
                    if fire.size:
                        mf = np.broadcast_to(mu, (N,))[fire]
                        frozen[fire] = mf               # schedule.freeze: first (lowest) cap
                        fft_time[fire] = tau
                        active[fire] = False
                        any_frozen = True
            bad = ~(np.isfinite(u[0]) & np.isfinite(u[1]) & np.isfinite(u[2]))
            if bad.any():
                u = tuple(np.where(bad, 0.0, c) for c in u)
            if lim > 0.0:
                nrm = _norm(u)
                sat = nrm > lim
                if sat.any():
                    f = lim / nrm
                    u = tuple(np.where(sat, c * f, c) for c in u)
            # -- what simulate_sampled records ---------------------------------------
            if tracking_ref:
                ds_t, dw_t, _ = tracking_errors_t(sigma, omega, ref_s, ref_w)
            else:
                ds_t, dw_t = sigma, omega
            NS[i] = _norm(ds_t)
            NW[i] = _norm(dw_t)
            NU[i] = _norm(u)
            if record:
                for key, v in (('sigma', sigma), ('omega', omega), ('u', u),
                               ('dsigma', ds_t), ('domega', dw_t)):
                    H[key][i] = v
                H_mu[i] = mu
                if tracking_ref:
                    H['sigma_d'][i] = ref_s
            if i < n:
                sigma, omega = body.step_t(sigma, omega,
                                           (u[0] + d[0], u[1] + d[1], u[2] + d[2]),
                                           h, s0.substeps)
    finally:
        err.__exit__(None, None, None)
    t = np.arange(n + 1) * h
    res = BatchResult(t=t, runs=N, **_finish(
        t, _tf_index(s0, n), tolerance, NS.T.copy(), NW.T.copy(), NU.T.copy(), cap_time,
        cap_code, fft_time))
    if record:
        for key, v in H.items():
            setattr(res, key, np.ascontiguousarray(v.transpose(2, 0, 1)))
        res.mu = np.ascontiguousarray(H_mu.T)
    return res


def result_stats(res, tolerance=(1e-4, 1e-3)):
    """The statistics of :func:`simulate_batch` for one :class:`simulate.Result`
    (length-1 arrays), by the same arithmetic. A diverged run (non-finite state, which
    simulate_sampled reports as NaN samples) has NaN statistics."""
    with np.errstate(all='ignore'):
        ns, nw, nu = res.norms()
    n = res.t.size - 1
    code = CAP_REASONS.index(res.cap_reason) if res.cap_time is not None else 0
    one = lambda x: np.array([np.nan if x is None else float(x)])  # noqa: E731
    return _finish(res.t, _tf_index(res.scenario, n), tolerance, ns[None], nw[None],
                   nu[None], one(res.cap_time), np.array([code]), one(res.fft_time))


def single_run_stats(scn, guard=True, tolerance=(1e-4, 1e-3)):
    """Statistics of one run through :func:`simulate.simulate_sampled` (the reference
    the batch is tested against); a run whose state goes non-finite is 'diverged'."""
    from .simulate import simulate_sampled
    return result_stats(simulate_sampled(scn, guard=guard), tolerance)


# ---------------------------------------------------------------------------------
# Campaign runners
# ---------------------------------------------------------------------------------

def run_chunk(campaign, start, stop):
    """Runs [start, stop) of a campaign as one batch -> (start, stats dict)."""
    scns = [campaign.run_scenario(i) for i in range(start, stop)]
    res = simulate_batch(scns, guard=campaign.guard, tolerance=campaign.tolerance)
    return start, res.stats()


def _chunks(runs, batch_size):
    return [(a, min(a + batch_size, runs)) for a in range(0, runs, batch_size)]


def _default_batch(runs, workers):
    return max(1, min(500, -(-runs // max(1, workers))))


def run_campaign(campaign, workers=1, batch_size=None, engine='local', scheduler=None,
                 client=None):
    """Run a :class:`Campaign`; returns a :class:`CampaignResult`.

    engine 'local': ``workers`` processes (1 = in this process). engine 'dask': the
    batches are tasks on a Dask cluster: ``client`` (a distributed.Client), else
    ``scheduler`` (its address, e.g. 'tcp://10.0.0.5:8786'), else a LocalCluster of
    ``workers`` single-threaded worker processes started and closed here. Results do
    not depend on engine, workers or batch_size."""
    return run_campaigns([campaign], workers, batch_size, engine, scheduler, client)[0]


def run_campaigns(campaigns, workers=1, batch_size=None, engine='local', scheduler=None,
                  client=None):
    """Several campaigns (e.g. the points of a parameter sweep) as one pool of batches;
    returns one :class:`CampaignResult` per campaign (``wall`` is the whole pool's)."""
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
    t_start = time.perf_counter()
    if engine == 'dask':
        parts = _run_dask(args, workers, scheduler, client)
    elif workers == 1 or len(tasks) == 1:
        parts = list(map(run_chunk, *args))
    else:
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor
        ctx = multiprocessing.get_context('spawn')
        with ProcessPoolExecutor(min(workers, len(tasks)), mp_context=ctx) as pool:
            parts = list(pool.map(run_chunk, *args))
    wall = time.perf_counter() - t_start
    out = []
    for k, (c, bs) in enumerate(zip(campaigns, sizes)):
        mine = sorted((p for (kk, _, _), p in zip(tasks, parts) if kk == k),
                      key=lambda p: p[0])
        stats = {key: np.concatenate([p[1][key] for p in mine]) for key in mine[0][1]}
        out.append(CampaignResult(c, stats, wall, engine, workers, bs))
    return out


def _run_dask(args, workers, scheduler, client):
    from dask.distributed import Client, LocalCluster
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
        return client.gather(client.map(run_chunk, *args, pure=False))
    finally:
        for obj in own:
            obj.close()


PERCENTILES = (0, 5, 25, 50, 75, 95, 99, 100)


class CampaignResult:
    """Per-run statistics of a campaign (``stats``: arrays over the runs, in run order)
    and their distribution."""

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

    def format(self):
        c = self.campaign
        sm = self.summary()
        units = {'terminal_sigma': '[-]', 'terminal_omega': '[rad/s]',
                 'peak_torque': '[N m]', 'mean_torque': '[N m]', 'cap_time': '[s]',
                 'fft_time': '[s]', 'settle_time': '[s]'}
        lines = ['%s: %d runs, seed %d, %s' % (c.scenario.description, c.runs, c.seed,
                                               c.dispersion),
                 'engine %s, %d worker(s), batch %d: %.3f s wall (%.1f runs/s)'
                 % (self.engine, self.workers, self.batch_size, self.wall,
                    self.runs / self.wall if self.wall > 0 else math.inf),
                 '%-16s %8s' % ('metric', 'n') + ''.join('%11s' % ('p%d' % q)
                                                        for q in PERCENTILES)]
        for m in METRICS:
            n = int(np.isfinite(self.stats[m]).sum())
            lines.append('%-16s %8d' % (m + ' ' + units[m], n) + ''.join(
                '%11.3e' % x for x in self.percentiles(m)))
        t_from = min(c.scenario.controller.t_f, c.scenario.duration)
        lines.append('met tolerance (|ds| <= %g, |dw| <= %g rad/s from t = %g s on): '
                     '%.1f %% (%d/%d)' % (c.tolerance[0], c.tolerance[1], t_from,
                                          100.0 * sm['fraction_met'],
                                          int(self.stats['met'].sum()), self.runs))
        lines.append('mu cap: %s; diverged: %d' % (
            ', '.join('%s %d' % kv for kv in sm['cap_reasons'].items()), sm['diverged']))
        return '\n'.join(lines)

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
    vals = [float(x) for x in text.split(',')]
    if len(vals) == 1:
        vals *= 2
    if len(vals) != 2 or not all(v > 0.0 for v in vals):
        raise argparse.ArgumentTypeError('tolerance is S or S,W with numbers > 0')
    return tuple(vals)


def add_campaign_arguments(p):
    """Options shared by the montecarlo and sweep commands."""
    d = Dispersion()
    p.add_argument('--scenario', default='fig4_noise_fft', choices=sorted(scen_mod.SCENARIOS))
    p.add_argument('--seed', type=int, default=0, help='campaign seed (>= 0)')
    p.add_argument('--tolerance', type=_tolerance, default=(1e-4, 1e-3),
                   help='|delta sigma|[,|delta omega| rad/s] to meet from t_f on '
                        '(default 1e-4,1e-3)')
    p.add_argument('--attitude-std', type=float, default=d.attitude_std, help='[rad]')
    p.add_argument('--rate-std', type=float, default=d.rate_std, help='[rad/s]')
    p.add_argument('--inertia-std', type=float, default=d.inertia_std, help='[-] relative')
    p.add_argument('--disturbance-std', type=float, default=d.disturbance_std,
                   help='[N m]')
    p.add_argument('--same-noise', action='store_true',
                   help="every run uses the scenario's noise seed")
    p.add_argument('--duration', type=float, default=None, help='[s] simulated time')
    p.add_argument('--no-guard', action='store_true')
    p.add_argument('--workers', type=int, default=os.cpu_count() or 1)
    p.add_argument('--batch-size', type=int, default=None)
    p.add_argument('--engine', choices=('local', 'dask'), default='local')
    p.add_argument('--scheduler', default=None,
                   help='Dask scheduler address (engine dask), e.g. tcp://host:8786; '
                        'default: a LocalCluster of --workers processes')


def dispersion_from_args(a):
    return Dispersion(a.attitude_std, a.rate_std, a.inertia_std, a.disturbance_std,
                      not a.same_noise)


def main(argv=None):
    p = argparse.ArgumentParser(prog='python -m attitude_ftc.montecarlo', description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument('--runs', type=int, default=100)
    add_campaign_arguments(p)
    p.add_argument('--csv', default=None, help='write one row per run to this file')
    a = p.parse_args(argv)
    scn = scen_mod.get(a.scenario)
    if a.duration is not None:
        scn = scn.replace(duration=a.duration)
    camp = Campaign(scn, a.runs, a.seed, dispersion_from_args(a), a.tolerance,
                    not a.no_guard)
    try:
        res = run_campaign(camp, a.workers, a.batch_size, a.engine, a.scheduler)
    except ValueError as e:
        p.error(str(e))
    print(res.format())
    if a.csv:
        os.makedirs(os.path.dirname(os.path.abspath(a.csv)), exist_ok=True)
        print('per-run csv: %s' % res.to_csv(a.csv))
    return 0


if __name__ == '__main__':
    sys.exit(main())

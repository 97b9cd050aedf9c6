"""
The compiled batch step: the sampled loop for a batch, one run at a time, in numba.

:func:`attitude_ftc.simulate.closed_loop` for a batch, one run at a time inside a numba
kernel.

:func:`attitude_ftc.montecarlo.simulate_batch` runs a batch of the sampled loop either
through the core objects with numpy arrays as components (``kernel='numpy'``) or here
(``kernel='compiled'``): a loop over the samples in Python that, per sample, calls one
compiled function looping over the runs. Per run and sample it does what one sample of
``closed_loop`` does: the wire round trips of :mod:`attitude_ftc.quaternion`, the paper's
noise model (:class:`~attitude_ftc.sensors.NoiseModel`: its normals are drawn by the
model itself, per run from the run's generator), the controller's update, the statistics
of :mod:`attitude_ftc.montecarlo` reduced as the samples come (no history unless asked)
and the plant's RK4 step. The estimator, controller and statistics go run by run (their
libm ``tan`` and ``pow`` calls keep that loop scalar); the plant's step then goes in a
loop of its own over the state as (component, run) rows, which LLVM vectorizes (8 runs
per AVX-512 instruction, the same IEEE operations per lane).

What is compiled, and from where: every equation is the core's own float kernel compiled
by :func:`attitude_ftc.floatjit.float_kernel` from its one source (``law_t``,
``lyapunov_t``, ``tracking_errors_t``, ``compose_t``, ``from_rotation_vector_t``,
``wire_t``, ``RigidBody.step_t``, ``GainSchedule.evaluate``, ``saturate_t``), so a change
to a law or to the plant reaches the kernel by construction. What is written here a
second time is the controller's bookkeeping between those calls: the order of
:meth:`~attitude_ftc.control.FiniteTimeController.update_t` (hand-over latch, schedule,
first cap, input check, law, FFT detector feed, torque check, torque limit) and of the
noise model's ``measure_t``. That copy is kept honest by test/test_batch_equals_single.py
(every run of a compiled batch equals its single run bit for bit, on every scenario family
and controller option), and it refuses what it does not know: :func:`supports` accepts a
batch only if every field of the scenario and of the controller configuration is one it
implements or still has its default, and only the paper's noise model or perfect
measurements as the estimator; anything else runs through the numpy path, which calls the
core objects themselves.

The FFT heuristic: the kernel keeps each run's window in the detector's buffer and
decides, with running sums, which windows the detector's quiet-window bound
(:mod:`attitude_ftc.fft_cap`, with twice its margin) rules out; the others go to the
detector's own transform (:meth:`~attitude_ftc.fft_cap.FFTCapDetector.fires`, numpy's
rfft, the single run's), so a run fires exactly when its single run does.
"""
from collections import namedtuple
from dataclasses import fields
import math

import numpy as np

from . import control, dynamics, laws, mrp, quaternion, schedule
from .fft_cap import QUIET_MARGIN
from .floatjit import float_kernel
from .scenarios import Scenario

#: the fields of a Scenario / ControllerConfig the kernel implements (any other field must
#: keep its default, else the batch runs on the numpy path)
SCENARIO_FIELDS = ('name', 'description', 'controller', 'inertia', 'sigma0', 'omega0',
                   'disturbance', 'reference', 'attitude_std', 'rate_std', 'seed',
                   'duration', 'h', 'substeps', 'reference_inertia', 'inertia_mismatch')
CONTROLLER_FIELDS = ('t_f', 'lam', 'k', 'kappa', 'inertia', 'mode', 'mu_cap', 'fft_window',
                     'fft_split_hz', 'control_period', 'guard', 'guard_margin',
                     'guard_delay', 'torque_limit', 'pd_K', 'pd_P', 'pd_handover')

_Body = namedtuple('_Body', 'J_t Jinv_t')
_Gains = namedtuple('_Gains', laws.LawGains.__slots__)
_Schedule = namedtuple('_Schedule', schedule.GainSchedule.__slots__)
MODE_CODES = ('regulate', 'track', 'pd')


def _unknown(obj, known):
    return [f.name for f in fields(obj) if f.name not in known
            and getattr(obj, f.name) != f.default]


def supports(scns, estimators=None):
    """
    Return '' if the compiled kernel runs this batch, else why not (one line).

    See the module docstring: known scenario and controller fields, no per-run estimators.
    """
    if estimators is not None:
        return 'per-run estimators run on the numpy path'
    if not all(isinstance(s, Scenario) for s in scns):
        return 'not a Scenario'
    extra = _unknown(scns[0].controller, CONTROLLER_FIELDS)   # shared by the batch
    for s in scns:                                            # per run
        extra += _unknown(s, SCENARIO_FIELDS)
    if extra:
        return 'the compiled kernel does not implement %s' % ', '.join(sorted(set(extra)))
    return ''


def _kernels():
    """Return the compiled step (built on first use: numba is imported then)."""
    global _STEP
    if _STEP is None:
        _STEP = _build()
    return _STEP


_STEP = None


def _build():
    """Compile the core's kernels the step calls, then the step (numba's cache on disk)."""
    from .floatjit import _numba
    numba = _numba()
    for name, fn in (('law_t', laws.law_t), ('lyapunov_t', laws.lyapunov_t),
                     ('tracking_errors_t', laws.tracking_errors_t),
                     ('compose_t', mrp.compose_t), ('rotvec_t', mrp.from_rotation_vector_t),
                     ('wire_t', quaternion.wire_t), ('step_t', dynamics.RigidBody.step_t),
                     ('evaluate', schedule.GainSchedule.evaluate),
                     ('saturate_t', control.saturate_t)):
        globals()[name] = float_kernel(fn)
    globals()['norm'] = numba.njit(cache=True, inline='always')(_norm)
    globals()['plant_runs'] = numba.njit(cache=True, inline='always',
                                         error_model='numpy')(_plant_runs)
    globals()['plant'] = numba.njit(cache=True, error_model='numpy')(_plant)
    return numba.njit(cache=True, error_model='numpy')(_step)


# the compiled kernels _step calls, set by _build (numba takes globals as constants)
law_t = lyapunov_t = tracking_errors_t = compose_t = rotvec_t = wire_t = step_t = None
evaluate = saturate_t = norm = plant = plant_runs = None


def _plant(X, J, Ji, T, h, substeps):
    """
    Step every run's state X (6, N) by h under its held torque T (3, N); returns the finite.

    ``RigidBody.step_t`` per run, in place. With one RK4 step per period (the default) the
    loop body is straight-line code (the loop of :func:`_plant_runs` inlined with the
    constant 1), which LLVM vectorizes over the runs (SIMD lanes: the same IEEE operations
    per run, so the same bits as one run at a time).
    """
    if substeps == 1:
        return plant_runs(X, J, Ji, T, h, 1)
    return plant_runs(X, J, Ji, T, h, substeps)


def _plant_runs(X, J, Ji, T, h, substeps):
    """Step each run: the loop of :func:`_plant` over the runs."""
    s0, s1, s2, w0, w1, w2 = X[0], X[1], X[2], X[3], X[4], X[5]
    nfin = 0
    for j in range(X.shape[1]):
        s, w = step_t(_Body((J[0, j], J[1, j], J[2, j], J[3, j], J[4, j], J[5, j],
                             J[6, j], J[7, j], J[8, j]),
                            (Ji[0, j], Ji[1, j], Ji[2, j], Ji[3, j], Ji[4, j], Ji[5, j],
                             Ji[6, j], Ji[7, j], Ji[8, j])),
                      (s0[j], s1[j], s2[j]), (w0[j], w1[j], w2[j]),
                      (T[0, j], T[1, j], T[2, j]), h, substeps)
        s0[j], s1[j], s2[j] = s
        w0[j], w1[j], w2[j] = w
        nfin += math.isfinite(s[0] + s[1] + s[2] + w[0] + w[1] + w[2])
    return nfin


def _norm(v):
    """control._norm / montecarlo._norm: sqrt((v0^2 + v1^2) + v2^2)."""
    return math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])


def _step(i, n, h, substeps, tau, X, J, Ji, D, T, g, mode, pd_K, pd_P, sch, frozen,
          handover, pd_handover, kappa_tf, cap_time, cap_code, n_invalid, n_saturated,
          torque_limit, noisy, a_std, r_std, Z, kz, tracking, ref, truth_ref,
          fft_on, W, buf, cnt, sums, fired, s2, margin, cand, mu_now, tol_s, tol_w,
          last_bad, bad, peak, usum, last, record, H3, H1):
    """
    One sample of closed_loop for every run; returns (FFT candidates, finite runs).

    The state, inertias, disturbances and torques are (components, runs) arrays: X (6, N),
    J and Ji (9, N), D and T (3, N).
    """
    ncand = 0
    nfin = 0
    mode_name = MODE_CODES[mode]
    for j in range(X.shape[1]):
        sigma = (X[0, j], X[1, j], X[2, j])
        omega = (X[3, j], X[4, j], X[5, j])
        # -- estimator: the truth decoded, the noise model, decoded by the controller
        sm = wire_t(sigma)
        wm = omega
        if noisy:
            if a_std > 0.0:
                d_s = rotvec_t((a_std * Z[j, kz, 0], a_std * Z[j, kz, 1],
                                a_std * Z[j, kz, 2]))
                sm = compose_t(d_s, sm)
            if r_std > 0.0:
                wm = (wm[0] + r_std * Z[j, kz, 3], wm[1] + r_std * Z[j, kz, 4],
                      wm[2] + r_std * Z[j, kz, 5])
        sm = wire_t(sm)
        # -- controller (FiniteTimeController.update_t)
        pd = False
        if pd_handover:
            hj = handover[j]
            if hj != hj and (tau >= kappa_tf or cap_time[j, 1] == cap_time[j, 1]):
                handover[j] = tau
                hj = tau
            pd = hj == hj
        mu, mu_dot, code = evaluate(_Schedule(sch[0], sch[1], sch[2], sch[3], sch[4],
                                              frozen[j]), tau)
        mu_now[j] = mu
        if cap_code[j] == 0 and code != 0:
            cap_time[j, 0] = tau
            cap_code[j] = code
        tot = sm[0] + sm[1] + sm[2] + wm[0] + wm[1] + wm[2]
        if tracking:
            for v in ref:
                tot = tot + v[0] + v[1] + v[2]
        ok = math.isfinite(tot)
        u = (0.0, 0.0, 0.0)
        ds = (0.0, 0.0, 0.0)
        dw = (0.0, 0.0, 0.0)
        if not ok:
            n_invalid[j] += 1
        else:
            if tracking:
                u, ds, dw = law_t(g, 'pd' if pd else mode_name, pd_K, pd_P, sm, wm, ref,
                                  mu, mu_dot)
            else:
                u, ds, dw = law_t(g, 'pd' if pd else mode_name, pd_K, pd_P, sm, wm,
                                  None, mu, mu_dot)
            if fft_on and not fired[j]:
                # the detector's window and the quiet-window bound on running sums
                # (exact sums again every window): s = (sum x, sum x^2, sum d^2)
                value = norm(dw)
                c = cnt[j]
                p = c % W
                old = buf[j, p]
                prev = buf[j, (p - 1) % W]
                nxt = buf[j, (p + 1) % W]
                buf[j, p] = value
                cnt[j] = c + 1
                if p == W - 1:
                    s1 = 0.0
                    sq = 0.0
                    sd = 0.0
                    for q in range(W):
                        x = buf[j, q]
                        s1 += x
                        sq += x * x
                        e = x - buf[j, (q - 1) % W]
                        sd += e * e
                    sums[j, 0] = s1
                    sums[j, 1] = sq
                    sums[j, 2] = sd
                else:
                    sums[j, 0] += value - old
                    sums[j, 1] += value * value - old * old
                    sums[j, 2] += ((value - prev) * (value - prev)
                                   - (old - prev) * (old - prev)
                                   + (nxt - value) * (nxt - value)
                                   - (nxt - old) * (nxt - old))
                if c + 1 >= W:
                    e2 = sums[j, 1] - sums[j, 0] * sums[j, 0] / W
                    quiet = (e2 > 1e-8 * sums[j, 1]
                             and sums[j, 2] <= 2.0 * s2 * e2 * (1.0 - margin))
                    if not quiet:
                        cand[ncand] = j
                        ncand += 1
            tq = u[0] + u[1] + u[2]
            if not math.isfinite(tq):
                n_invalid[j] += 1
                u = (0.0, 0.0, 0.0)
        if torque_limit > 0.0:
            u, sat = saturate_t(u, torque_limit)
            if sat:
                n_saturated[j] += 1
        # -- what the record sees: the true errors and the torque
        if tracking:
            es, ew, _ = tracking_errors_t(sigma, omega, truth_ref[0], truth_ref[1])
        else:
            es = sigma
            ew = omega
        ns = norm(es)
        nw = norm(ew)
        nu = norm(u)
        if not ((ns <= tol_s) and (nw <= tol_w)):
            last_bad[j] = i
        if not (math.isfinite(ns) and math.isfinite(nw) and math.isfinite(nu)):
            bad[j] = True
        if nu > peak[j] or nu != nu:
            peak[j] = nu
        usum[j] += nu
        last[j, 0] = ns
        last[j, 1] = nw
        if record:
            for c3 in range(3):
                H3[0, j, i, c3] = sigma[c3]
                H3[1, j, i, c3] = omega[c3]
                H3[2, j, i, c3] = u[c3]
                H3[3, j, i, c3] = es[c3]
                H3[4, j, i, c3] = ew[c3]
                if tracking:
                    H3[5, j, i, c3] = truth_ref[0][c3]
            H1[0, j, i] = mu
            H1[1, j, i] = lyapunov_t(g, ds, dw, mu) if ok else math.nan
        # -- the torque the plant holds over the next period
        T[0, j] = u[0] + D[0, j]
        T[1, j] = u[1] + D[1, j]
        T[2, j] = u[2] + D[2, j]
    # -- plant: every run's RK4 step, in a loop of its own that the compiler vectorizes
    if i < n:
        nfin = plant(X, J, Ji, T, h, substeps)
    return ncand, nfin


def _col(values, runs):
    """Return the (k, runs) array of per-run components (floats or arrays over the runs)."""
    return np.ascontiguousarray(np.stack([np.broadcast_to(np.asarray(c, float), (runs,))
                                          for c in values]))


def run(scns, ctl, plant, d, sigma, omega, noise, reference, tolerance, record, progress):
    """
    Run the batch; returns (reduced statistics, histories or None), see montecarlo.

    ``ctl`` a batch :class:`~attitude_ftc.control.FiniteTimeController`, ``plant`` the
    batch :class:`~attitude_ftc.dynamics.RigidBody`, (``sigma``, ``omega``) the initial
    state components, ``noise`` a batch :class:`~attitude_ftc.sensors.NoiseModel` or None.
    """
    step = _kernels()
    s0 = scns[0]
    N = len(scns)
    h = s0.h
    n = int(round(s0.duration / h))
    c = ctl.config
    ctl.arm(0.0)                       # closed_loop's first update arms it at t = 0
    g = ctl.gains
    gains = _Gains(*(getattr(g, k) for k in laws.LawGains.__slots__))
    sc = ctl.schedule
    sch = (sc.t_f, sc.kappa, sc.mu_kappa, sc.t_kappa, sc.ceiling)
    frozen = np.full(N, math.inf)
    handover = np.full(N, math.nan)
    cap_time = np.full((N, 2), math.nan)     # [first cap, FFT fired]
    cap_code = np.zeros(N, np.int64)
    n_invalid = np.zeros(N, np.int64)
    n_saturated = np.zeros(N, np.int64)
    X = _col(tuple(sigma) + tuple(omega), N)
    J = _col(plant.J_t, N)
    Ji = _col(plant.Jinv_t, N)
    D = _col(d, N)
    T = np.zeros((3, N))
    det = ctl.fft
    fft_on = det is not None
    W = det.window if fft_on else 1
    buf = det.buf if fft_on else np.zeros((N, 1))
    cnt = np.zeros(N, np.int64)
    sums = np.zeros((N, 3))
    fired = det.fired if fft_on else np.zeros(N, bool)
    s2 = det._s2 if fft_on else 0.0
    cand = np.zeros(N, np.int64)
    mu_now = np.zeros(N)
    last_bad = np.full(N, -1, np.int64)
    bad = np.zeros(N, bool)
    peak = np.full(N, -math.inf)
    usum = np.zeros(N)
    last = np.full((N, 2), math.nan)
    tracking = reference is not None
    H3 = np.full((6 if record else 0, N, n + 1 if record else 0, 3), math.nan)
    H1 = np.full((2 if record else 0, N, n + 1 if record else 0), math.nan)
    noisy = noise is not None and not noise.perfect
    a_std = noise.attitude_std if noisy else 0.0
    r_std = noise.rate_std if noisy else 0.0
    chunk = noise.CHUNK if noisy else 1
    Z = np.zeros((N, 1, 6))
    Zbuf = np.empty((N, chunk, 6)) if noisy else None    # (runs, chunk, 6)
    zero3 = (0.0, 0.0, 0.0)
    ref = (zero3, zero3, zero3)
    truth_ref = (zero3, zero3)
    every = max(1, (n + 1) // 50)
    share = N * every / (n + 1)
    reported = 0
    mode = MODE_CODES.index(c.mode)
    i_end = n + 1
    for i in range(n + 1):
        t = i * h
        tau = t - ctl.t0
        if noisy and i % chunk == 0:
            Z = noise.normals(chunk, by_run=True, out=Zbuf)   # the model's draws
        if tracking:
            sd, wd, wdd = reference.state_t(t)
            ref = (quaternion.wire_t(sd), wd, wdd)
            truth_ref = (sd, wd)
        ncand, nfin = step(i, n, h, s0.substeps, tau, X, J, Ji, D, T, gains, mode, c.pd_K,
                           c.pd_P, sch, frozen, handover, c.pd_handover, c.kappa * c.t_f,
                           cap_time, cap_code, n_invalid, n_saturated, c.torque_limit,
                           noisy, a_std, r_std, Z, i % chunk, tracking, ref, truth_ref,
                           fft_on, W, buf, cnt, sums, fired, s2, 2.0 * QUIET_MARGIN, cand,
                           mu_now, float(tolerance[0]), float(tolerance[1]), last_bad, bad,
                           peak, usum, last, record, H3, H1)
        if ncand:
            fire = det.fires(cand[:ncand].copy())
            if fire.size:
                fired[fire] = True
                cap_time[fire, 1] = tau
                sel = fire[mu_now[fire] < frozen[fire]]
                frozen[sel] = mu_now[sel]
        if progress is not None and (i + 1) % every == 0:
            progress(share)
            reported += 1
        if i < n and nfin == 0:
            i_end = i + 1       # every run diverged: the rest is undefined (closed_loop)
            break
    if progress is not None:
        progress(N - reported * share)
    ctl.n_updates += i_end
    if i_end < n + 1:                        # samples after the stop: NaN, as closed_loop
        bad[:] = True
        last[:] = math.nan
        usum[:] = math.nan
    # the controller's per-run state, as its update_t would have left it
    ctl._cap_time = cap_time[:, 0].copy()
    ctl._cap_code = cap_code
    ctl._fft_time = cap_time[:, 1].copy()
    ctl._handover = handover
    ctl.n_invalid = n_invalid
    ctl.n_saturated = n_saturated
    if fft_on:
        sc.frozen = frozen
    reduced = {'last_bad': last_bad, 'bad': bad, 'peak': peak, 'usum': usum,
               'ns_last': last[:, 0], 'nw_last': last[:, 1], 'samples': n + 1}
    hist = None
    if record:
        hist = {'sigma': H3[0], 'omega': H3[1], 'u': H3[2], 'dsigma': H3[3],
                'domega': H3[4], 'mu': H1[0], 'V': H1[1]}
        if tracking:
            hist['sigma_d'] = H3[5]
    return reduced, hist


__all__ = ['CONTROLLER_FIELDS', 'MODE_CODES', 'SCENARIO_FIELDS', 'run', 'supports']

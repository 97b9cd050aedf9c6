"""
Monte Carlo throughput and memory: dispersed runs of the 30 s Fig. 4 (FFT) scenario.

Run from the repository root after ``. scripts/bootstrap``::

    python bench/bench_montecarlo.py [--runs 2000] [--old-runs 500] [--repeats 3]
        [--workers 2] [--campaigns 1000,10000,100000] [--no-dask]

One command measures, for the campaign ``Campaign(fig4_noise_fft, runs, seed 1)``:

1. runs/s per core in one process (``run_campaign(workers=1)``, batches of 500): the
   compiled kernel (``kernel='compiled'``), the numpy path (``kernel='numpy'``, the batch
   engine before the kernel: the core objects on arrays over the runs) and the single-run
   loop (``simulate_sampled`` per run), ``--repeats`` times each, interleaved so that every
   repeat of the new engine has an old-engine repeat beside it under the same load; wall
   and CPU time, the load average before each repeat, and new / old per repeat.
2. the local engine on ``--workers`` processes: wall time and runs/s per core.
3. campaigns of each size in ``--campaigns`` on a fresh Dask LocalCluster of ``--workers``
   single-threaded processes: wall time and the peak RSS of every worker (its
   ``ru_maxrss``), and for each the per-run statistics of its first 1000 runs against the
   local engine's campaign of 1000 (identical, ``np.array_equal``).

The first compiled batch of a process loads the kernel from numba's cache on disk (or
compiles it, about 10-40 s, once per machine and source version); it is timed apart.
Anchor: Basilisk's MonteCarlo controller ran 16 runs of its scenario in 12 s on 2
processes here, about 750 s per 1000.
"""
import argparse
import logging
import os
import resource
import sys
import time

# The repository first on sys.path (no install needed), so the imports below follow code
# (E402); the third-party ones sort after attitude_ftc in the google order.
sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), '..'))

from attitude_ftc import montecarlo as mc  # noqa: E402 (see above)
from attitude_ftc import scenarios as S  # noqa: E402 (see above)
from attitude_ftc.simulate import simulate_sampled  # noqa: E402 (see above)
from benchlib import header, loadavg, spread  # noqa: E402 (see above)
import numpy as np  # noqa: E402 (see above)

BASILISK_PER_RUN = 12.0 / 16       # s per run on 2 processes
PREFIX = 1000                      # runs compared between the Dask and the local engine


def _timed(fn):
    load = loadavg()
    w, c = time.perf_counter(), time.process_time()
    out = fn()
    return time.perf_counter() - w, time.process_time() - c, load, out


def _maxrss_mb():
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def _same(a, b, n=None):
    return all(np.array_equal(a.stats[k][:n], b.stats[k][:n], equal_nan=True)
               for k in b.stats)


def throughput(camp, old_runs, repeats):
    """Part 1: runs/s per core in this process, new vs old engine vs the single-run loop."""
    w, _, load, _ = _timed(lambda: mc.simulate_batch([camp.run_scenario(0)],
                                                     kernel='compiled'))
    print('\nfirst compiled batch in this process (numba import, kernel from its disk cache '
          'or compiled): %.2f s (load %s)' % (w, load))
    new_camp = camp.replace(kernel='compiled')
    old_camp = camp.replace(runs=old_runs, kernel='numpy')
    scns = [camp.run_scenario(i) for i in range(20)]
    rows = {'new': [], 'old': [], 'single': []}
    ref = None
    for r in range(repeats):
        w, c, load, res = _timed(lambda: mc.run_campaign(new_camp, workers=1))
        rows['new'].append((camp.runs / w, camp.runs / c, load))
        ref = res
        w, c, load, old = _timed(lambda: mc.run_campaign(old_camp, workers=1))
        rows['old'].append((old_runs / w, old_runs / c, load))
        if r == 0:
            assert _same(old, ref, old_runs), 'numpy path differs from the kernel'
        w, c, load, _ = _timed(lambda: [simulate_sampled(s) for s in scns])
        rows['single'].append((len(scns) / w, len(scns) / c, load))
    print('\n1. one process, batches of 500, runs/s per core (wall; cpu), repeats '
          'interleaved:')
    names = {'new': 'compiled kernel (%d runs)' % camp.runs,
             'old': 'numpy path, the engine before (%d runs)' % old_runs,
             'single': 'single-run loop, simulate_sampled (20 runs)'}
    for key, label in names.items():
        v = np.array([x[:2] for x in rows[key]])
        print('  %-46s wall %s' % (label, spread(v[:, 0], 'runs/s', fmt='%.0f')))
        print('  %-46s cpu  %s' % ('', spread(v[:, 1], 'runs/s', fmt='%.0f')))
        print('  %-46s load before each: %s' % ('', ' | '.join(x[2] for x in rows[key])))
    ratio = np.array([a[0] / b[0] for a, b in zip(rows['new'], rows['old'])])
    ratio_c = np.array([a[1] / b[1] for a, b in zip(rows['new'], rows['old'])])
    single = np.array([a[0] / b[0] for a, b in zip(rows['new'], rows['single'])])
    print('  new / old per repeat: wall %s; cpu %s'
          % (spread(ratio, 'x', fmt='%.1f'), spread(ratio_c, 'x', fmt='%.1f')))
    print('  new / single-run loop per repeat: wall %s' % spread(single, 'x', fmt='%.0f'))
    med = float(np.median([x[0] for x in rows['new']]))
    print('  target >= 1000 runs/s per core: %s (median %.0f)'
          % ('met' if med >= 1000 else 'MISSED', med))
    print('  fraction met tolerance %.3f; median terminal |sigma| %.3e, fft cap time p50 '
          '%.2f s' % (ref.fraction_met(), np.nanmedian(ref.stats['terminal_sigma']),
                      np.nanmedian(ref.stats['cap_time'])))
    return ref


def local_engine(camp, workers):
    """Part 2: the local engine on ``workers`` processes."""
    w, _, load, res = _timed(lambda: mc.run_campaign(camp, workers=workers))
    print('\n2. engine local, %d workers, %d runs, batch %d: %.2f s wall (load %s) -> %.0f '
          'runs/s, %.0f runs/s per core; Basilisk anchor %.0f s -> %.0fx'
          % (workers, camp.runs, res.batch_size, w, load, camp.runs / w,
             camp.runs / w / workers, BASILISK_PER_RUN * camp.runs,
             BASILISK_PER_RUN * camp.runs / w))
    return res


def dask_campaigns(base, sizes, workers, prefix_ref):
    """Part 3: Dask LocalCluster campaigns, wall time and peak RSS per worker."""
    from dask.distributed import Client, LocalCluster
    print('\n3. Dask LocalCluster, %d workers x 1 thread, batches of 500 (cluster start-up '
          'not counted):' % workers)
    for runs in sizes:
        with LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                          host='127.0.0.1', dashboard_address=None,
                          silence_logs=logging.ERROR) as cluster, \
                Client(cluster) as client:
            client.wait_for_workers(workers)
            client.run(lambda: mc.simulate_batch([base.run_scenario(0)], kernel='compiled'))
            rss0 = client.run(_maxrss_mb)
            camp = base.replace(runs=runs)
            w, _, load, res = _timed(lambda: mc.run_campaign(camp, engine='dask',
                                                             client=client))
            rss = client.run(_maxrss_mb)
        same = _same(res, prefix_ref, PREFIX)
        print('  %6d runs: %.1f s wall (load %s) -> %.0f runs/s per core; peak RSS per '
              'worker %s MB (after the warm-up batch: %s MB); first %d runs identical to '
              'the local engine: %s; fraction met %.4f'
              % (runs, w, load, runs / w / workers,
                 ' / '.join('%.0f' % v for v in rss.values()),
                 ' / '.join('%.0f' % v for v in rss0.values()), PREFIX, same,
                 res.fraction_met()))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    ap.add_argument('--runs', type=int, default=2000)
    ap.add_argument('--old-runs', type=int, default=500)
    ap.add_argument('--repeats', type=int, default=3)
    ap.add_argument('--workers', type=int, default=2)
    ap.add_argument('--seed', type=int, default=1)
    ap.add_argument('--campaigns', default='1000,10000,100000')
    ap.add_argument('--no-dask', action='store_true')
    a = ap.parse_args(argv)
    import dask
    import numba
    header(['dask %s' % dask.__version__, 'numba %s' % numba.__version__])
    camp = mc.Campaign(S.get('fig4_noise_fft'), a.runs, a.seed)
    print('campaign: %s, %g s at 100 Hz, seed %d, %s'
          % (camp.scenario.name, camp.scenario.duration, a.seed, camp.dispersion.describe()))
    throughput(camp, a.old_runs, a.repeats)
    local = local_engine(camp.replace(runs=max(PREFIX, 2000)), a.workers)
    if not a.no_dask:
        dask_campaigns(camp, [int(x) for x in a.campaigns.split(',')], a.workers, local)
    print('\nload average at the end: %s' % loadavg())


if __name__ == '__main__':
    main()

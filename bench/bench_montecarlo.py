"""
Monte Carlo throughput: 1000 dispersed runs of the 30 s Fig. 4 (FFT) scenario.

Run from the repository root after ``. scripts/bootstrap``::

    python bench/bench_montecarlo.py [--runs 1000] [--repeats 3] [--workers 2] [--no-dask]

Times ``run_campaign`` (the same as ``python -m attitude_ftc.montecarlo --scenario
fig4_noise_fft --runs 1000 --seed 1 --workers 2``) ``--repeats`` times, then the same campaign
on a Dask LocalCluster of ``--workers`` processes (loopback), and checks that both give
identical per-run statistics. For scale: the single-run loop (simulate_sampled, one
process) on 20 of the dispersed scenarios, and one in-process batch of 500.
Target: 1000 runs <= 30 s. Anchor: Basilisk's MonteCarlo controller ran 16 runs of its
scenario in 12 s on 2 processes here, about 750 s for 1000.
"""
import argparse
import os
import sys
import time

# The repository first on sys.path (no install needed), so the imports below follow code
# (E402); the third-party ones sort after attitude_ftc in the google order.
sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), '..'))

from attitude_ftc import montecarlo as mc  # noqa: E402 (see above)
from attitude_ftc import scenarios as S  # noqa: E402 (see above)
from attitude_ftc.simulate import simulate_sampled  # noqa: E402 (see above)
from benchlib import header, loadavg, repeat, spread  # noqa: E402 (see above)
import numpy as np  # noqa: E402 (see above)

BASILISK_PER_RUN = 12.0 / 16       # s per run on 2 processes


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    ap.add_argument('--runs', type=int, default=1000)
    ap.add_argument('--repeats', type=int, default=3)
    ap.add_argument('--workers', type=int, default=2)
    ap.add_argument('--seed', type=int, default=1)
    ap.add_argument('--no-dask', action='store_true')
    a = ap.parse_args(argv)
    import dask
    header(['dask %s' % dask.__version__])
    camp = mc.Campaign(S.get('fig4_noise_fft'), a.runs, a.seed)
    print('campaign: %s, %d runs x %g s at 100 Hz, seed %d, %s'
          % (camp.scenario.name, a.runs, camp.scenario.duration, a.seed, camp.dispersion))

    wall, cpu, res = repeat(lambda: mc.run_campaign(camp, workers=a.workers), a.repeats)
    med = float(np.median(wall))
    anchor = BASILISK_PER_RUN * a.runs
    print('\nengine local, %d workers, batch %d:' % (a.workers, res.batch_size))
    print('  wall  ' + spread(wall) + ' (parent cpu %s)' % spread(cpu))
    print('  %.1f runs/s; target %d runs <= 30 s: %s; Basilisk anchor %.0f s -> ratio %.0fx'
          % (a.runs / med, a.runs, 'met' if med * 1000 / a.runs <= 30 else 'MISSED', anchor,
             anchor / med))
    print('  fraction met tolerance %.3f; median terminal |sigma| %.3e, fft cap time p50 %.2f s'
          % (res.fraction_met(), np.nanmedian(res.stats['terminal_sigma']),
             np.nanmedian(res.stats['cap_time'])))

    if not a.no_dask:
        from dask.distributed import Client, LocalCluster
        t = time.perf_counter()
        with LocalCluster(n_workers=a.workers, threads_per_worker=1, processes=True,
                          host='127.0.0.1', dashboard_address=None) as cluster, \
                Client(cluster) as client:
            client.wait_for_workers(a.workers)
            t_up = time.perf_counter() - t
            d = mc.run_campaign(camp, engine='dask', client=client, workers=a.workers)
        same = all(np.array_equal(d.stats[k], res.stats[k], equal_nan=True)
                   for k in res.stats)
        print('\nengine dask, LocalCluster %d workers x 1 thread (start-up %.2f s, not '
              'counted): %.2f s wall; per-run statistics identical to local: %s'
              % (a.workers, t_up, d.wall, same))

    scns = [camp.run_scenario(i) for i in range(20)]
    w1, _, _ = repeat(lambda: [simulate_sampled(s) for s in scns], 1)
    per = w1[0] / len(scns)
    print('\nfor scale, one process:')
    print('  single-run loop (simulate_sampled): %.3f s per run -> %.0f s for %d runs'
          % (per, per * a.runs, a.runs))
    n_b = min(500, a.runs)
    t = time.perf_counter()
    mc.run_chunk(camp, 0, n_b)
    tb = time.perf_counter() - t
    print('  one batch of %d (simulate_batch): %.2f s -> %.2f ms per run, %.0fx the '
          'single-run loop' % (n_b, tb, tb / n_b * 1e3, per / (tb / n_b)))
    print('\nload average at the end: %s' % loadavg())


if __name__ == '__main__':
    main()

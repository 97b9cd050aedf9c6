"""
The Monte Carlo campaign on Dask gives exactly the local results.

A LocalCluster started here (loopback only), reached
through a Client and through its scheduler address (what a real cluster needs), gives
exactly the local results for the same seeds.
"""
from attitude_ftc import montecarlo as mc
from attitude_ftc import scenarios as S
import distributed  # dask[distributed]: requirements.txt, installed by scripts/bootstrap
import numpy as np
import pytest


@pytest.mark.slow
def test_dask_campaign_equals_local_run():
    camp = mc.Campaign(S.get('fig4_noise_fft').replace(duration=13.0), 6, seed=21)
    local = mc.run_campaign(camp, workers=1, batch_size=6)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  host='127.0.0.1', dashboard_address=None) as cluster, \
            distributed.Client(cluster) as client:
        via_client = mc.run_campaign(camp, engine='dask', client=client, batch_size=2)
        via_address = mc.run_campaign(camp, engine='dask',
                                      scheduler=cluster.scheduler_address, batch_size=4)
        assert len(client.scheduler_info()['workers']) == 2
    for res in (via_client, via_address):
        assert res.engine == 'dask'
        for key in local.stats:
            assert np.array_equal(res.stats[key], local.stats[key], equal_nan=True), key
    assert np.isfinite(local.stats['fft_time']).all()


@pytest.mark.slow
def test_dask_campaign_prefix_equals_local_campaign():
    """Run i depends on (seed, i) only: a longer Dask campaign's first runs are the local ones."""
    base = S.get('fig4_noise_fft').replace(duration=13.0)
    local = mc.run_campaign(mc.Campaign(base, 5, seed=22), workers=1)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  host='127.0.0.1', dashboard_address=None) as cluster, \
            distributed.Client(cluster) as client:
        big = mc.run_campaign(mc.Campaign(base, 12, seed=22), engine='dask', client=client,
                              batch_size=3)
    for key in local.stats:
        assert np.array_equal(big.stats[key][:5], local.stats[key], equal_nan=True), key

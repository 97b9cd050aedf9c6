"""Parameter sweep example: grid order, CSV and heat-map PNG, rows from the campaigns."""
import csv

from attitude_ftc import montecarlo as mc
from attitude_ftc import scenarios as S
from attitude_ftc import sweep
import matplotlib
import matplotlib.image
import numpy as np


def test_grid_campaigns_order_and_common_draws():
    camps = sweep.grid_campaigns(S.get('fig4_noise_fkm'), [20.0, 30.0], [1.0], [0.8, 0.9], 3, 7,
                                 mc.Dispersion(), (1e-4, 1e-3), duration_factor=0.5)
    got = [(c.scenario.controller.t_f, c.scenario.controller.kappa, c.scenario.duration)
           for c in camps]
    assert got == [(20.0, 0.8, 10.0), (20.0, 0.9, 10.0), (30.0, 0.8, 15.0), (30.0, 0.9, 15.0)]
    # common random numbers: run i has the same dispersion at every grid point
    assert camps[0].run_scenario(2).omega0 == camps[3].run_scenario(2).omega0
    assert camps[0].run_scenario(2).seed == camps[3].run_scenario(2).seed


def check_heat_maps(path, rows):
    """
    Check the heat maps of a sweep's PNG against its CSV.

    The PNG of a sweep over two k values (one t_f, one kappa): two heat maps, one
    above the other (terminal |delta sigma|, then peak |u|), k growing upwards. Each map
    spans its own value range, so one cell is viridis' lowest colour and the other its
    highest; the highest is the cell of the larger value in the CSV.
    """
    img = np.asarray(matplotlib.image.imread(str(path)))
    assert img.ndim == 3 and img.shape[0] > 100 and img.shape[1] > 100, img.shape
    rgb = np.round(img[..., :3] * 255).astype(int)
    half = rgb.shape[0] // 2
    for part, key in ((rgb[:half], 'terminal_sigma_p50'), (rgb[half:], 'peak_torque_p50')):
        y = {}
        for end in (0.0, 1.0):
            colour = np.round(np.array(matplotlib.colormaps['viridis'](end)[:3]) * 255)
            mask = np.all(np.abs(part - colour) <= 1, axis=-1)
            assert mask.mean() > 0.05, (key, end, mask.mean())     # a cell, not a speck
            y[end] = np.nonzero(mask)[0].mean()
        k2_larger = float(rows[1][key]) > float(rows[0][key])        # rows: k = 1, 2
        assert (y[1.0] < y[0.0]) == k2_larger, (key, y)              # image rows grow down


def test_sweep_command_writes_csv_and_png(tmp_path, capsys):
    assert sweep.main(['--t-f', '2', '--k', '1,2', '--kappa', '0.8', '--runs', '2',
                       '--workers', '1', '--seed', '3', '--out', str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert '2 grid points x 2 runs' in out
    rows = list(csv.DictReader(open(tmp_path / 'sweep_fig4_noise_fkm.csv')))
    assert [(float(r['k']), float(r['kappa'])) for r in rows] == [(1.0, 0.8), (2.0, 0.8)]
    png = tmp_path / 'sweep_fig4_noise_fkm.png'
    assert png.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    check_heat_maps(png, rows)
    # a row is the campaign's own statistics
    camp = sweep.grid_campaigns(S.get('fig4_noise_fkm'), [2.0], [2.0], [0.8], 2, 3,
                                mc.Dispersion(), (1e-4, 1e-3))[0]
    res = mc.run_campaign(camp)
    assert float(rows[1]['peak_torque_p50']) == float(
        '%.10g' % np.percentile(res.stats['peak_torque'], 50))

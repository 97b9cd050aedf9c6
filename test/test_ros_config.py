"""
config/*.yaml: the scenarios' values, loaded unchanged into sim and each node.

config/*.yaml carry the scenarios of attitude_ftc.scenarios (the paper's values) and
load into the ``sim`` process and into each separate node unchanged.
"""
import math
from pathlib import Path

from attitude_ftc.nodes import defaults
from attitude_ftc.nodes.sim import NODE_CLASSES
from attitude_ftc.scenarios import SCENARIOS
import numpy as np
import pytest
import yaml

pytestmark = pytest.mark.ros

CONFIG = Path(__file__).resolve().parents[1] / 'config'


def _load(name):
    return yaml.safe_load((CONFIG / (name + '.yaml')).read_text())


def _plain(v):
    return list(v) if isinstance(v, tuple) else v


def test_every_scenario_has_a_config_file():
    assert sorted(defaults.CONFIG_FILES) == sorted(SCENARIOS)
    assert sorted(p.stem for p in CONFIG.glob('*.yaml')) == sorted(defaults.CONFIG_FILES)


@pytest.mark.parametrize('name', sorted(defaults.CONFIG_FILES))
def test_config_equals_scenario(name):
    """The YAML equals the scenario: every value the core scenario defines, and nothing else."""
    scen = SCENARIOS[name]
    data = _load(name)
    assert sorted(data) == ['/controller', '/estimator', '/plant', '/reference']
    want = defaults.scenario_params(scen)
    for node, params in want.items():
        got = data['/' + node]['ros__parameters']
        assert got == {k: _plain(v) for k, v in params.items()}, node
    # the generated text is up to date (python -m attitude_ftc.nodes.defaults config)
    assert (CONFIG / (name + '.yaml')).read_text() == defaults.params_file_text(name)


PAPER_FIGURES = sorted(n for n in defaults.CONFIG_FILES if n.startswith('fig'))


@pytest.mark.parametrize('name', PAPER_FIGURES)
def test_config_carries_the_papers_values(name):
    """Independent of the scenario module: the numbers printed in the paper."""
    data = _load(name)
    plant = data['/plant']['ros__parameters']
    ctl = data['/controller']['ros__parameters']
    J = [95.0, -0.69, 0.18, -0.69, 190.0, 0.12, 0.18, 0.12, 142.5]      # Eq. 53
    assert plant['inertia'] == J and ctl['inertia'] == J
    e = np.ones(3) / math.sqrt(3.0)                                    # psi = pi about e
    np.testing.assert_allclose(plant['sigma0'], e * math.tan(math.pi / 4.0), rtol=1e-15)
    assert plant['omega0'] == [-0.03, 0.04, -0.05]
    assert ctl['t_f'] == 30.0
    assert plant['control_period'] == 0.01 and ctl['control_period'] == 0.01
    for node in ('/plant', '/estimator', '/controller', '/reference'):
        p = data[node]['ros__parameters']
        assert p['use_sim_time'] is True and p['lockstep'] is True
    est = data['/estimator']['ros__parameters']
    if name.startswith('fig4'):
        assert est['attitude_noise_std'] == 9.7e-6 and est['rate_noise_std'] == 0.002
        assert est['rate_hz'] == 100.0
        if name.endswith('fkm'):
            assert ctl['kappa'] == 0.85 and ctl['mu_cap'] == 'kappa'
        else:
            assert ctl['mu_cap'] == 'fft'
            assert ctl['fft_window'] == 256 and ctl['fft_split_hz'] == 10.0
    else:
        assert est['attitude_noise_std'] == 0.0 and est['rate_noise_std'] == 0.0
        assert ctl['kappa'] == 0.995
    if name == 'fig2_disturbance':
        assert plant['disturbance'] == [1.0, 1.0, 1.0] and ctl['lambda'] == 8.0
    else:
        assert plant['disturbance'] == [0.0, 0.0, 0.0]
    ref = data['/reference']['ros__parameters']
    if name == 'fig3_tracking':
        assert ctl['mode'] == 'track' and ref['hold'] is False
        np.testing.assert_allclose(ref['sigma_d0'], -e, rtol=1e-15)
        assert ref['omega_d0'] == [0.01, 0.01, 0.01]
    else:
        assert ctl['mode'] == 'regulate'


def test_rw_slew_config_carries_the_wheels_data_sheet_values():
    """
    Independent of the scenario module: rw_slew's spacecraft, wheels and maneuver.

    The paper's J and sigma(0) at rest; four HR16-class wheels (Honeywell HR16 data
    sheet: 0.2 N m motor torque, 6000 rpm, 50 N m s at that speed) in the pyramid whose
    axes are the cube's diagonals (G G^T = 4/3 I); the same wheels on the plant and the
    controller; the controller tracks the reference's slew, whose time is t_f.
    """
    data = _load('rw_slew')
    plant = data['/plant']['ros__parameters']
    ctl = data['/controller']['ros__parameters']
    ref = data['/reference']['ros__parameters']
    J = [95.0, -0.69, 0.18, -0.69, 190.0, 0.12, 0.18, 0.12, 142.5]      # Eq. 53
    assert plant['inertia'] == J and ctl['inertia'] == J
    e = np.ones(3) / math.sqrt(3.0)
    np.testing.assert_allclose(plant['sigma0'], e, rtol=1e-15)
    assert plant['omega0'] == [0.0, 0.0, 0.0]
    G = np.array(plant['wheel_axes']).reshape(4, 3).T
    np.testing.assert_allclose(G @ G.T, 4.0 / 3.0 * np.eye(3), atol=1e-15)
    np.testing.assert_allclose(np.abs(G), 1.0 / math.sqrt(3.0), rtol=1e-15)
    assert plant['wheel_max_torque'] == 0.2
    rpm = plant['wheel_max_speed'] * 60.0 / (2.0 * math.pi)
    assert rpm == pytest.approx(6000.0, rel=1e-15)
    assert plant['wheel_inertia'] * plant['wheel_max_speed'] == pytest.approx(50.0, rel=1e-15)
    assert plant['wheel_friction'] == 0.0
    for key in ('wheel_axes', 'wheel_inertia', 'wheel_max_torque', 'wheel_max_speed'):
        assert ctl[key] == plant[key], key
    assert ctl['mode'] == 'track' and ctl['torque_limit'] == 0.0
    assert ref['slew_time'] == ctl['t_f'] > 0.0 and ref['hold'] is False
    assert ref['sigma_d0'] == plant['sigma0']
    assert plant['duration'] >= ctl['t_f'] + 5.0


@pytest.mark.parametrize('name', sorted(defaults.CONFIG_FILES))
def test_config_loads_into_sim_and_separate_nodes(ros, name):
    """
    The params file loads into sim and into each separate node unchanged.

    `sim --ros-args --params-file` (all nodes, one context) and each node on its own
    (its own context, as a separate process would) read every value of the file.
    """
    path = str(CONFIG / (name + '.yaml'))
    data = _load(name)
    ctx = ros.context(['--ros-args', '--params-file', path])
    ex = ros.executor(ctx)
    together = [ros.add(ex, cls(context=ctx)) for cls in NODE_CLASSES]
    for cls, node_in_sim in zip(NODE_CLASSES, together):
        ctx1 = ros.context(['--ros-args', '--params-file', path])
        alone = ros.add(ros.executor(ctx1), cls(context=ctx1))
        for node in (node_in_sim, alone):
            want = data['/' + node.get_name()]['ros__parameters']
            for key, value in want.items():
                got = node.get_parameter(key).value
                assert _plain(list(got) if not isinstance(got, (bool, int, float, str))
                              else got) == value, (node.get_name(), key)


def test_every_parameter_is_documented():
    """
    Check every node executable and parameter is in docs/REFERENCE.md.

    Every node executable of setup.py is in the generator's NODE_MODULES and every
    parameter of each in its section (test_reference_doc.py checks that the file is the
    generator's output).
    """
    import re

    from attitude_ftc.nodes import reference_doc
    root = Path(__file__).resolve().parents[1]
    scripts = re.findall(r"'(\w+) = attitude_ftc\.nodes\.(\w+):main'",
                         (root / 'setup.py').read_text())
    listed = {(mod, exe) for mod, _, exe in reference_doc.NODE_MODULES}
    assert {(mod, exe) for exe, mod in scripts if exe != 'sim'} <= listed
    doc = (root / 'docs' / 'REFERENCE.md').read_text()
    for mod, _, exe in reference_doc.NODE_MODULES:
        section = doc.split('\n## /%s\n' % exe)[1].split('\n## /')[0]
        for s in reference_doc.node_specs(reference_doc.node_module(mod)):
            assert '| `%s` |' % s.name in section, (exe, s.name)


def test_rolling_stats_nearest_rank_over_the_window():
    """
    The /diagnostics timing figures are nearest-rank statistics over the window.

    The /diagnostics timing figures: nearest-rank p50 / p99 and max of the last n
    samples (ns in, ms out).
    """
    from attitude_ftc.nodes.diagnostics import RollingStats
    st = RollingStats(n=100)
    assert st.values('x') == {}
    for ns in range(1, 201):            # only 101..200 stay in the window
        st.add(ns * 1_000_000)
    assert len(st) == 100 and st.count == 200
    assert st.values('x') == {'x_p50_ms': 150.0, 'x_p99_ms': 199.0, 'x_max_ms': 200.0}

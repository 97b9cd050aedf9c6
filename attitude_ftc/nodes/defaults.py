"""
ROS parameters of each node for a core scenario (the single source of config/*.yaml).

``scenario_params(SCENARIOS[name])`` maps a :class:`attitude_ftc.scenarios.Scenario` to
``{'plant': {...}, 'estimator': {...}, 'controller': {...}, 'reference': {...}}``: the
parameters (ROS names, plain Python values) that make the ROS loop run exactly that
scenario in lockstep. The nodes' defaults are the Fig. 1 scenario (``DEFAULTS``), so bare
``ros2 run attitude_ftc <node>`` processes reproduce Fig. 1.

``python -m attitude_ftc.nodes.defaults [--check] [DIR]`` writes (or checks) the params
files config/<file>.yaml from the scenarios; test_ros_config checks that they agree.
"""
import sys

import numpy as np

from ..scenarios import SCENARIOS

# scenario name (= config/<name>.yaml) -> the one-line description written in its header.
CONFIG_FILES = {
    'fig1_regulation': 'Fig. 1: set-point regulation to the origin, perfect measurements, '
                       'kappa = 0.995',
    'fig2_disturbance': 'Fig. 2: regulation with the constant disturbance d = [1, 1, 1] N m, '
                        'lambda = 8, kappa = 0.995',
    'fig3_tracking': 'Fig. 3: tracking the torque-free tumbling reference of Eq. 54, perfect '
                     'measurements, kappa = 0.995',
    'fig4_noise_fkm': 'Fig. 4 (blue): noisy star tracker / gyro at 100 Hz, mu capped at the '
                      'fixed kappa = 0.85 (FKM)',
    'fig4_noise_fft': 'Fig. 4 (red): noisy star tracker / gyro at 100 Hz, mu capped by the '
                      'FFT heuristic (256 samples, 10 Hz)',
}

NODES = ('plant', 'estimator', 'controller', 'reference')

# Wall-clock seconds the plant waits for cmd/torque before publishing the state again.
TORQUE_TIMEOUT = 0.5
# Controller: an estimate older than this (s, node clock) is stale (0 disables).
STALE_TIMEOUT = 0.5


def _vec(v, n=3):
    if v is None:
        return tuple([0.0] * n)
    a = np.asarray(v, dtype=float).reshape(-1)
    if a.size != n:
        raise ValueError('expected %d values, got %r' % (n, v))
    return tuple(float(x) for x in a)


def _noise(sc):
    """(attitude_std, rate_std, seed) of the scenario's measurement model."""
    return float(sc.attitude_std), float(sc.rate_std), int(sc.seed)


def _reference(sc):
    """(sigma_d0, omega_d0, hold) of the scenario's reference."""
    if sc.reference is None:
        return (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), True
    s, w = sc.reference
    return _vec(s), _vec(w), False


def controller_params(cfg):
    """ROS parameters of a ControllerConfig (the core's field ``lam`` is ``lambda``)."""
    return {
        't_f': float(cfg.t_f),
        'lambda': float(cfg.lam),
        'k': float(cfg.k),
        'kappa': float(cfg.kappa),
        'inertia': _vec(cfg.inertia, 9),
        'mode': str(cfg.mode),
        'mu_cap': str(cfg.mu_cap),
        'fft_window': int(cfg.fft_window),
        'fft_split_hz': float(cfg.fft_split_hz),
        'control_period': float(cfg.control_period),
        'guard': bool(cfg.guard),
        'guard_margin': float(cfg.guard_margin),
        'torque_limit': float(cfg.torque_limit),
        'pd_K': float(cfg.pd_K),
        'pd_P': float(cfg.pd_P),
        'disturbance_observer': bool(cfg.disturbance_observer),
        'observer_bandwidth': float(cfg.observer_bandwidth),
    }


def scenario_params(sc, lockstep=True):
    """Per-node ROS parameters (dicts) that run scenario ``sc`` on the ROS loop."""
    h = float(sc.h)
    att_std, rate_std, seed = _noise(sc)
    sigma_d0, omega_d0, hold = _reference(sc)
    common = {'use_sim_time': bool(lockstep), 'lockstep': bool(lockstep)}
    plant = dict(common, **{
        'inertia': _vec(sc.plant_inertia, 9),
        'sigma0': _vec(sc.sigma0),
        'omega0': _vec(sc.omega0),
        'disturbance': _vec(sc.disturbance),
        'substeps': int(sc.substeps),
        'control_period': h,
        'torque_timeout': TORQUE_TIMEOUT,
        'duration': float(sc.duration),
    })
    estimator = dict(common, **{
        'mode': 'noise',
        'rate_hz': 1.0 / h,
        'attitude_noise_std': att_std,
        'rate_noise_std': rate_std,
        'seed': seed,
    })
    # as simulate.simulate_sampled runs it: the loop's period, the sampled-data guard on
    controller = dict(common, **controller_params(
        sc.controller.replace(control_period=h, guard=True)))
    controller['stale_timeout'] = STALE_TIMEOUT
    reference = dict(common, **{
        'inertia': _vec(sc.reference_body_inertia, 9),
        'sigma_d0': sigma_d0,
        'omega_d0': omega_d0,
        'hold': hold,
        'control_period': h,
        'substeps': int(sc.substeps),
    })
    return {'plant': plant, 'estimator': estimator, 'controller': controller,
            'reference': reference}


def _without(d, *keys):
    return {k: v for k, v in d.items() if k not in keys}


# Node defaults: the Fig. 1 scenario, lockstep (use_sim_time is rclpy's own parameter).
DEFAULTS = {n: _without(p, 'use_sim_time')
            for n, p in scenario_params(SCENARIOS['fig1_regulation']).items()}


# -- params files -------------------------------------------------------------------------

def params_file_data(sc, lockstep=True):
    """{'/plant': {'ros__parameters': {...}}, ...} with YAML-friendly lists."""
    out = {}
    for node, p in scenario_params(sc, lockstep).items():
        out['/' + node] = {'ros__parameters': {
            k: list(v) if isinstance(v, tuple) else v for k, v in sorted(p.items())}}
    return out


def params_file_text(name):
    import yaml
    scen, title = name, CONFIG_FILES[name]
    header = ('# %s\n'
              '# Generated from attitude_ftc.scenarios.SCENARIOS[%r] by\n'
              '#   python -m attitude_ftc.nodes.defaults config\n'
              '# Load with:  ros2 run attitude_ftc sim --ros-args --params-file <this file>\n'
              '# or pass it to each of plant, estimator, controller, reference.\n'
              '# Lockstep sim time (plant publishes /clock); units in docs/REFERENCE.md.\n'
              % (title, scen))

    class Dumper(yaml.SafeDumper):
        pass

    Dumper.add_representer(list, lambda d, v: d.represent_sequence(
        'tag:yaml.org,2002:seq', v, flow_style=True))
    body = yaml.dump(params_file_data(SCENARIOS[scen]), Dumper=Dumper, sort_keys=False,
                     default_flow_style=False, width=100)
    return header + body


def main(argv=None):
    import os
    argv = list(sys.argv[1:] if argv is None else argv)
    check = '--check' in argv
    argv = [a for a in argv if a != '--check']
    out_dir = argv[0] if argv else 'config'
    bad = 0
    for name in CONFIG_FILES:
        path = os.path.join(out_dir, name + '.yaml')
        text = params_file_text(name)
        if check:
            with open(path) as f:
                if f.read() != text:
                    print('out of date: %s' % path)
                    bad += 1
        else:
            with open(path, 'w') as f:
                f.write(text)
            print('wrote %s' % path)
    return 1 if bad else 0


if __name__ == '__main__':
    sys.exit(main())

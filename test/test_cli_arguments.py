"""
Every command line's bad arguments, as a user sees them.

Exit status 2, one line on
stderr naming the option and what it takes, nothing on stdout (the work never started),
no traceback. Every case runs in this process through the tool's main(argv); the marked
ones (at least one per tool and kind of check) also as a separate process, the way a
user starts it. And the scenario names: exactly those of scenarios.SCENARIOS, accepted by
every tool and its params files, listed by every --help, the old short names rejected.
"""
import importlib.util
import os
from pathlib import Path
import subprocess
import sys

from attitude_ftc import montecarlo, simulate, sweep
from attitude_ftc.scenarios import SCENARIOS
import pytest

ROOT = Path(__file__).resolve().parents[1]
NAMES = sorted(SCENARIOS)
OLD_NAMES = ('fig1', 'fig2', 'fig3', 'fig4', 'fig4_fft', 'fig4_fkm', 'FIG1_REGULATION',
             'fig1_regulation.yaml')

SIM = ('-m', 'attitude_ftc.simulate')
MC = ('-m', 'attitude_ftc.montecarlo')
SWEEP = ('-m', 'attitude_ftc.sweep')
TABLE = (str(ROOT / 'bench' / 'paper_table.py'),)
P = 'process'       # also run as a separate process

# (command, arguments, what the one line must say[, P]); FILE is a regular file, so a
# path under it can be made by nobody (root included), DIR a directory
BAD = [
    (SIM, ['--duration', '-5'], '--duration: expected a finite number in (0, 3600] [s]', P),
    (SIM, ['--duration', '0'], '--duration'),
    (SIM, ['--duration', 'nan'], '--duration'),
    (SIM, ['--duration', '1e9'], '--duration'),
    (SIM, ['--duration', '0.004', '--continuous'],
     '--duration 0.004 s is shorter than one control period (h = 0.01 s)'),
    (SIM, ['--seed', '-1'], '--seed: expected an integer >= 0'),
    (SIM, ['--times', '1,,2'], '--times'),
    (SIM, ['--times', '40'], '--times 40 is after the end of the run (t = 30 s)'),
    (SIM, ['--out', 'FILE/sub'], '--out: cannot write to directory', P),
    (SIM, ['--scenario', 'fig1'], "unknown scenario 'fig1'; choose from " + ', '.join(NAMES), P),
    (SIM, ['--compare', 'fig4_fft'], "unknown scenario 'fig4_fft'"),
    (SIM, ['--bogus'], 'unrecognized arguments: --bogus'),
    (MC, ['--runs', '0'], '--runs: expected an integer >= 1', P),
    (MC, ['--runs', '2.5'], '--runs'),
    (MC, ['--workers', '0'], '--workers: expected an integer >= 1', P),
    (MC, ['--batch-size', '0'], '--batch-size'),
    (MC, ['--rate-std', '-1'], '--rate-std: expected a finite number >= 0', P),
    (MC, ['--attitude-std', 'inf'], '--attitude-std'),
    (MC, ['--disturbance-std', '-0.1'], '--disturbance-std'),
    (MC, ['--inertia-std', '0.3'], '--inertia-std: expected a finite number in [0, 0.3)'),
    (MC, ['--tolerance', 'a'], '--tolerance'),
    (MC, ['--tolerance', '1,2,3'], '--tolerance'),
    (MC, ['--tolerance', '0'], '--tolerance'),
    (MC, ['--seed', '-3'], '--seed'),
    (MC, ['--duration', '-1'], '--duration'),
    (MC, ['--duration', '0.001'], 'shorter than one control period'),
    (MC, ['--engine', 'spark'], '--engine'),
    (MC, ['--scheduler', 'tcp://127.0.0.1:1'], '--scheduler needs --engine dask'),
    (MC, ['--csv', 'FILE/runs.csv'], '--csv: cannot write to directory', P),
    (MC, ['--csv', 'DIR'], 'is a directory, not a file'),
    (MC, ['--scenario', 'fig4_fft'], "unknown scenario 'fig4_fft'", P),
    (SWEEP, ['--t-f', '1,,2'], '--t-f: expected comma-separated numbers, each > 0', P),
    (SWEEP, ['--t-f', '-1'], '--t-f'),
    (SWEEP, ['--t-f', '4000'], 'longer than 3600 s'),
    (SWEEP, ['--t-f', '0.001'], 'shorter than one control period'),
    (SWEEP, ['--k', 'x'], '--k'),
    (SWEEP, ['--k', '1,1'], 'a value is given twice'),
    (SWEEP, ['--kappa', '1'], '--kappa: expected comma-separated numbers, each in (0, 1)'),
    (SWEEP, ['--kappa', '0.8,nan'], '--kappa'),
    (SWEEP, ['--runs', '0'], '--runs'),
    (SWEEP, ['--duration-factor', '0'], '--duration-factor'),
    (SWEEP, ['--duration', '3'], '--duration does not apply to a sweep'),
    (SWEEP, ['--workers', '-2'], '--workers'),
    (SWEEP, ['--out', 'FILE/sub'], '--out: cannot write to directory', P),
    (SWEEP, ['--scenario', 'fig4_fkm'], "unknown scenario 'fig4_fkm'", P),
    (TABLE, ['--seeds', '0'], '--seeds: expected an integer in [1, 1000]', P),
    (TABLE, ['--seeds', 'x'], '--seeds'),
]


def _env():
    env = dict(os.environ)
    env['PYTHONPATH'] = os.pathsep.join([str(ROOT)] + [p for p in env.get(
        'PYTHONPATH', '').split(os.pathsep) if p])
    return env


def _paper_table():
    spec = importlib.util.spec_from_file_location('paper_table', TABLE[0])
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


MAINS = {SIM: simulate.main, MC: montecarlo.main, SWEEP: sweep.main}


def _args(args, d):
    return [str(d / a) if a.split('/')[0] in ('FILE', 'DIR') else a for a in args]


@pytest.fixture(scope='module')
def workdir(tmp_path_factory):
    d = tmp_path_factory.mktemp('cli')
    (d / 'FILE').write_text('a regular file\n')
    (d / 'DIR').mkdir()
    return d


@pytest.fixture(scope='module')
def process_runs(workdir):
    """Run the marked command lines, all started at once, each a separate process."""
    procs = {}
    for k, (cmd, args, _, *mark) in enumerate(BAD):
        if mark:
            procs[k] = subprocess.Popen(
                [sys.executable, *cmd, *_args(args, workdir)], cwd=workdir, env=_env(),
                stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                text=True)
    return {k: p.communicate(timeout=120) + (p.returncode,) for k, p in procs.items()}


def _check(cmd, says, stdout, stderr, rc):
    assert rc == 2, (rc, stderr)
    assert stdout == ''                      # nothing ran before the check
    lines = stderr.splitlines()
    assert len(lines) == 1, stderr
    assert 'Traceback' not in stderr
    prog = 'bench/paper_table.py' if cmd == TABLE else 'python %s %s' % cmd
    assert lines[0].startswith(prog + ': error: '), lines[0]
    assert says in lines[0], lines[0]
    assert lines[0].endswith(' (see --help)')


def _id(case):
    return '%s %s' % (case[0][-1].split('.')[-1].replace('/', '_'), ' '.join(case[1]))


@pytest.mark.parametrize('k', range(len(BAD)), ids=[_id(c) for c in BAD])
def test_bad_arguments_exit_2_with_one_line(workdir, monkeypatch, capsys, k):
    cmd, args, says = BAD[k][:3]
    monkeypatch.chdir(workdir)
    main = MAINS[cmd] if cmd in MAINS else _paper_table().main
    with pytest.raises(SystemExit) as e:
        main(_args(args, workdir))
    out, err = capsys.readouterr()
    _check(cmd, says, out, err, e.value.code)


@pytest.mark.parametrize('k', [k for k, c in enumerate(BAD) if len(c) > 3],
                         ids=[_id(c) for c in BAD if len(c) > 3])
def test_bad_arguments_as_a_user_sees_them(process_runs, k):
    _check(BAD[k][0], BAD[k][2], *process_runs[k])


@pytest.mark.parametrize('build', [simulate.build_parser, montecarlo.build_parser,
                                   sweep.build_parser], ids=['simulate', 'montecarlo', 'sweep'])
def test_every_tool_takes_exactly_the_scenario_names(build, capsys):
    for name in NAMES:
        assert build().parse_args(['--scenario', name]).scenario == name
    for name in OLD_NAMES:
        with pytest.raises(SystemExit) as e:
            build().parse_args(['--scenario', name])
        assert e.value.code == 2
        err = capsys.readouterr().err
        assert ('unknown scenario %r; choose from %s' % (name, ', '.join(NAMES))) in err
    if build is simulate.build_parser:
        assert build().parse_args(['--compare', 'fig4_noise_fft']).compare == 'fig4_noise_fft'
        with pytest.raises(SystemExit):
            build().parse_args(['--compare', 'fig4_fft'])


def test_params_files_are_named_for_the_scenarios():
    assert sorted(p.stem for p in (ROOT / 'config').glob('*.yaml')) == NAMES


@pytest.mark.parametrize('cmd', [SIM, MC, SWEEP], ids=['simulate', 'montecarlo', 'sweep'])
def test_help_lists_every_scenario(cmd):
    r = subprocess.run([sys.executable, *cmd, '--help'], env=_env(), capture_output=True,
                       text=True, timeout=60)
    assert r.returncode == 0 and r.stderr == ''
    for name in NAMES:
        # in the --scenario option's help and, with its description, in the epilog
        assert '  %s  %s' % (name.ljust(max(map(len, NAMES))),
                             SCENARIOS[name].description) in r.stdout
        assert r.stdout.count(name) >= 2, name


def test_paper_table_help():
    r = subprocess.run([sys.executable, *TABLE, '-h'], env=_env(), capture_output=True,
                       text=True, timeout=60)
    assert r.returncode == 0 and '--seeds' in r.stdout and '--quiet' in r.stdout


def test_unreachable_dask_scheduler_is_one_line(workdir, capsys):
    import dask  # requirements.txt (the dask engine)
    with dask.config.set({'distributed.comm.timeouts.connect': '1s'}):
        with pytest.raises(SystemExit) as e:
            montecarlo.main(['--engine', 'dask', '--scheduler', 'tcp://127.0.0.1:1',
                             '--runs', '2', '--duration', '0.1', '--quiet'])
    out, err = capsys.readouterr()
    _check(MC, '--scheduler tcp://127.0.0.1:1: ', out, err, e.value.code)

"""
What the package's command lines share (simulate, montecarlo, sweep, the benches).

* :class:`Parser`: an :class:`argparse.ArgumentParser` whose errors are one line on
  stderr, ``<prog>: error: <what> (see --help)``, with exit status 2.
* Argument types that say the allowed range in their error: :func:`number`,
  :func:`integer`, :func:`number_list`; :func:`add_scenario_argument` takes exactly the
  names of :data:`attitude_ftc.scenarios.SCENARIOS` and lists them in ``--help``.
* :func:`output_dir` and :func:`output_file`: an output path is made and tried before the
  work starts, so a bad one fails in a second, not after the whole run.
* :func:`add_observer_arguments` / :func:`with_observer_arguments`: the disturbance
  observer's options and their check against the scenario's control period.
* :func:`progress`: a tqdm bar on stderr for long work, silent when stderr is not a
  terminal or with ``--quiet``.
"""
import argparse
import math
import os
import sys
import tempfile

from . import scenarios as scen_mod
from .control import ControllerConfig


class Parser(argparse.ArgumentParser):
    """ArgumentParser with one-line errors (exit status 2) and the description verbatim."""

    def __init__(self, *args, **kw):
        kw.setdefault('formatter_class', argparse.RawDescriptionHelpFormatter)
        super().__init__(*args, **kw)

    def error(self, message):
        self.exit(2, '%s: error: %s (see --help)\n' % (self.prog, ' '.join(message.split())))


def _range_text(lo, hi, lo_open, hi_open):
    if lo is not None and hi is not None:
        return 'in %s%g, %g%s' % ('(' if lo_open else '[', lo, hi, ')' if hi_open else ']')
    if lo is not None:
        return '%s %g' % ('>' if lo_open else '>=', lo)
    if hi is not None:
        return '%s %g' % ('<' if hi_open else '<=', hi)
    return ''


def _inside(v, lo, hi, lo_open, hi_open):
    return not ((lo is not None and (v <= lo if lo_open else v < lo))
                or (hi is not None and (v >= hi if hi_open else v > hi)))


def number(lo=None, hi=None, lo_open=False, hi_open=False, unit=''):
    """Return an argparse type: a finite float in the given range (``lo_open``: lo excluded)."""
    want = ' '.join(x for x in ('a finite number', _range_text(lo, hi, lo_open, hi_open),
                                '[%s]' % unit if unit else '') if x)

    def parse(text):
        try:
            v = float(text)
        except ValueError:
            v = math.nan
        if not (math.isfinite(v) and _inside(v, lo, hi, lo_open, hi_open)):
            raise argparse.ArgumentTypeError('expected %s, got %r' % (want, text))
        return v
    parse.__name__ = 'number'
    return parse


def integer(lo=None, hi=None):
    """Return an argparse type: an integer in [lo, hi]."""
    want = ' '.join(x for x in ('an integer', _range_text(lo, hi, False, False)) if x)

    def parse(text):
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError('expected %s, got %r' % (want, text)) from None
        if not _inside(v, lo, hi, False, False):
            raise argparse.ArgumentTypeError('expected %s, got %r' % (want, text))
        return v
    parse.__name__ = 'integer'
    return parse


def number_list(lo=None, hi=None, lo_open=False, hi_open=False, unit='', distinct=True):
    """
    Return an argparse type: comma-separated finite numbers in the given range.

    At least one number; with ``distinct`` no value twice.
    """
    one = number(lo, hi, lo_open, hi_open, unit)
    want = 'comma-separated numbers, each %s' % _range_text(lo, hi, lo_open, hi_open)

    def parse(text):
        items = [x.strip() for x in text.split(',')]
        try:
            if not all(items):
                raise argparse.ArgumentTypeError('')
            vals = [one(x) for x in items]
        except argparse.ArgumentTypeError:
            raise argparse.ArgumentTypeError('expected %s, got %r' % (want, text)) from None
        if distinct and len(set(vals)) != len(vals):
            raise argparse.ArgumentTypeError('a value is given twice in %r' % text)
        return vals
    parse.__name__ = 'list'
    return parse


def scenario_names():
    return sorted(scen_mod.SCENARIOS)


def scenarios_epilog():
    """Return the scenario names with their descriptions, for a parser's epilog."""
    names = scenario_names()
    width = max(len(n) for n in names)
    return 'scenarios:\n' + '\n'.join('  %-*s  %s' % (width, n, scen_mod.SCENARIOS[n].description)
                                      for n in names)


def scenario(text):
    """Return an argparse type: a scenario name, exactly as in scenarios.SCENARIOS."""
    if text not in scen_mod.SCENARIOS:
        raise argparse.ArgumentTypeError('unknown scenario %r; choose from %s'
                                         % (text, ', '.join(scenario_names())))
    return text


def add_scenario_argument(p, default, dest='scenario', flag='--scenario',
                          help_text=None):
    p.add_argument(flag, dest=dest, type=scenario, default=default, metavar='NAME',
                   help=(help_text or 'scenario (default %(default)s)') + ': one of '
                   + ', '.join(scenario_names()))


def add_quiet_argument(p):
    p.add_argument('-q', '--quiet', action='store_true',
                   help='no progress bar (there is none either when stderr is not a terminal)')


def add_observer_arguments(p):
    """--disturbance-observer and --observer-bandwidth (simulate, montecarlo, sweep)."""
    p.add_argument('--disturbance-observer', action='store_true',
                   help='estimate the disturbance torque and cancel it (the controller '
                        'parameter disturbance_observer; docs/CONTROL_LAW.md)')
    p.add_argument('--observer-bandwidth', type=number(lo=0.0, lo_open=True, unit='rad/s'),
                   default=None, metavar='RAD_S',
                   help="[rad/s] the observer's bandwidth, > 0 and <= 0.5/h (default %g; "
                        'needs --disturbance-observer)' % ControllerConfig().observer_bandwidth)


def with_observer_arguments(p, a, scn):
    """Return ``scn`` with the observer options applied; a bad value is a parser error."""
    if a.observer_bandwidth is not None and not a.disturbance_observer:
        p.error('--observer-bandwidth needs --disturbance-observer')
    if not a.disturbance_observer:
        return scn
    changes = {'disturbance_observer': True}
    if a.observer_bandwidth is not None:
        changes['observer_bandwidth'] = a.observer_bandwidth
    ctl = scn.controller.replace(**changes)
    try:
        ctl.replace(control_period=scn.h).validate()
    except ValueError as e:
        p.error(str(e))
    return scn.replace(controller=ctl)


def _try_write(directory):
    with tempfile.TemporaryFile(dir=directory):
        pass


def output_dir(path):
    """
    Make the directory ``path`` (and its parents) and check that it takes files.

    Returns the path. Raises ValueError with a one-line reason.
    """
    try:
        os.makedirs(path, exist_ok=True)
        _try_write(path)
    except OSError as e:
        raise ValueError('cannot write to directory %r: %s' % (path, e.strerror or e)) from None
    return path


def output_file(path):
    """
    Check that the file ``path`` can be written; return the path.

    Its directory is made if missing; an existing file is not changed. Raises ValueError
    with a one-line reason.
    """
    if os.path.isdir(path):
        raise ValueError('%r is a directory, not a file' % path)
    output_dir(os.path.dirname(os.path.abspath(path)))
    if os.path.exists(path):
        try:
            with open(path, 'ab'):
                pass
        except OSError as e:
            raise ValueError('cannot write %r: %s' % (path, e.strerror or e)) from None
    return path


def progress(total, desc, unit, quiet=False):
    """
    Return a tqdm progress bar on stderr.

    Call ``update(n)``, n may be fractional, then ``close()``; the bar is disabled with
    ``quiet`` or when stderr is not a terminal.
    """
    from tqdm import tqdm
    return tqdm(total=total, desc=desc, unit=unit, file=sys.stderr,
                disable=True if quiet else None, leave=False, dynamic_ncols=True,
                bar_format='{desc}: {percentage:3.0f}%|{bar}| {n:.0f}/{total_fmt} '
                           + unit + 's [{elapsed}<{remaining}]')

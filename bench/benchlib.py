"""
What every figure of bench/ prints with it: machine, command, spread of repeats.

The machine, the command, and min / median / max over repeated runs. Imported by the
bench scripts (not a test, not installed).
"""
import os
import platform
import shlex
import sys
import time

import numpy as np

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
if REPO not in sys.path:
    sys.path.insert(0, REPO)


def cpu_model():
    try:
        with open('/proc/cpuinfo') as f:
            for line in f:
                if line.startswith('model name'):
                    return line.split(':', 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or 'unknown'


def loadavg():
    try:
        with open('/proc/loadavg') as f:
            return ' '.join(f.read().split()[:3])
    except OSError:
        return 'n/a'


def header(extra=()):
    """
    Print the command, machine and library versions, and the load.

    The 1/5/15-min load is printed since a busy machine slows every figure.
    """
    import scipy
    print('command: %s' % shlex.join([os.path.relpath(sys.executable, REPO)
                                      if sys.executable.startswith(REPO) else sys.executable]
                                     + sys.argv))
    print('cpu: %s (%d logical cpus); load average %s' % (cpu_model(), os.cpu_count(),
                                                          loadavg()))
    libs = ['python %s' % platform.python_version(), 'numpy %s' % np.__version__,
            'scipy %s' % scipy.__version__] + list(extra)
    print('%s; %s' % (', '.join(libs), platform.platform()))


def spread(values, unit='s', scale=1.0, fmt='%.4g'):
    """'min X / median Y / max Z unit (n=N)'."""
    v = np.asarray(values, dtype=float) * scale
    return ('min %s / median %s / max %s %s (n=%d)'
            % (fmt % v.min(), fmt % np.median(v), fmt % v.max(), unit, v.size))


def repeat(fn, runs, setup=None):
    """Wall and CPU seconds of ``fn(setup())`` over ``runs`` repetitions (setup untimed)."""
    wall, cpu, out = [], [], None
    for _ in range(runs):
        arg = setup() if setup is not None else None
        w, c = time.perf_counter(), time.process_time()
        out = fn(arg) if setup is not None else fn()
        cpu.append(time.process_time() - c)
        wall.append(time.perf_counter() - w)
    return np.array(wall), np.array(cpu), out


def per_call(fn, number, runs):
    """Seconds per call of fn(), as ``runs`` blocks of ``number`` calls."""
    out = []
    for _ in range(runs):
        t = time.perf_counter()
        for _ in range(number):
            fn()
        out.append((time.perf_counter() - t) / number)
    return np.array(out)

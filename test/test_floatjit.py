"""
The compiled float kernels are the core's own: the same bits as CPython runs them.

attitude_ftc.floatjit compiles the ``*_t`` kernels from their one source (float branches
only); here each is compared with the interpreted function on many drawn inputs, the
transcendental ones (libm pow, log1p, tan) included, and the batch kernel's guard sends
what it does not implement to the numpy path.
"""
from collections import namedtuple
from dataclasses import dataclass
import math

from attitude_ftc import batch_kernel, control, dynamics, laws, montecarlo as mc, mrp
from attitude_ftc import quaternion, scenarios as S, schedule, vec3
from attitude_ftc.floatjit import float_kernel, float_source
import numpy as np
import pytest

DRAWS = 3000


def _r3(rng, s):
    return tuple((s * rng.standard_normal(3)).tolist())


def test_float_source_keeps_the_float_branches():
    import ast
    text = ast.unparse(float_source(mrp.compose_t))
    assert 'np.where' not in text and 'isinstance' not in text and 'if den >= alt' in text
    text = ast.unparse(float_source(control._norm))
    assert '__class__' not in text and 'math.sqrt(n2)' in text


@pytest.mark.parametrize('name', ['compose_t', 'wire_t', 'from_rotation_vector_t',
                                  'step_t', 'lyapunov_t', 'evaluate', 'law_t'])
def test_compiled_kernel_equals_the_interpreted_one(name):
    rng = np.random.default_rng(abs(hash(name)) % 2**32)
    J = np.diag([40.0, 35.0, 30.0]) + 2.0
    body = dynamics.RigidBody(J)
    g = laws.LawGains(body.J_t, 8.0, 1.0, 30.0)
    G = namedtuple('G', laws.LawGains.__slots__)(*(getattr(g, k) for k in g.__slots__))
    sch = schedule.GainSchedule(30.0, 0.995, 12.9)
    sch.frozen = 7.5
    Sch = namedtuple('S', sch.__slots__)(*(getattr(sch, k) for k in sch.__slots__))
    Body = namedtuple('B', 'J_t Jinv_t')(body.J_t, body.Jinv_t)
    cases = {
        'compose_t': (mrp.compose_t, lambda: (_r3(rng, 0.7), _r3(rng, 0.7)), None),
        'wire_t': (quaternion.wire_t, lambda: (_r3(rng, 0.6),), None),
        'from_rotation_vector_t': (mrp.from_rotation_vector_t,
                                   lambda: (_r3(rng, 10 ** rng.uniform(-6, 0)),), None),
        'step_t': (dynamics.RigidBody.step_t,
                   lambda: (_r3(rng, 0.5), _r3(rng, 0.1), _r3(rng, 5.0), 0.01, 2), Body),
        'lyapunov_t': (laws.lyapunov_t,
                       lambda: (_r3(rng, 0.3), _r3(rng, 0.05), rng.uniform(1.0, 40.0)), G),
        'evaluate': (schedule.GainSchedule.evaluate, lambda: (rng.uniform(-1.0, 40.0),), Sch),
        'law_t': (laws.law_t, lambda: (
            str(rng.choice(['regulate', 'track', 'pd'])), 30.0, 75.5, _r3(rng, 0.5),
            _r3(rng, 0.1), (_r3(rng, 0.5), _r3(rng, 0.05), _r3(rng, 0.01)),
            rng.uniform(1.0, 40.0), rng.uniform(0.0, 50.0)), G),
    }
    fn, draw, this = cases[name]
    jit = float_kernel(fn)
    plain = {'step_t': body, 'lyapunov_t': g, 'evaluate': sch, 'law_t': g}.get(name)
    for _ in range(DRAWS):
        args = draw()
        want = fn(plain, *args) if this is not None else fn(*args)
        got = jit(this, *args) if this is not None else jit(*args)
        assert got == want, (name, args)


def test_libm_calls_match_bit_for_bit():
    """pow, log1p and tan compiled call the libm CPython's float arithmetic calls."""
    rng = np.random.default_rng(3)
    x = np.exp(rng.uniform(-5.0, 5.0, 20000)).tolist()
    e = rng.uniform(-8.0, 8.0, 20000).tolist()
    pw = float_kernel(vec3.power)
    lg = float_kernel(vec3.log1p)
    tn = float_kernel(vec3.tan)
    assert all(pw(a, b) == a ** b for a, b in zip(x, e))
    assert all(lg(a) == math.log1p(a) for a in x)
    assert all(tn(a) == math.tan(a) for a in e)


def test_the_kernel_refuses_what_it_does_not_implement():
    @dataclass
    class WithObserver(control.ControllerConfig):     # a feature the kernel does not know
        observer: bool = False

    base = S.get('fig1_regulation').replace(duration=0.5)
    scns = [base]
    assert batch_kernel.supports(scns) == ''
    on = base.replace(controller=WithObserver(**vars(base.controller), observer=True))
    assert 'observer' in batch_kernel.supports([on])
    off = base.replace(controller=WithObserver(**vars(base.controller)))
    assert batch_kernel.supports([off]) == ''          # at its default it changes nothing
    with pytest.raises(ValueError, match='observer'):
        mc.simulate_batch([on], kernel='compiled')
    with pytest.raises(ValueError, match='kernel'):
        mc.simulate_batch(scns, kernel='fortran')


def test_auto_runs_on_numpy_when_the_kernel_does_not_compile(monkeypatch):
    """E.g. a law with a new argument the kernel does not pass: auto warns, compiled fails."""
    import numba
    monkeypatch.setattr(batch_kernel, '_STEP', numba.njit(lambda *a: a[0].no_such_thing))
    monkeypatch.setattr(mc, '_WARNED', [])
    scns = [S.get('fig1_regulation').replace(duration=0.5)]
    with pytest.warns(RuntimeWarning, match='numpy path'):
        res = mc.simulate_batch(scns)
    assert res.kernel == 'numpy'
    assert np.array_equal(res.terminal_sigma, mc.single_run_stats(scns[0])['terminal_sigma'])
    with pytest.raises(numba.core.errors.TypingError):
        mc.simulate_batch(scns, kernel='compiled')

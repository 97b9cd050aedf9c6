"""
The core's own float kernels, compiled with numba: one source, two ways to run it.

The equations of the core are written once, in the ``*_t`` kernels of
:mod:`attitude_ftc.mrp`, :mod:`attitude_ftc.quaternion`, :mod:`attitude_ftc.laws`,
:mod:`attitude_ftc.dynamics` and :mod:`attitude_ftc.schedule`, for components that are
Python floats (one run) or numpy arrays (many). :func:`float_kernel` compiles such a
kernel for float components with numba (``nopython``): it reads the function's source,
keeps the float branch of each ``isinstance(x, np.ndarray)`` / ``x.__class__ is float``
test (the array branches are dropped, they never run on floats) and compiles the result
with the functions of the package it calls compiled the same way. The elementwise helpers
of :mod:`attitude_ftc.vec3` become the float calls they make for a float (``x ** e``,
``math.sqrt``, ``math.tan``, ...). Methods compile too: pass a namedtuple with the
attributes the method reads as ``self`` (e.g. ``RigidBody.step_t`` reads ``J_t`` and
``Jinv_t``).

Why the bits are the same: the compiled code does the same IEEE operations in the same
order as CPython (numba does not reassociate or contract to FMA without ``fastmath``,
which is off), + - * / and sqrt are correctly rounded, also in SIMD lanes where LLVM
vectorizes a loop over runs (the batch plant's RK4 step), and the transcendental calls
(``pow``, ``tan``, ``log1p``) go to the libm that CPython's float arithmetic and
``math`` call (a loop that calls one is not vectorized: LLVM has no vector libm here).
test/test_batch_equals_single.py and test/test_floatjit.py check it.

numba is imported only here, and only when a kernel is first compiled: the ROS nodes and
a single run never load it.
"""
import ast
import functools
import hashlib
import inspect
import math
import os
import tempfile
import textwrap
import types

from . import vec3

PACKAGE = __name__.rpartition('.')[0]


def _twins():
    """Return the float calls vec3's elementwise helpers make for a float argument."""
    def power(x, e):
        return x ** e

    def sqrt(x):
        return math.sqrt(x)

    def tan(x):
        return math.tan(x)

    def sin(x):
        return math.sin(x)

    def cos(x):
        return math.cos(x)

    def log1p(x):
        return math.log1p(x)

    def atan2(y, x):
        return math.atan2(y, x)

    return {vec3.power: power, vec3.sqrt: sqrt, vec3.tan: tan, vec3.sin: sin,
            vec3.cos: cos, vec3.log1p: log1p, vec3.atan2: atan2}


def _is_array_test(node):
    """``isinstance(x, np.ndarray)``, or several of them joined by ``or``."""
    if isinstance(node, ast.BoolOp) and isinstance(node.op, ast.Or):
        return all(_is_array_test(v) for v in node.values)
    return (isinstance(node, ast.Call) and isinstance(node.func, ast.Name)
            and node.func.id == 'isinstance' and len(node.args) == 2
            and isinstance(node.args[1], ast.Attribute) and node.args[1].attr == 'ndarray')


def _is_float_test(node):
    """``x.__class__ is float``."""
    return (isinstance(node, ast.Compare) and len(node.ops) == 1
            and isinstance(node.ops[0], ast.Is) and isinstance(node.left, ast.Attribute)
            and node.left.attr == '__class__' and isinstance(node.comparators[0], ast.Name)
            and node.comparators[0].id == 'float')


class _FloatBranches(ast.NodeTransformer):
    """Keep the branch a float takes at every array / float type test."""

    def visit_If(self, node):
        self.generic_visit(node)
        if _is_array_test(node.test):
            return node.orelse or [ast.Pass()]
        if _is_float_test(node.test):
            return node.body
        return node

    def visit_IfExp(self, node):
        self.generic_visit(node)
        if _is_array_test(node.test):
            return node.orelse
        if _is_float_test(node.test):
            return node.body
        return node


def float_source(fn):
    """Return the syntax tree of ``fn`` with only its float branches (module docstring)."""
    lines, first = inspect.getsourcelines(fn)
    tree = ast.parse(textwrap.dedent(''.join(lines)))
    ast.increment_lineno(tree, first - 1)
    fdef = tree.body[0]
    fdef.decorator_list = []
    return ast.fix_missing_locations(_FloatBranches().visit(tree))


def _numba():
    """
    Import numba, with its on-disk cache in a folder named for the package's sources.

    numba validates a cached function against its own file only; a kernel inlines the
    kernels it calls from other files, so the folder changes whenever any source of the
    package does (unless NUMBA_CACHE_DIR is set).
    """
    if 'NUMBA_CACHE_DIR' not in os.environ:
        h = hashlib.sha256()
        here = os.path.dirname(os.path.abspath(__file__))
        h.update(repr(sorted(JIT_OPTIONS.items())).encode())
        for name in sorted(os.listdir(here)):
            if name.endswith('.py'):
                with open(os.path.join(here, name), 'rb') as f:
                    h.update(name.encode() + b'\0' + f.read())
        base = os.environ.get('XDG_CACHE_HOME') or os.path.join(
            os.path.expanduser('~'), '.cache')
        if not os.access(os.path.dirname(base) or '.', os.W_OK):
            base = tempfile.gettempdir()
        os.environ['NUMBA_CACHE_DIR'] = os.path.join(base, 'attitude_ftc', 'numba-'
                                                     + h.hexdigest()[:16])
    import numba
    if not numba.config.CACHE_DIR:       # numba imported before: its config read then
        numba.config.CACHE_DIR = os.environ['NUMBA_CACHE_DIR']
    _vectorizer_checks()
    return numba


#: how many run-time pointer-overlap checks LLVM's loop vectorizer may emit for one loop
#: (LLVM's default is 128): the batch plant's loop reads and writes 30 rows of arrays
#: that numba cannot declare disjoint, and vectorizes only with about 200 checks, done
#: once per call before the loop
VECTORIZE_MEMORY_CHECKS = 1024
_CHECKS_SET = []


def _vectorizer_checks():
    """Raise LLVM's limit on the loop vectorizer's run-time checks (once per process)."""
    if not _CHECKS_SET:
        import llvmlite.binding as llvm
        llvm.set_option('attitude_ftc', '-vectorize-memory-check-threshold=%d'
                        % VECTORIZE_MEMORY_CHECKS)
        _CHECKS_SET.append(True)


#: how the kernels are compiled: inlined into their caller at numba's level (so that a
#: loop over runs calling them is one straight-line body LLVM can vectorize), and float
#: division by zero giving inf / NaN as numpy does instead of raising ZeroDivisionError
#: (an exception path in every loop the kernels are in; the interpreted kernels are
#: written so that they never divide by zero)
JIT_OPTIONS = {'cache': True, 'inline': 'always', 'error_model': 'numpy'}


@functools.lru_cache(maxsize=None)
def float_kernel(fn):
    """
    Return ``fn`` compiled by numba for float components (cached per function).

    The package's functions it calls are compiled the same way; see the module docstring.
    """
    numba = _numba()
    twin = _twins().get(fn)
    if twin is not None:
        return numba.njit(**JIT_OPTIONS)(twin)
    tree = float_source(fn)
    env = dict(fn.__globals__)
    for name in _names(tree):
        obj = env.get(name)
        if isinstance(obj, types.FunctionType) and obj.__module__.startswith(PACKAGE):
            env[name] = float_kernel(obj)
    exec(compile(tree, inspect.getsourcefile(fn), 'exec'), env)
    return numba.njit(**JIT_OPTIONS)(env[fn.__name__])


def _names(tree):
    return sorted({n.id for n in ast.walk(tree) if isinstance(n, ast.Name)})


__all__ = ['float_kernel', 'float_source']

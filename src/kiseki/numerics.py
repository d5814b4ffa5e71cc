"""What the kernels share: the ``jit`` decorator, small dense linear algebra, threads.

Every formula is one numba kernel beside its model (``STYLE.md`` #10); :func:`jit` compiles
it into numba's on-disk cache with the GIL released and numpy's error model (a division by
zero is an ``inf`` for the caller's finite checks, never an exception in a kernel);
``NUMBA_DISABLE_JIT=1`` runs the kernels as plain Python. :func:`mm`, :func:`mt`, :func:`mv`
are small products as loops (faster than BLAS at these sizes), :func:`cholesky` the one
Cholesky factorisation; :func:`flat`, :func:`arg` and :func:`each_run` bring arrays and runs
to the kernels.
"""

from __future__ import annotations

import hashlib
import math
import os
import threading
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numba
import numpy as np
from numba.core import caching

_PACKAGE = Path(__file__).resolve().parent


def _package_stamp() -> str:
    """A digest of every source file of the package (path, modification time, size)."""
    digest = hashlib.sha256()
    for path in sorted(_PACKAGE.rglob("*.py")):
        st = path.stat()
        digest.update(f"{path.relative_to(_PACKAGE)}:{st.st_mtime_ns}:{st.st_size};".encode())
    return digest.hexdigest()


def _kernels_cached_as_one() -> None:
    """Stamp numba's cache of every kiseki kernel with the whole package: numba keys a kernel
    on its own file only, so a kernel calling one of another module (the filter calls the
    dynamics) would keep a stale callee after that module changed."""
    stamp = _package_stamp()
    classes = []
    for name in ("UserProvidedCacheLocator", "InTreeCacheLocator", "UserWideCacheLocator"):
        base = getattr(caching, name, None) or getattr(caching, "_" + name, None)
        if base is None:
            return

        def get_source_stamp(self, _base=base):
            if Path(self._py_file).resolve().is_relative_to(_PACKAGE):
                return stamp
            return _base.get_source_stamp(self)

        classes.append(type("Kiseki" + name, (base,), {"get_source_stamp": get_source_stamp}))
    impl = getattr(caching, "CacheImpl", None) or getattr(caching, "_CacheImpl", None)
    if impl is not None and not any(c.__name__.startswith("Kiseki")
                                    for c in impl._locator_classes):
        impl._locator_classes[0:0] = classes


_kernels_cached_as_one()


def jit(fn=None, *, inner: bool = False):
    """``fn`` compiled by numba (``cache=True, nogil=True, error_model="numpy"``);
    ``@jit(inner=True)`` for a kernel only kernels call (no Python wrapper to compile).
    Without a writable cache folder the kernels compile in every process."""
    if fn is None:
        return lambda f: jit(f, inner=inner)
    options = {"nogil": True, "error_model": "numpy"}
    if inner:
        options["no_cpython_wrapper"] = True
    try:
        return numba.njit(cache=True, **options)(fn)
    except RuntimeError:  # "cannot cache function ...: no locator available"
        return numba.njit(**options)(fn)


def arg(a, dtype=float) -> np.ndarray:
    """``a`` as the kernels take arrays: C-contiguous and writable (a read-only array, such
    as a broadcast view, is another type to numba and would compile every kernel again)."""
    out = np.ascontiguousarray(a, dtype=dtype)
    return out if out.flags.writeable else out.copy()


def flat(a, tail: int, dtype=float) -> np.ndarray:
    """``a`` ``(..., *tail_shape)`` as a C-contiguous writable ``(N, *tail_shape)`` array
    whose last ``tail`` axes are kept (the loop kernels' layout); a view where it can be."""
    a = np.asarray(a, dtype=dtype)
    keep = a.ndim - tail
    out = a.reshape((math.prod(a.shape[:keep]),) + a.shape[keep:])
    if not (out.flags.c_contiguous and out.flags.writeable):
        out = np.array(out, order="C")
    return out


def cores() -> int:
    """The cores this process may use (``KISEKI_THREADS`` caps it)."""
    try:
        usable = len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        usable = os.cpu_count() or 1
    cap = os.environ.get("KISEKI_THREADS", "")
    return max(1, min(usable, int(cap))) if cap.isdigit() and int(cap) > 0 else usable


_POOLS: dict[int, ThreadPoolExecutor] = {}


def each_run(count: int, work):
    """``work(r)`` for every run ``r < count``, on threads over the usable cores (the kernels
    release the GIL; runs are independent, so the results do not depend on the split).
    Yields each run's result in run order as it is ready (an exception is raised here).
    The threads are kept for the process (a truth simulation calls this once per epoch)."""
    workers = min(count, cores())
    if workers <= 1 or threading.current_thread().name.startswith("kiseki"):  # not nested
        for r in range(count):
            yield work(r)
        return
    if workers not in _POOLS:
        _POOLS[workers] = ThreadPoolExecutor(workers, thread_name_prefix="kiseki")
    yield from _POOLS[workers].map(work, range(count))


def cold(kernel) -> bool:
    """True when ``kernel`` has no compiled version in numba's cache for this package (the
    first run after an install, an update or a change): the commands say so. Reads numba's
    cache index, which is empty when its stamp is not the package's; unknown: not cold."""
    try:
        return not kernel._cache._cache_file._load_index()
    except Exception:  # noqa: BLE001 - numba's internals: never stop a command for them
        return False


#: What the commands print when :func:`cold` is True.
COLD_NOTICE = ("kiseki: compiling the filter kernels for this machine (once after an install "
               "or an update, about 20 s)")


@jit(inner=True)
def mm(a, b, q=-1):
    """``a @ b`` for small matrices (loops beat a BLAS call at this size; a sparse left
    factor's zeros skipped); with ``q >= 0``, ``a[:, :q] @ b[:q]``."""
    m, n = a.shape[0], b.shape[1]
    q = a.shape[1] if q < 0 else q
    out = np.zeros((m, n))
    for i in range(m):
        for k in range(q):
            aik = a[i, k]
            if aik != 0.0:
                for j in range(n):
                    out[i, j] += aik * b[k, j]
    return out


@jit(inner=True)
def mt(a, b, q=-1):
    """``a @ b.T`` for small matrices; with ``q >= 0``, ``a[:, :q] @ b[:, :q].T``."""
    m, n = a.shape[0], b.shape[0]
    q = a.shape[1] if q < 0 else q
    out = np.empty((m, n))
    for i in range(m):
        for j in range(n):
            t = 0.0
            for k in range(q):
                t += a[i, k] * b[j, k]
            out[i, j] = t
    return out


@jit(inner=True)
def mv(a, v):
    """``a @ v``."""
    m, q = a.shape
    out = np.empty(m)
    for i in range(m):
        t = 0.0
        for k in range(q):
            t += a[i, k] * v[k]
        out[i] = t
    return out


@jit(inner=True)
def symmetric(a):
    """``(a + a^T) / 2``."""
    n = a.shape[0]
    out = np.empty((n, n))
    for i in range(n):
        for j in range(n):
            out[i, j] = 0.5 * (a[i, j] + a[j, i])
    return out


@jit(inner=True)
def cholesky(a, shift):
    """Lower Cholesky factor of ``a - shift I`` (``a`` symmetric: its lower triangle is
    read) and whether every pivot was positive (False: not positive definite)."""
    low = np.zeros(a.shape)
    return low, cholesky_into(a, shift, low)


@jit(inner=True)
def cholesky_into(a, shift, low):
    """:func:`cholesky` into ``low`` (its lower triangle); whether it went through."""
    m = a.shape[0]
    for j in range(m):
        s = a[j, j] - shift
        for k in range(j):
            s -= low[j, k] * low[j, k]
        if not (s > 0.0):
            return False
        d = math.sqrt(s)
        low[j, j] = d
        for i in range(j + 1, m):
            t = a[i, j]
            for k in range(j):
                t -= low[i, k] * low[j, k]
            low[i, j] = t / d
    return True


@jit
def _cholesky_many(a, out, ok):
    for b in range(a.shape[0]):
        out[b], ok[b] = cholesky(a[b], 0.0)


def cholesky_lower(a) -> np.ndarray:
    """Lower Cholesky factors of symmetric positive definite matrices ``(..., n, n)``
    (:func:`cholesky`); raises ``numpy.linalg.LinAlgError`` where one is not."""
    a = np.asarray(a, dtype=float)
    af = flat(a, 2)
    out, ok = np.empty(af.shape), np.empty(af.shape[0], dtype=np.bool_)
    _cholesky_many(af, out, ok)
    if not np.all(ok):
        raise np.linalg.LinAlgError("matrix is not positive definite")
    return out.reshape(a.shape)


@jit(inner=True)
def cholesky_solve(a, b):
    """Solve ``a x = b`` ``(m, c)`` for symmetric positive definite ``a``; ``ok`` False
    (and ``b`` back) when a pivot is not positive."""
    low, ok = cholesky(a, 0.0)
    if not ok:
        return b, False
    m = a.shape[0]
    out = b.copy()
    for c in range(b.shape[1]):
        for i in range(m):  # forward: L y = b
            t = out[i, c]
            for k in range(i):
                t -= low[i, k] * out[k, c]
            out[i, c] = t / low[i, i]
        for i in range(m - 1, -1, -1):  # backward: L^T x = y
            t = out[i, c]
            for k in range(i + 1, m):
                t -= low[k, i] * out[k, c]
            out[i, c] = t / low[i, i]
    return out, True


@jit(inner=True)
def spd_inverse(a):
    """The inverse of a symmetric positive definite matrix; ``ok`` False where it is not
    one."""
    return cholesky_solve(a, np.eye(a.shape[0]))


@jit(inner=True)
def finite(x, p):
    """Whether a mean ``(n,)`` and a covariance ``(n, n)`` are finite."""
    for i in range(x.shape[0]):
        if not math.isfinite(x[i]):
            return False
        for j in range(p.shape[1]):
            if not math.isfinite(p[i, j]):
                return False
    return True


@jit(inner=True)
def wrap(a):
    """An angle difference wrapped to ``(-pi, pi]``."""
    return math.pi - (math.pi - a) % (2.0 * math.pi)

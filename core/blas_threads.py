"""One multi-threaded BLAS pool while the core computes: numpy's OpenBLAS is held to one thread.

numpy's and scipy's PyPI wheels each bundle their own OpenBLAS, each with its own pool of
threads. When both pools are multi-threaded, the idle workers of one keep spinning for a while
after each call, on the cores that the other pool's next call needs. The core alternates the two
all the time (``@`` is numpy's, ``scipy.linalg`` is scipy's), so on 2 cores a held-out
generation ran 1.9x slower (93 s against 49.6 s, median input on five synthetic walks), and a
least-squares fit that takes 3 ms alone took 40-130 ms. Holding either pool to one thread ends it.
numpy's is held (49.6 s; scipy's: 53.4 s): the large factorisations are scipy's and keep their threads.

:func:`limited` is a context manager and a decorator; nested uses change nothing more, and the
previous thread count comes back when the outermost one ends. Where numpy has no OpenBLAS of its
own (another BLAS, or a build that shares scipy's), it does nothing. The environment variable
``OPENBLAS_NUM_THREADS``, read when the libraries load, still rules both pools; this module
only ever lowers numpy's pool below it, never raises it.
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import threading
from pathlib import Path

import numpy as np

# (setter, getter) of OpenBLAS builds: numpy 2's scipy-openblas64, numpy 1's openblas64, plain OpenBLAS
_ENTRY_POINTS = (("scipy_openblas_set_num_threads64_", "scipy_openblas_get_num_threads64_"),
                 ("openblas_set_num_threads64_", "openblas_get_num_threads64_"),
                 ("scipy_openblas_set_num_threads", "scipy_openblas_get_num_threads"),
                 ("openblas_set_num_threads", "openblas_get_num_threads"))
_LIBRARY_FOLDERS = ("numpy.libs", "numpy/.dylibs")  # where numpy's wheels keep their OpenBLAS (Linux, Windows; macOS)
_SCIPY_LIBRARY_FOLDERS = ("scipy.libs", "scipy/.dylibs")  # and scipy's
_THREAD_VARIABLES = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS")  # a BLAS thread count the environment asks for

_lock = threading.Lock()
_depth = 0
_saved: int | None = None
_pool = None  # (set, get) of numpy's OpenBLAS, found on first use; () when there is none


def _numpy_openblas():
    """(set_num_threads, get_num_threads) of the OpenBLAS that numpy's wheel loaded, or () without one."""
    global _pool
    if _pool is None:
        _pool = _openblas_in(Path(np.__file__).resolve().parent.parent, _LIBRARY_FOLDERS)
    return _pool


def _openblas_in(site: Path, folders) -> tuple:
    """(set_num_threads, get_num_threads) of the first OpenBLAS in ``site``'s ``folders``, or ()."""
    for folder in folders:
        for path in sorted((site / folder).glob("*openblas*")):
            try:
                library = ctypes.CDLL(str(path))  # already loaded by its package: the same handle
            except OSError:
                continue
            for setter, getter in _ENTRY_POINTS:
                if hasattr(library, setter) and hasattr(library, getter):
                    set_threads, get_threads = getattr(library, setter), getattr(library, getter)
                    set_threads.argtypes, set_threads.restype = [ctypes.c_int], None
                    get_threads.argtypes, get_threads.restype = [], ctypes.c_int
                    return set_threads, get_threads
    return ()


_scipy_pool = None  # (set, get) of scipy's OpenBLAS, found on first use of single(); () when there is none


def _scipy_openblas():
    global _scipy_pool
    if _scipy_pool is None:
        import scipy
        import scipy.linalg  # noqa: F401  (loads scipy's OpenBLAS, so the handle below is the one in use)

        _scipy_pool = _openblas_in(Path(scipy.__file__).resolve().parent.parent, _SCIPY_LIBRARY_FOLDERS)
    return _scipy_pool


def worker_count() -> int:
    """Threads the core may compute in at once: the cores this process may use, but never more than a
    BLAS thread count the environment asks for (``OPENBLAS_NUM_THREADS``, ``OMP_NUM_THREADS``), so a
    process told to stay on one core does (Dask's worker processes are started with both set to 1)."""
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    for name in _THREAD_VARIABLES:
        value = os.environ.get(name, "").strip()
        if value.isdigit() and int(value) >= 1:
            cores = min(cores, int(value))
    return max(1, cores)


@contextlib.contextmanager
def single():
    """Both numpy's and scipy's OpenBLAS pools at one thread inside, for work the caller runs in several
    threads at once (each thread's factorisations then keep to their own core); nests with :func:`limited`."""
    with limited():
        pool = _scipy_openblas()
        with _lock:
            saved = int(pool[1]()) if pool else 1
            if saved > 1:
                pool[0](1)
        try:
            yield
        finally:
            if saved > 1:
                with _lock:
                    pool[0](saved)


def numpy_threads() -> int | None:
    """Threads of numpy's OpenBLAS pool now, or None when numpy has no OpenBLAS of its own."""
    pool = _numpy_openblas()
    return int(pool[1]()) if pool else None


class _Limited(contextlib.ContextDecorator):
    def __enter__(self):
        global _depth, _saved
        with _lock:
            _depth += 1
            if _depth == 1:
                pool = _numpy_openblas()
                if pool:
                    _saved = int(pool[1]())
                    if _saved > 1:
                        pool[0](1)
        return self

    def __exit__(self, *exc_info):
        global _depth, _saved
        with _lock:
            _depth -= 1
            if _depth == 0:
                pool = _numpy_openblas()
                if pool and _saved is not None and _saved > 1:
                    pool[0](_saved)
                _saved = None
        return False


def limited() -> _Limited:
    """Context manager and decorator: numpy's OpenBLAS pool at one thread inside (module docstring)."""
    return _Limited()

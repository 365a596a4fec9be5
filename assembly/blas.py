"""One BLAS thread for seatwin's solvers.

The solvers' dense linear algebra is small (the transient marcher's 150 x 150 step Jacobian, row
scales, predictors): too small for threads to help, but OpenBLAS starts them anyway and lets
them spin-wait between calls. On a 2-core machine a spinning thread takes the core that CasADi's
mapped functions (two threads) and a second worker process need. Measured on the W8L50DF
engine (``python benchmarks/bench_engine.py`` back to back, ``OPENBLAS_NUM_THREADS=1`` against
the default): a warm steady point 46-50 ms against 53-61 ms, and the 20 s transient used
18.9 s of CPU in 18.9 s against 36 s in 19.6 s (the same wall time: the second core was only
spinning).

The limit is set once per process, when the first solver call starts (:func:`use_solver_blas`,
by ``threadpoolctl``, the scikit-learn project's library for this; the solver calls are
``periodic_steady_state``, ``PeriodicSolver.sensitivity`` and ``RadauMarcher.march``, which the
engine's steady points, sensitivities and transients go through), and not lifted afterwards:
switching OpenBLAS between one and two threads around every call was measured slower than
either (a warm point 68-72 ms), because OpenBLAS rebuilds its thread pool on each change.
``SEATWIN_BLAS_THREADS`` sets another number; ``0`` leaves BLAS alone.
"""

from __future__ import annotations

import functools
import logging
import os
import threading

_log = logging.getLogger("seatwin.blas")
_lock = threading.Lock()
_done = False
#: threadpoolctl's record of the limit (keeps the user's original setting, see restore())
_limit = None


def thread_count(variable: str, default: int, minimum: int, hint: str = "") -> int:
    """A number of threads from the environment variable ``variable`` (``default`` when unset),
    at least ``minimum``; a clear error naming the variable otherwise (``hint``: what a value
    means, added to the message)."""
    text = os.environ.get(variable, str(default)).strip()
    try:
        n = int(text)
    except ValueError:
        raise ValueError(f"{variable}={text!r}: give a number of threads{hint}") from None
    if n < minimum:
        raise ValueError(f"{variable}={n}: give {minimum} or more threads{hint}")
    return n


def blas_threads() -> int:
    """BLAS threads for the solvers (``SEATWIN_BLAS_THREADS``, default 1; 0: unchanged)."""
    return thread_count("SEATWIN_BLAS_THREADS", 1, 0, " (0 leaves BLAS alone)")


def use_solver_blas() -> None:
    """Limit BLAS to :func:`blas_threads` threads for the rest of the process (once; later
    calls cost a flag test)."""
    global _done, _limit
    if _done:
        return
    with _lock:
        if _done:
            return
        n = blas_threads()
        if n > 0:
            from threadpoolctl import threadpool_limits

            _limit = threadpool_limits(limits=n, user_api="blas")
            _log.info("BLAS limited to %d thread(s) for the solvers (SEATWIN_BLAS_THREADS)", n)
        _done = True


def restore() -> None:
    """Give BLAS back the thread counts it had before :func:`use_solver_blas` (the next solver
    call limits it again)."""
    global _done, _limit
    with _lock:
        if _limit is not None:
            _limit.restore_original_limits()
            _limit = None
        _done = False


def with_solver_blas(func):
    """Decorator: :func:`use_solver_blas` before ``func`` runs."""

    @functools.wraps(func)
    def wrapper(*args, **kwargs):
        use_solver_blas()
        return func(*args, **kwargs)

    return wrapper

"""pincal's numerics on one BLAS thread by default: small dense algebra must not wait for busy cores.

pincal's linear algebra is small: :math:`J^T J` of a few thousand residuals by 42 columns, 6 x 6
solves per pose. A multi-threaded BLAS splits even these across cores and waits for all of
them; on a machine whose other cores are busy, every call then waits for a time slice. On this
project's 2-core machine (``scripts/benchmark.py --busy``, docs/benchmarks.md) the default
calibration of 110 poses took 0.24 s on one thread and 0.42 s on the BLAS's own two, and with
one busy process 0.28 s against 0.78 s (issue 13 saw 0.08 s against 0.76 s). One thread is as
fast on a quiet machine and steady on a busy one.

:func:`calibrate <pincal.calibrate>`, :func:`compensate <pincal.compensate>` and
:func:`select_poses <pincal.identification.pose_selection.select_poses>` run under :func:`numeric_threads`
(threadpoolctl limits the BLAS pools while they run, and restores them after).
Wrap a call in ``with blas_threads(n):`` to give them ``n`` threads, or ``None`` to leave the
libraries' own setting.
"""

from __future__ import annotations

import contextlib
import functools
from collections.abc import Callable, Iterator
from contextvars import ContextVar
from typing import Any, TypeVar

#: BLAS threads of pincal's numerics unless :func:`blas_threads` says otherwise.
DEFAULT_BLAS_THREADS = 1

_limit: ContextVar[int | None] = ContextVar("pincal_blas_threads", default=DEFAULT_BLAS_THREADS)

F = TypeVar("F", bound=Callable[..., Any])


@contextlib.contextmanager
def _limited(n: int | None) -> Iterator[None]:
    if n is None:
        yield
        return
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=n, user_api="blas"):
        yield


@contextlib.contextmanager
def blas_threads(n: int | None) -> Iterator[None]:
    """Run pincal's numerics (and any BLAS call) inside the block on ``n`` BLAS threads.

    Args:
        n: threads, ``>= 1``; ``None`` leaves the BLAS library's own setting (often one per core).
    """
    if n is not None and (not isinstance(n, int) or n < 1):
        raise ValueError(f"blas_threads({n!r}): expected a positive number of threads or None")
    token = _limit.set(n)
    try:
        with _limited(n):
            yield
    finally:
        _limit.reset(token)


def numeric_threads(func: F) -> F:
    """Decorator: run ``func`` on the BLAS threads :func:`blas_threads` set (default one)."""

    @functools.wraps(func)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        with _limited(_limit.get()):
            return func(*args, **kwargs)

    return wrapper  # type: ignore[return-value]

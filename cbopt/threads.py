"""How many BLAS/OpenMP threads a computation uses (``threadpoolctl``).

NumPy's BLAS (OpenBLAS here) splits every product over all cores by default. For the
small and medium matrices of a solver iteration that costs more than it gains — on the
project's 2-core machine the energy optimiser's two-link solve took 0.6 s on two threads
and 0.2 s on one — and it makes results depend, in their last bits, on the thread count
(a sum in another order). :func:`blas_threads` sets the count for a block and restores
the process's own setting afterwards.
"""

from __future__ import annotations

from contextlib import AbstractContextManager, nullcontext

from threadpoolctl import threadpool_limits

from cbopt.errors import InputError


def check_thread_count(count: object, name: str) -> int | None:
    """``count`` if it is a thread count (an integer ≥ 1) or ``None``, else
    :class:`~cbopt.errors.InputError` naming ``name``."""
    if count is None or (isinstance(count, int) and not isinstance(count, bool) and count >= 1):
        return count
    raise InputError(f"{name} must be an integer ≥ 1 or None, got {count!r}")


def blas_threads(count: int | None) -> AbstractContextManager[object]:
    """A context in which BLAS and OpenMP use ``count`` threads (``None``: the process's
    own setting, unchanged)."""
    if check_thread_count(count, "the BLAS thread count") is None:
        return nullcontext()
    return threadpool_limits(limits=count)

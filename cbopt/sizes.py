"""Documented size limits: inputs that size an allocation are checked against these before
anything is allocated, so a typo (``n_basis = 10**9``, a duration of ``1e5`` s) is a clear
:class:`~cbopt.errors.SizeLimitError` instead of a ``MemoryError`` or a swapping machine.

Each limit is a module attribute; raise it for a run that really needs more, e.g.
``cbopt.sizes.MAX_ELEMENTS = 10**9``.
"""

from __future__ import annotations

from cbopt.errors import SizeLimitError

#: Largest number of float64 elements one array of a result may hold (10⁸: 800 MB).
MAX_ELEMENTS = 10**8
#: Largest number of samples a rollout or a simulated run may record.
MAX_SAMPLES = 10**7
#: Largest number of DOF (of a DMP) and of basis functions per DOF.
MAX_DOF = 10**4
MAX_BASIS = 10**5


def check_elements(n: float, what: str) -> None:
    """Raise :class:`SizeLimitError` if an array of ``n`` float64 elements for ``what``
    would exceed :data:`MAX_ELEMENTS`."""
    if n > MAX_ELEMENTS:
        raise SizeLimitError(
            f"{what} needs {_count(n)} float64 elements ({8 * n / 2**30:.3g} GiB), more than "
            f"cbopt.sizes.MAX_ELEMENTS = {_count(MAX_ELEMENTS)}; raise that limit if you mean it"
        )


def check_count(n: float, limit_name: str, what: str) -> None:
    """Raise :class:`SizeLimitError` if ``n`` exceeds the limit ``cbopt.sizes.<limit_name>``."""
    limit = globals()[limit_name]
    if n > limit:
        raise SizeLimitError(
            f"{what} is {_count(n)}, more than cbopt.sizes.{limit_name} = {_count(limit)}; "
            "raise that limit if you mean it"
        )


def _count(n: float) -> str:
    """``n`` with all its digits when it is a whole number below 10¹⁵, else in ``g`` form."""
    return f"{int(n):,}" if float(n).is_integer() and abs(n) < 1e15 else f"{n:.6g}"

"""Registry of HQP back-ends, by name (one module per back-end, qpsolvers-style).

Every module of this package is imported on first use; a module registers its
:class:`~cbopt.cb.hqp.backends.base.Backend` subclass with :func:`register`. A module
whose solver library is not installed raises ``ImportError`` and is skipped, so
:func:`available` lists only what works here. Adding a back-end is adding one module.
"""

from __future__ import annotations

import importlib
import pkgutil
from collections.abc import Sequence
from typing import Any

from cbopt.cb.hqp.backends.base import Backend, LevelQP, LevelResult
from cbopt.errors import InputError, UnknownNameError

_REGISTRY: dict[str, type[Backend]] = {}
_LOADED = False

__all__ = [
    "FALLBACK_ORDER",
    "Backend",
    "LevelQP",
    "LevelResult",
    "available",
    "chain",
    "make",
    "register",
]

FALLBACK_ORDER = ("daqp", "proxsuite", "osqp")
"""The order in which the other back-ends stand in for a failed one by default (most
robust first, as measured on the level QPs of ``tests/cb/test_hqp_backends.py``; a
registered back-end not named here comes after these)."""


def register(cls: type[Backend]) -> type[Backend]:
    """Class decorator: add a back-end to the registry under ``cls.name``."""
    _REGISTRY[cls.name] = cls
    return cls


def _load() -> None:
    global _LOADED
    if _LOADED:
        return
    for module in pkgutil.iter_modules(__path__):
        if module.name != "base":
            try:
                importlib.import_module(f"{__name__}.{module.name}")
            except ImportError:  # the back-end's solver library is not installed
                continue
    _LOADED = True


def available() -> tuple[str, ...]:
    """Names of the back-ends usable here, sorted."""
    _load()
    return tuple(sorted(_REGISTRY))


def make(backend: str | Backend, settings: Any = None) -> Backend:
    """A back-end instance: ``backend`` itself if it already is one, else a new instance of
    the registered class of that name (with ``settings``, its own settings dataclass)."""
    if isinstance(backend, Backend):
        if settings is not None:
            raise InputError("pass settings when creating a back-end, not with an instance")
        return backend
    _load()
    try:
        cls = _REGISTRY[backend]
    except (KeyError, TypeError):
        raise UnknownNameError("HQP back-end", str(backend), available()) from None
    return cls() if settings is None else cls(settings)  # type: ignore[call-arg]  # back-ends take their settings


def chain(
    backend: str | Backend,
    fallback: Sequence[str | Backend] | None = None,
    settings: Any = None,
) -> tuple[Backend, ...]:
    """The primary back-end (:func:`make` of ``backend`` and ``settings``), then its
    fall-backs: ``fallback`` in order (names or instances; ``()`` for none), or by default
    every other available back-end that handles constraints, in :data:`FALLBACK_ORDER`."""
    primary = make(backend, settings)
    if fallback is None:
        names = available()
        order = [b for b in FALLBACK_ORDER if b in names] + [
            b for b in names if b not in FALLBACK_ORDER
        ]
        fallback = [b for b in order if b != primary.name and _REGISTRY[b].handles_constraints]
    elif isinstance(fallback, str | Backend):
        raise InputError(
            f"fallback must be a sequence of back-ends, e.g. ({fallback!r},), "
            f"got {type(fallback).__name__}"
        )
    return (primary, *(make(b) for b in fallback))

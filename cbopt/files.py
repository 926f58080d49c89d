"""The one place cbopt writes files: figures, HTML scenes, metrics, whole reports.

Every write of the library, the problems and the command goes through these functions, so
every failure is a :class:`~cbopt.errors.WriteError` (a :class:`~cbopt.errors.CBOptError`
and an :class:`OSError`) that names the path and the reason — never a bare ``OSError``
from deep inside matplotlib or pathlib.

- :func:`write_bytes`, :func:`write_text`, :func:`write_json` write one file *atomically*:
  into a hidden temporary file beside it, then renamed over it, so a reader never sees half
  a file and an interrupted write leaves the old file as it was. Parent folders are
  created. A path that exists and is not a regular file (``/dev/null``, a FIFO) is written
  in place; a symbolic link is followed (the file it points to is replaced, not the link).
- :func:`make_dir` creates a folder (and its parents).
- :func:`check_writable_dir` checks, creating nothing, that a folder exists and can be
  written or can be created; :func:`check_report_folder` that a report can be put in a
  place (what ``cbopt run`` checks before it starts).
- :func:`report_folder` makes a whole report atomic: the report is written into a hidden
  sibling folder ``.NAME.partial-PID-XXXXXXXX`` and only when it is complete is that folder
  put in the report's place (an atomic exchange on Linux), the old report removed. A run
  that fails or is interrupted (``KeyboardInterrupt``, or SIGTERM/SIGHUP in ``cbopt run``,
  which turns them into exceptions) removes its partial folder and leaves the old report
  whole; a run killed outright (SIGKILL) leaves the old report whole and its partial folder
  behind, marked incomplete by its name and its manifest — the next run into the same place
  removes partial folders whose process is gone.
- Every report carries a manifest, ``manifest.json``: ``{"complete": false, "files": {}}``
  while it is written, ``{"complete": true, "files": {NAME: {"bytes": …, "sha256": …}}}``
  once done. :func:`is_complete_report` checks a folder against it. A folder that is not
  empty and is no report (no manifest; nor, from before manifests, a ``metrics.json``
  among plain files) is never replaced: ``--out .`` does not wipe the current folder.
"""

from __future__ import annotations

import contextlib
import ctypes
import ctypes.util
import errno as errno_codes
import glob
import hashlib
import json
import os
import secrets
import shutil
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from cbopt.errors import WriteError

#: The name part that marks a report folder still being written (see :func:`report_folder`).
PARTIAL = ".partial-"
#: The name part of an older report set aside where no atomic exchange exists.
_ASIDE = ".old-"
#: The manifest every report carries (see :func:`report_folder`).
MANIFEST = "manifest.json"


def _as_path(path: str | os.PathLike[str], what: str) -> Path:
    try:
        text = os.fspath(path)
    except TypeError as exc:
        raise WriteError(path, f"a path must be a str or os.PathLike, not {type(path).__name__}",
                         what) from exc  # fmt: skip
    if not text:
        raise WriteError(text, "the path is empty", what)
    if "\0" in text:
        raise WriteError(text, "the path holds a NUL character", what)
    return Path(text)


def _reason(exc: OSError, path: Path) -> str:
    """The operating system's words for ``exc``, and the path it failed on when that is not
    ``path`` itself (a parent folder that could not be created, a temporary file …)."""
    words = exc.strerror or str(exc)
    code = errno_codes.errorcode.get(exc.errno or -1)
    if code:
        words = f"{words} ({code})"
    where = exc.filename
    if where is not None and os.fspath(where) != os.fspath(path):
        words = f"{words} at {os.fspath(where)!r}"
    return words


def _fail(exc: OSError, path: Path, what: str) -> WriteError:
    return WriteError(path, _reason(exc, path), what, exc.errno)


def make_dir(path: str | os.PathLike[str], *, what: str = "the folder") -> Path:
    """Create the folder ``path`` and its parents (nothing to do when it exists); return it."""
    folder = _as_path(path, what)
    try:
        if folder.exists() and not folder.is_dir():
            raise WriteError(folder, "it is a file, not a folder", what, errno_codes.ENOTDIR)
        folder.mkdir(parents=True, exist_ok=True)
    except WriteError:
        raise
    except NotADirectoryError as exc:
        in_the_way = next((p for p in folder.parents if p.exists() and not p.is_dir()), None)
        if in_the_way is None:
            raise _fail(exc, folder, what) from exc
        raise WriteError(folder, f"{str(in_the_way)!r} is a file, not a folder", what,
                         exc.errno) from exc  # fmt: skip
    except OSError as exc:
        raise _fail(exc, folder, what) from exc
    return folder


def write_bytes(path: str | os.PathLike[str], data: bytes, *, what: str = "the file") -> Path:
    """Write ``data`` to ``path`` atomically (see the module docstring); return ``path``."""
    path = _as_path(path, what)
    target = Path(os.path.realpath(path))  # follow links: replace what a link points to
    try:
        if target.is_dir():
            raise WriteError(path, "it is a folder, not a file", what, errno_codes.EISDIR)
        if target.exists() and not target.is_file():  # /dev/null, a FIFO: never replaced
            with open(target, "wb") as stream:
                stream.write(data)
            return path
        make_dir(target.parent, what=what)
        temporary = target.with_name(f".{target.name}.{secrets.token_hex(4)}.tmp")
        try:
            fd = os.open(temporary, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)  # umask
        except OSError as exc:
            reason = f"nothing can be created in {str(target.parent)!r}: {_reason(exc, temporary)}"
            raise WriteError(path, reason, what, exc.errno) from exc
        try:
            with os.fdopen(fd, "wb") as stream:
                stream.write(data)
            os.replace(temporary, target)
        except BaseException:
            with contextlib.suppress(OSError):
                os.unlink(temporary)
            raise
    except WriteError as exc:
        if exc.path == str(path):
            raise
        # a parent that could not be made: say which file it was for
        raise WriteError(path, f"cannot create its folder {exc.path!r}: {exc.reason}", what,
                         exc.errno) from exc  # fmt: skip
    except OSError as exc:
        raise _fail(exc, path, what) from exc
    return path


def write_text(
    path: str | os.PathLike[str], text: str, *, what: str = "the file", encoding: str = "utf-8"
) -> Path:
    """Write ``text`` to ``path`` atomically (UTF-8 by default); return ``path``."""
    return write_bytes(path, text.encode(encoding), what=what)


def write_json(path: str | os.PathLike[str], data: Any, *, what: str = "the JSON file") -> Path:
    """Write ``data`` as JSON (sorted keys, indented two spaces, a final newline)."""
    try:
        text = json.dumps(data, indent=2, sort_keys=True) + "\n"
    except (TypeError, ValueError) as exc:
        raise WriteError(path, f"the data cannot be written as JSON ({exc})", what) from exc
    return write_text(path, text, what=what)


def check_writable_dir(path: str | os.PathLike[str], *, what: str = "the folder") -> Path:
    """Check that ``path`` is a folder that can be written, or one that can be created
    (its nearest existing parent is a folder that can be written), creating nothing that
    stays behind: a temporary folder is made and removed in the folder that decides.
    Returns ``path``; raises :class:`~cbopt.errors.WriteError` otherwise."""
    folder = _as_path(path, what)
    _check_creatable(folder, Path(os.path.abspath(folder)), what)
    return folder


def check_report_folder(path: str | os.PathLike[str], *, what: str = "the report") -> Path:
    """Check, before a long run, that :func:`report_folder` can put a report at ``path``:
    ``path`` is not a file, and the folder that holds it (where the partial folder is made)
    exists and can be written, or can be created. Creates nothing that stays behind;
    returns ``path``; raises :class:`~cbopt.errors.WriteError` otherwise."""
    folder = _as_path(path, what)
    target = Path(os.path.realpath(folder))
    _check_replaceable(folder, target, what)
    _check_creatable(folder, target.parent, what)
    return folder


def _check_replaceable(path: str | os.PathLike[str], target: Path, what: str) -> None:
    """A :class:`WriteError` unless ``target`` is absent, an empty folder or an earlier
    report: a manifest, or (from before manifests) a ``metrics.json`` among plain files."""
    try:
        if not target.exists():
            return
        if not target.is_dir():
            raise WriteError(path, "it is a file, not a folder", what, errno_codes.ENOTDIR)
        entries = list(target.iterdir())
        if not entries or (target / MANIFEST).is_file():
            return
        if (target / "metrics.json").is_file() and all(e.is_file() for e in entries):
            return
    except WriteError:
        raise
    except OSError as exc:
        raise _fail(exc, Path(path), what) from exc
    raise WriteError(path, f"it holds files but no report (no {MANIFEST}), and a report "
                     "replaces its whole folder: choose a new or empty folder", what,
                     errno_codes.EEXIST)  # fmt: skip


def _check_creatable(folder: Path, decides: Path, what: str) -> None:
    """A :class:`WriteError` about ``folder`` unless a folder can be created in
    ``decides`` or, when it does not exist yet, in its nearest existing parent."""
    probe = decides
    while not probe.exists() and probe != probe.parent:
        probe = probe.parent
    if not probe.is_dir():
        where = "it is" if probe == Path(os.path.abspath(folder)) else f"{str(probe)!r} is"
        raise WriteError(folder, f"{where} a file, not a folder", what, errno_codes.ENOTDIR)
    trial = probe / f".cbopt-check-{os.getpid()}-{secrets.token_hex(4)}"
    try:
        os.mkdir(trial)
    except OSError as exc:
        reason = f"nothing can be created in {str(probe)!r}: {_reason(exc, trial)}"
        raise WriteError(folder, reason, what, exc.errno) from exc
    with contextlib.suppress(OSError):
        os.rmdir(trial)


@contextlib.contextmanager
def report_folder(path: str | os.PathLike[str], *, what: str = "the report") -> Iterator[Path]:
    """Write a report atomically: yield a hidden partial folder beside ``path`` to write
    into (its manifest says ``"complete": false``), and when the ``with`` block ends
    normally complete its manifest (every file, its size and SHA-256) and put it in
    ``path``'s place (an older report there is removed). When the block raises — any
    exception, ``KeyboardInterrupt`` too — the partial folder is removed and an older report
    stays as it was. ``path`` must be new, an empty folder or an earlier report (see the
    module docstring), else :class:`~cbopt.errors.WriteError` before the block runs.

    >>> with report_folder("out/arm_reach") as folder:  # doctest: +SKIP
    ...     write_json(folder / "metrics.json", metrics)
    """
    target = Path(os.path.realpath(_as_path(path, what)))
    _check_replaceable(path, target, what)
    make_dir(target.parent, what=what)
    _remove_stale_partials(target)
    partial = target.with_name(f".{target.name}{PARTIAL}{os.getpid()}-{secrets.token_hex(4)}")
    try:
        os.mkdir(partial)
    except OSError as exc:
        raise _fail(exc, Path(path), what) from exc
    try:
        write_json(partial / MANIFEST, {"complete": False, "files": {}}, what=what)
        yield partial
        write_json(partial / MANIFEST, {"complete": True, "files": _inventory(partial)},
                   what=what)  # fmt: skip
        _put_in_place(partial, target, what)
    except BaseException:
        shutil.rmtree(partial, ignore_errors=True)
        raise


def _inventory(folder: Path) -> dict[str, dict[str, int | str]]:
    """Every file under ``folder`` but the manifest (``/``-separated relative paths, sorted)
    with its size in bytes and its SHA-256."""
    found: dict[str, dict[str, int | str]] = {}
    for file in sorted(p for p in folder.rglob("*") if p.is_file()):
        name = file.relative_to(folder).as_posix()
        if name != MANIFEST:
            data = file.read_bytes()
            found[name] = {"bytes": len(data), "sha256": hashlib.sha256(data).hexdigest()}
    return found


def is_complete_report(path: str | os.PathLike[str]) -> bool:
    """Whether ``path`` holds a complete report: its manifest says ``"complete": true`` and
    lists exactly the files there, with their sizes and SHA-256 (nothing missing, nothing
    changed, nothing added — never an older file beside a newer one)."""
    folder = Path(os.fspath(path))
    try:
        manifest = json.loads((folder / MANIFEST).read_text(encoding="utf-8"))
        return (
            isinstance(manifest, dict)
            and manifest.get("complete") is True
            and manifest.get("files") == _inventory(folder)
        )
    except (OSError, ValueError):
        return False


def _remove_stale_partials(target: Path) -> None:
    """Remove the partial folders of ``target`` (and older reports set aside, see
    :func:`_put_in_place`) left by processes that no longer run."""
    for mark in (PARTIAL, _ASIDE):
        prefix = f".{target.name}{mark}"
        for folder in target.parent.glob(f"{glob.escape(prefix)}*"):
            pid = folder.name[len(prefix) :].split("-")[0]
            if pid.isdigit() and not _alive(int(pid)):
                shutil.rmtree(folder, ignore_errors=True)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # someone else's process
        return True
    return True


def _put_in_place(partial: Path, target: Path, what: str) -> None:
    """Move the complete report ``partial`` to ``target``: a rename when there is nothing
    there; an atomic exchange (Linux ``renameat2(RENAME_EXCHANGE)``) with an older report,
    which is then removed; elsewhere the older report is renamed aside first."""
    try:
        if not target.exists():
            os.rename(partial, target)
            return
        if not _exchange(partial, target):
            aside = target.with_name(f".{target.name}{_ASIDE}{os.getpid()}-{secrets.token_hex(4)}")
            os.rename(target, aside)
            os.rename(partial, target)
            partial = aside
    except OSError as exc:
        raise _fail(exc, target, what) from exc
    shutil.rmtree(partial, ignore_errors=True)  # now the older report


_RENAME_EXCHANGE = 2
_AT_FDCWD = -100


def _exchange(a: Path, b: Path) -> bool:
    """Swap two paths atomically; ``False`` when the system cannot (not Linux, old glibc,
    a file system without ``RENAME_EXCHANGE``)."""
    if not sys.platform.startswith("linux"):
        return False
    name = ctypes.util.find_library("c")
    try:
        libc = ctypes.CDLL(name, use_errno=True)
        renameat2 = libc.renameat2
    except (OSError, AttributeError):
        return False
    renameat2.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p,
                          ctypes.c_uint]  # fmt: skip
    renameat2.restype = ctypes.c_int
    if renameat2(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE) == 0:
        return True
    code = ctypes.get_errno()
    if code in (errno_codes.EINVAL, errno_codes.ENOSYS, errno_codes.EPERM):
        return False
    raise OSError(code, os.strerror(code), os.fspath(b))

"""Records whose fields ``help()`` shows: attribute docstrings appended to the class's.

cbopt's records (frozen dataclasses, NamedTuples) document each field where it is
declared, in the string that follows it — the convention documentation tools read::

    @documented
    @dataclass(frozen=True)
    class PhaseReversal:
        \"\"\"Back up along the DMP's own path.\"\"\"

        max_retries: int = 3
        \"\"\"Reversals allowed in one run; the next detection escalates.\"\"\"

Python itself drops those strings, so ``help(PhaseReversal)`` would show the fields' names
only. :func:`documented` reads them back from the class's source (its own and its bases',
once per module) and appends a ``Fields`` section — each documented field, its default
(unless a factory makes it) and its docstring — to the class docstring. Without the
source (a frozen application) the class is left as it is.
"""

from __future__ import annotations

import ast
import dataclasses
import inspect
import textwrap
from functools import cache
from typing import TypeVar

T = TypeVar("T", bound=type)


def documented(cls: T) -> T:
    """Append the ``Fields`` section of a dataclass or NamedTuple (module docstring) to its
    docstring and return the class (unchanged if no field has a docstring)."""
    notes: dict[str, str] = {}
    for klass in reversed(cls.__mro__):
        notes.update(_attribute_docs(klass))
    lines = []
    for name, default in _fields(cls):
        if name in notes:
            shown = "" if default is _NONE else f" = {default!r}"
            lines += [f"{name}{shown}", textwrap.indent(notes[name], "    ")]
    if lines:
        head = inspect.cleandoc(cls.__doc__ or "")
        cls.__doc__ = f"{head}\n\nFields\n------\n" + "\n".join(lines)
    return cls


_NONE = object()


def _fields(cls: type) -> list[tuple[str, object]]:
    """``(name, default)`` of each field a record's constructor takes (``_NONE``: none)."""
    if dataclasses.is_dataclass(cls):
        out = []
        for f in dataclasses.fields(cls):
            if not f.init:
                continue
            out.append((f.name, _NONE if f.default is dataclasses.MISSING else f.default))
        return out
    defaults = getattr(cls, "_field_defaults", {})
    return [(name, defaults.get(name, _NONE)) for name in getattr(cls, "_fields", ())]


def _attribute_docs(cls: type) -> dict[str, str]:
    """The docstring that follows each annotated name in ``cls``'s body, by name."""
    try:
        path = inspect.getsourcefile(cls)
    except TypeError:  # a builtin
        return {}
    if path is None:
        return {}
    node = _classes(path).get(cls.__qualname__)
    if node is None:
        return {}
    docs = {}
    for item, following in zip(node.body, node.body[1:], strict=False):
        if (
            isinstance(item, ast.AnnAssign)
            and isinstance(item.target, ast.Name)
            and isinstance(following, ast.Expr)
            and isinstance(following.value, ast.Constant)
            and isinstance(following.value.value, str)
        ):
            docs[item.target.id] = inspect.cleandoc(following.value.value)
    return docs


@cache
def _classes(path: str) -> dict[str, ast.ClassDef]:
    """Every class defined in a source file, by qualified name (parsed once per file)."""
    try:
        with open(path, encoding="utf-8") as file:
            tree = ast.parse(file.read())
    except (OSError, SyntaxError):
        return {}
    found: dict[str, ast.ClassDef] = {}

    def visit(body: list[ast.stmt], prefix: str) -> None:
        for item in body:
            if isinstance(item, ast.ClassDef):
                found[prefix + item.name] = item
                visit(item.body, f"{prefix}{item.name}.")

    visit(tree.body, "")
    return found

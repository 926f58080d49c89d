"""The documentation a newcomer reads: ``help(cbopt)`` maps the package, and every public
class documents every parameter of its constructor in the text ``help()`` shows."""

from __future__ import annotations

import enum
import importlib
import inspect
import pkgutil
import pydoc
import re

import pytest

import cbopt

#: Modules without ``__all__`` whose classes are public all the same.
PUBLIC_MODULES = (
    "cbopt.model", "cbopt.trajectory", "cbopt.world", "cbopt.viz.scene", "cbopt.viz.server",
    "cbopt.viz.meshes", "cbopt.files", "cbopt.sampling",
)  # fmt: skip


def _public_classes() -> list[type]:
    """The classes a package exports (``__all__``) and those of :data:`PUBLIC_MODULES`."""
    found: dict[type, None] = {}
    for info in pkgutil.walk_packages(cbopt.__path__, "cbopt."):
        if any(part.startswith("_") for part in info.name.split(".")):
            continue
        module = importlib.import_module(info.name)
        names = getattr(module, "__all__", None)
        if names is None and info.name in PUBLIC_MODULES:
            names = [n for n, o in vars(module).items() if inspect.isclass(o)
                     and o.__module__ == module.__name__ and not n.startswith("_")]  # fmt: skip
        for name in names or ():
            obj = getattr(module, name)
            if inspect.isclass(obj) and not issubclass(obj, BaseException | enum.Enum):
                found[obj] = None
    return [cls for cls in found if not getattr(cls, "_is_protocol", False)]


CLASSES = _public_classes()


def _help_text(cls: type) -> str:
    """What ``help(cls)`` says of the class and its constructor."""
    text = inspect.getdoc(cls) or ""
    if "__init__" in vars(cls):
        text += "\n" + (inspect.getdoc(cls.__init__) or "")
    return text


def test_help_cbopt_maps_the_package_and_says_where_to_start():
    text = pydoc.render_doc(cbopt, renderer=pydoc.plaintext)
    assert "Where to start" in text and "robots.load" in text and "notebooks/" in text
    for package in ("cbopt.cb", "cbopt.dmp", "cbopt.sim", "cbopt.execution", "cbopt.viz",
                    "cbopt.model", "cbopt.world", "cbopt.tasks", "cbopt.dynamics"):  # fmt: skip
        assert package in text, package


def test_the_public_classes_are_found():
    names = {cls.__name__ for cls in CLASSES}
    assert {"FramePosition", "HierarchicalQP", "DMP", "PhaseReversal", "Scene", "World"} <= names
    assert len(CLASSES) > 80


@pytest.mark.parametrize("cls", CLASSES, ids=lambda cls: f"{cls.__module__}.{cls.__name__}")
def test_every_parameter_is_documented(cls):
    try:
        signature = inspect.signature(cls)
    except (TypeError, ValueError):  # no Python signature to document
        return
    text = _help_text(cls)
    hidden = [p.name for p in signature.parameters.values()
              if p.kind in (p.VAR_KEYWORD, p.VAR_POSITIONAL)]  # fmt: skip
    assert not hidden, f"{cls.__name__}(…) hides its parameters behind *{', *'.join(hidden)}"
    missing = [p for p in signature.parameters if not re.search(rf"\b{re.escape(p)}\b", text)]
    assert not missing, f"help({cls.__name__}) does not say what {', '.join(missing)} is"


@pytest.mark.parametrize("cls", [c for c in CLASSES if "\nFields\n------\n" in (c.__doc__ or "")],
                         ids=lambda cls: cls.__name__)  # fmt: skip
def test_every_field_of_a_record_says_what_it_is(cls):
    # cbopt.fields.documented lists each field, then its docstring indented under it
    section = cls.__doc__.split("\nFields\n------\n", 1)[1].splitlines()
    bare = [line for line, after in zip(section, [*section[1:], ""], strict=True)
            if not line.startswith(" ") and not after.startswith("    ")]  # fmt: skip
    assert not bare, f"{cls.__name__}: no docstring for {', '.join(bare)}"


def test_the_phase_reversal_explains_its_fields():
    from cbopt.dmp import PhaseReversal

    text = pydoc.render_doc(PhaseReversal, renderer=pydoc.plaintext)
    for field in ("max_retries = 3", "hold = 0.4", "then = None"):
        assert field in text
    assert "Reversals allowed in one run" in text

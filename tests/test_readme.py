"""The README's examples run as written: every ``python`` block of README.md, in order, in
one namespace, as one session — the only preamble is a scratch working folder (the examples
write their scenes to ``out/``)."""

from __future__ import annotations

import re
from pathlib import Path

README = Path(__file__).resolve().parent.parent / "README.md"


def _blocks() -> list[str]:
    return re.findall(r"^```python\n(.*?)^```", README.read_text(encoding="utf-8"), re.M | re.S)


def test_the_readme_has_examples_and_no_links_outside_the_repository():
    text = README.read_text(encoding="utf-8")
    assert len(_blocks()) >= 8
    for target in re.findall(r"\]\(([^)]+)\)", text):  # markdown links and pictures
        assert not target.startswith(("../", "/", "http")), target
        assert (README.parent / target).is_file(), f"{target} is not in the repository"


def test_the_readme_examples_run_in_order(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    session: dict = {"__name__": "readme"}
    for number, block in enumerate(_blocks(), start=1):
        exec(compile(block, f"README.md, python block {number}", "exec"), session)
    assert all((tmp_path / "out" / f).is_file() for f in ("ubot.html", "pushed.html", "panda.html"))
    assert session["blocked"].outcome == "blocked" and session["res"].status == "optimal"

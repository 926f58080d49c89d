"""cbopt.files, the one place cbopt writes: a path that cannot be written is a WriteError
naming it and the reason; a failed write leaves the old file as it was; a report is put in
place whole or not at all. Real files, real failures (a full quota, a killed writer)."""

from __future__ import annotations

import errno
import hashlib
import json
import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from cbopt import files
from cbopt.errors import CBOptError, WriteError
from cbopt.viz.plots import plot_robot, save_figure
from cbopt.viz.scene import Scene

ROOT = Path(__file__).resolve().parent.parent

root_ignores_permissions = pytest.mark.skipif(
    os.geteuid() == 0, reason="root writes into read-only folders"
)


def _save_html(robot, path):
    with Scene(robot) as scene:
        return scene.save_html(path)


def _save_png(robot, path):
    return save_figure(plot_robot(robot), path)


SAVERS = [pytest.param(_save_html, ".html", id="save_html"),
          pytest.param(_save_png, ".png", id="save_figure")]  # fmt: skip


def _listing(folder: Path) -> dict[str, bytes]:
    """Every file under ``folder`` (hidden ones too) and its bytes."""
    return {str(p.relative_to(folder)): p.read_bytes() for p in folder.rglob("*") if p.is_file()}


@pytest.mark.parametrize(("save", "suffix"), SAVERS)
def test_a_path_in_proc_is_a_write_error(arm, save, suffix):
    with pytest.raises(WriteError) as info:
        save(arm, f"/proc/x/a{suffix}")
    err = info.value
    assert isinstance(err, CBOptError) and isinstance(err, OSError)
    assert err.path == f"/proc/x/a{suffix}" and err.errno == errno.ENOENT
    assert f"'/proc/x/a{suffix}'" in str(err) and "cannot create its folder '/proc/x'" in str(err)
    assert "\n" not in str(err)


@pytest.mark.parametrize(("save", "suffix"), SAVERS)
@pytest.mark.parametrize("under", ["file", "file/sub"])
def test_a_path_under_a_file_is_a_write_error(arm, tmp_path, save, suffix, under):
    (tmp_path / "file").write_text("a file, not a folder")
    path = tmp_path / under / f"a{suffix}"
    with pytest.raises(WriteError, match="is a file, not a folder") as info:
        save(arm, path)
    assert info.value.path == str(path) and str(path) in str(info.value)
    assert (tmp_path / "file").read_text() == "a file, not a folder"


@root_ignores_permissions
@pytest.mark.parametrize(("save", "suffix"), SAVERS)
def test_a_read_only_folder_is_a_write_error(arm, tmp_path, save, suffix):
    folder = tmp_path / "read_only"
    folder.mkdir(mode=0o555)
    try:
        with pytest.raises(WriteError, match="Permission denied") as info:
            save(arm, folder / f"a{suffix}")
        assert info.value.errno == errno.EACCES
        with pytest.raises(WriteError, match="cannot create its folder"):
            save(arm, folder / "sub" / f"a{suffix}")
        assert list(folder.iterdir()) == []  # no temporary file left
    finally:
        folder.chmod(0o755)


def test_a_folder_is_not_overwritten_by_a_file(tmp_path):
    with pytest.raises(WriteError, match="it is a folder, not a file"):
        files.write_text(tmp_path, "text")
    assert tmp_path.is_dir()


#: A writer whose files may not grow beyond 64 KiB (RLIMIT_FSIZE; Python ignores SIGXFSZ, so
#: the write fails with EFBIG): it saves the two-link arm's HTML scene (about 860 kB) over
#: an existing file and prints what it raised.
QUOTA = textwrap.dedent(
    """
    import json, resource, sys
    import robots
    from cbopt.viz.scene import Scene

    resource.setrlimit(resource.RLIMIT_FSIZE, (64 * 1024, resource.RLIM_INFINITY))
    try:
        Scene(robots.load("two_link_arm")).save_html(sys.argv[1])
    except Exception as exc:
        print(json.dumps([type(exc).__name__, exc.errno, str(exc)]))
    """
)


def test_a_write_that_fails_midway_leaves_the_old_file_as_it_was(tmp_path):
    old = tmp_path / "scene.html"
    old.write_text("the old scene\n")
    result = subprocess.run(
        [sys.executable, "-c", QUOTA, str(old)], capture_output=True, text=True, timeout=300,
        env={**os.environ, "PYTHONPATH": str(ROOT)}, check=True,
    )  # fmt: skip
    kind, code, message = json.loads(result.stdout)
    assert (kind, code) == ("WriteError", errno.EFBIG), message
    assert str(old) in message and "File too large" in message
    assert _listing(tmp_path) == {"scene.html": b"the old scene\n"}  # no half file beside it


def test_data_that_is_not_json_leaves_the_old_file_as_it_was(tmp_path):
    path = files.write_json(tmp_path / "metrics.json", {"a": 1})
    with pytest.raises(WriteError, match="cannot be written as JSON"):
        files.write_json(path, {"a": object()})
    assert json.loads(path.read_text()) == {"a": 1}
    assert _listing(tmp_path) == {"metrics.json": b'{\n  "a": 1\n}\n'}


def test_a_link_is_followed(tmp_path):
    real = files.write_text(tmp_path / "real.txt", "old")
    (tmp_path / "link.txt").symlink_to(real)
    files.write_text(tmp_path / "link.txt", "new")
    assert (tmp_path / "link.txt").is_symlink() and real.read_text() == "new"


@pytest.mark.parametrize("bad", ["/proc/x", "file", "file/sub"])
def test_check_writable_dir_refuses_and_creates_nothing(tmp_path, bad):
    (tmp_path / "file").write_text("")
    path = bad if bad.startswith("/") else tmp_path / bad
    with pytest.raises(WriteError) as info:
        files.check_writable_dir(path)
    assert str(path) in str(info.value)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file"]


def test_check_writable_dir_accepts_a_folder_to_be_and_creates_nothing(tmp_path):
    assert files.check_writable_dir(tmp_path / "a" / "b") == tmp_path / "a" / "b"
    assert files.check_report_folder(tmp_path / "report") == tmp_path / "report"
    assert list(tmp_path.iterdir()) == []


def test_check_report_folder_refuses_a_file(tmp_path):
    (tmp_path / "report").write_text("")
    with pytest.raises(WriteError, match="it is a file, not a folder"):
        files.check_report_folder(tmp_path / "report")


def _old_report(target: Path) -> dict[str, bytes]:
    with files.report_folder(target) as folder:
        files.write_json(folder / "metrics.json", {"run": "old"})
        files.write_bytes(folder / "figure.png", b"old figure")
        files.write_bytes(folder / "sub" / "only_old.txt", b"gone after a new report")
    assert files.is_complete_report(target)
    return _listing(target)


def _manifest(folder: Path) -> dict:
    return json.loads((folder / files.MANIFEST).read_text())


def test_a_complete_report_replaces_the_old_one_whole(tmp_path):
    target = tmp_path / "report"
    _old_report(target)
    with files.report_folder(target) as folder:
        assert folder.parent == tmp_path and files.PARTIAL in folder.name
        assert _manifest(folder) == {"complete": False, "files": {}}
        assert not files.is_complete_report(folder)
        assert _listing(target)["figure.png"] == b"old figure"  # untouched while writing
        files.write_bytes(folder / "figure.png", b"new figure")
        files.write_json(folder / "metrics.json", {"run": "new"})
    assert set(_listing(target)) == {"figure.png", "metrics.json", files.MANIFEST}
    assert (target / "figure.png").read_bytes() == b"new figure"
    manifest = _manifest(target)
    assert manifest["complete"] is True and set(manifest["files"]) == {"figure.png", "metrics.json"}
    assert manifest["files"]["figure.png"] == {
        "bytes": 10, "sha256": hashlib.sha256(b"new figure").hexdigest()}  # fmt: skip
    assert files.is_complete_report(target)
    assert [p.name for p in tmp_path.iterdir()] == ["report"]  # no partial, no old report


def test_a_mixed_report_is_not_complete(tmp_path):
    target = tmp_path / "report"
    _old_report(target)
    (target / "figure.png").write_bytes(b"a newer figure beside the old metrics")
    assert not files.is_complete_report(target)
    _old_report(target)
    (target / "extra.png").write_bytes(b"a file the manifest does not list")
    assert not files.is_complete_report(target)
    assert not files.is_complete_report(tmp_path / "nothing_here")


def test_a_folder_that_holds_no_report_is_never_replaced(tmp_path):
    # ``--out .`` in a project folder: a report would replace the whole folder
    (tmp_path / "src").mkdir()
    (tmp_path / "src" / "code.py").write_text("precious")
    (tmp_path / "notes.txt").write_text("precious")
    with pytest.raises(WriteError, match="holds files but no report"):
        files.check_report_folder(tmp_path)
    with (
        pytest.raises(WriteError, match="holds files but no report"),
        files.report_folder(tmp_path),
    ):
        pytest.fail("the block must not run")
    assert _listing(tmp_path) == {"src/code.py": b"precious", "notes.txt": b"precious"}


def test_a_report_from_before_manifests_is_replaced(tmp_path):
    target = tmp_path / "report"
    files.write_json(target / "metrics.json", {"run": "old, no manifest"})
    files.write_bytes(target / "figure.png", b"old figure")
    files.check_report_folder(target)
    with files.report_folder(target) as folder:
        files.write_json(folder / "metrics.json", {"run": "new"})
    assert set(_listing(target)) == {"metrics.json", files.MANIFEST}


@pytest.mark.parametrize("failure", [RuntimeError, KeyboardInterrupt])
def test_a_failed_report_leaves_the_old_one_whole(tmp_path, failure):
    target = tmp_path / "report"
    old = _old_report(target)
    with pytest.raises(failure), files.report_folder(target) as folder:
        files.write_bytes(folder / "figure.png", b"new figure")
        raise failure("the run failed")
    assert _listing(target) == old
    assert [p.name for p in tmp_path.iterdir()] == ["report"]


#: A report writer killed outright (SIGKILL) after its first figure.
KILLED = textwrap.dedent(
    """
    import os, signal, sys
    from cbopt import files

    with files.report_folder(sys.argv[1]) as folder:
        files.write_bytes(folder / "figure.png", b"new figure")
        os.kill(os.getpid(), signal.SIGKILL)
    """
)


def test_a_killed_report_leaves_the_old_one_whole_and_its_partial_marked(tmp_path):
    target = tmp_path / "report"
    old = _old_report(target)
    result = subprocess.run([sys.executable, "-c", KILLED, str(target)], timeout=120,
                            env={**os.environ, "PYTHONPATH": str(ROOT)}, check=False)  # fmt: skip
    assert result.returncode == -signal.SIGKILL
    assert _listing(target) == old and files.is_complete_report(target)
    (partial,) = (p for p in tmp_path.iterdir() if p.name != "report")
    assert partial.name.startswith(f".report{files.PARTIAL}")  # incomplete, by its name
    assert _manifest(partial)["complete"] is False  # and by its manifest
    assert _listing(partial)["figure.png"] == b"new figure"
    with files.report_folder(target) as folder:  # the next run removes what was left
        files.write_json(folder / "metrics.json", {"run": "new"})
    assert [p.name for p in tmp_path.iterdir()] == ["report"]
    assert set(_listing(target)) == {"metrics.json", files.MANIFEST}


def test_a_report_cannot_replace_a_file(tmp_path):
    (tmp_path / "report").write_text("a file")
    with (
        pytest.raises(WriteError, match="it is a file, not a folder"),
        files.report_folder(tmp_path / "report"),
    ):
        pytest.fail("the block must not run")
    assert (tmp_path / "report").read_text() == "a file"

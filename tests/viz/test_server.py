"""The live meshcat server (cbopt.viz.server): it dies with its parent whatever the signal,
no command waits on a dead or hung server longer than its reply timeout, and closing a
scene gives back every descriptor, thread and process it took. Real servers, real signals."""

from __future__ import annotations

import os
import select
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from cbopt.errors import ArgumentTypeError, InputError, ServerError
from cbopt.viz.scene import Scene
from cbopt.viz.server import MeshcatServer, ServerSettings

ROOT = Path(__file__).resolve().parents[2]

#: How long a server may outlive its parent.
GRACE_S = 2.0

#: A process holding a live scene: it prints its server's pid, then waits for its stdin to
#: close (or for a signal). ``THREAD`` opens the scene on a worker thread, where the kernel's
#: parent-death signal cannot be used and the server's watchdog alone must end it.
CHILD = textwrap.dedent(
    """
    import sys, threading
    import robots
    from cbopt.viz.scene import Scene

    def open_scene():
        global scene
        scene = Scene(robots.load("two_link_arm"), server=True)

    if THREAD:
        worker = threading.Thread(target=open_scene)
        worker.start()
        worker.join()
    else:
        open_scene()
    print(scene.server.pid, flush=True)
    sys.stdin.readline()
    """
)


def running(pid: int) -> bool:
    """Whether process ``pid`` runs (an unreaped zombie does not): read from /proc."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except (FileNotFoundError, ProcessLookupError):
        return False
    return stat.rsplit(")", 1)[1].split()[0] not in ("Z", "X")


def seconds_until_gone(pid: int, limit: float) -> float | None:
    """Poll ``pid`` every 10 ms; the seconds until it no longer ran, ``None`` past ``limit``."""
    start = time.monotonic()
    while running(pid):
        if time.monotonic() - start > limit:
            return None
        time.sleep(0.01)
    return time.monotonic() - start


def start_child(thread: bool) -> tuple[subprocess.Popen[str], int]:
    """A child holding a live scene, and its server's pid."""
    child = subprocess.Popen(
        [sys.executable, "-c", f"THREAD = {thread}\n{CHILD}"],
        stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
    )  # fmt: skip
    assert child.stdout is not None
    if not select.select([child.stdout], [], [], 120)[0]:
        child.kill()
        pytest.fail("the child did not report its server within 120 s")
    line = child.stdout.readline()
    assert line.strip().isdigit(), f"the child failed: {line!r} (exit {child.wait()})"
    pid = int(line)
    assert running(pid)
    return child, pid


@pytest.mark.parametrize("ending", ["SIGTERM", "SIGHUP", "SIGKILL", "exit"])
def test_the_server_dies_with_its_parent(ending):
    child, pid = start_child(thread=False)
    if ending == "exit":  # a normal exit without Scene.close(): the scene's finalizer
        assert child.stdin is not None
        child.stdin.close()
    else:
        child.send_signal(getattr(signal, ending))
    child.wait(timeout=30)
    gone = seconds_until_gone(pid, GRACE_S)
    assert gone is not None, f"the server {pid} outlived its parent ({ending}) by > {GRACE_S} s"
    print(f"{ending}: server {pid} gone {gone:.3f} s after its parent")


def test_the_watchdog_ends_a_server_started_off_the_main_thread():
    # no PR_SET_PDEATHSIG there: the server notices its parent is gone by itself
    child, pid = start_child(thread=True)
    child.kill()
    child.wait(timeout=30)
    gone = seconds_until_gone(pid, GRACE_S)
    assert gone is not None, f"the server {pid} outlived its killed parent by > {GRACE_S} s"
    print(f"watchdog: server {pid} gone {gone:.3f} s after its parent")


def test_a_killed_server_raises_server_error_within_the_reply_timeout(arm):
    settings = ServerSettings(reply_timeout=1)
    with Scene(arm, server=settings) as scene:
        server = scene.server
        assert server is not None
        scene.show(arm.q0)  # a live server answers
        os.kill(server.pid, signal.SIGKILL)
        start = time.monotonic()
        with pytest.raises(ServerError, match=f"pid {server.pid}") as info:
            scene.show(arm.q0)
        assert time.monotonic() - start < settings.reply_timeout + 0.5
        assert info.value.pid == server.pid and not server.alive
        with pytest.raises(ServerError, match="open a new Scene"):  # every later command
            scene.show(arm.q0)
        assert "handle_command_bytearray" in scene.html()  # the recording goes on


def test_a_hung_server_raises_server_error_within_the_reply_timeout(arm):
    settings = ServerSettings(reply_timeout=1)
    with Scene(arm, server=settings) as scene:
        server = scene.server
        assert server is not None
        os.kill(server.pid, signal.SIGSTOP)  # alive, but never answers
        start = time.monotonic()
        with pytest.raises(ServerError, match="did not answer within 1 s"):
            scene.show(arm.q0)
        waited = time.monotonic() - start
        assert settings.reply_timeout - 0.1 < waited < settings.reply_timeout + 0.5
        assert seconds_until_gone(server.pid, GRACE_S) is not None  # and it was ended


def test_a_server_that_does_not_start_in_time_is_ended():
    settings = ServerSettings(start_timeout=0.001)
    with pytest.raises(ServerError, match="did not start within") as info:
        MeshcatServer(settings)
    assert info.value.pid is not None
    assert seconds_until_gone(info.value.pid, GRACE_S) is not None


def _descriptors() -> int:
    return len(os.listdir("/proc/self/fd"))


def _threads() -> int:
    return len(os.listdir("/proc/self/task"))


def test_thirty_scenes_give_back_every_descriptor(arm):
    """A descriptor kept per scene, or per server killed under its scene (three of them),
    would leave more than the two the check allows."""
    Scene(arm, server=True).close()  # first use: lazy imports, zmq's first context
    fds, threads, pids = _descriptors(), _threads(), []
    for k in range(30):
        with Scene(arm, server=ServerSettings(reply_timeout=1)) as scene:
            assert scene.server is not None
            pids.append(scene.server.pid)
            scene.show(arm.q0)
            if k % 10 == 9:  # a server gone under the scene is released as well
                os.kill(scene.server.pid, signal.SIGKILL)
                with pytest.raises(ServerError):
                    scene.show(arm.q0)
    print(f"descriptors {fds} → {_descriptors()}, threads {threads} → {_threads()}")
    assert abs(_descriptors() - fds) <= 2
    assert _threads() <= threads
    assert [pid for pid in pids if running(pid)] == []


def test_settings_are_checked(arm):
    with pytest.raises(ArgumentTypeError, match="server must be bool or ServerSettings"):
        Scene(arm, server="yes")  # type: ignore[arg-type]
    with pytest.raises(InputError, match="reply_timeout"):
        ServerSettings(reply_timeout=0)
    with pytest.raises(InputError, match="start_timeout"):
        ServerSettings(start_timeout=float("inf"))
    with pytest.raises(ArgumentTypeError, match="watchdog_interval"):
        ServerSettings(watchdog_interval="0.1")  # type: ignore[arg-type]

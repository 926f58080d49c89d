"""The live meshcat server of a :class:`~cbopt.viz.scene.Scene`, a process cbopt owns.

meshcat 0.3.2 starts its server in a new session and relies on ``atexit`` to end it, so a
parent ended by SIGTERM, SIGHUP or SIGKILL leaves the server running; its client socket has
no timeouts, so a command to a dead server blocks forever; and each closed window keeps two
pipes and a socket open. :class:`MeshcatServer` starts meshcat's own server
(``meshcat.servers.zmqserver.ZMQWebSocketBridge``) through this module instead:

- **The server dies with its parent, whatever the signal.** It stays in the parent's
  process group (a terminal's SIGHUP or a group SIGTERM reaches it too); on Linux it asks
  the kernel for SIGKILL when its parent dies (``prctl(PR_SET_PDEATHSIG)``, only when the
  scene was opened on the main thread: the kernel ties that signal to the thread that
  started the process); and a watchdog thread in the server exits as soon as its parent
  process is gone (``os.getppid()`` changes), every :attr:`ServerSettings.watchdog_interval`
  seconds — which covers SIGKILL of the parent on every POSIX system. The server ignores
  SIGINT: Ctrl-C is the parent's to handle, the server follows the parent.
- **No call waits forever.** Starting waits at most :attr:`ServerSettings.start_timeout`;
  every command waits at most :attr:`ServerSettings.reply_timeout` for the server's reply
  (zmq ``SNDTIMEO`` / ``RCVTIMEO``, ``LINGER`` 0). A server that has exited or does not
  answer raises :class:`~cbopt.errors.ServerError` (a
  :class:`~cbopt.errors.VisualizationError`); the server is then ended and every later
  command raises the same way.
- **Closing releases everything**: the socket and its zmq context, the start-up pipes
  (closed as soon as the server has reported its URLs) and the process (killed and
  reaped). A server never closed is ended when its object is collected or at exit.

``python -m cbopt.viz.server --parent PID`` is the server side (what :class:`MeshcatServer`
runs); it reports ``{"zmq_url": …, "web_url": …}`` as one JSON line on stdout, then sends
its output to ``/dev/null``.
"""

from __future__ import annotations

import argparse
import contextlib
import ctypes
import ctypes.util
import json
import os
import select
import signal
import subprocess
import sys
import threading
import time
import weakref
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import umsgpack
import zmq

from cbopt.checks import positive
from cbopt.errors import ServerError


@dataclass(frozen=True)
class ServerSettings:
    """Time limits of a live meshcat server, in seconds: ``start_timeout``, how long it may
    take to start; ``reply_timeout``, how long one command may wait for its reply;
    ``watchdog_interval``, how often its watchdog checks that its parent still runs."""

    #: How long the server may take to start and report its URLs.
    start_timeout: float = 30.0
    #: How long one command may wait for the server's reply (meshcat answers each at once;
    #: a large mesh takes milliseconds).
    reply_timeout: float = 5.0
    #: How often the server's watchdog checks that its parent process still runs.
    watchdog_interval: float = 0.1

    def __post_init__(self) -> None:
        for name in ("start_timeout", "reply_timeout", "watchdog_interval"):
            object.__setattr__(self, name, positive(getattr(self, name), f"ServerSettings.{name}"))


class _Resources:
    """What a server holds in this process; released once (by close, collection or exit)."""

    def __init__(self, process: subprocess.Popen[bytes]) -> None:
        self.process = process
        self.context: zmq.Context[Any] | None = None
        self.socket: zmq.Socket[Any] | None = None

    def close_pipes(self) -> None:
        for stream in (self.process.stdout, self.process.stderr, self.process.stdin):
            if stream is not None:
                with contextlib.suppress(OSError):
                    stream.close()

    def release(self) -> None:
        if self.socket is not None:
            self.socket.close(linger=0)
            self.socket = None
        if self.context is not None:
            self.context.term()
            self.context = None
        self.close_pipes()
        if self.process.poll() is None:
            with contextlib.suppress(ProcessLookupError):
                self.process.kill()
        with contextlib.suppress(subprocess.TimeoutExpired):
            self.process.wait(timeout=5.0)  # SIGKILL: reaped at once


class MeshcatServer:
    """A meshcat server process owned by this process (see the module docstring), with
    the time limits of ``settings`` (:class:`ServerSettings`, the defaults if ``None``).

    ``web_url`` is the page to open in a browser, ``zmq_url`` where commands go, ``pid``
    the server's process id. :meth:`send` forwards one meshcat command; :meth:`close` (safe
    to call twice) ends the server and releases every descriptor.
    """

    def __init__(self, settings: ServerSettings | None = None) -> None:
        self.settings = ServerSettings() if settings is None else settings
        on_main_thread = threading.current_thread() is threading.main_thread()
        command = [sys.executable, "-u", "-m", "cbopt.viz.server", "--parent", str(os.getpid()),
                   "--interval", repr(self.settings.watchdog_interval)]  # fmt: skip
        if on_main_thread and sys.platform.startswith("linux"):
            command.append("--death-signal")
        env = dict(os.environ)
        roots = [str(Path(__file__).resolve().parents[2]), env.get("PYTHONPATH", "")]
        env["PYTHONPATH"] = os.pathsep.join(r for r in roots if r)
        try:
            process = subprocess.Popen(command, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                                       stderr=subprocess.PIPE, env=env)  # fmt: skip
        except OSError as exc:
            raise ServerError(f"cannot start a meshcat server: {exc}") from exc
        self.process = process
        self._resources = _Resources(process)
        self._finalizer = weakref.finalize(self, self._resources.release)
        self._failure: str | None = None
        try:
            info = self._handshake()
            self.zmq_url: str = info["zmq_url"]
            self.web_url: str = info["web_url"]
            context: zmq.Context[Any] = zmq.Context()
            self._resources.context = context
            socket = context.socket(zmq.REQ)
            self._resources.socket = socket
            timeout_ms = max(1, round(1000 * self.settings.reply_timeout))
            socket.setsockopt(zmq.LINGER, 0)
            socket.setsockopt(zmq.RCVTIMEO, timeout_ms)
            socket.setsockopt(zmq.SNDTIMEO, timeout_ms)
            socket.connect(self.zmq_url)
        except BaseException:
            self.close()
            raise
        finally:
            self._resources.close_pipes()

    @property
    def pid(self) -> int:
        """The server's process id."""
        return self.process.pid

    @property
    def alive(self) -> bool:
        """Whether the server runs and this object can still talk to it."""
        return self._resources.socket is not None and self.process.poll() is None

    def _handshake(self) -> dict[str, str]:
        """The server's one JSON line, read within ``start_timeout``."""
        stdout = self.process.stdout
        assert stdout is not None
        deadline, data = time.monotonic() + self.settings.start_timeout, b""
        while b"\n" not in data:
            remaining = deadline - time.monotonic()
            ready = select.select([stdout], [], [], max(0.0, remaining))[0] if remaining > 0 else []
            if not ready:
                raise ServerError(f"the meshcat server (pid {self.pid}) did not start within "
                                  f"{self.settings.start_timeout:g} s", self.pid)  # fmt: skip
            chunk = os.read(stdout.fileno(), 4096)
            if not chunk:
                raise ServerError(f"the meshcat server (pid {self.pid}) exited while starting"
                                  f"{self._exit_details()}", self.pid)  # fmt: skip
            data += chunk
        line = data.split(b"\n", 1)[0]
        try:
            info = json.loads(line)
        except ValueError:
            info = None
        if isinstance(info, dict) and "error" in info:
            raise ServerError(f"the meshcat server cannot start: {info['error']}", self.pid)
        if not (isinstance(info, dict) and {"zmq_url", "web_url"} <= info.keys()):
            raise ServerError(f"the meshcat server (pid {self.pid}) reported {line[:200]!r}; "
                              'expected {"zmq_url": …, "web_url": …}', self.pid)  # fmt: skip
        return {"zmq_url": str(info["zmq_url"]), "web_url": str(info["web_url"])}

    def _exit_details(self) -> str:
        try:
            code = self.process.wait(timeout=2.0)
        except subprocess.TimeoutExpired:
            return ""
        stderr = self.process.stderr
        text = b"" if stderr is None else stderr.read()
        last = text.decode(errors="replace").strip().splitlines()[-3:]
        return f" (exit code {code}" + (": " + " / ".join(last) if last else "") + ")"

    def send(self, command: Any) -> None:
        """Forward one meshcat command (``meshcat.commands.*``) and wait for the server's
        reply, at most ``reply_timeout`` seconds. Raises :class:`~cbopt.errors.ServerError`
        when the server is closed, has exited or does not answer in time."""
        socket = self._resources.socket
        if socket is None:
            raise ServerError(self._failure or f"the meshcat server (pid {self.pid}) is "
                              "closed; expected a live server: open a new "
                              "Scene(robot, server=True)", self.pid)  # fmt: skip
        code = self.process.poll()
        if code is not None:
            self._fail(f"has exited (exit code {code})")
        data = command.lower()
        try:
            socket.send_multipart(
                [data["type"].encode(), data["path"].encode(), umsgpack.packb(data)]
            )
            socket.recv()
        except zmq.Again:
            self._fail(f"did not answer within {self.settings.reply_timeout:g} s")
        except zmq.ZMQError as exc:
            self._fail(f"failed to exchange a command ({exc})")

    def _fail(self, reason: str) -> None:
        self._failure = (
            f"the meshcat server {self.web_url} (pid {self.pid}) {reason}; expected a running "
            "server. The scene is still recorded (save_html works); open a new "
            "Scene(robot, server=True) to view it live"
        )
        self.close()
        raise ServerError(self._failure, self.pid)

    def close(self) -> None:
        """End the server and release its socket, context, pipes and process."""
        self._finalizer()

    def __enter__(self) -> MeshcatServer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


# ---------------------------------------------------------------------- the server side
def _set_parent_death_signal(signum: int) -> None:
    """Linux ``prctl(PR_SET_PDEATHSIG, signum)``: the kernel sends ``signum`` to this process
    when the thread that started it ends."""
    libc = ctypes.CDLL(ctypes.util.find_library("c"), use_errno=True)
    if libc.prctl(1, signum, 0, 0, 0) != 0:  # PR_SET_PDEATHSIG = 1
        raise OSError(ctypes.get_errno(), "prctl(PR_SET_PDEATHSIG) failed")


def _watchdog(parent: int, interval: float) -> None:
    """Exit the process as soon as ``parent`` is no longer its parent (it died)."""
    while os.getppid() == parent:
        time.sleep(interval)
    os._exit(0)


def _report(info: dict[str, str]) -> None:
    sys.stdout.write(json.dumps(info) + "\n")
    sys.stdout.flush()


def _serve(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m cbopt.viz.server")
    parser.add_argument("--parent", type=int, required=True, help="the owner's process id")
    parser.add_argument("--interval", type=float, default=0.1, help="watchdog period (s)")
    parser.add_argument("--death-signal", action="store_true", help="PR_SET_PDEATHSIG (Linux)")
    args = parser.parse_args(argv)
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's; we follow it
    if args.death_signal:
        _set_parent_death_signal(signal.SIGKILL)
    if os.getppid() != args.parent:  # the parent died before we could watch it
        os._exit(0)
    threading.Thread(target=_watchdog, args=(args.parent, args.interval), daemon=True).start()
    try:
        from meshcat.servers.zmqserver import ZMQWebSocketBridge

        bridge = ZMQWebSocketBridge()
    except Exception as exc:
        _report({"error": f"{type(exc).__name__}: {exc}"})
        os._exit(1)
    _report({"zmq_url": bridge.zmq_url, "web_url": bridge.web_url})
    null = os.open(os.devnull, os.O_WRONLY)  # nobody reads the pipes from now on
    os.dup2(null, 1)
    os.dup2(null, 2)
    os.close(null)
    bridge.run()


if __name__ == "__main__":
    _serve()

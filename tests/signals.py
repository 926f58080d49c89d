"""For tests that interrupt a child process: its SIGINT at the default whatever this
process inherited (a shell's background job ignores SIGINT, and so would its children)."""

from __future__ import annotations

import signal


def default_sigint() -> None:
    """A ``preexec_fn``: SIGINT back to its default, so that the child's Python raises
    ``KeyboardInterrupt`` on it."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)

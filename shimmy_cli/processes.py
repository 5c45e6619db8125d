"""Process plumbing shared by the executor and the console script (`launch`), light enough to
import before the numerical libraries: the default number of worker processes, Ctrl-C
held while processes start, and dying with the parent."""

from __future__ import annotations

import os
import signal
import sys
import threading
from contextlib import contextmanager

DEFAULT_JOBS = 2  # worker processes unless --jobs says otherwise


@contextmanager
def sigint_held():
    """Ctrl-C held for the block and honoured as soon as it ends (KeyboardInterrupt), never
    dropped. Main thread only (elsewhere a no-op). The signal is blocked in this thread, so a
    process or thread started inside is born with it blocked (the mask survives fork and exec:
    a worker still importing never sees it, and ignores it once it runs, `executor`); a
    Ctrl-C that reaches another thread of this process is recorded by the handler meanwhile."""
    if threading.current_thread() is not threading.main_thread() or not hasattr(signal, "pthread_sigmask"):
        yield  # (on Windows nothing is held: there the workers are not forked from a server)
        return
    received = []
    previous = signal.signal(signal.SIGINT, lambda *_: received.append(True))
    signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})  # one held is delivered here
        # signal.signal first runs the handlers of signals already delivered: the one just
        # unblocked is recorded before the previous handler is back
        signal.signal(signal.SIGINT, previous)
    if received and previous != signal.SIG_IGN:
        if callable(previous):
            previous(signal.SIGINT, None)  # Python's default raises KeyboardInterrupt
        raise KeyboardInterrupt


MAIN_PID_VARIABLE = "SHIMMY_MAIN_PID"  # the console script's pid, for the fork server it starts


def die_with_parent(parent: int | None = None):
    """(Linux) SIGTERM to this process when its parent ends, however it ends (PR_SET_PDEATHSIG);
    where the parent has ended already, this process ends now. parent: the pid the parent
    had (default: this process's parent now; an orphan's parent is already someone else).
    Elsewhere a no-op."""
    if not sys.platform.startswith("linux"):
        return
    if parent is None:
        parent = os.getppid()
    try:
        import ctypes

        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGTERM)  # 1 = PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        return
    if os.getppid() != parent:  # the parent ended before the request took effect
        os._exit(1)

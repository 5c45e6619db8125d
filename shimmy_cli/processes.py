"""Process plumbing shared by the executor and the console script (`launch`), light enough to
import before the numerical libraries: the default number of worker processes, Ctrl-C
ignored around starting processes, and dying with the parent."""

from __future__ import annotations

import os
import signal
import sys
import threading
from contextlib import contextmanager

DEFAULT_JOBS = 2  # worker processes unless --jobs says otherwise


@contextmanager
def sigint_ignored():
    """SIGINT ignored in this process for the block (main thread only; elsewhere a no-op). A
    process started inside it ignores Ctrl-C from birth (an ignored signal stays ignored across
    exec)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


def die_with_parent():
    """(Linux) SIGTERM to this process when its parent ends, however it ends (PR_SET_PDEATHSIG);
    where the parent has ended already, this process ends now. Elsewhere a no-op."""
    if not sys.platform.startswith("linux"):
        return
    parent = os.getppid()
    try:
        import ctypes

        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGTERM)  # 1 = PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        return
    if os.getppid() != parent:  # the parent ended before the request took effect
        os._exit(1)

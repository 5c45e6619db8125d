"""How work is spread: one `Executor` value (processes, backend, progress) for every stage."""

from __future__ import annotations

import os
import signal
import sys
import warnings
from dataclasses import dataclass

from joblib import Parallel, delayed, parallel_config

from .errors import ShimmyInputError
from .processes import DEFAULT_JOBS, die_with_parent, sigint_held

BACKENDS = ("loky", "dask")
# loky replaces a worker whose memory, after garbage collection, has grown by 300 MB since its
# first task, and warns of a "memory leak" on the user's terminal; the Floquet stage's
# monodromy matrices in the undamped low-speed lobes (thousands of rows where the mesh is
# refined) leave the heap that large. The replacement costs a worker start and changes nothing.
warnings.filterwarnings("ignore", message="A worker stopped while some jobs were given to the executor", category=UserWarning)
# joblib's note, after a Ctrl-C, that the tasks still running were cancelled: the user asked for it
warnings.filterwarnings(
    "ignore", message=r"\d+ tasks (have been successfully executed|which were still being processed)", category=UserWarning
)


@dataclass(frozen=True)
class Executor:
    """jobs: worker processes (loky); backend "dask" sends the work to the dask.distributed
    scheduler at `scheduler` (an address such as tcp://127.0.0.1:8786); progress: a progress
    bar on stderr."""

    jobs: int = DEFAULT_JOBS
    backend: str = "loky"
    scheduler: str | None = None
    progress: bool = True

    def __post_init__(self):
        if self.backend not in BACKENDS:
            raise ShimmyInputError(f"backend {self.backend!r} must be 'loky' or 'dask'")
        if self.backend == "dask" and not self.scheduler:
            raise ShimmyInputError("backend dask needs a scheduler address (e.g. tcp://127.0.0.1:8786)")
        if isinstance(self.jobs, bool) or not isinstance(self.jobs, int) or self.jobs < 1:
            raise ShimmyInputError(f"jobs = {self.jobs!r} must be a positive integer")

    def map(self, func, items, description: str = "", cost=None) -> list:
        """[func(item) for item in items], in order. cost(item): a guess of its work; the
        dearest are started first (so that the last to finish is not a dear one started late)."""
        items = list(items)
        if cost is not None and len(items) > 1:
            order = sorted(range(len(items)), key=lambda i: cost(items[i]), reverse=True)
            done = self.map(func, [items[i] for i in order], description)
            results = [None] * len(items)
            for i, r in zip(order, done, strict=True):
                results[i] = r
            return results
        if self.backend == "dask":
            return _dask_map(func, items, self.scheduler)
        if self.jobs == 1 or len(items) <= 1:
            return self._collect(map(func, items), len(items), description)
        return self.submit(func, items, description or "working")()

    @property
    def pooled(self) -> bool:
        """Whether the work goes to this machine's worker processes (loky, jobs > 1)."""
        return self.backend == "loky" and self.jobs > 1

    def submit(self, func, items, description: str = ""):
        """Start [func(item) for item in items] on the worker processes without waiting
        (computed at once where the executor has none: not `pooled`, here or on the dask
        cluster); returns a function that waits for the results and returns them in order
        (with a description: a progress bar while it waits)."""
        items = list(items)
        if not self.pooled:
            local = not description and self.backend != "dask"  # (dask: its cluster, without a bar)
            results = [func(it) for it in items] if local else self.map(func, items, description)
            return lambda: results
        # Workers ignore Ctrl-C: the parent gets it, and joblib ends the workers on the way out.
        # While the call starts (and spawns) them, a Ctrl-C is held and honoured once they are
        # up (`sigint_held`): they are born with it blocked, so that one arriving while a worker
        # still imports prints no traceback of the worker's, and the parent never drops it.
        with parallel_config(backend="loky", initializer=_ignore_sigint):
            with sigint_held():
                pending = Parallel(n_jobs=self.jobs, return_as="generator", max_nbytes=None)(delayed(func)(it) for it in items)
        if not description:
            return lambda: list(pending)
        return lambda: self._collect(pending, len(items), description)

    def _collect(self, iterator, total: int, description: str) -> list:
        if not self.progress:
            return list(iterator)
        from rich.console import Console
        from rich.progress import Progress

        results = []
        with Progress(console=Console(stderr=True), transient=True) as bar:
            task = bar.add_task(description or "working", total=total)
            for res in iterator:
                results.append(res)
                bar.advance(task)
        return results


SERIAL = Executor(jobs=1, progress=False)


def _ignore_sigint():
    """Worker start-up: leave Ctrl-C to the parent, and die with the parent even if it is
    killed outright (`die_with_parent`), removing the file it was writing."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, _end_worker)
    die_with_parent()


def _end_worker(signum, _frame):
    """A worker told to end (its parent ended): the temporary file of a write in progress
    removed (`store.discard_unfinished`), then out at once."""
    store = sys.modules.get("shimmy_cli.store")
    if store is not None:
        store.discard_unfinished()
    os._exit(128 + signum)


def _dask_map(func, items, scheduler):
    try:
        from distributed import Client
    except ImportError:  # pragma: no cover - a declared dependency
        raise ShimmyInputError("backend dask needs the package 'distributed'") from None
    try:
        client = Client(scheduler, timeout=10)
    except OSError as exc:
        raise ShimmyInputError(f"cannot reach the dask scheduler at {scheduler!r} ({exc})") from None
    # the client's own map: joblib's dask backend runs every item in this process where the
    # cluster has a single core (it takes one job for no parallelism)
    with client:
        return client.gather(client.map(func, items, pure=False))


def check_scheduler(address: str, timeout: float = 5.0):
    """Reach the dask scheduler at `address` once (before any work is sent); ShimmyInputError
    naming it if it cannot be reached."""
    try:
        from distributed import Client
    except ImportError:  # pragma: no cover - a declared dependency
        raise ShimmyInputError("backend dask needs the package 'distributed'") from None
    try:
        with Client(address, timeout=timeout):
            pass
    except (OSError, ValueError, TypeError) as exc:
        raise ShimmyInputError(f"cannot reach the dask scheduler at {address!r} ({exc})") from None

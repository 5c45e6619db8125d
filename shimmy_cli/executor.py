"""How work is spread: one `Executor` value (processes, backend, progress) for every stage."""

from __future__ import annotations

import signal
import sys
import threading
import warnings
from collections import deque
from collections.abc import Callable
from concurrent.futures import Future, as_completed
from contextlib import contextmanager
from dataclasses import dataclass, field

from .errors import ShimmyInputError

BACKENDS = ("loky", "dask")
# loky replaces a worker whose memory, after garbage collection, has grown by 300 MB since its
# first task, and warns of a "memory leak" on the user's terminal; the Floquet stage's
# monodromy matrices in the undamped low-speed lobes (thousands of rows where the mesh is
# refined) leave the heap that large. The replacement costs a worker start and changes nothing.
warnings.filterwarnings("ignore", message="A worker stopped while some jobs were given to the executor", category=UserWarning)


@dataclass(frozen=True)
class Executor:
    """jobs: processes at work (loky): this one and jobs - 1 worker processes; backend "dask"
    sends the work to the dask.distributed scheduler at `scheduler` (an address such as
    tcp://127.0.0.1:8786); progress: a progress bar on stderr."""

    jobs: int = 2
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
        if not self.pooled or len(items) <= 1:
            return self._collect(map(func, items), len(items), description or "working")
        return self.submit(func, items, description or "working")()

    def start_workers(self) -> Executor:
        """Start the worker processes now (where `pooled`), so that they import the stages
        while this process plans the work; the executor itself."""
        if self.pooled:
            _queue(self.jobs - 1)
        return self

    @property
    def pooled(self) -> bool:
        """Whether the work is shared with this machine's worker processes (loky, jobs > 1)."""
        return self.backend == "loky" and self.jobs > 1

    def submit(self, func, items, description: str = ""):
        """Start [func(item) for item in items] without waiting: queued for the jobs - 1 worker
        processes, behind the work queued before (computed at once where the executor has none:
        not `pooled`). Returns a function that waits for the results and returns them in order;
        while it waits, this process takes the items no worker has taken yet, in order (with a
        description: a progress bar meanwhile)."""
        items = list(items)
        if not self.pooled:
            results = self.map(func, items, description) if description else [func(it) for it in items]
            return lambda: results
        queue = _queue(self.jobs - 1)
        jobs = queue.add(func, items)
        return lambda: self._shared(queue, jobs, description)

    def _shared(self, queue, jobs, description):
        """The results of `jobs`: those no worker has taken computed by this process, on one
        BLAS thread as in the workers (where numpy was loaded before shimmy_cli set that, a
        second BLAS thread would contend with the worker for the cores: dense charts 2x slower)."""
        from threadpoolctl import threadpool_limits

        with self._bar(len(jobs), description) as advance, threadpool_limits(limits=1, user_api="blas"):
            try:
                while (job := queue.take(jobs)) is not None:
                    job.future.set_result(job.func(job.item))
                    advance()
                # while the workers end this map, the jobs queued after it (the figures of the
                # stages before, a started stage's work) are done here rather than waited for
                while not all(j.future.done() for j in jobs) and (other := queue.take()) is not None:
                    other.run()
                for _ in as_completed([j.future for j in jobs if j.where == "worker"]):
                    advance()
                return [job.future.result() for job in jobs]
            except BaseException:
                queue.drop(jobs)
                raise

    def _collect(self, iterator, total: int, description: str) -> list:
        results = []
        with self._bar(total, description) as advance:
            for res in iterator:
                results.append(res)
                advance()
        return results

    @contextmanager
    def _bar(self, total: int, description: str):
        """A progress bar on stderr (where progress and a description are asked for): yields
        the function that advances it by one."""
        if not (self.progress and description):
            yield lambda: None
            return
        from rich.console import Console
        from rich.progress import Progress

        with Progress(console=Console(stderr=True), transient=True) as bar:
            task = bar.add_task(description, total=total)
            yield lambda: bar.advance(task)


def _pool(workers: int):
    """The loky pool of `workers` worker processes (reused from call to call; idle ones end
    after 5 minutes). Workers ignore Ctrl-C, from birth (an ignored signal stays ignored across
    exec): the parent gets it and ends them, and a Ctrl-C while one still imports prints no
    traceback of its own."""
    from joblib.externals.loky import get_reusable_executor

    with _sigint_ignored():
        return get_reusable_executor(max_workers=workers, timeout=300, initializer=_ignore_sigint)


@dataclass(eq=False)
class _Job:
    func: Callable
    item: object
    future: Future = field(default_factory=Future)
    where: str = ""  # "" waiting, "worker" handed to a worker, "here" taken by this process

    def run(self):
        """Run here; the result or the error goes to the future (its map's waiter raises it)."""
        try:
            self.future.set_result(self.func(self.item))
        except Exception as exc:  # noqa: BLE001 - handed to whoever waits for the job
            self.future.set_exception(exc)


class _Queue:
    """Work shared by this process and `workers` worker processes, first in first out. A
    worker is handed a job only when it is free (by a thread of this process that waits for
    that), so a job no worker holds yet can still be taken here: loky itself would hand the
    jobs on at once, and then they could no longer be taken."""

    def __init__(self, workers: int):
        self.workers = workers
        self.pending: deque[_Job] = deque()
        self.ready = threading.Condition()
        # A worker is handed no job before it has started and imported the stages (about a
        # second, which this process spends on the jobs): each starts with `_ready`.
        self.busy = workers
        with _sigint_ignored():  # a worker started now ignores Ctrl-C from birth
            for _ in range(workers):
                _pool(workers).submit(_ready).add_done_callback(lambda r: self._done(None, r))
        threading.Thread(target=self._hand_out, name="shimmy-dispatch", daemon=True).start()

    def add(self, func, items) -> list[_Job]:
        jobs = [_Job(func, it) for it in items]
        with self.ready:
            self.pending.extend(jobs)
            free = [self._next() for _ in range(min(self.workers - self.busy, len(self.pending)))]
        with _sigint_ignored():  # handed on from this thread: a worker started now ignores Ctrl-C
            for job in free:
                self._send(job)
        return jobs

    def take(self, jobs=None) -> _Job | None:
        """The first of `jobs` (of all) still waiting, now this process's; None if there is none."""
        with self.ready:
            job = next((j for j in (self.pending if jobs is None else jobs) if not j.where), None)
            if job is not None:
                job.where = "here"
                self.pending.remove(job)
        return job

    def drop(self, jobs):
        """Forget the waiting jobs of a failed or interrupted map; the workers are stopped at
        once if they hold one of them."""
        with self.ready:
            for job in jobs:
                if not job.where:
                    job.where = "here"
                    self.pending.remove(job)
                    job.future.cancel()
        if not all(job.future.done() for job in jobs):
            _pool(self.workers).shutdown(wait=False, kill_workers=True)

    def _next(self) -> _Job:
        """The first waiting job, now a worker's (with self.ready held)."""
        job = self.pending.popleft()
        job.where = "worker"
        self.busy += 1
        return job

    def _send(self, job):
        try:
            remote = _pool(self.workers).submit(job.func, job.item)
        except Exception as exc:  # noqa: BLE001 - the pool broke or was shut down: the job's error
            self._done(job, None, exc)
            return
        remote.add_done_callback(lambda r, job=job: self._done(job, r))

    def _hand_out(self):
        """Hands the next job to a worker that has become free (after the first ones, which
        `add` hands on)."""
        while True:
            with self.ready:
                self.ready.wait_for(lambda: self.pending and self.busy < self.workers)
                job = self._next()
            self._send(job)

    def _done(self, job, remote, error=None):
        with self.ready:
            self.busy -= 1
            self.ready.notify_all()
        try:
            result = remote.result() if remote is not None else None
        except BaseException as exc:  # noqa: BLE001 - handed to whoever waits for the job
            error = exc
        if job is None:  # a worker's start (`_ready`)
            return
        if error is not None:
            job.future.set_exception(error)
        else:
            job.future.set_result(result)


def _ready():
    """A worker's first job: the stages imported (so that its first real job is not delayed
    by them, nor loky's memory reference taken before them: loky replaces a worker whose
    memory has grown by 300 MB since its first job)."""
    from .stages import registry  # noqa: F401


_queues: dict[int, _Queue] = {}


def _queue(workers: int) -> _Queue:
    """The queue of `workers` workers (one per process; executors of different job counts at
    once would resize loky's one pool back and forth: the command line makes one)."""
    if workers not in _queues:
        _queues[workers] = _Queue(workers)
    return _queues[workers]


SERIAL = Executor(jobs=1, progress=False)


@contextmanager
def _sigint_ignored():
    """SIGINT ignored in this process for the block (main thread only; elsewhere a no-op)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


def _ignore_sigint():
    """Worker start-up: leave Ctrl-C to the parent, and (Linux) die with the parent even if it is
    killed outright (PR_SET_PDEATHSIG)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if sys.platform.startswith("linux"):
        try:
            import ctypes

            ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGTERM)  # 1 = PR_SET_PDEATHSIG
        except (OSError, AttributeError):
            pass


def _dask_map(func, items, scheduler):
    try:
        from distributed import Client
    except ImportError:  # pragma: no cover - a declared dependency
        raise ShimmyInputError("backend dask needs the package 'distributed'") from None
    from joblib import Parallel, delayed, parallel_config

    try:
        client = Client(scheduler, timeout=10)
    except OSError as exc:
        raise ShimmyInputError(f"cannot reach the dask scheduler at {scheduler!r} ({exc})") from None
    with client, parallel_config(backend="dask"):
        return Parallel()(delayed(func)(it) for it in items)

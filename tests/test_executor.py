"""The executor: this process and the worker processes share a map's jobs; results in order,
errors raised from the map they belong to."""

import os
import subprocess
import sys
import time

import pytest

from shimmy_cli.executor import SERIAL, Executor


def _pid_square(x):
    time.sleep(0.03)
    return os.getpid(), x * x


def _fails_at_three(x):
    if x == 3:
        raise ValueError(f"job {x} fails")
    time.sleep(0.01)
    return x


def test_a_map_is_shared_with_this_process_and_keeps_the_order():
    ex = Executor(jobs=2, progress=False).start_workers()
    ex.map(_pid_square, range(4))  # the worker has started and imported
    out = ex.map(_pid_square, range(60))
    assert [r[1] for r in out] == [x * x for x in range(60)] == [r[1] for r in SERIAL.map(_pid_square, range(60))]
    pids = {r[0] for r in out}
    assert os.getpid() in pids and len(pids) == 2, "both this process and the worker took jobs"


def test_a_failing_job_raises_from_its_map_and_the_executor_goes_on():
    ex = Executor(jobs=2, progress=False)
    with pytest.raises(ValueError, match="job 3 fails"):
        ex.map(_fails_at_three, range(8))
    assert [r[1] for r in ex.map(_pid_square, range(6))] == [x * x for x in range(6)]


def test_a_job_of_another_map_done_here_keeps_its_error_for_that_map():
    """Jobs queued by one submit may be done by this process while it waits for another map:
    their error is raised by the submit's waiter, not by the map that happened to run them."""
    ex = Executor(jobs=2, progress=False)
    pending = ex.submit(_fails_at_three, [3, 4, 5])
    assert [r[1] for r in ex.map(_pid_square, range(10))] == [x * x for x in range(10)]
    with pytest.raises(ValueError, match="job 3 fails"):
        pending()


BLAS_THREADS = """
import os
import numpy  # before shimmy_cli: its one-thread default comes too late for this process
from threadpoolctl import threadpool_info
from shimmy_cli.executor import Executor


def threads(_):
    return os.getpid(), max(i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas")


out = Executor(jobs=2, progress=False).map(threads, range(8))
print(threads(0)[1], sorted({n for pid, n in out if pid == os.getpid()}))
"""


def test_jobs_done_here_use_one_blas_thread_whatever_imported_numpy_first():
    env = {k: v for k, v in os.environ.items() if k not in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")}
    run = subprocess.run([sys.executable, "-c", BLAS_THREADS], env=env, capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr
    outside, here = run.stdout.split(" ", 1)
    if int(outside) == 1:
        pytest.skip("one BLAS thread here anyway (one core)")
    assert here.strip() == "[1]", "the jobs this process ran used more than one BLAS thread"

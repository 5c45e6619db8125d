"""The executor: results in order, errors raised from the map they belong to."""

import os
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


def test_a_map_keeps_the_order_and_uses_the_workers():
    ex = Executor(jobs=2, progress=False)
    out = ex.map(_pid_square, range(60))
    assert [r[1] for r in out] == [x * x for x in range(60)] == [r[1] for r in SERIAL.map(_pid_square, range(60))]
    assert os.getpid() not in {r[0] for r in out}


def test_a_failing_job_raises_from_its_map_and_the_executor_goes_on():
    ex = Executor(jobs=2, progress=False)
    with pytest.raises(ValueError, match="job 3 fails"):
        ex.map(_fails_at_three, range(8))
    assert [r[1] for r in ex.map(_pid_square, range(6))] == [x * x for x in range(6)]


def test_a_started_map_keeps_its_error_for_its_own_waiter():
    """A map started without waiting (`submit`) and one run meanwhile share the workers: the
    error of the first is raised by its waiter, not by the second."""
    ex = Executor(jobs=2, progress=False)
    pending = ex.submit(_fails_at_three, [3, 4, 5])
    assert [r[1] for r in ex.map(_pid_square, range(10))] == [x * x for x in range(10)]
    with pytest.raises(ValueError, match="job 3 fails"):
        pending()

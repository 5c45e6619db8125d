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


def test_a_started_map_without_a_description_goes_to_the_dask_cluster():
    """`submit` without a progress bar (the fit's evaluations) on the dask backend runs on the
    cluster's workers, not here."""
    from distributed import LocalCluster

    with LocalCluster(n_workers=1, threads_per_worker=1, host="127.0.0.1", dashboard_address=None, processes=True) as cluster:
        ex = Executor(progress=False, backend="dask", scheduler=cluster.scheduler_address)
        out = ex.submit(_pid_square, range(4))()
    assert [r[1] for r in out] == [0, 1, 4, 9] and os.getpid() not in {r[0] for r in out}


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


def test_the_launcher_knows_every_command_that_starts_workers():
    """launch.WORKER_COMMANDS (read before the CLI is imported) against the CLI's own options."""
    import typer

    from shimmy_cli import launch
    from shimmy_cli.cli import app

    commands = typer.main.get_command(app).commands
    with_jobs = {name for name, cmd in commands.items() if any(p.name == "jobs" for p in cmd.params)}
    assert with_jobs == launch.WORKER_COMMANDS


@pytest.mark.parametrize(
    "args, expected",
    [
        (["curves", "--config", "c.toml"], True),  # --jobs 2 by default
        (["chart", "--config", "c.toml", "--jobs", "4"], True),
        (["chart", "--config", "c.toml", "--jobs=1"], False),
        (["chart", "--jobs", "1", "--config", "c.toml"], False),
        (["label", "--config", "c.toml", "--backend", "dask", "--scheduler", "tcp://x:1"], False),
        (["label", "--config", "c.toml", "--backend=loky"], True),
        (["chart", "--config", "c.toml", "--jobs", "two"], False),  # refused by the command
        (["chart", "--help"], False),
        (["simulate", "--config", "c.toml"], False),
        (["run", "pipelines/default.toml"], True),
        (["run", "pipelines/default.toml", "--dry-run"], False),
        ([], False),
    ],
)
def test_the_fork_server_is_started_only_where_workers_will_be(args, expected, monkeypatch):
    from shimmy_cli import launch

    monkeypatch.setattr(launch.os, "cpu_count", lambda: 2)
    assert launch.wants_workers(args) is expected
    monkeypatch.setattr(launch.os, "cpu_count", lambda: 1)
    assert launch.wants_workers(args) is False  # --jobs is capped at the cores: no workers


def test_a_cold_numba_cache_is_noticed_per_kernel_group(tmp_path, monkeypatch):
    """With NUMBA_CACHE_DIR set numba looks only there: an empty one holds no kernel (the note
    names the chart's alone for `shimmy chart`, both groups for a command using the contact
    model); an index file of the chart's module for this Python counts as held."""
    import sys

    from shimmy_cli import kernel_cache

    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path))
    assert not kernel_cache.is_cached("chart") and not kernel_cache.is_cached("contact")
    assert "(chart)" in kernel_cache.cold_note("chart")
    assert "(chart, contact)" in kernel_cache.cold_note("continue")
    tag = f"py{sys.version_info.major}{sys.version_info.minor}"
    (tmp_path / "numerics_0123abcd").mkdir()
    (tmp_path / "numerics_0123abcd" / f"characteristic_kernels.char_value-155.{tag}.nbi").write_bytes(b"")
    assert kernel_cache.is_cached("chart") and kernel_cache.cold_note("chart") is None
    assert "(contact)" in kernel_cache.cold_note("hopf")
    (tmp_path / "model_0123abcd").mkdir()
    (tmp_path / "model_0123abcd" / "contact_kernels.follow_tips-54.py27.nbi").write_bytes(b"")  # another Python's
    assert not kernel_cache.is_cached("contact")

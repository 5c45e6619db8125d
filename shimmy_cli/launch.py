"""The `shimmy` console script: the workers' fork server is started first, then the command runs.

A loky worker is a fresh interpreter: each imports numpy, scipy, numba, pandas and matplotlib
and loads the numba kernels (about 1.7 s of one core) before its first task, and on 2 cores
the workers of a run together spend as long on that as the chart takes. Here, before the main
process imports anything heavy, one server process (multiprocessing's forkserver, with loky's
workers started from it) imports all of it once (`shimmy_cli.preload`), on the core the main
process leaves idle while it imports; each worker is then forked from it ready to work. Only
for commands that will start workers (a command with --jobs, more than one job, the loky
backend, not --help); in-process callers (`python -m shimmy_cli.cli`, CliRunner) keep loky's
own start.
"""

from __future__ import annotations

import os
import sys

from .kernel_cache import KERNELS_VARIABLE, cold_note, command_groups
from .processes import DEFAULT_JOBS, MAIN_PID_VARIABLE, sigint_held

# the commands that take --jobs (tests/test_executor.py checks this against the CLI); `run`,
# whose steps take it, is decided apart
WORKER_COMMANDS = frozenset(
    {"chart", "hopf", "curves", "continue", "floquet", "label", "compare-measurements", "fit", "treadmill", "design"}
)
PRELOAD = ["shimmy_cli.preload"]
KERNEL_COMMANDS = WORKER_COMMANDS | {"simulate", "run"}  # those that call numba kernels


def _option(args: list[str], name: str) -> str | None:
    """The value of option `name` in args (`--name VALUE` or `--name=VALUE`; the last one given)."""
    value = None
    for k, arg in enumerate(args):
        if arg == name and k + 1 < len(args):
            value = args[k + 1]
        elif arg.startswith(name + "="):
            value = arg[len(name) + 1 :]
    return value


def wants_workers(args: list[str]) -> bool:
    """Whether the command line args (without the program's name) will start worker processes."""
    if not args or "--help" in args or "-h" in args or (os.cpu_count() or 1) < 2:
        return False
    if args[0] == "run":
        return "--dry-run" not in args
    if args[0] not in WORKER_COMMANDS or (_option(args, "--backend") or "loky") != "loky":
        return False
    try:
        jobs = int(_option(args, "--jobs") or DEFAULT_JOBS)
    except ValueError:
        return False  # the command refuses it
    return jobs > 1


def start_fork_server(command: str = "") -> None:
    """Start the fork server (importing PRELOAD and the kernels `command` uses) and make it
    loky's way of starting workers.
    The server is born with Ctrl-C blocked and then ignores it (its workers inherit both): the
    main process gets it (held while the server starts) and ends them. joblib is imported after
    the server is started: its import is time the server already works."""
    import multiprocessing
    from multiprocessing import forkserver, resource_tracker

    multiprocessing.set_forkserver_preload(PRELOAD)
    os.environ[MAIN_PID_VARIABLE] = str(os.getpid())  # the server ends with this process
    os.environ[KERNELS_VARIABLE] = ",".join(command_groups(command))
    # the server's start would start multiprocessing's resource tracker, whose start unblocks
    # SIGINT and so would end the hold: started first
    resource_tracker.ensure_running()
    with sigint_held():
        forkserver.ensure_running()
    from joblib.externals.loky.backend.context import set_start_method

    set_start_method("forkserver", force=True)


def main():  # pragma: no cover - console-script entry point (tests run it as a subprocess)
    args = sys.argv[1:]
    try:
        if args and args[0] in KERNEL_COMMANDS and not {"--help", "-h", "--dry-run"} & set(args):
            note = cold_note(args[0])  # a first run after a plain `pip install .` says why it is slow
            if note:
                sys.stderr.write(note + "\n")
        if sys.platform != "win32" and wants_workers(args):
            try:
                start_fork_server(args[0])
            except (OSError, ValueError):  # no server: loky starts the workers its own way
                pass
        from .cli import main as run
    except KeyboardInterrupt:  # Ctrl-C while the program still imports: nothing was written
        sys.stderr.write("interrupted: nothing was written\n")
        sys.stderr.flush()
        os._exit(130)
    run()  # answers a Ctrl-C itself, and never returns


if __name__ == "__main__":  # pragma: no cover
    main()

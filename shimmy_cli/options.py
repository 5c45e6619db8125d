"""Command-line options made from declarations: a stage's settings (`config.setting`, each
declared once with its help, unit, default and bounds) and the options every computing command
shares (config, output folder, executor, cache)."""

from __future__ import annotations

import functools
import inspect
import os
import sys
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Optional

import typer

from .config import (
    OPTION_STYLE,
    SETTINGS,
    Config,
    caster_plane,
    check_caster_lengths,
    load_config,
    option_name,
    with_plane,
)
from .errors import ShimmyInputError, UpstreamNotCurrent
from .figure_formats import DEFAULT_FORMATS, FIGURE_FORMATS, figure_formats
from .processes import DEFAULT_JOBS


def _base_type(f):
    kind = str(f.type).split(" ")[0].split("|")[0].strip()
    if kind.startswith("tuple[str"):
        return list[str]
    if kind.startswith("tuple"):
        return list[float]
    return {"float": float, "int": int, "str": str}[kind]


def _shown_default(table: str, f) -> str:
    default = f.metadata.get("default_text") or repr(f.default)
    return f"[{table}] {f.name} of the config, else {default}"


def setting_parameters(table: str) -> list[inspect.Parameter]:
    """One keyword parameter (a Typer option) per field of the table's settings dataclass."""
    cls, _ = SETTINGS[table]
    out = []
    for f in fields(cls):
        unit = f.metadata.get("unit")
        help_text = f.metadata["help"].rstrip(".") + (f" [{unit}]." if unit else ".")
        names = [option_name(f)] + ([f.metadata["alias"]] if f.metadata.get("alias") else [])
        option = typer.Option(None, *names, help=help_text, show_default=_shown_default(table, f))
        out.append(inspect.Parameter(f.name, inspect.Parameter.KEYWORD_ONLY, default=option, annotation=Optional[_base_type(f)]))
    return out


@dataclass
class Run:
    """What a computing command was given beyond its stage settings: the config, the output
    folder, how to compute (executor, cache, upstream) and its settings overrides by table."""

    config: Config
    out: Path
    jobs: int
    backend: str
    scheduler: str | None
    no_cache: bool
    no_upstream: bool
    quiet: bool
    overrides: dict
    formats: tuple[str, ...] = DEFAULT_FORMATS  # the figures' file formats

    @functools.cached_property
    def executor(self):
        return make_executor(self.jobs, self.quiet, self.backend, self.scheduler)

    def stages(self, targets, also=()):
        """The (stage, overrides) targets through one resolution of the stage graph (and the
        outputs of the upstream stages `also` as they were used)."""
        from .stages.registry import ensure_all

        def report(message):
            typer.echo(message, err=True)

        return ensure_all(
            targets, self.config, self.out, self.executor, not self.no_cache, not self.no_upstream, report, also, self.formats
        )


def make_executor(jobs: int = DEFAULT_JOBS, quiet: bool = False, backend: str = "loky", scheduler: str | None = None):
    """The executor of a command: --jobs capped at the cores (with a note); a dask scheduler is
    reached once before any work starts."""
    from .executor import Executor, check_scheduler

    cores = os.cpu_count() or 1
    if jobs > cores:
        typer.echo(f"note: --jobs {jobs} is more than the {cores} cores here: using {cores}", err=True)
        jobs = cores
    if backend not in ("loky", "dask"):
        raise ShimmyInputError(f"--backend {backend!r} must be 'loky' or 'dask'")
    if backend == "dask" and not scheduler:
        raise ShimmyInputError("--backend dask needs --scheduler ADDRESS (e.g. tcp://127.0.0.1:8786)")
    if backend == "dask":
        check_scheduler(scheduler)
    return Executor(jobs=jobs, backend=backend, scheduler=scheduler, progress=not quiet)


def check_writable_folder(folder: Path, option: str):
    """folder is (or can be created as) a writable folder, else ShimmyInputError naming option."""
    if folder.exists():
        if not folder.is_dir():
            raise ShimmyInputError(f"{option} {str(folder)!r} is a file, not a folder")
        if not os.access(folder, os.W_OK | os.X_OK):
            raise ShimmyInputError(f"{option} {str(folder)!r} is not writable")
        return
    parent = folder.parent
    while not parent.exists():
        parent = parent.parent
    if not parent.is_dir():
        raise ShimmyInputError(f"{option} {str(folder)!r} cannot be created: {str(parent)!r} is a file")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise ShimmyInputError(f"{option} {str(folder)!r} cannot be created: {str(parent)!r} is not writable")


def out_dir(out: Path | None, config: Config) -> Path:
    """The output folder, checked to be (or to be creatable as) a writable folder."""
    folder = out if out is not None else Path("data/results") / config.name
    check_writable_folder(folder, "--out")
    from .store import claim_output_folder

    claim_output_folder(folder)  # what a run killed outright left half-written goes
    return folder


def _common_parameters(upstream: bool) -> list[inspect.Parameter]:
    opt = inspect.Parameter.KEYWORD_ONLY
    params = [
        ("config", Path, typer.Option(..., "--config", help="Model config (TOML), e.g. configs/paper-damped.toml.")),
        ("out", Optional[Path], typer.Option(None, "--out", help="Output folder [default: data/results/<config name>/].")),
        ("jobs", int, typer.Option(DEFAULT_JOBS, "--jobs", min=1, help="Parallel worker processes.")),
    ]
    params += [
        ("backend", str, typer.Option("loky", help="loky (local processes) or dask (a dask.distributed cluster).")),
        ("scheduler", Optional[str], typer.Option(None, help="Dask scheduler address, with --backend dask.")),
    ]
    params.append(("no_cache", bool, typer.Option(False, "--no-cache", help="Recompute even if a cached result exists.")))
    if upstream:
        help_text = "Refuse to recompute missing or stale upstream stages (exit 2, naming the file)."
        params.append(("no_upstream", bool, typer.Option(False, "--no-upstream", help=help_text)))
    params.append(("quiet", bool, typer.Option(False, "--quiet", help="No progress bars.")))
    help_text = f"Figure file formats, comma-separated ({', '.join(FIGURE_FORMATS)}), e.g. png,pdf for print."
    params.append(("formats", str, typer.Option(",".join(DEFAULT_FORMATS), "--formats", help=help_text)))
    return [inspect.Parameter(n, opt, default=d, annotation=a) for n, a, d in params]


def computing_command(app: typer.Typer, name: str | None = None, tables=(), upstream=True):
    """Register func(run: Run, **own options) as a command taking the shared options and one
    option per setting of each config table in `tables` (their given values in
    run.overrides[table]). Settings are validated (each table's settings function) before the
    command runs, and errors are turned into one line and exit code 2 (`user_errors`)."""

    def register(func):
        own = [
            p.replace(kind=inspect.Parameter.KEYWORD_ONLY) for p in inspect.signature(func).parameters.values() if p.name != "run"
        ]
        settings = {t: setting_parameters(t) for t in tables}
        if "plane" in settings and "continuation" in settings:
            settings["plane"] = [_repeatable_caster_length(p) for p in settings["plane"]]
        common = _common_parameters(upstream)

        @functools.wraps(func)
        def command(**kwargs):
            config = load_config(kwargs["config"])
            formats = figure_formats(kwargs["formats"])
            if "plane" not in tables:  # a command whose caster lengths are physical
                config = caster_plane(config)
            overrides = {t: {p.name: _given(kwargs[p.name]) for p in ps} for t, ps in settings.items()}
            if "plane" in overrides and "continuation" in overrides:
                _caster_lengths_as_given(config, overrides)
            if "plane" in overrides:
                config = with_plane(config, **overrides["plane"])
            for table, given in overrides.items():
                SETTINGS[table][1](config, **given)  # refused before any work
            run = Run(
                config,
                out_dir(kwargs["out"], config),
                kwargs["jobs"],
                kwargs["backend"],
                kwargs["scheduler"],
                kwargs["no_cache"],
                kwargs.get("no_upstream", False),
                kwargs["quiet"],
                overrides,
                formats,
            )
            return func(run, **{p.name: kwargs[p.name] for p in own})

        params = common[:1] + own + [p for ps in settings.values() for p in ps] + common[1:]
        command.__signature__ = inspect.Signature(params)
        del command.__wrapped__  # typer reads the signature above, not func's
        return app.command(name=name)(user_errors(command))

    return register


def _repeatable_caster_length(parameter: inspect.Parameter) -> inspect.Parameter:
    """On a command with sections, --caster-length is repeatable: in the (V, l) plane it gives
    sections (as --section does), in a parameter plane the one fixed caster length."""
    if parameter.name != "caster_length":
        return parameter
    help_text = (
        "The fixed caster length of a plane in another parameter than l; in the (V, l) plane a section's caster "
        "length, repeat for several (as --section) [m]."
    )
    option = typer.Option(None, "--caster-length", help=help_text, show_default="[plane] caster_length of the config, else none")
    return parameter.replace(default=option, annotation=Optional[list[float]])


def _caster_lengths_as_given(config: Config, overrides: dict) -> None:
    """--caster-length of a command with sections, given values L: in the (V, l) plane sections
    (before those of --section), in a parameter plane its fixed caster length (one value)."""
    lengths = overrides["plane"]["caster_length"]
    if not lengths:
        overrides["plane"]["caster_length"] = None
        return
    parameter = overrides["plane"]["parameter"] or config.study.get("plane", {}).get("parameter", "l")
    if parameter == "l":
        check_caster_lengths(lengths, "--caster-length")  # named as typed, before they join the sections
        overrides["continuation"]["caster_lengths"] = tuple(lengths) + tuple(overrides["continuation"]["caster_lengths"] or ())
        overrides["plane"]["caster_length"] = None
    elif len(lengths) > 1:
        shown = " ".join(f"--caster-length {v:g}" for v in lengths)
        raise ShimmyInputError(
            f"{shown}: the plane (V, {parameter}) fixes one caster length; its sections along {parameter} are --section VALUE"
        )
    else:
        overrides["plane"]["caster_length"] = lengths[0]


def _given(value):
    return tuple(value) if isinstance(value, list) else value


INTERRUPTED = "interrupted: nothing more was written"
_INTERRUPTS = []  # Ctrl-C reported by `user_errors` in this process (seen from every thread)


def interrupt_told() -> bool:
    """Whether a command's Ctrl-C was reported already (`user_errors`): the console script
    reports one that came anywhere else (typer ends a command interrupted before it starts with
    exit code 130 and no word)."""
    return bool(_INTERRUPTS)


def user_errors(func):
    """Turn bad input into one line on stderr and exit code 2, without a traceback; settings
    given as options are named as the user typed them (`--v-max 0.2`)."""

    @functools.wraps(func)
    def wrapper(*args, **kwargs):
        style = OPTION_STYLE.set("cli")
        try:
            return func(*args, **kwargs)
        except UpstreamNotCurrent as exc:
            typer.echo(f"error: {exc}; drop --no-upstream to recompute it", err=True)
            raise typer.Exit(code=2) from None
        except ShimmyInputError as exc:
            typer.echo(f"error: {exc}", err=True)
            raise typer.Exit(code=2) from None
        except KeyboardInterrupt:
            store = sys.modules.get("shimmy_cli.store")
            if store is not None:  # a figure half-written on a thread or a killed worker goes
                store.discard_unfinished()
                store.sweep_output_folders()
            typer.echo(INTERRUPTED, err=True)
            _INTERRUPTS.append(True)
            raise typer.Exit(code=130) from None
        finally:
            OPTION_STYLE.reset(style)

    return wrapper

"""Command-line interface: one thin command per stage (options from the settings'
declarations, `options`); the numerics live elsewhere."""

from __future__ import annotations

import os
import shlex
import signal
import sys
import threading
from pathlib import Path
from typing import Optional

import numpy as np
import typer

from . import reports
from .config import base_model, caster_plane, load_config, simulation_settings, treadmill_settings
from .errors import ShimmyInputError
from .model.interface import has_sliding_model, require_sliding_model
from .options import INTERRUPTED, Run, check_writable_folder, computing_command, interrupt_told, user_errors

app = typer.Typer(
    help="Nonlinear dynamics of wheel shimmy: stability charts, limit cycles, measurements.",
    no_args_is_help=True,
    add_completion=False,
    rich_markup_mode=None,  # plain help: "[m/s]" and "[default: ...]" are text, not markup
)
QuietOpt = typer.Option(False, "--quiet", help="No progress bars.")


def _print_version(value: bool):
    if value:
        from . import __version__

        typer.echo(f"shimmy {__version__}")
        raise typer.Exit()


@app.callback()
def _root(
    version: bool = typer.Option(False, "--version", callback=_print_version, is_eager=True, help="Print the version and exit."),
):
    """shimmy: a research pipeline for the nonlinear dynamics of a towed caster wheel."""


def _report_written(paths):
    for path in paths:
        typer.echo(f"  wrote {path}")


def _origin(result) -> str:
    return {"current": " (outputs current: nothing to do)", "cached": " (served from cache)"}.get(result.status, "")


@computing_command(app, tables=("plane", "chart"), upstream=False)
def chart(run: Run):
    """Linear stability chart of the rectilinear motion over (V, l) by semi-discretisation
    (over (V, p) with --parameter p --caster-length L: docs/planes.md)."""
    (out,) = run.stages([("chart", run.overrides["chart"])])
    b, grid = out["boundaries"], out["chart"]
    typer.echo(
        f"chart {run.config.name}: {len(grid)} grid points, {grid['stable'].mean():.0%} stable; {len(b)} boundary points "
        f"on {b['curve_id'].nunique()} curves, max |V - V_exact| / V_exact = {b['rel_error'].abs().max():.2e}" + _origin(out)
    )
    _report_written(out.paths)


@computing_command(app, tables=("plane", "hopf"))
def hopf(run: Run):
    """Criticality (δ, cone slope) of the Hopf bifurcation along every boundary of the chart.

    Reads the chart stage's outputs in the output folder; computes them first if they are
    missing or stale.
    """
    (out,) = run.stages([("hopf", run.overrides["hopf"])])
    counts = out["hopf"]["criticality"].value_counts()
    parts = [f"{counts.get(k, 0)} {k}critical" for k in ("sub", "super")] + [f"{counts.get('neutral', 0)} neutral"]
    if counts.get("unknown", 0):
        parts.append(f"{counts['unknown']} of unknown criticality ({run.config.model.nonlinear_missing})")
    typer.echo(f"hopf {run.config.name}: {len(out['hopf'])} points, " + ", ".join(parts) + _origin(out))
    _report_written(out.paths)


@computing_command(app, tables=("plane", "curves", "fold_curves"))
def curves(
    run: Run,
    folds: bool = typer.Option(
        True,
        "--folds/--no-folds",
        help="Also the fold-of-cycles curves and the nonlinear chart drawn from the curves "
        "(needs the continuation's sections and their labels; computed if missing).",
    ),
):
    """Hopf curves in (V, l) on the exact characteristic function, with δ and criticality
    along them and their codimension-two points; the chart checked against them; the
    fold-of-cycles curves continued from the sections' folds; and the nonlinear chart as the
    regions these curves bound, labelled by the sections.

    Writes hopf_curves.parquet, codim2.parquet, chart_check.parquet, hopf_curves.png; with
    --folds also fold_curves.parquet, curves.png (both kinds) and the nonlinear chart from the
    curves: domains.parquet (polygons), nonlinear_chart.parquet (sampled from them),
    domain_areas.parquet (beside the sections' areas), domain_faces.parquet, fold_joins.parquet
    and nonlinear_chart.png. Reads the chart, hopf, continue, floquet and label stages'
    outputs; computes them first if they are missing or stale.
    """
    from .config import domain_settings

    if folds and not has_sliding_model(run.config.model):
        typer.echo(f"curves: no fold curves: {run.config.model.nonlinear_missing}", err=True)
        folds = False
    if folds:
        domain_settings(run.config)  # a bad [domains] table refused before any work
    targets = [("curves", run.overrides["curves"])]
    targets += [("fold_curves", run.overrides["fold_curves"]), ("domains", {})] if folds else []
    out, *fold_runs = run.stages(targets)
    table, codim2, check = out["hopf_curves"], out["codim2"], out["chart_check"]
    kinds = codim2["kind"].value_counts()
    must = check[check["changes_stability"]]
    missed = must[~must["in_chart"]]
    typer.echo(
        f"curves {run.config.name}: {table['curve_id'].nunique()} Hopf curves, {len(table)} points; codimension two: "
        + ", ".join(f"{kinds.get(k, 0)} {k}" for k in ("degenerate_hopf", "hopf_hopf", "neutral_line"))
        + _origin(out)
    )
    typer.echo(
        f"  chart check: {int(check['in_chart'].sum())} chart boundary points, {int((~check['on_curve']).sum())} off the curves; "
        f"{len(must)} stability changes of the curves at the chart's levels, {len(missed)} missed by the chart"
    )
    for row in missed.itertuples():
        typer.echo(f"  warning: the chart misses the crossing at l = {row.l:.6g} m, V = {row.V_curve:.6g} m/s", err=True)
    _report_written(out.paths)
    if folds:
        fold_run, domain_run = fold_runs
        f = fold_run["fold_curves"]
        ends = f.groupby("curve_id")["kind"].agg(lambda k: f"{k.iloc[0]}-{k.iloc[-1]}")
        typer.echo(
            f"fold curves {run.config.name}: {f['curve_id'].nunique()} curves, {len(f)} points "
            f"({int((~f['smooth']).sum())} at kinks); ends: {', '.join(ends) or 'none'}" + _origin(fold_run)
        )
        _report_written(fold_run.paths)
        reports.domains(run.config.name + _origin(domain_run), domain_run, run.config.model)
        _report_written(domain_run.paths)


@computing_command(app, tables=("fit",), upstream=False)
def fit(run: Run):
    """Fit model parameters to treadmill measurements: the free parameters (--free NAME, any
    [model] key) that make the model's onset speeds (exact loss of stability) and decay
    speeds (the fold of the limit cycles below it) match the measured ones, by weighted least
    squares within bounds, with standard errors, 95 % intervals and the correlation matrix; a
    parameter the speeds cannot identify (mu, Fz) is said so and kept at its start.

    Writes fit.parquet (parameter, start, estimate, std_error, ci_low, ci_high, identified,
    unit, note), fit_residuals.parquet, fit_correlation.parquet, fit_curve.parquet, fitted.toml
    (the config with the estimates, for every other command) and fit.png. docs/methods/fit.md."""
    from .analysis.fit import FitData
    from .config import fit_settings
    from .fitting import run_fit
    from .measurements import amplitude_table, measured_table

    require_sliding_model(run.config.model, "shimmy fit (the decay speeds are folds of limit cycles)")
    s = fit_settings(run.config, **run.overrides["fit"])
    if not s.measurements:
        raise ShimmyInputError("--measurements FILE: the measurements to fit are missing")
    s.free_bounds(base_model(run.config.model))  # refused before any work
    FitData.from_table(measured_table(s), amplitude_table(s))  # the files validated (and weights) before any work
    check_writable_folder(run.out, "--out")
    report = None if run.quiet else lambda m: typer.echo(m, err=True)
    result, paths = run_fit(run.config, s, run.out, not run.no_cache, report, run.formats, run.executor)
    reports.fit(run.config, result)
    _report_written(paths)


@computing_command(app, tables=("design",), upstream=False)
def design(run: Run):
    """The design answer: for every caster length in [l-min, l-max], the values of --parameter
    (e.g. the joint damping b_t) for which the caster is safe at every speed in [v-min, v-max]:
    'linear' (straight rolling linearly stable) and 'global' (besides, no stable limit cycle on
    the branches attached to the Hopf and fold curves; isolated cycles are not searched).

    Runs each caster length's plane (V, parameter) through chart, curves, continue, floquet,
    label, fold curves and domains (files in <out>/design-<parameter>/l=<value>/; current ones
    read). Writes <out>/design-<parameter>/design.parquet (l, kind, p_low, p_high, end_low,
    end_high: what bounds each end) and design.png. docs/design.md."""
    from .config import design_settings
    from .design import run_design

    require_sliding_model(run.config.model, "shimmy design (the global answer needs limit cycles)")
    s = design_settings(run.config, **run.overrides["design"])
    folder = run.out / f"design-{s.parameter}"
    check_writable_folder(folder, "--out")
    report = lambda m: typer.echo(m, err=True)  # noqa: E731
    table, paths, _ = run_design(run.config, s, folder, run.executor, not run.no_cache, report, run.formats)
    reports.design(run.config, s, table)
    _report_written(paths)


@computing_command(app, name="continue", tables=("plane", "continuation"))
def continue_(run: Run):
    """Limit cycles by collocation and pseudo-arclength continuation in V along sections of fixed l.

    Reads the Hopf stage's outputs in the output folder; computes the chart and Hopf stages
    first if they are missing or stale.
    """
    out, chart = run.stages([("continue", run.overrides["continuation"])], also=("chart",))
    b = out["branches"]
    typer.echo(
        f"continue {run.config.name}: {len(out.settings['sections'])} sections, {len(b.groupby(['l', 'branch_id']))} "
        f"branches, {len(b)} points, {len(out['folds'])} folds" + _origin(out)
    )
    _window_notes(run, out, chart)
    _report_written(out.paths)


def _window_notes(run: Run, continuation, chart):
    """The continuation window's notes (`analysis.windows.window_notes`) on stderr: sections
    without a branch and why, unstable parts of the linear chart outside the sections' span."""
    from .analysis.windows import window_notes

    s = continuation.settings
    for note in window_notes(run.config.model, s["sections"], continuation["branches"], chart["chart"], (s["v_min"], s["v_max"])):
        typer.echo(f"note: {note}", err=True)


@computing_command(app, tables=("plane", "floquet"))
def floquet(run: Run):
    """Floquet multipliers of every limit cycle of the continuation (monodromy matrix from the
    extended Jacobian of the collocated variational equation, its contact part averaged over
    --phases sub-step shifts of the orbit), with more shifts and then finer meshes where the
    trivial multiplier is further than --trivial-tol from 1; the cycles' own bifurcations (a
    multiplier crossing the unit circle: fold, period doubling, torus). Reads the continuation's
    outputs."""
    (out,) = run.stages([("floquet", run.overrides["floquet"])])
    t, bif = out["floquet"], out["cycle_bifurcations"]
    kinds = ", ".join(f"{n} {k}" for k, n in bif["kind"].value_counts().items()) or "none"
    contact = t["contact"][t["contact"] != ""].value_counts() if "contact" in t else ()
    patch = "; the patch over the period: " + ", ".join(f"{n} {k}" for k, n in contact.items()) if len(contact) else ""
    typer.echo(
        f"floquet {run.config.name}: {len(t)} points, {int(t['stable'].sum())} stable, {int((~t['stable']).sum())} unstable; "
        f"cycle bifurcations: {kinds}{patch}" + _origin(out)
    )
    reports.floquet_notes(out, run.config.model)
    _report_written(out.paths)


@computing_command(app, tables=("plane", "labels"))
def label(run: Run):
    """Stability of the limit cycles (topology, Floquet, simulation) and the nonlinear chart.

    Reads the continuation's and the Floquet stage's outputs (computed first if missing or stale)."""
    from .analysis.labels import domain_areas, summary

    out, cont, chart = run.stages([("label", run.overrides["labels"])], also=("continue", "chart"))
    s = summary(out["labels"], out["branch_checks"], cont["branches"], out["section_chart"])
    reports.label_summary(run.config.name + _origin(out), s, domain_areas(out["section_chart"]), run.config.model)
    _window_notes(run, cont, chart)
    _report_written(out.paths)


@computing_command(app, name="compare-measurements", tables=("compare",))
def compare_measurements(
    run: Run,
    also: Optional[list[Path]] = typer.Option(
        None,
        "--also",
        help="Another model config compared with the same measurements (repeatable, e.g. another tyre); its stages "
        "run in OUT/<its name>/, and OUT/comparison_models.parquet and .png put every model side by side.",
    ),
):
    """Measured onset and decay speeds against the model's (linear boundary and fold).

    Uses the label stage's sections in the output folder (computed first if missing or stale)
    and computes the measured caster lengths they lack beside them (continuation, Floquet,
    labels; cached, not written to the folder). With --also, each further model the same way in
    its own subfolder, and each model's bias and RMS side by side."""
    from .config import compare_settings
    from .measurements import measured_table
    from .stages.compare import summary as comparison_summary
    from .stages.compare import unit_notes

    settings = compare_settings(run.config, **run.overrides["compare"])
    measured_table(settings)  # the file validated before anything runs
    runs = [run] + _other_models(run, also or [], settings)
    results = []
    for r in runs:
        (out,) = r.stages([("compare", r.overrides["compare"])])
        s, model = comparison_summary(out["comparison"]), out["comparison_model"]
        typer.echo(
            f"compare-measurements {r.config.name}: {s['points']} measurements at {model['l'].nunique()} caster lengths"
            + _origin(out)
        )
        for name in ("onset", "decay"):
            d = s[name]
            typer.echo(
                f"  {name:5s}: bias {d['bias']:+.4f} m/s, RMS {d['rms']:.4f} m/s, max |err| {d['max_abs']:.4f} m/s, "
                f"{d['points']} pts"
            )
        typer.echo(f"  measured decay inside the model's bistable band: {100 * s['inside_band']:.0f} %")
        window = (out.inputs["continue"].settings["v_min"], out.inputs["continue"].settings["v_max"])
        for note in unit_notes(out["comparison"], window, settings.speed_unit):
            typer.echo(f"warning: {note}", err=True)
        for m in model.itertuples():
            if not np.isfinite(m.V_onset_model):
                typer.echo(
                    f"warning: {r.config.name}, l = {m.l:g} m: the rectilinear motion does not lose stability in the speed "
                    "window",
                    err=True,
                )
            elif not np.isfinite(m.V_decay_model):
                typer.echo(
                    f"warning: {r.config.name}, l = {m.l:g} m: no stable limit cycle reaches the onset speed "
                    f"{m.V_onset_model:.3g} m/s",
                    err=True,
                )
        _report_written(out.paths)
        results.append((r.config, out))
    if len(runs) > 1:
        from .stages.compare import write_side_by_side

        _report_written(write_side_by_side(results, settings, run.out, run.formats))


def _other_models(run: Run, paths: list[Path], settings) -> list[Run]:
    """The runs of the --also configs: the same measurements (the first config's resolved
    settings), each in OUT/<its name>/; refused before any work where a name repeats."""
    from dataclasses import replace

    from .config import compare_settings
    from .options import out_dir

    configs, names = [], {run.config.name}
    given = {"measurements": settings.measurements, "speed_unit": settings.speed_unit}
    for path in paths:  # every one checked before any folder is made
        config = caster_plane(load_config(path))
        if config.name in names:
            raise ShimmyInputError(f"--also {path}: a config named {config.name!r} is already compared")
        names.add(config.name)
        require_sliding_model(config.model, f"--also {path} (the decay speeds are folds of limit cycles)")
        compare_settings(config, **given)
        configs.append(config)
    return [replace(run, config=c, out=out_dir(run.out / c.name, c), overrides={"compare": given}) for c in configs]


@app.command()
@user_errors
def simulate(
    config: Path = typer.Option(..., "--config", help="Model config (TOML), e.g. configs/paper-damped.toml."),
    speed: float = typer.Option(..., "--speed", help="Towing speed V [m/s]."),
    caster_length: float = typer.Option(..., "--caster-length", help="Caster length l [m]."),
    psi0: float = typer.Option(..., "--psi0", help="Initial yaw kick ψ(0) [rad], |ψ(0)| < 1."),
    omega0: float = typer.Option(0.0, "--omega0", help="Initial yaw rate Ω(0) [rad/s]."),
    t_end: float = typer.Option(10.0, "--t-end", help="Simulated time [s]."),
    dt: Optional[float] = typer.Option(None, "--dt", help="Time step [s] [default: tied to delay and period]."),
    out: Optional[Path] = typer.Option(None, "--out", help="Output Parquet file (a .png of the same name is written too)."),
    no_cache: bool = typer.Option(False, "--no-cache", help="Recompute even if a cached result exists."),
    quiet: bool = QuietOpt,
):
    """Simulate the non-smooth model from straight rolling after a yaw kick."""
    from .stages.simulation import run_simulation

    cfg = caster_plane(load_config(config))
    require_sliding_model(cfg.model, "shimmy simulate", need="simulator")
    settings = simulation_settings(speed, caster_length, psi0, omega0, t_end, dt, model=cfg.model)
    if out is not None and out.suffix != ".parquet":
        raise ShimmyInputError(f"--out {str(out)!r} must end in .parquet")
    if out is not None:
        if out.is_dir():
            raise ShimmyInputError(f"--out {str(out)!r} is a folder, not a .parquet file")
        check_writable_folder(out.parent, "--out")
    done = run_simulation(cfg, settings, out, use_cache=not no_cache, progress=not quiet)
    s = done.summary
    typer.echo(f"simulate {cfg.name}: {s['outcome']}, late amplitude {s['late_amplitude']:.4g} rad (dt = {s['time_step']:.3g} s)")
    _report_written(done.paths)


@computing_command(app, tables=("treadmill",), upstream=False)
def treadmill(
    run: Run,
    caster_length: list[float] = typer.Option(..., "--caster-length", help="Caster length l [m]; repeat for several."),
    runs: int = typer.Option(1, min=1, help="Repeat the protocol with seeds seed, seed+1, ..."),
    export: Optional[Path] = typer.Option(
        None, help="Also write the results as a measurement CSV (marked as simulated) for compare-measurements."
    ),
    noise: float = typer.Option(0.0, min=0.0, help="Gaussian noise std [m/s] added to the exported speeds."),
    export_amplitudes: Optional[Path] = typer.Option(
        None, help="Also write the shimmy amplitudes of the slowing-down sweeps as an amplitude CSV for shimmy fit."
    ),
    amplitude_noise: float = typer.Option(
        0.05, min=0.0, max=0.5, help="Relative Gaussian noise on the exported amplitudes (also their psi_max_std)."
    ),
):
    """The treadmill protocol on the simulator: onset speed going up, decay speed going down."""
    from .config import check_caster_lengths
    from .stages.treadmill import run_treadmill

    require_sliding_model(run.config.model, "shimmy treadmill", need="simulator")
    check_caster_lengths(caster_length, "--caster-length")
    settings = treadmill_settings(run.config, **run.overrides["treadmill"])
    for option, path in (("--export", export), ("--export-amplitudes", export_amplitudes)):
        if path is not None and path.suffix != ".csv":
            raise ShimmyInputError(f"{option} {str(path)!r} must end in .csv")
        if path is not None:
            check_writable_folder(path.parent, option)
    if export_amplitudes is not None and amplitude_noise <= 0:
        raise ShimmyInputError("--amplitude-noise 0: the exported amplitudes need a positive standard deviation")
    done = run_treadmill(
        run.config,
        caster_length,
        settings,
        run.out,
        run.executor,
        use_cache=not run.no_cache,
        runs=runs,
        export=export,
        noise=noise,
        export_amplitudes=export_amplitudes,
        amplitude_noise=amplitude_noise,
        formats=run.formats,
    )
    for row in done.summary.itertuples():
        tag = f" (run {row.run})" if runs > 1 else ""
        typer.echo(f"l = {row.l:g} m{tag}: onset {row.V_onset:.3g} m/s, decay {row.V_decay:.3g} m/s")
    _report_written(done.paths)


@app.command()
@user_errors
def info(file: Path = typer.Argument(..., help="A Parquet file a shimmy stage wrote.")):
    """A stage file's columns with their units, and its provenance (stage, version, config,
    settings, the hashes of its inputs)."""
    from .info import describe_file

    typer.echo(describe_file(file))


@app.command()
@user_errors
def export(
    file: Path = typer.Argument(..., help="A Parquet file a shimmy stage wrote."),
    to: str = typer.Option("csv", "--to", help="csv (units and provenance in # header lines) or mat (MATLAB)."),
    out: Optional[Path] = typer.Option(None, "--out", help="The file to write [default: FILE with .csv or .mat]."),
):
    """Any output table as CSV or as a MATLAB file (a struct `data` of columns, a struct `units`,
    the string `provenance`), for MATLAB, COCO or DDE-BIFTOOL."""
    from .export import export_file

    typer.echo(f"  wrote {export_file(file, to, out)}")


@app.command(name="run")
@user_errors
def run_pipeline(
    pipeline: Path = typer.Argument(..., help="Pipeline file, e.g. pipelines/default.toml."),
    dry_run: bool = typer.Option(False, "--dry-run", help="Print the commands without running them."),
    quiet: bool = QuietOpt,
):
    """Run a study pipeline: the shimmy commands it lists, in order (each stage is cached)."""
    from .pipeline import load_pipeline

    command = typer.main.get_command(app)
    name, steps = load_pipeline(pipeline, set(command.commands))
    for k, step in enumerate(steps, start=1):  # every step's options are parsed before any step runs
        try:
            command.commands[step.command].make_context(f"shimmy {step.command}", list(step.args[1:]))
        except typer.Exit:
            pass
        except Exception as exc:  # click's usage errors (typer vendors its own click)
            if not hasattr(exc, "format_message"):
                raise
            raise ShimmyInputError(f"{pipeline} step {k} (shimmy {shlex.join(step.args)}): {exc.format_message()}") from None
    for k, step in enumerate(steps, start=1):
        typer.echo(f"[{name} {k}/{len(steps)}] shimmy {shlex.join(step.args)}")
        if dry_run:
            continue
        try:
            code = command.main(step.args + (["--quiet"] if quiet else []), prog_name="shimmy", standalone_mode=False)
        except Exception as exc:
            if not hasattr(exc, "format_message"):
                raise
            raise ShimmyInputError(f"{pipeline} step {k}: {exc.format_message()}") from None
        if code:
            raise typer.Exit(code=code)


def main():  # pragma: no cover - console-script entry point
    """Runs the command, and then ends the process without the interpreter's teardown (on 2
    cores half a second or more of freeing the numerical libraries' modules and of waiting
    for the worker processes to wind down): by then every file is written and closed, and
    the workers end with their parent (`processes.die_with_parent`; the fork server's too). An
    error that is not the command's own (a traceback) takes the ordinary way out."""
    report = threading.excepthook
    # after a Ctrl-C, the worker pool's threads may fail on the way down (tasks cancelled
    # under them): nothing a user can act on, and the command has said it was interrupted
    threading.excepthook = lambda args: None if interrupt_told() else report(args)
    try:
        app()
        code = 0
    except SystemExit as done:
        code = done.code
    except KeyboardInterrupt:  # before typer runs the command, or after it has ended
        code = 130
    finally:
        signal.signal(signal.SIGINT, signal.SIG_IGN)  # the outcome stands: a late Ctrl-C changes nothing
    if code == 130 and not interrupt_told():
        print(INTERRUPTED, file=sys.stderr)
    if code is not None and not isinstance(code, int):
        print(code, file=sys.stderr)
        code = 1
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code or 0)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(app())

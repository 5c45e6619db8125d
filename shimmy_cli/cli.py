"""Command-line interface: one thin command per stage; the numerics live elsewhere."""

from __future__ import annotations

import functools
import math
import os
import shlex
import sys
from pathlib import Path
from typing import Optional

import numpy as np
import typer

from .config import (
    ChartSettings,
    ContinuationSettings,
    FloquetSettings,
    HopfSettings,
    LabelSettings,
    TreadmillSettings,
    chart_settings,
    continuation_settings,
    curve_settings,
    domain_settings,
    fold_curve_settings,
    hopf_settings,
    label_settings,
    load_config,
    simulation_settings,
    treadmill_settings,
)
from .errors import ShimmyInputError
from .processes import DEFAULT_JOBS

app = typer.Typer(
    help="Nonlinear dynamics of wheel shimmy: stability charts, limit cycles, measurements.",
    no_args_is_help=True,
    add_completion=False,
    rich_markup_mode=None,  # plain help: "[m/s]" and "[default: ...]" are text, not markup
)

ConfigOpt = typer.Option(..., "--config", help="Model config (TOML), e.g. configs/paper-damped.toml.")
OutOpt = typer.Option(None, "--out", help="Output folder [default: data/results/<config name>/].")
JobsOpt = typer.Option(DEFAULT_JOBS, "--jobs", min=1, help="Parallel worker processes.")
NoCacheOpt = typer.Option(False, "--no-cache", help="Recompute even if a cached result exists.")
QuietOpt = typer.Option(False, "--quiet", help="No progress bars.")
BackendOpt = typer.Option("loky", help="loky (local processes) or dask (a dask.distributed cluster).")
SchedulerOpt = typer.Option(None, help="Dask scheduler address, with --backend dask.")
NoUpstreamOpt = typer.Option(
    False, "--no-upstream", help="Refuse to recompute missing or stale upstream stages (exit 2, naming the file)."
)


def _default(cls, name: str) -> str:
    """What an option left out means: the config's table, else the settings' default."""
    table = {
        "ChartSettings": "chart",
        "HopfSettings": "hopf",
        "ContinuationSettings": "continuation",
        "CurveSettings": "curves",
        "FloquetSettings": "floquet",
    }
    table |= {"LabelSettings": "labels", "TreadmillSettings": "treadmill"}
    return f"[{table[cls.__name__]}] {name} of the config, else {getattr(cls(), name)!r}"


def _executor(jobs: int = DEFAULT_JOBS, quiet: bool = False, backend: str = "loky", scheduler: Optional[str] = None):
    from .executor import Executor

    cores = os.cpu_count() or 1
    if jobs > cores:
        typer.echo(f"note: --jobs {jobs} is more than the {cores} cores here: using {cores}", err=True)
        jobs = cores
    if backend not in ("loky", "dask"):
        raise ShimmyInputError(f"--backend {backend!r} must be 'loky' or 'dask'")
    if backend == "dask" and not scheduler:
        raise ShimmyInputError("--backend dask needs --scheduler ADDRESS (e.g. tcp://127.0.0.1:8786)")
    return Executor(jobs=jobs, backend=backend, scheduler=scheduler, progress=not quiet)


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


def user_errors(func):
    """Turn bad input into one line on stderr and exit code 2, without a traceback."""
    from .errors import UpstreamNotCurrent

    @functools.wraps(func)
    def wrapper(*args, **kwargs):
        try:
            return func(*args, **kwargs)
        except UpstreamNotCurrent as exc:
            typer.echo(f"error: {exc}; drop --no-upstream to recompute it", err=True)
            raise typer.Exit(code=2) from None
        except ShimmyInputError as exc:
            typer.echo(f"error: {exc}", err=True)
            raise typer.Exit(code=2) from None
        except KeyboardInterrupt:
            typer.echo("interrupted: nothing more was written", err=True)
            raise typer.Exit(code=130) from None

    return wrapper


def _report_written(paths):
    for path in paths:
        typer.echo(f"  wrote {path}")


def _out_dir(out: Optional[Path], config) -> Path:
    """The output folder, checked to be (or to be creatable as) a writable folder."""
    folder = out if out is not None else Path("data/results") / config.name
    _check_writable_folder(folder, "--out")
    return folder


def _check_writable_folder(folder: Path, option: str):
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


def _check_caster_lengths(lengths):
    for l in lengths or []:
        if not (math.isfinite(l) and 0 <= l < 10):
            raise ShimmyInputError(f"--caster-length {l!r} must be a caster length in [0, 10) m")


def _stage(name, config, out, executor, overrides, no_cache, no_upstream=False):
    """Run stage `name` through the stage graph (upstream stages as needed)."""
    return _stages([(name, overrides)], config, out, executor, no_cache, no_upstream)[0]


def _stages(targets, config, out, executor, no_cache, no_upstream=False, also=()):
    """Run the (stage, overrides) targets in turn through one resolution of the stage graph
    (and return the outputs of the upstream stages `also` as they were used)."""
    from .stages.registry import ensure_all

    def report(message):
        typer.echo(message, err=True)

    return ensure_all(targets, config, _out_dir(out, config), executor, not no_cache, not no_upstream, report, also)


def _origin(result) -> str:
    return {"current": " (outputs current: nothing to do)", "cached": " (served from cache)"}.get(result.status, "")


@app.command()
@user_errors
def chart(
    config: Path = ConfigOpt,
    v_min: Optional[float] = typer.Option(None, show_default=_default(ChartSettings, "v_min"), help="Lowest towing speed [m/s]."),
    v_max: Optional[float] = typer.Option(
        None, show_default=_default(ChartSettings, "v_max"), help="Highest towing speed [m/s]."
    ),
    n_v: Optional[int] = typer.Option(None, show_default=_default(ChartSettings, "n_v"), help="Number of speeds in the grid."),
    l_min: Optional[float] = typer.Option(
        None, show_default=_default(ChartSettings, "l_min"), help="Shortest caster length [m]."
    ),
    l_max: Optional[float] = typer.Option(None, show_default=_default(ChartSettings, "l_max"), help="Longest caster length [m]."),
    n_l: Optional[int] = typer.Option(
        None, show_default=_default(ChartSettings, "n_l"), help="Number of caster lengths in the grid."
    ),
    steps_per_period: Optional[int] = typer.Option(
        None, show_default=_default(ChartSettings, "steps_per_period"), help="Semi-discretisation steps per natural period."
    ),
    min_steps_per_delay: Optional[int] = typer.Option(
        None, show_default=_default(ChartSettings, "min_steps_per_delay"), help="Least semi-discretisation steps per delay 2a/V."
    ),
    method: Optional[str] = typer.Option(
        None, help="Dominant eigenvalue of each map: fast (Newton, verified by the argument principle) or dense. [default: fast]"
    ),
    out: Optional[Path] = OutOpt,
    jobs: int = JobsOpt,
    no_cache: bool = NoCacheOpt,
    quiet: bool = QuietOpt,
):
    """Linear stability chart of the rectilinear motion over (V, l) by semi-discretisation."""
    cfg = load_config(config)
    overrides = dict(
        v_min=v_min,
        v_max=v_max,
        n_v=n_v,
        l_min=l_min,
        l_max=l_max,
        n_l=n_l,
        steps_per_period=steps_per_period,
        min_steps_per_delay=min_steps_per_delay,
        method=method,
    )
    chart_settings(cfg, **overrides)  # validated before anything runs
    run = _stage("chart", cfg, out, _executor(jobs, quiet), overrides, no_cache)
    b, grid = run["boundaries"], run["chart"]
    typer.echo(
        f"chart {cfg.name}: {len(grid)} grid points, {grid['stable'].mean():.0%} stable; {len(b)} boundary points "
        f"on {b['curve_id'].nunique()} curves, max |V - V_exact| / V_exact = {b['rel_error'].abs().max():.2e}" + _origin(run)
    )
    _report_written(run.paths)


@app.command()
@user_errors
def hopf(
    config: Path = ConfigOpt,
    amplitude: Optional[float] = typer.Option(
        None, show_default=_default(HopfSettings, "amplitude"), help="Amplitude [rad] of the critical mode used to evaluate δ."
    ),
    neutral_tol: Optional[float] = typer.Option(
        None, show_default=_default(HopfSettings, "neutral_tol"), help="|δ| [1/(s rad)] below which a point counts as neutral."
    ),
    out: Optional[Path] = OutOpt,
    jobs: int = JobsOpt,
    no_cache: bool = NoCacheOpt,
    no_upstream: bool = NoUpstreamOpt,
    quiet: bool = QuietOpt,
):
    """Criticality (δ, cone slope) of the Hopf bifurcation along every boundary of the chart.

    Reads the chart stage's outputs in the output folder; computes them first if they are
    missing or stale.
    """
    cfg = load_config(config)
    overrides = dict(amplitude=amplitude, neutral_tol=neutral_tol)
    hopf_settings(cfg, **overrides)
    run = _stage("hopf", cfg, out, _executor(jobs, quiet), overrides, no_cache, no_upstream)
    table = run["hopf"]
    counts = table["criticality"].value_counts()
    typer.echo(
        f"hopf {cfg.name}: {len(table)} points, "
        + ", ".join(
            f"{counts.get(k, 0)} {k}critical" if k != "neutral" else f"{counts.get(k, 0)} neutral"
            for k in ("sub", "super", "neutral")
        )
        + _origin(run)
    )
    _report_written(run.paths)


def _window_default(name: str) -> str:
    return f"[curves] {name} of the config, else the chart's"


@app.command()
@user_errors
def curves(
    config: Path = ConfigOpt,
    v_min: Optional[float] = typer.Option(None, show_default=_window_default("v_min"), help="Lowest towing speed [m/s]."),
    v_max: Optional[float] = typer.Option(None, show_default=_window_default("v_max"), help="Highest towing speed [m/s]."),
    l_min: Optional[float] = typer.Option(None, show_default=_window_default("l_min"), help="Shortest caster length [m]."),
    l_max: Optional[float] = typer.Option(None, show_default=_window_default("l_max"), help="Longest caster length [m]."),
    folds: bool = typer.Option(
        True,
        "--folds/--no-folds",
        help="Also the fold-of-cycles curves and the nonlinear chart drawn from the curves "
        "(needs the continuation's sections and their labels; computed if missing).",
    ),
    out: Optional[Path] = OutOpt,
    jobs: int = JobsOpt,
    no_cache: bool = NoCacheOpt,
    no_upstream: bool = NoUpstreamOpt,
    quiet: bool = QuietOpt,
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
    cfg = load_config(config)
    overrides = dict(v_min=v_min, v_max=v_max, l_min=l_min, l_max=l_max)
    curve_settings(cfg, **overrides)
    if folds:  # refuse a bad [fold_curves] or [domains] table before any work
        fold_curve_settings(cfg)
        domain_settings(cfg)
    executor = _executor(jobs, quiet)
    targets = [("curves", overrides)] + ([("fold_curves", {}), ("domains", {})] if folds else [])
    run, *fold_runs = _stages(targets, cfg, out, executor, no_cache, no_upstream)
    table, codim2, check = run["hopf_curves"], run["codim2"], run["chart_check"]
    kinds = codim2["kind"].value_counts()
    must = check[check["changes_stability"]]
    missed = must[~must["in_chart"]]
    off = check[~check["on_curve"]]
    typer.echo(
        f"curves {cfg.name}: {table['curve_id'].nunique()} Hopf curves, {len(table)} points; codimension two: "
        + ", ".join(f"{kinds.get(k, 0)} {k}" for k in ("degenerate_hopf", "hopf_hopf", "neutral_line"))
        + _origin(run)
    )
    typer.echo(
        f"  chart check: {int(check['in_chart'].sum())} chart boundary points, {len(off)} off the curves; "
        f"{len(must)} stability changes of the curves at the chart's levels, {len(missed)} missed by the chart"
    )
    for row in missed.itertuples():
        typer.echo(f"  warning: the chart misses the crossing at l = {row.l:.6g} m, V = {row.V_curve:.6g} m/s", err=True)
    _report_written(run.paths)
    if folds:
        fold_run, domain_run = fold_runs
        f = fold_run["fold_curves"]
        ends = f.groupby("curve_id")["kind"].agg(lambda k: f"{k.iloc[0]}-{k.iloc[-1]}")
        typer.echo(
            f"fold curves {cfg.name}: {f['curve_id'].nunique()} curves, {len(f)} points ({int((~f['smooth']).sum())} at kinks); "
            f"ends: {', '.join(ends) or 'none'}" + _origin(fold_run)
        )
        _report_written(fold_run.paths)
        _print_domains(cfg.name + _origin(domain_run), domain_run)
        _report_written(domain_run.paths)


def _print_domains(name, run):
    """The curve-based chart's areas beside the sections', and what the user should know."""
    areas, faces, joins = run["domain_areas"], run["domain_faces"], run["fold_joins"]
    shown = areas[(areas["area"] > 0) | (areas["area_sections"] > 0)]
    if areas["area_span"].isna().all():  # one section: no span of l to compare over
        typer.echo(f"domains {name}: {len(faces)} faces; areas [m/s * m] from the polygons (one section: none to compare):")
        for r in shown.itertuples():
            typer.echo(f"  {r.domain:18s} {r.area:.6f}")
    else:
        typer.echo(
            f"domains {name}: {len(faces)} faces; areas [m/s * m] from the polygons (over the sections' span) vs the sections:"
        )
        for r in shown.itertuples():
            typer.echo(
                f"  {r.domain:18s} {r.area:.6f} ({r.area_span:.6f}) vs {r.area_sections:.6f}  ({100 * r.rel_difference:+.2f} %)"
            )
    voted = faces[faces["samples"] > 0]
    if len(voted):
        typer.echo(f"  section samples inside a face that agree with its label: at least {100 * voted['agreement'].min():.1f} %")
    for j in joins.itertuples():
        if j.end != "small":  # the corrector stopped short: the chord is a guess
            typer.echo(
                f"  warning: fold curve {j.curve_id} stops at V = {j.V:.4g} m/s, l = {j.l:.4g} m (no fold found beyond); "
                f"the bistable region is closed there by a straight chord onto the Hopf curve at "
                f"V = {j.V_hopf:.4g} m/s, l = {j.l_hopf:.4g} m (next to its degenerate Hopf point)",
                err=True,
            )
    for f in faces[faces["stable_cycles"] < 0].itertuples():
        typer.echo(
            f"  warning: a region of {f.area:.3g} m/s * m around V = {f.V:.4g} m/s, l = {f.l:.4g} m is crossed by no section: "
            "unlabelled (add a section there)",
            err=True,
        )


@app.command(name="continue")
@user_errors
def continue_(
    config: Path = ConfigOpt,
    caster_length: Optional[list[float]] = typer.Option(None, "--caster-length", help="Section caster length [m]; repeat."),
    n_sections: Optional[int] = typer.Option(
        None,
        show_default=_default(ContinuationSettings, "n_sections"),
        help="Number of sections in [l-min, l-max] (without --caster-length).",
    ),
    l_min: Optional[float] = typer.Option(
        None, show_default=_default(ContinuationSettings, "l_min"), help="Shortest section caster length [m]."
    ),
    l_max: Optional[float] = typer.Option(
        None, show_default=_default(ContinuationSettings, "l_max"), help="Longest section caster length [m]."
    ),
    v_min: Optional[float] = typer.Option(
        None, show_default=_default(ContinuationSettings, "v_min"), help="Lowest speed of the window [m/s]."
    ),
    v_max: Optional[float] = typer.Option(
        None, show_default=_default(ContinuationSettings, "v_max"), help="Highest speed of the window [m/s]."
    ),
    jacobian: Optional[str] = typer.Option(
        None, show_default=_default(ContinuationSettings, "jacobian"), help="analytic (default) or dense-fd (the reference)."
    ),
    backend: str = BackendOpt,
    scheduler: Optional[str] = SchedulerOpt,
    out: Optional[Path] = OutOpt,
    jobs: int = JobsOpt,
    no_cache: bool = NoCacheOpt,
    no_upstream: bool = NoUpstreamOpt,
    quiet: bool = QuietOpt,
):
    """Limit cycles by collocation and pseudo-arclength continuation in V along sections of fixed l.

    Reads the Hopf stage's outputs in the output folder; computes the chart and Hopf stages
    first if they are missing or stale.
    """
    cfg = load_config(config)
    overrides = dict(
        n_sections=n_sections,
        l_min=l_min,
        l_max=l_max,
        v_min=v_min,
        v_max=v_max,
        jacobian=jacobian,
        caster_lengths=tuple(caster_length) if caster_length else None,
    )
    _check_caster_lengths(caster_length)
    continuation_settings(cfg, **overrides)
    executor = _executor(jobs, quiet, backend, scheduler)
    run = _stage("continue", cfg, out, executor, overrides, no_cache, no_upstream)
    b = run["branches"]
    typer.echo(
        f"continue {cfg.name}: {len(run.settings['sections'])} sections, {len(b.groupby(['l', 'branch_id']))} branches, "
        f"{len(b)} points, {len(run['folds'])} folds" + _origin(run)
    )
    _report_written(run.paths)


@app.command()
@user_errors
def floquet(
    config: Path = ConfigOpt,
    out: Optional[Path] = OutOpt,
    jobs: int = JobsOpt,
    backend: str = BackendOpt,
    scheduler: Optional[str] = SchedulerOpt,
    no_cache: bool = NoCacheOpt,
    no_upstream: bool = NoUpstreamOpt,
    quiet: bool = QuietOpt,
    trivial_tol: Optional[float] = typer.Option(
        None,
        show_default=_default(FloquetSettings, "trivial_tol"),
        help="Refine the mesh where the trivial multiplier is further than this from 1.",
    ),
    max_intervals: Optional[int] = typer.Option(
        None, show_default=_default(FloquetSettings, "max_intervals"), help="Finest mesh of the refinement [intervals]."
    ),
):
    """Floquet multipliers of every limit cycle of the continuation (monodromy matrix from the
    extended Jacobian of the collocated variational equation), on meshes refined until the
    trivial multiplier is within --trivial-tol of 1; the cycles' own bifurcations (a multiplier
    crossing the unit circle: fold, period doubling, torus). Reads the continuation's outputs."""
    import numpy as np

    from .stages.floquet import AT_STAKE, inaccurate_points

    cfg = load_config(config)
    overrides = dict(trivial_tol=trivial_tol, max_intervals=max_intervals)
    run = _stage("floquet", cfg, out, _executor(jobs, quiet, backend, scheduler), overrides, no_cache, no_upstream)
    t, bif = run["floquet"], run["cycle_bifurcations"]
    kinds = ", ".join(f"{n} {k}" for k, n in bif["kind"].value_counts().items()) or "none"
    typer.echo(
        f"floquet {cfg.name}: {len(t)} points, {int(t['stable'].sum())} stable, {int((~t['stable']).sum())} unstable; "
        f"cycle bifurcations: {kinds}" + _origin(run)
    )
    tol, cap = run.settings["trivial_tol"], run.settings["max_intervals"]
    inaccurate = inaccurate_points(t, tol)
    if len(inaccurate):
        uncertain = inaccurate[~(np.abs(inaccurate["mu_max"] - 1) >= AT_STAKE * inaccurate["trivial_error"])]
        worst = inaccurate.sort_values("trivial_error", ascending=False).iloc[0]
        typer.echo(
            f"note: {len(inaccurate)} points have their trivial multiplier further than {tol:g} from 1 "
            f"(worst {worst['trivial_error']:.3g} at l = {worst['l']:.4g} m, branch {int(worst['branch_id'])}, "
            f"point {int(worst['point'])}); {int((t['intervals'] > t['intervals'].min()).sum())} points were solved "
            f"again on finer meshes (up to {cap} intervals) where the error could change the verdict",
            err=True,
        )
        if len(uncertain):
            typer.echo(
                f"warning: {len(uncertain)} points have |mu_max - 1| below {AT_STAKE:g} times their trivial error "
                f"even on {cap} intervals: their stability is uncertain (raise --max-intervals)",
                err=True,
            )
    _report_written(run.paths)


@app.command()
@user_errors
def label(
    config: Path = ConfigOpt,
    sample: Optional[int] = typer.Option(
        None, show_default=_default(LabelSettings, "sample"), help="Simulated points per stretch of equal topology label."
    ),
    out: Optional[Path] = OutOpt,
    jobs: int = JobsOpt,
    backend: str = BackendOpt,
    scheduler: Optional[str] = SchedulerOpt,
    no_cache: bool = NoCacheOpt,
    no_upstream: bool = NoUpstreamOpt,
    quiet: bool = QuietOpt,
):
    """Stability of the limit cycles (topology, Floquet, simulation) and the nonlinear chart.

    Reads the continuation's and the Floquet stage's outputs (computed first if missing or stale)."""
    from .analysis.labels import domain_areas, summary

    cfg = load_config(config)
    overrides = dict(sample=sample)
    label_settings(cfg, **overrides)
    executor = _executor(jobs, quiet, backend, scheduler)
    run, cont = _stages([("label", overrides)], cfg, out, executor, no_cache, no_upstream, also=("continue",))
    s = summary(run["labels"], run["branch_checks"], cont["branches"])
    _print_label_summary(cfg.name + _origin(run), s, domain_areas(run["section_chart"]))
    _report_written(run.paths)


def _print_label_summary(name, s, areas):
    from rich.console import Console
    from rich.table import Table

    table = Table(title=f"label {name}: {s['points']} limit-cycle points")
    table.add_column("indicator")
    table.add_column("points labelled", justify="right")
    table.add_column("note")
    table.add_row(
        "topology",
        str(s["topology"]),
        f"branch ends on a Hopf point consistent: {s['branch_ends_consistent']}/{s['branch_ends_checked']}",
    )
    table.add_row(
        "Floquet",
        str(s["floquet"]),
        f"disagrees with topology at {s['disagreements']} points ({s['disagreements_at_folds']} at folds, neutral there)",
    )
    table.add_row(
        "simulation",
        str(s["simulated_decided"]),
        f"agrees with topology {s['simulation_vs_topology']}, with the verdict {s['simulation_vs_verdict']}",
    )
    Console().print(table)
    if s["disagreement_places"]:
        places = ", ".join(f"(l = {l:.3g} m, V = {V:.3g} m/s, {kind})" for l, V, kind in s["disagreement_places"][:8])
        more = len(s["disagreement_places"]) - 8
        typer.echo(f"Floquet vs topology disagree at {places}" + (f" and {more} more" if more > 0 else ""))
    typer.echo("verdicts from: " + ", ".join(f"{k} {v}" for k, v in s["verdict_sources"].items()))
    typer.echo("domain areas [m/s · m]: " + ", ".join(f"{k} {v:.4g}" for k, v in areas.items()))


@app.command(name="compare-measurements")
@user_errors
def compare_measurements(
    config: Path = ConfigOpt,
    measurements: Path = typer.Option(..., "--measurements", help="Measurement file (.csv or .parquet): l, V_onset, V_decay."),
    speed_unit: str = typer.Option("ms", "--speed-unit", help="Unit of the file's speeds: ms (m/s) or kmh (km/h)."),
    out: Optional[Path] = OutOpt,
    jobs: int = JobsOpt,
    no_cache: bool = NoCacheOpt,
    no_upstream: bool = NoUpstreamOpt,
    quiet: bool = QuietOpt,
):
    """Measured onset and decay speeds against the model's (linear boundary and fold).

    Uses the label stage's sections in the output folder (computed first if missing or stale)
    and computes the measured caster lengths they lack beside them (continuation, Floquet,
    labels; cached, not written to the folder)."""
    from .config import compare_settings
    from .stages.compare import measured_table, summary

    cfg = load_config(config)
    overrides = dict(measurements=str(measurements), speed_unit=speed_unit)
    measured_table(compare_settings(cfg, **overrides))  # validated before anything runs
    run = _stage("compare", cfg, out, _executor(jobs, quiet), overrides, no_cache, no_upstream)
    s = summary(run["comparison"])
    model = run["comparison_model"]
    typer.echo(
        f"compare-measurements {cfg.name}: {s['points']} measurements at {model['l'].nunique()} caster lengths" + _origin(run)
    )
    for name in ("onset", "decay"):
        d = s[name]
        typer.echo(
            f"  {name:5s}: bias {d['bias']:+.4f} m/s, RMS {d['rms']:.4f} m/s, max |err| {d['max_abs']:.4f} m/s, {d['points']} pts"
        )
    typer.echo(f"  measured decay inside the model's bistable band: {100 * s['inside_band']:.0f} %")
    for r in model.itertuples():
        if not np.isfinite(r.V_onset_model):
            typer.echo(f"warning: l = {r.l:g} m: the rectilinear motion does not lose stability in the speed window", err=True)
        elif not np.isfinite(r.V_decay_model):
            typer.echo(
                f"warning: l = {r.l:g} m: no stable limit cycle reaches the onset speed {r.V_onset_model:.3g} m/s", err=True
            )
    _report_written(run.paths)


@app.command()
@user_errors
def simulate(
    config: Path = ConfigOpt,
    speed: float = typer.Option(..., "--speed", help="Towing speed V [m/s]."),
    caster_length: float = typer.Option(..., "--caster-length", help="Caster length l [m]."),
    psi0: float = typer.Option(..., "--psi0", help="Initial yaw kick ψ(0) [rad], |ψ(0)| < 1."),
    omega0: float = typer.Option(0.0, "--omega0", help="Initial yaw rate Ω(0) [rad/s]."),
    t_end: float = typer.Option(10.0, "--t-end", help="Simulated time [s]."),
    dt: Optional[float] = typer.Option(None, "--dt", help="Time step [s] [default: tied to delay and period]."),
    out: Optional[Path] = typer.Option(None, "--out", help="Output Parquet file (a .png of the same name is written too)."),
    no_cache: bool = NoCacheOpt,
    quiet: bool = QuietOpt,
):
    """Simulate the non-smooth model from straight rolling after a yaw kick."""
    from .stages.simulation import run_simulation

    cfg = load_config(config)
    settings = simulation_settings(speed, caster_length, psi0, omega0, t_end, dt, model=cfg.model)
    if out is not None and out.suffix != ".parquet":
        raise ShimmyInputError(f"--out {str(out)!r} must end in .parquet")
    if out is not None:
        if out.is_dir():
            raise ShimmyInputError(f"--out {str(out)!r} is a folder, not a .parquet file")
        _check_writable_folder(out.parent, "--out")
    run = run_simulation(cfg, settings, out, use_cache=not no_cache, progress=not quiet)
    s = run.summary
    typer.echo(f"simulate {cfg.name}: {s['outcome']}, late amplitude {s['late_amplitude']:.4g} rad (dt = {s['time_step']:.3g} s)")
    _report_written(run.paths)


@app.command()
@user_errors
def treadmill(
    config: Path = ConfigOpt,
    caster_length: list[float] = typer.Option(..., "--caster-length", help="Caster length l [m]; repeat for several."),
    v_start: Optional[float] = typer.Option(
        None, show_default=_default(TreadmillSettings, "v_start"), help="First belt speed [m/s]."
    ),
    v_stop: Optional[float] = typer.Option(
        None, show_default=_default(TreadmillSettings, "v_stop"), help="Highest belt speed [m/s]."
    ),
    v_step: Optional[float] = typer.Option(None, show_default=_default(TreadmillSettings, "v_step"), help="Speed step [m/s]."),
    dwell: Optional[float] = typer.Option(
        None, show_default=_default(TreadmillSettings, "dwell"), help="Time held at each speed [s]."
    ),
    disturbance: Optional[float] = typer.Option(
        None, show_default=_default(TreadmillSettings, "disturbance"), help="Largest random yaw kick per step [rad]."
    ),
    threshold: Optional[float] = typer.Option(
        None, show_default=_default(TreadmillSettings, "threshold"), help="Late amplitude that counts as shimmy [rad]."
    ),
    seed: Optional[int] = typer.Option(None, show_default=_default(TreadmillSettings, "seed"), help="Seed of the random kicks."),
    runs: int = typer.Option(1, min=1, help="Repeat the protocol with seeds seed, seed+1, ..."),
    export: Optional[Path] = typer.Option(
        None, help="Also write the results as a measurement CSV (marked as simulated) for compare-measurements."
    ),
    noise: float = typer.Option(0.0, min=0.0, help="Gaussian noise std [m/s] added to the exported speeds."),
    out: Optional[Path] = OutOpt,
    jobs: int = JobsOpt,
    no_cache: bool = NoCacheOpt,
    quiet: bool = QuietOpt,
):
    """The treadmill protocol on the simulator: onset speed going up, decay speed going down."""
    from .stages.treadmill import run_treadmill

    cfg = load_config(config)
    settings = treadmill_settings(
        cfg, v_start=v_start, v_stop=v_stop, v_step=v_step, dwell=dwell, disturbance=disturbance, threshold=threshold, seed=seed
    )
    _check_caster_lengths(caster_length)
    if export is not None and export.suffix != ".csv":
        raise ShimmyInputError(f"--export {str(export)!r} must end in .csv")
    if export is not None:
        _check_writable_folder(export.parent, "--export")
    run = run_treadmill(
        cfg,
        caster_length,
        settings,
        _out_dir(out, cfg),
        _executor(jobs, quiet),
        use_cache=not no_cache,
        runs=runs,
        export=export,
        noise=noise,
    )
    for row in run.summary.itertuples():
        tag = f" (run {row.run})" if runs > 1 else ""
        typer.echo(f"l = {row.l:g} m{tag}: onset {row.V_onset:.3g} m/s, decay {row.V_decay:.3g} m/s")
    _report_written(run.paths)


@app.command()
@user_errors
def info(file: Path = typer.Argument(..., help="A Parquet file a shimmy stage wrote.")):
    """A stage file's columns with their units, and its provenance (stage, version, config,
    settings, the hashes of its inputs)."""
    from .info import describe_file

    typer.echo(describe_file(file))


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
    the workers end with their parent (`processes.die_with_parent`; the fork server's too). An error that is not the
    command's own (a traceback) takes the ordinary way out."""
    try:
        app()
        code = 0
    except SystemExit as done:
        code = done.code
    if code is not None and not isinstance(code, int):
        print(code, file=sys.stderr)
        code = 1
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code or 0)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(app())

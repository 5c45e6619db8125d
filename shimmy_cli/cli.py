"""Command-line interface: one thin command per stage; the numerics live elsewhere."""

from __future__ import annotations

import functools
import sys
from pathlib import Path
from typing import Optional

import typer

from .config import chart_settings, load_config
from .errors import ShimmyInputError

app = typer.Typer(
    help="Nonlinear dynamics of wheel shimmy: stability charts, limit cycles, measurements.",
    no_args_is_help=True,
    add_completion=False,
)

ConfigOpt = typer.Option(..., "--config", help="Model config (TOML), e.g. configs/paper-damped.toml.")
OutOpt = typer.Option(None, "--out", help="Output folder [default: data/results/<config name>/].")
JobsOpt = typer.Option(2, "--jobs", min=1, help="Parallel worker processes.")
NoCacheOpt = typer.Option(False, "--no-cache", help="Recompute even if a cached result exists.")
QuietOpt = typer.Option(False, "--quiet", help="No progress bars.")


@app.callback()
def _root():
    """shimmy: a research pipeline for the nonlinear dynamics of a towed caster wheel."""


def user_errors(func):
    """Turn bad input into one line on stderr and exit code 2, without a traceback."""

    @functools.wraps(func)
    def wrapper(*args, **kwargs):
        try:
            return func(*args, **kwargs)
        except ShimmyInputError as exc:
            typer.echo(f"error: {exc}", err=True)
            raise typer.Exit(code=2) from None

    return wrapper


def _out_dir(out: Optional[Path], config) -> Path:
    return out if out is not None else Path("data/results") / config.name


@app.command()
@user_errors
def chart(
    config: Path = ConfigOpt,
    v_min: Optional[float] = typer.Option(None, help="Lowest towing speed [m/s]."),
    v_max: Optional[float] = typer.Option(None, help="Highest towing speed [m/s]."),
    n_v: Optional[int] = typer.Option(None, help="Number of speeds in the grid."),
    l_min: Optional[float] = typer.Option(None, help="Shortest caster length [m]."),
    l_max: Optional[float] = typer.Option(None, help="Longest caster length [m]."),
    n_l: Optional[int] = typer.Option(None, help="Number of caster lengths in the grid."),
    steps_per_period: Optional[int] = typer.Option(None, help="Semi-discretisation steps per natural period."),
    min_steps_per_delay: Optional[int] = typer.Option(None, help="Least semi-discretisation steps per delay 2a/V."),
    out: Optional[Path] = OutOpt,
    jobs: int = JobsOpt,
    no_cache: bool = NoCacheOpt,
    quiet: bool = QuietOpt,
):
    """Linear stability chart of the rectilinear motion over (V, l) by semi-discretisation."""
    from .stages.chart import run_chart

    cfg = load_config(config)
    settings = chart_settings(
        cfg,
        v_min=v_min,
        v_max=v_max,
        n_v=n_v,
        l_min=l_min,
        l_max=l_max,
        n_l=n_l,
        steps_per_period=steps_per_period,
        min_steps_per_delay=min_steps_per_delay,
    )
    run = run_chart(cfg, settings, _out_dir(out, cfg), jobs=jobs, use_cache=not no_cache, progress=not quiet)
    b = run.boundaries
    stable = run.chart["stable"].mean()
    typer.echo(
        f"chart {cfg.name}: {len(run.chart)} grid points, {stable:.0%} stable; {len(b)} boundary points "
        f"on {b['curve_id'].nunique()} curves, max |V - V_exact| / V_exact = {b['rel_error'].abs().max():.2e}"
        + (" (served from cache)" if run.from_cache else "")
    )
    for path in run.paths:
        typer.echo(f"  wrote {path}")


def main():  # pragma: no cover - console-script entry point
    app()


if __name__ == "__main__":  # pragma: no cover
    sys.exit(app())

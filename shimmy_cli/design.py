"""The design study (`shimmy design`): at each caster length, the plane (V, parameter) through
the stages (chart, hopf, curves, continue, floquet, label, fold_curves, domains; each plane's
files in <folder>/l=<value>/, current ones read, as every stage), then the safe intervals of the
parameter (`analysis.design`) in design.parquet and design.png. docs/design.md."""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from . import store
from .analysis.design import COLUMNS, design_rows
from .config import Config, DesignSettings, caster_plane, chart_settings, continuation_settings, with_plane
from .executor import Executor
from .figure_formats import DEFAULT_FORMATS
from .model.plane import parameter_unit
from .provenance import metadata


def plane_folder(folder: Path, l: float) -> Path:
    return Path(folder) / f"l={l:.6g}"


def plane_targets(plane: Config, s: DesignSettings) -> list[tuple[str, dict]]:
    """The stages of one plane, in order, with the windows of the design: the parameter's
    window on the second axis, speeds covering [v_min, v_max] (the chart's and continuation's
    own where wider), n_sections sections."""
    chart, cont = chart_settings(plane), continuation_settings(plane)
    window = dict(l_min=s.p_min, l_max=s.p_max)
    return [
        ("chart", window | dict(v_min=min(chart.v_min, s.v_min), v_max=max(chart.v_max, s.v_max))),
        (
            "continue",
            window | dict(v_min=min(cont.v_min, s.v_min), v_max=max(cont.v_max, s.v_max), n_sections=s.n_sections),
        ),
        ("curves", {}),
        ("fold_curves", {}),
        ("domains", {}),
    ]


def run_design(
    config: Config,
    s: DesignSettings,
    folder,
    executor: Executor | None = None,
    use_cache=True,
    report=None,
    formats=DEFAULT_FORMATS,
):
    """(design table, the paths written, {l: the plane's outputs by stage}). Every plane's
    stages resolved in its own folder; design.parquet with the settings and each plane's
    domains hash as its inputs; design.png (and each plane's figures) in `formats`."""
    from .stages import registry

    executor = executor or Executor()
    folder = Path(folder)
    rows, planes, inputs = [], {}, {}
    config = caster_plane(config)  # its [plane] table, if any, is the design's to set
    for l in s.caster_lengths:
        plane = with_plane(config, parameter=s.parameter, caster_length=l)
        targets = plane_targets(plane, s)
        outs = registry.ensure_all(targets, plane, plane_folder(folder, l), executor, use_cache, True, report, figures=formats)
        by_stage = dict(zip((t[0] for t in targets), outs, strict=True))
        planes[l] = by_stage
        tables = dict(
            hopf_curves=by_stage["curves"]["hopf_curves"],
            codim2=by_stage["curves"]["codim2"],
            fold_curves=by_stage["fold_curves"]["fold_curves"],
            domains=by_stage["domains"]["domains"],
        )
        rows += design_rows(plane.model, l, tables, s.v_min, s.v_max, s.p_min, s.p_max)
        inputs[f"l={l:.6g}"] = by_stage["domains"].input_hash
    table = pd.DataFrame(rows, columns=COLUMNS)
    unit = parameter_unit(config.model, s.parameter)
    table.attrs["units"] = {"p_low": unit, "p_high": unit, "V_low": "m/s", "V_high": "m/s"}
    meta = metadata("design", config, s.as_dict() | {"unit": unit}, hashed=s.as_dict(), inputs=inputs)
    folder.mkdir(parents=True, exist_ok=True)
    paths = [store.write_table(table, folder / "design.parquet", meta)]
    from .plotting import design_figure

    paths += store.save_figure(
        design_figure(table, s, float(getattr(config.model, s.parameter)), unit, config.name), folder / "design", formats
    )
    return table, paths, planes

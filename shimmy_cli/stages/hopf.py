"""Stage `hopf`: criticality of the non-smooth Hopf bifurcation along the chart's boundaries.

Reads boundaries.parquet (and chart.parquet for the figure's background). For every boundary
point: the critical frequency ω and μ'(V_cr) = d Re λ / dV from the exact D, δ by first-harmonic
balance on the nonlinear contact model, the criticality and the cone slope dψ_max/dV = -μ'/δ of
the emerging cycles (cycles exist where sign(V - V_cr) = sign(cone_slope)). Writes hopf.parquet
and hopf.png/.pdf.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import pandas as pd

from .. import __version__, store
from ..config import Config, HopfSettings
from ..errors import ShimmyInputError
from ..model import hopf, linear
from ..model.parameters import ModelParameters

COLUMNS = ["l", "V", "omega", "dmu_dV", "delta", "criticality", "cone_slope", "curve_id"]


def criticality(delta: float, neutral_tol: float) -> str:
    if abs(delta) <= neutral_tol:
        return "neutral"
    return "sub" if delta > 0 else "super"


def hopf_point(p: ModelParameters, l, V, omega, s: HopfSettings):
    """dict of the Hopf quantities at one boundary point (V, ω) polished on the exact D."""
    polished = linear.polish_boundary(p, V, omega, l)
    if polished is None:
        return None
    V, omega = polished
    dmu, delta, cone = hopf.hopf_quantities(p, V, l, omega, s.amplitude, s.tips_per_patch)
    return dict(
        l=l,
        V=V,
        omega=omega,
        dmu_dV=dmu,
        delta=delta,
        criticality=criticality(delta, s.neutral_tol),
        cone_slope=cone,
    )


def _chunk(task):
    p, rows, s = task
    out = []
    for l, V, omega, curve in rows:
        point = hopf_point(p, l, V, omega, s)
        if point is not None:
            out.append(point | {"curve_id": int(curve)})
    return out


def compute_hopf(p: ModelParameters, boundaries: pd.DataFrame, s: HopfSettings, jobs=2, progress=True, version=__version__):
    """hopf DataFrame for every boundary point. Pure: no files."""
    V = boundaries["V_exact"].fillna(boundaries["V"])
    omega = boundaries["omega_exact"].fillna(boundaries["omega"])
    rows = list(zip(boundaries["l"], V, omega, boundaries["curve_id"], strict=True))
    chunks = [rows[i : i + 20] for i in range(0, len(rows), 20)]
    parts = store.parallel_map(_chunk, [(p, c, s) for c in chunks], jobs, "hopf", progress)
    return pd.DataFrame([r for part in parts for r in part], columns=COLUMNS)


@dataclass
class HopfRun:
    hopf: pd.DataFrame
    paths: list[Path]


def run_hopf(config: Config, s: HopfSettings, out_dir, jobs=2, use_cache=True, progress=True) -> HopfRun:
    """Read the chart stage's files in out_dir, compute (or load) the Hopf data, write files."""
    from ..plotting import hopf_figure

    out = Path(out_dir)
    for name in ("boundaries.parquet", "chart.parquet"):
        if not (out / name).is_file():
            raise ShimmyInputError(f"{out / name} is missing: run `shimmy chart --config {config.path}` first")
    boundaries, meta_b = store.read_table(out / "boundaries.parquet")
    if meta_b.get("config_hash") != config.hash:
        raise ShimmyInputError(f"{out / 'boundaries.parquet'} was made from another model (config hash differs): rerun the chart")
    chart, _ = store.read_table(out / "chart.parquet")
    cached = store.memory(use_cache).cache(compute_hopf, ignore=["jobs", "progress"])
    table = cached(config.model, boundaries, s, jobs=jobs, progress=progress)
    meta = store.run_metadata("hopf", config, s.as_dict() | {"chart_settings": meta_b.get("settings")})
    paths = [store.write_table(table, out / "hopf.parquet", meta)]
    paths += store.save_figure(hopf_figure(chart, table, config.model, title=f"Hopf criticality: {config.name}"), out / "hopf")
    return HopfRun(table, paths)

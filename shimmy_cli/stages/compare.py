"""Stage `compare-measurements`: treadmill measurements against the model (seed sect. 6).

For each measured caster length the model's onset speed (the lowest speed at which the
rectilinear motion loses stability as V increases, from the exact D) and decay speed (the
lower end of the stable limit cycles reaching that speed: the fold below it, from the labelled
branches; the onset itself if the bifurcation there is supercritical). Sections already in the
stage outputs (branches.parquet and labels.parquet) are used; the others are computed
(continuation, Floquet, labels; cached). Writes comparison.parquet and comparison.png/.pdf.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from .. import __version__, store
from ..config import (
    Config,
    ContinuationSettings,
    HopfSettings,
    LabelSettings,
    continuation_settings,
    hopf_settings,
    label_settings,
)
from ..measurements import read_measurements
from ..model import linear
from . import continuation as cstage
from . import floquet as fstage
from . import labels as lstage

COLUMNS = [
    "l",
    "run",
    "V_onset",
    "V_decay",
    "V_onset_model",
    "V_decay_model",
    "dV_onset",
    "dV_decay",
    "rel_err_onset",
    "rel_err_decay",
    "inside_band",
]


def stable_intervals(branches: pd.DataFrame, stable: np.ndarray, gap=1e-3) -> list[tuple[float, float]]:
    """Speed intervals covered by stable limit cycles at one caster length, merged across gaps
    narrower than `gap` [m/s]: two branches that stop at a non-smooth point of the same curve
    (where the step collapsed) from both sides leave such a sliver between them."""
    merged: list[list[float]] = []
    for lo, hi in sorted(lstage.stable_segments(branches, stable)):
        if merged and lo <= merged[-1][1] + gap:
            merged[-1][1] = max(merged[-1][1], hi)
        else:
            merged.append([lo, hi])
    return [(lo, hi) for lo, hi in merged]


def decay_speed(intervals, V_onset, rel_tol=0.02) -> float:
    """Lower end of the stable cycles that exist at (or are born just above) the onset speed;
    nan if no stable cycle reaches it."""
    if not np.isfinite(V_onset):
        return float("nan")
    for lo, hi in intervals:
        if lo <= V_onset * (1 + rel_tol) and hi >= V_onset:
            return float(min(lo, V_onset))
    return float("nan")


def model_speeds(p, branches, labels, sections, v_window) -> pd.DataFrame:
    """l, V_onset_model, V_decay_model [m/s] for each section."""
    rows = []
    data = branches.merge(labels[["l", "branch_id", "point", "stable"]], on=["l", "branch_id", "point"])
    for l in sections:
        sec = data[np.isclose(data["l"], l, rtol=0, atol=1e-12)].sort_values(["branch_id", "point"])
        onset = linear.onset_speed(p, l, *v_window)
        decay = decay_speed(stable_intervals(sec, sec["stable"].to_numpy(bool)), onset)
        rows.append(dict(l=float(l), V_onset_model=onset, V_decay_model=decay))
    return pd.DataFrame(rows, columns=["l", "V_onset_model", "V_decay_model"])


def compute_sections(
    p,
    sections,
    hopf_table,
    cs: ContinuationSettings,
    hs: HopfSettings,
    ls: LabelSettings,
    jobs=2,
    progress=True,
    version=__version__,
):
    """(branches, labels, nonlinear chart) at the given caster lengths: continuation, Floquet
    and labels, as the stages compute them. Pure: no files."""
    branches, orbits, _ = cstage.compute_continuation(p, sections, hopf_table, cs, hs, jobs=jobs, progress=progress)
    floquet = fstage.compute_floquet(p, branches, orbits, cs.intervals, cs.degree, jobs=jobs, progress=progress)
    labels, chart, _ = lstage.compute_labels(p, sections, branches, orbits, floquet, ls, (cs.v_min, cs.v_max), jobs, progress)
    return branches, labels, chart


def compare(measured: pd.DataFrame, model: pd.DataFrame) -> pd.DataFrame:
    """comparison rows (COLUMNS): measured minus model, relative to the model; inside_band: the
    measured decay speed lies in the model's bistable band [V_decay_model, V_onset_model]."""
    key = np.round(measured["l"].to_numpy(), 12)
    m = model.assign(_key=np.round(model["l"].to_numpy(), 12)).set_index("_key")
    out = measured.copy()
    if "run" not in out:
        out["run"] = ""
    out["V_onset_model"] = m.loc[key, "V_onset_model"].to_numpy()
    out["V_decay_model"] = m.loc[key, "V_decay_model"].to_numpy()
    out["dV_onset"] = out["V_onset"] - out["V_onset_model"]
    out["dV_decay"] = out["V_decay"] - out["V_decay_model"]
    out["rel_err_onset"] = out["dV_onset"] / out["V_onset_model"]
    out["rel_err_decay"] = out["dV_decay"] / out["V_decay_model"]
    out["inside_band"] = (out["V_decay"] >= out["V_decay_model"]) & (out["V_decay"] <= out["V_onset_model"])
    return out[COLUMNS].reset_index(drop=True)


def summary(comparison: pd.DataFrame) -> dict:
    """bias (mean), RMS and max |error| [m/s] of onset and decay, and the fraction inside the band."""
    out = {}
    for name in ("onset", "decay"):
        d = comparison[f"dV_{name}"].dropna().to_numpy()
        out[name] = dict(
            bias=float(d.mean()) if d.size else np.nan,
            rms=float(np.sqrt(np.mean(d**2))) if d.size else np.nan,
            max_abs=float(np.abs(d).max()) if d.size else np.nan,
            points=int(d.size),
        )
    out["inside_band"] = float(comparison["inside_band"].mean()) if len(comparison) else np.nan
    out["points"] = len(comparison)
    return out


@dataclass
class CompareRun:
    comparison: pd.DataFrame
    model: pd.DataFrame
    summary: dict
    paths: list[Path]


def _stage_outputs(config: Config, out: Path):
    """(branches, labels, chart, sections) from the label stage's files, if they match the config."""
    files = [out / n for n in ("branches.parquet", "labels.parquet", "nonlinear_chart.parquet")]
    if not all(f.is_file() for f in files):
        return None
    (branches, meta), (labels, meta_l), (chart, _) = (store.read_table(f) for f in files)
    fresh = meta_l.get("settings", {}).get("continuation_created") == meta.get("created")
    if meta.get("config_hash") != config.hash or not fresh or len(labels) != len(branches):
        return None  # another model, or labels of an earlier continuation: compute what is needed
    return branches, labels, chart, [float(v) for v in meta["settings"]["sections"]]


def run_compare(config: Config, measurements_file, out_dir, speed_unit="ms", jobs=2, use_cache=True, progress=True) -> CompareRun:
    from ..plotting import comparison_figure

    measured = read_measurements(measurements_file, speed_unit)
    out = Path(out_dir)
    cs, hs, ls = continuation_settings(config), hopf_settings(config), label_settings(config)
    have = _stage_outputs(config, out)
    branches, labels, chart, known = have if have else (None, None, None, [])
    wanted = sorted(set(np.round(measured["l"].to_numpy(), 12)))
    missing = [l for l in wanted if not np.any(np.isclose(known, l, rtol=0, atol=1e-12))]
    parts_b, parts_l, parts_c = [branches] if have else [], [labels] if have else [], [chart] if have else []
    if missing:
        hopf_table = store.read_table(out / "hopf.parquet")[0] if (out / "hopf.parquet").is_file() else None
        cached = store.memory(use_cache).cache(compute_sections, ignore=["jobs", "progress"])
        b, lab, c = cached(config.model, tuple(missing), hopf_table, cs, hs, ls, jobs=jobs, progress=progress)
        parts_b.append(b)
        parts_l.append(lab)
        parts_c.append(c)
    branches, labels = pd.concat(parts_b, ignore_index=True), pd.concat(parts_l, ignore_index=True)
    chart = pd.concat(parts_c, ignore_index=True)
    model = model_speeds(config.model, branches, labels, wanted, (cs.v_min, cs.v_max))
    comparison = compare(measured, model)
    meta = store.run_metadata(
        "compare-measurements",
        config,
        {"measurements": str(measurements_file), "speed_unit": speed_unit, "sections_computed": missing},
    )
    paths = [store.write_table(comparison, out / "comparison.parquet", meta)]
    fig = comparison_figure(comparison, model, chart, branches, labels, config.model, config.name)
    paths += store.save_figure(fig, out / "comparison")
    return CompareRun(comparison, model, summary(comparison), paths)

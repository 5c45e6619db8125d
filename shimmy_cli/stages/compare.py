"""Stage `compare-measurements`: treadmill measurements against the model (seed sect. 6).

For each measured caster length the model's onset speed (the lowest speed at which the
rectilinear motion loses stability as V increases, from the exact D) and decay speed (the
lower end of the stable limit cycles reaching that speed: the fold below it, from the labelled
branches; the onset itself if the bifurcation there is supercritical). Reads the label and
continuation stages; measured caster lengths its sections lack are asked of the
graph as a side computation (continuation, Floquet, labels at those lengths; cached, not written
to the folder). Writes comparison.parquet, comparison_model.parquet and comparison.png (PDF, SVG with --formats).
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from ..analysis.labels import stable_segments
from ..config import CompareSettings, compare_settings, file_hash
from ..measurements import measured_table
from ..model import linear
from .base import Stage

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
    for lo, hi in sorted(stable_segments(branches, stable)):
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


KMH_RATIO = (3.0, 4.3)  # measured over model speeds in this band (3.6 = km/h per m/s) look like km/h read as m/s
MS_RATIO = (1 / 4.3, 1 / 3.0)  # ... and in this one like m/s read as km/h


def unit_notes(comparison: pd.DataFrame, v_window, speed_unit: str) -> list[str]:
    """Warnings on implausible measured speeds: their median ratio to the model's near 3.6 or
    1/3.6 (a unit mistaken: the likely --speed-unit named), and measured speeds outside the
    model's speed window v_window (m/s), where the model says nothing."""
    notes = []
    measured = comparison[["V_onset", "V_decay"]].to_numpy(float).ravel()
    model = comparison[["V_onset_model", "V_decay_model"]].to_numpy(float).ravel()
    both = np.isfinite(measured) & np.isfinite(model) & (model > 0)
    if both.any():
        ratio = float(np.median(measured[both] / model[both]))
        if speed_unit == "ms" and KMH_RATIO[0] <= ratio <= KMH_RATIO[1]:
            notes.append(
                f"the measured speeds are {ratio:.2f} times the model's (3.6 = km/h per m/s): are they in km/h? "
                "Give --speed-unit kmh"
            )
        elif speed_unit == "kmh" and MS_RATIO[0] <= ratio <= MS_RATIO[1]:
            notes.append(f"the measured speeds are {ratio:.3g} times the model's (1/3.6): are they in m/s? Drop --speed-unit kmh")
    outside = np.isfinite(measured) & ((measured < v_window[0]) | (measured > v_window[1]))
    if outside.any():
        notes.append(
            f"{int(outside.sum())} of {int(np.isfinite(measured).sum())} measured speeds lie outside the model's speed window "
            f"{v_window[0]:g}-{v_window[1]:g} m/s (from {np.nanmin(measured):.3g} to {np.nanmax(measured):.3g} m/s)"
        )
    return notes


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


MODEL_COLUMNS = [
    "model",
    "tyre",
    "onset_bias",
    "onset_rms",
    "onset_max_abs",
    "decay_bias",
    "decay_rms",
    "decay_max_abs",
    "onset_points",
    "decay_points",
    "inside_band",
]


def model_summaries(results) -> pd.DataFrame:
    """One row per model (MODEL_COLUMNS, speeds in m/s): its bias (mean of measured minus model),
    RMS and max |error| of onset and decay against the same measurements, and the fraction of
    measured decays inside its bistable band. results: [(config, the compare stage's output)]."""
    rows = []
    for config, out in results:
        s = summary(out["comparison"])
        row = dict(model=config.name, tyre=config.model.tyre, inside_band=s["inside_band"])
        for name in ("onset", "decay"):
            row |= {f"{name}_{k}": s[name][k] for k in ("bias", "rms", "max_abs")} | {f"{name}_points": s[name]["points"]}
        rows.append(row)
    return pd.DataFrame(rows, columns=MODEL_COLUMNS)


def write_side_by_side(results, settings: CompareSettings, folder, formats) -> list:
    """comparison_models.parquet (`model_summaries`) and comparison_models.png (every model's
    onset and decay speeds and its bistable band with the measurements) in `folder`."""
    from pathlib import Path

    from .. import store
    from ..plotting import models_comparison_figure
    from ..provenance import metadata

    first = results[0][0]
    inputs = {config.name: out.input_hash for config, out in results}
    meta = metadata("compare_models", first, settings.as_dict(), inputs=inputs, content=file_hash(settings.measurements))
    table = model_summaries(results)
    table.attrs["units"] = {c: "m/s" for c in MODEL_COLUMNS if c.endswith(("bias", "rms", "max_abs"))}
    folder = Path(folder)
    paths = [store.write_table(table, folder / "comparison_models.parquet", meta)]
    models = [(config.name, out["comparison_model"]) for config, out in results]
    fig = models_comparison_figure(results[0][1]["comparison"], models, table)
    return paths + store.save_figure(fig, folder / "comparison_models", formats)


def _known_and_missing(settings: CompareSettings, label_output):
    """(measured table, the measured caster lengths that the label stage's sections lack)."""
    measured = measured_table(settings)
    known = [float(v) for v in label_output.settings["sections"]]
    wanted = sorted(set(np.round(measured["l"].to_numpy(), 12)))
    return measured, wanted, [l for l in wanted if not np.any(np.isclose(known, l, rtol=0, atol=1e-12))]


def _extra_inputs(settings, inputs):
    """The measured caster lengths missing from the label stage: continuation, Floquet and
    labels there, computed beside the folder's results (cached, not written)."""
    _, _, missing = _known_and_missing(settings, inputs["label"])
    if not missing:
        return {}
    overrides = {"continue": {"caster_lengths": tuple(missing)}}
    return {
        "missing": {"stage": "label", "overrides": overrides},
        "missing_continue": {"stage": "continue", "overrides": overrides},
    }


def _parts(inputs):
    """(branches, labels, nonlinear chart) of the folder's sections and the extra ones."""
    outs = [inputs[k] for k in ("label", "missing") if k in inputs]
    conts = [inputs[k] for k in ("continue", "missing_continue") if k in inputs]
    branches = pd.concat([o["branches"] for o in conts], ignore_index=True)
    labels = pd.concat([o["labels"] for o in outs], ignore_index=True)
    chart = pd.concat([o["section_chart"] for o in outs], ignore_index=True)
    return branches, labels, chart


def _compute(model, settings, inputs, executor):
    measured, wanted, _ = _known_and_missing(settings, inputs["label"])
    branches, labels, _ = _parts(inputs)
    cs = inputs["continue"].settings
    model_table = model_speeds(model, branches, labels, wanted, (cs["v_min"], cs["v_max"]))
    return {"comparison": compare(measured, model_table), "comparison_model": model_table}


def _draw(config, out, inputs, name):
    from ..plotting import comparison_figure

    branches, labels, chart = _parts(inputs)
    return comparison_figure(out["comparison"], out["comparison_model"], chart, branches, labels, config.model, config.name)


def _describe(settings, inputs):
    _, _, missing = _known_and_missing(settings, inputs["label"])
    return {"sections_computed": missing}


STAGE = Stage(
    name="compare",
    reads=("label", "continue"),
    writes=("comparison", "comparison_model"),
    settings=compare_settings,
    compute=_compute,
    draw=_draw,
    figures=("comparison",),
    describe=_describe,
    extra_inputs=_extra_inputs,
    content_hash=lambda s: file_hash(s.measurements),
    unhashed=("measurements",),
    sliding=True,
)

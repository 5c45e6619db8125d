"""Benchmark: the nonlinear chart of paper-damped from the curves against the chart from 33 sections.

Window V ∈ [0.3, 1.6] m/s, l ∈ [0.1, 0.3] m, each run from an empty output folder and an
empty cache, 2 cores, in one run, through the CLI a user would type:
- curves: `shimmy curves` (chart, Hopf, Hopf curves, the sections: continuation, Floquet,
  labels; fold curves from the sections' folds; the domains' polygons). The curves carry the
  chart's shape; the sections only say which side of a fold curve is bistable, so the curve
  chart needs a section through every face of the arrangement: at l = 0.25 m one section
  crosses them all (both lobes, their bistable bands, the stable rest; two slivers between a
  fold curve's closing chord and its Hopf curve take their neighbour's label), checked below.
  It is also run with three sections (0.15, 0.2, 0.25 m): the
  polygons are the same.
- sections: `shimmy label` with 33 sections (chart, Hopf, continuation, Floquet, labels).
All use the same linear chart over the window and 13001 speeds per section for the labels.
Each is run REPEATS times, interleaved; the medians are compared (every run is recorded).
Areas of the domains from the polygons and from the 33 sections side by side. Results:
benchmarks/results/curve_chart.json.
"""

from __future__ import annotations

import os
import shutil
import statistics
import tempfile
from pathlib import Path

import numpy as np
from results_io import timed_shimmy, write_result

from shimmy_cli import store
from shimmy_cli.analysis import labels as lstage
from shimmy_cli.model.arrangement import SLIVER
from shimmy_cli.model.warmup import compile_kernels

ROOT = Path(__file__).resolve().parents[1]
V_WINDOW, L_WINDOW = (0.3, 1.6), (0.1, 0.3)  # m/s, m
WINDOW = f"v_min = {V_WINDOW[0]}\nv_max = {V_WINDOW[1]}\nl_min = {L_WINDOW[0]}\nl_max = {L_WINDOW[1]}\n"
CHART = "[chart]\n" + WINDOW + "n_v = 66\nn_l = 41\n"
CURVE_SECTIONS = (0.25,)  # one section through every face (checked)
THREE_SECTIONS = (0.15, 0.2, 0.25)
# 1e-4 m/s between the sections' chart speeds: their areas count grid points, and at the
# default 1e-3 m/s that count alone is uncertain by about 0.5 % of the bistable area
LABELS = "[labels]\nn_v = 13001\n"
REPEATS = 5  # runs of each, interleaved: medians (this machine's speed drifts by tens of per cent within minutes)


def _config(folder: Path, name: str, continuation: str) -> Path:
    text = (ROOT / "configs" / "paper-damped.toml").read_text()
    text = text[: text.index("[chart]")] + CHART + LABELS + "\n[curves]\n" + WINDOW + "\n[continuation]\n" + continuation
    path = folder / f"{name}.toml"
    path.write_text(text)
    return path


def main(repeats: int = REPEATS):
    compile_kernels()  # into numba's cache before timing (as `make setup` does; both runs would share it)
    runs = {"curves": [], "curves_3": [], "sections": []}
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        configs = {
            "curves": (_config(tmp, "curves", f"caster_lengths = {list(CURVE_SECTIONS)}\n"), "curves"),
            "curves_3": (_config(tmp, "curves_3", f"caster_lengths = {list(THREE_SECTIONS)}\n"), "curves"),
            "sections": (_config(tmp, "sections", "n_sections = 33\n"), "label"),
        }
        for k in range(repeats):  # interleaved, each from an empty folder and an empty cache
            env = os.environ | {"SHIMMY_CACHE_DIR": str(tmp / f"cache{k}")}
            for name, (cfg, command) in configs.items():
                shutil.rmtree(tmp / name, ignore_errors=True)
                args = ["--out", str(tmp / name), "--no-cache"]
                runs[name].append(timed_shimmy([command, "--config", str(cfg), *args], env))
        t_curves, t_three, t_sections = (statistics.median(runs[n]) for n in ("curves", "curves_3", "sections"))
        areas, _ = store.read_table(tmp / "curves" / "domain_areas.parquet")
        areas_3, _ = store.read_table(tmp / "curves_3" / "domain_areas.parquet")
        faces, _ = store.read_table(tmp / "curves" / "domain_faces.parquet")
        faces_3, _ = store.read_table(tmp / "curves_3" / "domain_faces.parquet")
        joins, _ = store.read_table(tmp / "curves" / "fold_joins.parquet")
        folds, _ = store.read_table(tmp / "curves" / "fold_curves.parquet")
        section_chart, _ = store.read_table(tmp / "sections" / "section_chart.parquet")
    # the sections label the faces: every face must hold samples of them, slivers of the
    # geometry aside (labelled from their neighbour: between a join's chord and its Hopf curve)
    window_area = (V_WINDOW[1] - V_WINDOW[0]) * (L_WINDOW[1] - L_WINDOW[0])
    unlabelled = [int(((f["samples"] == 0) & (f["area"] >= SLIVER * window_area)).sum()) for f in (faces, faces_3)]
    present = areas_3["area"].to_numpy() > 0
    same_polygons = float(np.max(np.abs(areas["area"].to_numpy()[present] / areas_3["area"].to_numpy()[present] - 1)))
    by_sections = lstage.domain_areas(section_chart)
    rows = []
    for r in areas.itertuples():
        ref = by_sections.get(r.domain, 0.0)
        rows.append(
            dict(
                domain=r.domain,
                polygons=round(r.area, 7),
                sections_33=round(ref, 7),
                rel_difference=round(r.area / ref - 1, 5) if ref > 0 else None,
            )
        )
    write_result(
        "curve_chart",
        dict(
            config="paper-damped",
            window=dict(V=list(V_WINDOW), l=list(L_WINDOW)),
            cores=2,
            wall_s_curves=round(t_curves, 1),
            wall_s_33_sections=round(t_sections, 1),
            speedup=round(t_sections / t_curves, 2),
            runs_s_curves=[round(t, 2) for t in runs["curves"]],
            runs_s_33_sections=[round(t, 2) for t in runs["sections"]],
            curve_sections=list(CURVE_SECTIONS),
            wall_s_curves_3_sections=round(t_three, 1),
            speedup_3_sections=round(t_sections / t_three, 2),
            runs_s_curves_3_sections=[round(t, 2) for t in runs["curves_3"]],
            polygon_areas_3_sections_max_rel_difference=same_polygons,
            fold_curves=int(folds["curve_id"].nunique()),
            fold_curve_points=len(folds),
            fold_curve_ends=[str(k) for k in folds.sort_values(["curve_id", "point"]).groupby("curve_id")["kind"].last()],
            chord_gaps_window_units=[round(float(g), 5) for g in joins["gap"]],
            faces=len(faces),
            face_samples=[int(n) for n in faces["samples"]],
            face_samples_3_sections=[int(n) for n in faces_3["samples"]],
            face_areas=[float(a) for a in faces["area"]],
            faces_without_section_samples=unlabelled,  # slivers aside; must be 0 for both
            min_section_agreement=round(float(faces["agreement"].min()), 4),
            area_units="m/s * m",
            areas=rows,
        ),
    )
    assert unlabelled == [0, 0], f"faces no section crosses: {unlabelled}"


if __name__ == "__main__":
    main()

"""Benchmark: the string with a tread as its relaxation length σ shrinks, against its brush limit.

With σ → 0 the carcass under a tip is a local spring of stiffness k per length in series with
the tread's k_t: the tyre becomes the brush with k_brush = k k_t / (k + k_t) and the same
sliding limits (docs/theory.md, "String carcass with a brush tread"). For paper-damped-tread
at l = 0.15 m: the exact onset (the characteristic function's crossing) and the decay at the
fold of the limit cycles (`fit.SpeedModel`: one section at the largest σ, then each smaller σ
solved from the last fold) at σ = 20 ... 5 mm on two collocation meshes, against the brush's
(paper-damped with k_brush, its own code: an independent oracle for the limit).
Results: benchmarks/results/tread_sigma_limit.json.
"""

from __future__ import annotations

import time
from dataclasses import replace
from pathlib import Path

from results_io import write_result

from shimmy_cli.analysis.fit import SpeedModel
from shimmy_cli.config import continuation_settings, hopf_settings, load_config

ROOT = Path(__file__).resolve().parents[1]
SIGMAS = (0.02, 0.014, 0.01, 0.007, 0.005)
MESHES = (40, 60)  # collocation intervals (degree 3): the tips' spacing is V T / (3 intervals)
L = 0.15


def _speeds(model, name, values, cont, hopf) -> list[dict]:
    speeds = SpeedModel(model, (name,), (L,), cont, hopf)
    rows = []
    for value in values:
        t0 = time.perf_counter()
        onsets, decays = speeds.speeds([value])
        rows.append(dict(value=value, onset=round(float(onsets[0]), 5), fold=round(float(decays[0]), 5)))
        rows[-1]["seconds"] = round(time.perf_counter() - t0, 1)
        print(name, rows[-1], flush=True)
    return rows


def main():
    tread = load_config(ROOT / "configs" / "paper-damped-tread.toml")
    t = tread.model
    k_brush = t.k * t.k_tread / (t.k + t.k_tread)
    brush = replace(load_config(ROOT / "configs" / "paper-damped.toml").model, k=k_brush)
    hopf = hopf_settings(tread)
    result = dict(config="paper-damped-tread", l=L, k_brush=round(k_brush, 2), meshes={})
    for intervals in MESHES:
        cont = continuation_settings(tread, caster_lengths=(L,), v_min=0.4, v_max=0.8, intervals=intervals)
        limit = _speeds(brush, "k", [k_brush], cont, hopf)[0]
        rows = _speeds(t, "sigma", SIGMAS, cont, hopf)
        for r in rows:
            r["onset_shift"] = round(r["onset"] - limit["onset"], 5)
            r["fold_shift"] = round(r["fold"] - limit["fold"], 5)
        result["meshes"][str(intervals)] = dict(brush=limit, tread=rows)
    write_result("tread_sigma_limit", result)


if __name__ == "__main__":
    main()

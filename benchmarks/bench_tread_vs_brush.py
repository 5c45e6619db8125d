"""Study: what relaxation and sliding on the string with a tread do to the paper-damped caster
at equal cornering stiffness (configs/paper-damped-tread.toml against configs/paper-damped.toml).

At the example set's caster lengths: the exact onset and the upper boundary of the unstable
interval (`linear.exact_boundaries`), δ at the onset (subcritical: bistable below it), each
model's decay speed from its fold of the cycles (`shimmy compare-measurements --config
paper-damped --also paper-damped-tread`, which also gives each model's bias and RMS against the
example set), and the decay speed of the treadmill protocol on each model's simulator (the same
protocol for both: belt speed up from 0.3 m/s, then down, 0.02 m/s steps held 6 s, threshold
5 mrad): the protocol's own bias is its difference from the fold.

The figure docs/tread-vs-brush.png puts both models' nonlinear charts (`shimmy curves`: the Hopf
curves, the fold curves of the cycles and the bistable domains between them), both treadmill
protocols' speeds and the example measurement set (simulated from the brush model: it shows the
procedure, not which model is right) on one set of axes.

Run with `make benchmark` (half an hour on 2 cores: the tread's continuation, Floquet and fold
curves); `python benchmarks/bench_tread_vs_brush.py FOLDER` keeps the commands' outputs in FOLDER
(a rerun reads what is current there). Results go to benchmarks/results/tread_vs_brush.json.
"""

from __future__ import annotations

import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd
from results_io import write_result

from shimmy_cli.config import load_config
from shimmy_cli.measurements import read_measurements
from shimmy_cli.model import linear
from shimmy_cli.model.hopf import hopf_quantities

ROOT = Path(__file__).resolve().parents[1]
SHIMMY = str(Path(sys.executable).parent / "shimmy")
LENGTHS = (0.12, 0.15, 0.18, 0.21)
MODELS = {"paper-damped": ("brush", "#1f4e79"), "paper-damped-tread": ("string with a tread", "#c0392b")}
PROTOCOL = ["--v-start", "0.3", "--v-stop", "1.3", "--v-step", "0.02", "--dwell", "6", "--threshold", "0.005"]


EXAMPLE = ROOT / "data" / "measurements" / "example-simulated.csv"


def shimmy(*args) -> None:
    subprocess.run([SHIMMY, *map(str, args), "--quiet"], check=True, capture_output=True)


def treadmill(config: str, out: Path) -> pd.DataFrame:
    lengths = [arg for l in LENGTHS for arg in ("--caster-length", str(l))]
    shimmy("treadmill", "--config", ROOT / "configs" / config, *lengths, *PROTOCOL, "--out", out)
    return pd.read_parquet(out / "treadmill.parquet")


def folders(root: Path) -> dict:
    """Each model's output folder: compare-measurements' (the first) and its --also subfolder."""
    return {"paper-damped": root, "paper-damped-tread": root / "paper-damped-tread"}


def figure(models, table, outputs: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8.4, 4.8))
    for name in models:
        label, colour = MODELS[name]
        domains = pd.read_parquet(outputs[name] / "domains.parquet")
        outer = domains[(domains["domain"] == "bistable") & (domains["ring"] == 0)]
        for k, (_, d) in enumerate(outer.groupby("polygon_id")):
            d = d.sort_values("vertex")
            ax.fill(d["V"], d["l"], color=colour, alpha=0.18, lw=0, label=f"{label}: bistable" if k == 0 else None)
        hopf = pd.read_parquet(outputs[name] / "hopf_curves.parquet")
        for i, (_, c) in enumerate(hopf.groupby("curve_id")):
            c = c.sort_values("point")
            ax.plot(c["V"], c["l"], color=colour, lw=1.4, label=f"{label}: Hopf curve (exact)" if i == 0 else None)
        folds = pd.read_parquet(outputs[name] / "fold_curves.parquet")
        for i, (_, c) in enumerate(folds.groupby("curve_id")):
            c = c.sort_values("point")
            ax.plot(c["V"], c["l"], color=colour, lw=1.2, ls="--", label=f"{label}: fold of the cycles" if i == 0 else None)
        rows = table[table["model"] == name]
        ax.plot(rows["treadmill_onset"], rows["l"], "^", color=colour, ms=7, label=f"{label}: treadmill onset")
        ax.plot(rows["treadmill_decay"], rows["l"], "v", color=colour, ms=7, mfc="none", label=f"{label}: treadmill decay")
    m = read_measurements(EXAMPLE)
    ax.plot(m["V_onset"], m["l"], "k+", ms=8, label="example set: onset (simulated from the brush)")
    ax.plot(m["V_decay"], m["l"], "kx", ms=6, label="example set: decay (simulated from the brush)")
    ax.set_xlim(0.3, 1.3)
    ax.set_ylim(0.05, 0.3)
    ax.set_xlabel("towing speed V [m/s]")
    ax.set_ylabel("caster length l [m]")
    ax.set_title("paper-damped at equal cornering stiffness: brush against the string with a tread", fontsize=10)
    ax.legend(fontsize=7, loc="center left", bbox_to_anchor=(1.01, 0.5))
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(root: Path):
    outputs = folders(root)
    t0 = time.perf_counter()
    configs = {name: ROOT / "configs" / f"{name}.toml" for name in MODELS}
    first, other = configs.values()
    shimmy("compare-measurements", "--config", first, "--also", other, "--measurements", EXAMPLE, "--out", root)
    for name, config in configs.items():
        shimmy("curves", "--config", config, "--out", outputs[name])
    pipeline_seconds = time.perf_counter() - t0
    speeds = {name: pd.read_parquet(folder / "comparison_model.parquet") for name, folder in outputs.items()}
    summaries = pd.read_parquet(root / "comparison_models.parquet")
    rows = []
    models = {}
    for name in MODELS:
        p = models[name] = load_config(configs[name]).model
        t1 = time.perf_counter()
        with tempfile.TemporaryDirectory() as tmp:
            protocol = treadmill(f"{name}.toml", Path(tmp))
        seconds = time.perf_counter() - t1
        for l in LENGTHS:
            crossings = linear.exact_boundaries(p, l, 0.1, 3.0)
            onset, omega = crossings[0] if crossings else (float("nan"), float("nan"))
            delta = hopf_quantities(p, onset, l, omega)[1] if crossings else float("nan")
            measured = protocol[protocol["l"] == l].iloc[0]
            fold = speeds[name][np.isclose(speeds[name]["l"], l)]["V_decay_model"]
            rows.append(
                dict(
                    model=name,
                    l=l,
                    onset=round(onset, 4),
                    upper=round(crossings[1][0], 4) if len(crossings) > 1 else None,
                    delta_at_onset=round(delta, 1),
                    decay_fold=round(float(fold.iloc[0]), 4) if len(fold) and np.isfinite(fold.iloc[0]) else None,
                    treadmill_onset=float(measured["V_onset"]),
                    treadmill_decay=float(measured["V_decay"]),
                    treadmill_seconds=round(seconds, 1),
                )
            )
    table = pd.DataFrame(rows)
    print(table.to_string(index=False))
    figure(models, table, outputs, ROOT / "docs" / "tread-vs-brush.png")
    against = summaries.round(4).to_dict(orient="records")
    write_result(
        "tread_vs_brush",
        dict(rows=rows, protocol=" ".join(PROTOCOL), against_example=against, pipeline_seconds=round(pipeline_seconds, 1)),
    )


if __name__ == "__main__":
    if len(sys.argv) > 1:
        main(Path(sys.argv[1]))
    else:
        with tempfile.TemporaryDirectory() as tmp:
            main(Path(tmp))

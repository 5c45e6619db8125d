"""Study: what relaxation and sliding on the string with a tread do to the paper-damped caster
at equal cornering stiffness (configs/paper-damped-tread.toml against configs/paper-damped.toml).

At three caster lengths: the exact onset and the upper boundary of the unstable interval
(`linear.exact_boundaries`), δ at the onset (subcritical: bistable below it), and the decay
speed of the treadmill protocol on each model's simulator (the same protocol for both: belt
speed up from 0.3 m/s, then down, 0.02 m/s steps held 6 s, threshold 5 mrad). The brush's decay
speed from its fold of the cycles (the `fold` of compare-measurements) is the protocol's
reference: the protocol's own bias is the difference on the brush.

The figure docs/tread-vs-brush.png puts both models' Hopf curves (the boundaries of linear
stability, traced on the exact characteristic functions), both protocols' onset and decay
speeds and the example measurement set (simulated from the brush model: it shows the
procedure, not which model is right) on one set of axes.

Run with `make benchmark`; results go to benchmarks/results/tread_vs_brush.json (and stdout).
"""

from __future__ import annotations

import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pandas as pd
from results_io import write_result

from shimmy_cli.config import load_config
from shimmy_cli.measurements import read_measurements
from shimmy_cli.model import hopf_curves as hc
from shimmy_cli.model import linear
from shimmy_cli.model.hopf import hopf_quantities

ROOT = Path(__file__).resolve().parents[1]
SHIMMY = str(Path(sys.executable).parent / "shimmy")
LENGTHS = (0.12, 0.15, 0.18, 0.21)
MODELS = {"paper-damped": ("brush", "#1f4e79"), "paper-damped-tread": ("string with a tread", "#c0392b")}
PROTOCOL = ["--v-start", "0.3", "--v-stop", "1.3", "--v-step", "0.02", "--dwell", "6", "--threshold", "0.005"]


def treadmill(config: str, out: Path) -> pd.DataFrame:
    lengths = [arg for l in LENGTHS for arg in ("--caster-length", str(l))]
    cmd = [SHIMMY, "treadmill", "--config", str(ROOT / "configs" / config), *lengths, *PROTOCOL, "--out", str(out), "--quiet"]
    subprocess.run(cmd, check=True, capture_output=True)
    return pd.read_parquet(out / "treadmill.parquet")


def figure(models, table, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8.4, 4.8))
    for name, p in models.items():
        label, colour = MODELS[name]
        for i, curve in enumerate(hc.trace_hopf_curves(p, hc.Window(0.3, 1.3, 0.05, 0.3))):
            ax.plot(curve.V, curve.l, color=colour, lw=1.4, label=f"{label}: Hopf curve (exact)" if i == 0 else None)
        rows = table[table["model"] == name]
        ax.plot(rows["treadmill_onset"], rows["l"], "^", color=colour, ms=7, label=f"{label}: treadmill onset")
        ax.plot(rows["treadmill_decay"], rows["l"], "v", color=colour, ms=7, mfc="none", label=f"{label}: treadmill decay")
    m = read_measurements(ROOT / "data" / "measurements" / "example-simulated.csv")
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


def main():
    rows = []
    models = {}
    for name in MODELS:
        p = models[name] = load_config(ROOT / "configs" / f"{name}.toml").model
        t0 = time.perf_counter()
        with tempfile.TemporaryDirectory() as tmp:
            protocol = treadmill(f"{name}.toml", Path(tmp))
        seconds = time.perf_counter() - t0
        for l in LENGTHS:
            crossings = linear.exact_boundaries(p, l, 0.1, 3.0)
            onset, omega = crossings[0] if crossings else (float("nan"), float("nan"))
            delta = hopf_quantities(p, onset, l, omega)[1] if crossings else float("nan")
            measured = protocol[protocol["l"] == l].iloc[0]
            rows.append(
                dict(
                    model=name,
                    l=l,
                    onset=round(onset, 4),
                    upper=round(crossings[1][0], 4) if len(crossings) > 1 else None,
                    delta_at_onset=round(delta, 1),
                    treadmill_onset=float(measured["V_onset"]),
                    treadmill_decay=float(measured["V_decay"]),
                    treadmill_seconds=round(seconds, 1),
                )
            )
    table = pd.DataFrame(rows)
    print(table.to_string(index=False))
    figure(models, table, ROOT / "docs" / "tread-vs-brush.png")
    write_result("tread_vs_brush", dict(rows=rows, protocol=" ".join(PROTOCOL)))


if __name__ == "__main__":
    main()

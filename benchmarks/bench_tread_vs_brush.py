"""Study: what relaxation and sliding on the string with a tread do to the paper-damped caster
at equal cornering stiffness (configs/paper-damped-tread.toml against configs/paper-damped.toml).

At three caster lengths: the exact onset and the upper boundary of the unstable interval
(`linear.exact_boundaries`), δ at the onset (subcritical: bistable below it), and the decay
speed of the treadmill protocol on each model's simulator (the same protocol for both: belt
speed up from 0.3 m/s, then down, 0.02 m/s steps held 6 s, threshold 5 mrad). The brush's decay
speed from its fold of the cycles (the `fold` of compare-measurements) is the protocol's
reference: the protocol's own bias is the difference on the brush.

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
from shimmy_cli.model import linear
from shimmy_cli.model.hopf import hopf_quantities

ROOT = Path(__file__).resolve().parents[1]
SHIMMY = str(Path(sys.executable).parent / "shimmy")
LENGTHS = (0.12, 0.15, 0.18)
PROTOCOL = ["--v-start", "0.3", "--v-stop", "1.3", "--v-step", "0.02", "--dwell", "6", "--threshold", "0.005"]


def treadmill(config: str, out: Path) -> pd.DataFrame:
    lengths = [arg for l in LENGTHS for arg in ("--caster-length", str(l))]
    cmd = [SHIMMY, "treadmill", "--config", str(ROOT / "configs" / config), *lengths, *PROTOCOL, "--out", str(out), "--quiet"]
    subprocess.run(cmd, check=True, capture_output=True)
    return pd.read_parquet(out / "treadmill.parquet")


def main():
    rows = []
    for name in ("paper-damped", "paper-damped-tread"):
        p = load_config(ROOT / "configs" / f"{name}.toml").model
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
    write_result("tread_vs_brush", dict(rows=rows, protocol=" ".join(PROTOCOL)))


if __name__ == "__main__":
    main()

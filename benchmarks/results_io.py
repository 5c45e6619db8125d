"""Where the benchmarks write what they measured: benchmarks/results/<name>.json (and stdout);
and how they time a whole command as a user runs it."""

import json
import subprocess
import sys
import time
from pathlib import Path

RESULTS = Path(__file__).resolve().parent / "results"


def write_result(name: str, row: dict) -> Path:
    text = json.dumps(row, indent=2)
    print(text)
    RESULTS.mkdir(parents=True, exist_ok=True)
    out = RESULTS / f"{name}.json"
    out.write_text(text + "\n")
    return out


def timed_shimmy(args, env) -> float:
    """Wall seconds of `shimmy ARGS --jobs 2 --quiet` run as a subprocess (the whole command)."""
    t0 = time.perf_counter()
    subprocess.run([str(Path(sys.executable).parent / "shimmy"), *args, "--jobs", "2", "--quiet"], check=True, env=env)
    return time.perf_counter() - t0

"""Where the benchmarks write what they measured: benchmarks/results/<name>.json (and stdout)."""

import json
from pathlib import Path

RESULTS = Path(__file__).resolve().parent / "results"


def write_result(name: str, row: dict) -> Path:
    text = json.dumps(row, indent=2)
    print(text)
    RESULTS.mkdir(parents=True, exist_ok=True)
    out = RESULTS / f"{name}.json"
    out.write_text(text + "\n")
    return out

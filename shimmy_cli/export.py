"""`shimmy export FILE --to csv|mat`: any stage file as CSV or as a MATLAB file, with its units
and provenance, for the tools the field uses beside Parquet (MATLAB, COCO, DDE-BIFTOOL)."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np

from .errors import ShimmyInputError, no_file

FORMATS = ("csv", "mat")


def _read(path: Path):
    """(table, {column: unit}, metadata) of a Parquet file."""
    import pyarrow.parquet as pq

    from .store import METADATA_KEY

    if not path.is_file():
        raise ShimmyInputError(f"file {str(path)!r} {no_file(path)}")
    try:
        table = pq.read_table(path)
    except (OSError, ValueError) as exc:
        raise ShimmyInputError(f"{str(path)!r} is not a Parquet file ({exc})") from None
    units = {f.name: (f.metadata or {}).get(b"unit", b"").decode() for f in table.schema}
    raw = (table.schema.metadata or {}).get(METADATA_KEY)
    return table.to_pandas(), units, (json.loads(raw) if raw else {})


def _matlab_name(name: str) -> str:
    """A MATLAB identifier for a column name (letters, digits, _; a letter first)."""
    clean = re.sub(r"\W", "_", name)
    return clean if re.match(r"[A-Za-z]", clean) else "x" + clean


def export_file(path, to: str = "csv", out=None) -> Path:
    """Write the stage file `path` as `to` (csv: '#' header lines with the units and the
    provenance as JSON, then the table; mat: a struct `data` with one field per column, a struct
    `units` and the string `provenance`) to `out` (default: beside it, its suffix replaced).
    ShimmyInputError naming a bad format, file or output path; written atomically."""
    from .options import check_writable_folder
    from .store import atomic_path

    if to not in FORMATS:
        raise ShimmyInputError(f"--to {to!r} must be 'csv' or 'mat'")
    path = Path(path)
    target = Path(out) if out is not None else path.with_suffix(f".{to}")
    if target.suffix != f".{to}":
        raise ShimmyInputError(f"--out {str(target)!r} must end in .{to} (the format of --to {to})")
    if target.resolve() == path.resolve():
        raise ShimmyInputError(f"--out {str(target)!r} is the file being exported")
    df, units, meta = _read(path)
    check_writable_folder(target.parent, "--out")
    with atomic_path(target) as tmp:
        if to == "csv":
            header = [
                f"# exported by shimmy from {path.name}",
                "# units: " + ", ".join(f"{c} [{u}]" if u else c for c, u in units.items()),
                "# provenance: " + json.dumps(meta, default=str),
            ]
            with open(tmp, "w", newline="") as f:
                f.write("\n".join(header) + "\n")
                df.to_csv(f, index=False)
        else:
            from scipy.io import savemat

            names = {c: _matlab_name(c) for c in df.columns}
            data = {}
            for c in df.columns:
                column = df[c].to_numpy()
                data[names[c]] = np.array(column.astype(str), dtype=object) if column.dtype == object else column
            content = {
                "data": data,
                "units": {names[c]: u for c, u in units.items()},
                "provenance": json.dumps(meta, default=str),
            }
            with open(tmp, "wb") as f:  # a file object: savemat would append .mat to the temporary name
                savemat(f, content, do_compression=True)
    return target

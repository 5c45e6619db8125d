"""`shimmy info FILE`: a stage file's columns with their units, and its provenance."""

from __future__ import annotations

import json
from pathlib import Path

from .errors import ShimmyInputError, no_file


def describe_file(path) -> str:
    """A stage file's columns (type, unit) and the provenance its metadata records, as text."""
    import pyarrow.parquet as pq

    from .store import METADATA_KEY

    path = Path(path)
    if not path.is_file():
        raise ShimmyInputError(f"file {str(path)!r} {no_file(path)}")
    try:
        parquet = pq.ParquetFile(path)
        schema, rows = parquet.schema_arrow, parquet.metadata.num_rows
    except (OSError, ValueError) as exc:
        raise ShimmyInputError(f"{str(path)!r} is not a Parquet file ({exc})") from None
    raw = (schema.metadata or {}).get(METADATA_KEY)
    meta = json.loads(raw) if raw else {}
    lines = [f"{path}: {rows} rows, {len(schema.names)} columns" + ("" if meta else " (no shimmy metadata)")]
    width = max((len(n) for n in schema.names), default=0)
    for fld in schema:
        unit = (fld.metadata or {}).get(b"unit", b"").decode()
        lines.append(f"  {fld.name:{width}s}  {str(fld.type):10s}  {unit}")
    if meta:
        lines.append(
            f"made by stage {meta.get('stage')} of shimmy {meta.get('shimmy_version')} (code {meta.get('shimmy_code', '?')}) "
            f"at {meta.get('created')}"
        )
        lines.append(
            f"config {meta.get('config_name')} (model hash {meta.get('config_hash')}); input_hash {meta.get('input_hash')}"
        )
        lines.append("model: " + ", ".join(f"{k} = {v}" for k, v in (meta.get("model") or {}).items()))
        settings = meta.get("settings") or {}
        if settings:
            lines.append("settings: " + ", ".join(f"{k} = {_short(v)}" for k, v in settings.items()))
        for up, h in (meta.get("inputs") or {}).items():
            lines.append(f"input {up}: input_hash {h}")
    return "\n".join(lines)


def _short(value, limit=60) -> str:
    text = json.dumps(value, default=str)
    return text if len(text) <= limit else text[: limit - 3] + "..."

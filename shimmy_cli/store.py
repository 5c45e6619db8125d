"""Stage I/O shared by all stages: atomic Parquet and figure writes with run metadata,
the joblib cache, and a parallel map with a progress bar."""

from __future__ import annotations

import json
import os
import tempfile
from contextlib import contextmanager
from datetime import UTC, datetime
from pathlib import Path

import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
from joblib import Memory, Parallel, delayed

from . import __version__

METADATA_KEY = b"shimmy"


def run_metadata(stage: str, config, settings: dict) -> dict:
    """What every output file records: stage, config name and hash, settings, code version."""
    return {
        "stage": stage,
        "config_name": config.name,
        "config_hash": config.hash,
        "model": config.model.as_dict(),
        "settings": settings,
        "shimmy_version": __version__,
        "created": datetime.now(UTC).isoformat(timespec="seconds"),
    }


@contextmanager
def atomic_path(path):
    """Yield a temporary path beside `path`; rename it onto `path` only if the block succeeds."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".part")
    os.close(fd)
    try:
        yield Path(tmp)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def write_table(df: pd.DataFrame, path, metadata: dict) -> Path:
    """Write `df` as Parquet atomically, with `metadata` (JSON) in the schema metadata."""
    table = pa.Table.from_pandas(df, preserve_index=False)
    meta = dict(table.schema.metadata or {})
    meta[METADATA_KEY] = json.dumps(metadata, default=str).encode()
    table = table.replace_schema_metadata(meta)
    with atomic_path(path) as tmp:
        pq.write_table(table, tmp)
    return Path(path)


def read_table(path) -> tuple[pd.DataFrame, dict]:
    """Read a stage's Parquet file: (data, metadata)."""
    table = pq.read_table(path)
    raw = (table.schema.metadata or {}).get(METADATA_KEY)
    return table.to_pandas(), (json.loads(raw) if raw else {})


def save_figure(fig, path, formats=("png", "pdf")) -> list[Path]:
    """Save a matplotlib figure atomically in each format: `path` plus ".png", ".pdf"."""
    out = []
    for fmt in formats:
        target = Path(path).parent / f"{Path(path).name}.{fmt}"
        with atomic_path(target) as tmp:
            fig.savefig(tmp, format=fmt, dpi=150, bbox_inches="tight")
        out.append(target)
    fig.clf()
    import matplotlib.pyplot as plt

    plt.close(fig)
    return out


def default_cache_dir() -> Path:
    return Path(os.environ.get("SHIMMY_CACHE_DIR", "data/cache"))


def memory(use_cache: bool = True, location=None) -> Memory:
    """joblib Memory keyed on the arguments (config + settings + version); a no-op when disabled."""
    if not use_cache:
        return Memory(location=None, verbose=0)
    return Memory(location=str(location or default_cache_dir()), verbose=0)


def parallel_map(func, items, jobs: int = 2, description: str = "", progress: bool = True, backend="loky", scheduler=None):
    """[func(item) for item in items] over `jobs` processes, in order, with a progress bar.

    backend="dask" sends the work to the dask.distributed scheduler at `scheduler` (an
    address such as tcp://127.0.0.1:8786) through joblib's dask backend.
    """
    items = list(items)
    if backend == "dask":
        return _dask_map(func, items, scheduler)
    if jobs == 1 or len(items) <= 1:
        iterator = map(func, items)
    else:
        iterator = Parallel(n_jobs=jobs, return_as="generator")(delayed(func)(it) for it in items)
    if not progress:
        return list(iterator)
    from rich.console import Console
    from rich.progress import Progress

    results = []
    with Progress(console=Console(stderr=True), transient=True) as bar:
        task = bar.add_task(description or "working", total=len(items))
        for res in iterator:
            results.append(res)
            bar.advance(task)
    return results


def _dask_map(func, items, scheduler):
    from .errors import ShimmyInputError

    if not scheduler:
        raise ShimmyInputError("--backend dask needs --scheduler ADDRESS (e.g. tcp://127.0.0.1:8786)")
    try:
        from distributed import Client
    except ImportError:  # pragma: no cover - a declared dependency
        raise ShimmyInputError("--backend dask needs the package 'distributed'") from None
    from joblib import parallel_config

    try:
        client = Client(scheduler, timeout=10)
    except OSError as exc:
        raise ShimmyInputError(f"cannot reach the dask scheduler at {scheduler!r} ({exc})") from None
    with client, parallel_config(backend="dask"):
        return Parallel()(delayed(func)(it) for it in items)

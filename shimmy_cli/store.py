"""Stage I/O shared by all stages: atomic Parquet and figure writes with run metadata, and
the joblib cache's folder."""

from __future__ import annotations

import json
import os
import stat
import tempfile
from contextlib import contextmanager
from pathlib import Path

import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
from joblib import Memory

from .figure_formats import DEFAULT_FORMATS

METADATA_KEY = b"shimmy"


_UNFINISHED: set[str] = set()  # this process's temporary files of writes in progress


@contextmanager
def atomic_path(path):
    """Yield a temporary path beside `path` (`.<name>.<pid>.<random>.part`); rename it onto
    `path` only if the block succeeds."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    remove_leftovers(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.{os.getpid()}.", suffix=".part")
    os.close(fd)
    _UNFINISHED.add(tmp)
    try:
        yield Path(tmp)
        _respect_umask(Path(tmp))
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
        _UNFINISHED.discard(tmp)


def discard_unfinished():
    """Remove this process's temporary files of writes in progress (a process about to end)."""
    for tmp in list(_UNFINISHED):
        try:
            os.unlink(tmp)
        except OSError:
            pass


def write_table(df: pd.DataFrame, path, metadata: dict) -> Path:
    """Write `df` as Parquet atomically, with `metadata` (JSON) in the schema metadata and each
    column's unit (`units.UNITS`, or the frame's own `df.attrs["units"]` for columns a model
    names, e.g. its tyre states) in its field's metadata (key `unit`)."""
    from .units import unit_of

    own = dict(df.attrs.get("units", {}))
    table = pa.Table.from_pandas(df, preserve_index=False)
    fields = [f.with_metadata({**(f.metadata or {}), b"unit": own.get(f.name, unit_of(f.name)).encode()}) for f in table.schema]
    table = table.cast(pa.schema(fields, metadata=table.schema.metadata))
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


def save_figure(fig, path, formats=DEFAULT_FORMATS) -> list[Path]:
    """Save a matplotlib figure atomically in each format: `path` plus ".png" (".pdf", ".svg")."""
    from matplotlib.layout_engine import PlaceHolderLayoutEngine

    if isinstance(fig.get_layout_engine(), PlaceHolderLayoutEngine):
        # what fig.tight_layout() leaves behind: with it, every savefig draws the whole figure
        # once more to lay out what is laid out already (the files are the same bytes without)
        fig.set_layout_engine(None)
    out = []
    for fmt in formats:
        target = Path(path).parent / f"{Path(path).name}.{fmt}"
        with atomic_path(target) as tmp:
            fig.savefig(tmp, format=fmt, dpi=150)  # each figure lays itself out (tight_layout)
        out.append(target)
    fig.clf()
    import matplotlib.pyplot as plt

    plt.close(fig)
    return out


def default_cache_dir() -> Path:
    return Path(os.environ.get("SHIMMY_CACHE_DIR", "data/cache"))


def memory(use_cache: bool = True, location=None) -> Memory:
    """joblib Memory (a no-op when disabled). A cache holds pickles, which run code when loaded:
    the folder must belong to this user and not be writable by others (ShimmyInputError)."""
    if not use_cache:
        return Memory(location=None, verbose=0)
    folder = Path(location or default_cache_dir())
    check_cache_folder(folder)
    return Memory(location=str(folder), verbose=0)


def check_cache_folder(folder: Path):
    """Refuse a cache folder (or its joblib subfolder) owned by someone else or writable by others."""
    from .errors import ShimmyInputError

    for f in (folder, folder / "joblib"):
        if not f.exists():
            continue
        st = f.stat()
        if hasattr(os, "getuid") and st.st_uid != os.getuid():
            raise ShimmyInputError(f"cache folder {str(f)!r} belongs to another user: a cache is code, refusing to load it")
        if st.st_mode & stat.S_IWOTH:
            raise ShimmyInputError(
                f"cache folder {str(f)!r} is writable by others: a cache is code, refusing to load it (chmod o-w, or use another)"
            )


def _respect_umask(path: Path):
    """mkstemp makes files 0600; give the output the permissions an ordinary write would."""
    mask = os.umask(0)
    os.umask(mask)
    os.chmod(path, 0o666 & ~mask)


def remove_leftovers(path: Path):
    """Remove temporary files of earlier writes of `path` whose process was killed before the
    rename (a write in progress elsewhere keeps its own)."""
    for leftover in Path(path).parent.glob(f".{Path(path).name}.*.part"):
        _remove_if_stale(leftover)


_OUTPUT_FOLDERS: set[Path] = set()  # the output folders of this process's commands


def claim_output_folder(folder: Path):
    """A command's output folder: its stale temporary files removed now (`sweep_leftovers`),
    and again by `sweep_output_folders` (after a Ctrl-C)."""
    _OUTPUT_FOLDERS.add(Path(folder))
    sweep_leftovers(folder)


def sweep_output_folders():
    """Stale temporary files removed from every claimed output folder: after a Ctrl-C, joblib
    ends the workers with SIGKILL, which leaves a figure a worker was writing half-written."""
    for folder in _OUTPUT_FOLDERS:
        sweep_leftovers(folder)


def sweep_leftovers(folder: Path):
    """Remove the stale temporary files (`remove_leftovers`) in a folder and the two levels of
    folders below it, whatever file they were writing."""
    if not Path(folder).is_dir():
        return
    for pattern in (".*.part", "*/.*.part", "*/*/.*.part"):
        for leftover in Path(folder).glob(pattern):
            _remove_if_stale(leftover)


def _remove_if_stale(leftover: Path):
    fields = leftover.name.rsplit(".", 3)  # ".<name>", "<pid>", "<random>", "part"
    if len(fields) == 4 and fields[1].isdigit() and _alive(int(fields[1])):
        return
    try:
        leftover.unlink()
    except OSError:
        pass


def _alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:  # someone else's process, alive
        return True
    return True

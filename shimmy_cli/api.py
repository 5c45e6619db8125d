"""The Python API: run any stage of the pipeline from a script, with the settings, provenance
and cache of the command line.

    from shimmy_cli.api import load_config, run_stage

    config = load_config("configs/paper-damped.toml")
    result = run_stage("chart", config, out="data/results/my-study", n_v=60, n_l=40)
    result.tables["chart"]      # a pandas DataFrame
    result.metadata             # how it was made (settings, input hashes, version)

A wrong stage or setting, or a setting's bad value, raises `ValueError` naming it.
"""

from __future__ import annotations

import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import pandas as pd

from .config import Config
from .config import load_config as _load_config
from .errors import ShimmyInputError
from .executor import Executor
from .figure_formats import FIGURE_FORMATS, figure_formats
from .stages import registry

STAGES: tuple[str, ...] = tuple(registry.STAGES)
"""The names of the stages `run_stage` runs, in dependency order."""


@dataclass
class StageResult:
    """What a stage gave: its tables by name, the metadata every file of it records, the files
    it holds in the output folder (none where run without one) and how it was obtained:
    'computed', 'cached' (from the cache) or 'current' (the folder's files were up to date)."""

    stage: str
    tables: dict[str, pd.DataFrame]
    metadata: dict
    status: str
    files: list[Path] = field(default_factory=list)


def load_config(path) -> Config:
    """A validated config (TOML file): its model parameters and stage settings tables.
    Raises ValueError naming a bad key or value."""
    return _load_config(path)


def run_stage(
    name: str,
    config: Config | str | Path,
    out: str | Path | None = None,
    *,
    jobs: int = 1,
    use_cache: bool = True,
    figures: bool | tuple[str, ...] = True,
    upstream: bool = True,
    progress: bool = False,
    **settings,
) -> StageResult:
    """Run stage `name` (one of STAGES) for `config` and what it needs upstream.

    out: the output folder (tables and figures are written there, current ones reused); None
    computes in a temporary folder that is removed afterwards (no figures; the tables stay in
    memory). settings: the stage's own settings (the keys of its config table, e.g. `n_v` of
    [chart]), overriding the config. jobs: worker processes; use_cache: the joblib cache;
    figures: draw the stage's figures (True: as PNG; a tuple such as ("png", "pdf"): in those
    formats); upstream=False refuses to recompute a missing or stale upstream stage. Raises
    ValueError naming a wrong stage, setting or value.
    """
    if name not in registry.STAGES:
        raise ShimmyInputError(f"no stage {name!r} (stages: {', '.join(STAGES)})")
    if not isinstance(config, Config):
        config = _load_config(config)
    registry.STAGES[name].settings(config, **settings)  # a wrong setting is refused before any work
    if not isinstance(figures, bool):
        figures = figure_formats(figures, "figures =")
    executor = Executor(jobs=jobs, progress=progress)
    if out is None:
        with tempfile.TemporaryDirectory(prefix="shimmy-") as folder:
            result = _run(name, config, folder, executor, use_cache, False, upstream, settings)
            result.files = []
            return result
    return _run(name, config, out, executor, use_cache, figures, upstream, settings)


def _run(name, config, folder, executor, use_cache, figures, upstream, settings) -> StageResult:
    output = registry.ensure(
        name, config, Path(folder), executor, settings, use_cache=use_cache, upstream=upstream, figures=figures
    )
    stage = registry.STAGES[name]
    tables = {table: output[table].copy() for table in stage.writes}
    drawn = [Path(folder) / f"{fig}.{ext}" for fig in stage.figures for ext in FIGURE_FORMATS]
    files = [Path(p) for p in output.files.values()] + [f for f in drawn if f.is_file()]
    return StageResult(name, tables, output.meta, output.status, files)

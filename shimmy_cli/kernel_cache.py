"""Which numba kernels a command needs, and whether numba's on-disk cache holds them yet.

Light enough for the console script to ask before anything heavy is imported. numba compiles
a kernel on its first call and keeps the machine code in an index (`.nbi`) and data files
next to the source (`__pycache__`), or under NUMBA_CACHE_DIR, or in the user's cache folder
where the package's folder is not writable. After a plain `pip install .` (without `make
setup`, which compiles them ahead) the first command compiles the kernels it uses: the chart's
take about 30 s, the contact model's about 20 s more.
"""

from __future__ import annotations

import functools
import importlib
import os
import sys
from pathlib import Path

PACKAGE = Path(__file__).resolve().parent
MODULES = {  # kernel group: the module that holds it (in this package)
    "chart": "numerics.characteristic_kernels",
    "contact": "model.contact_kernels",
    "tread": "model.tread_kernels",  # the string with a tread's contact
}
GROUPS = {group: PACKAGE.joinpath(*name.split(".")).with_suffix(".py") for group, name in MODULES.items()}
# the groups a command's workers load before any work: the brush's; the tread's load on the
# first use of that tyre (0.6 s), which a brush study should not pay
PRELOADED = ("chart", "contact")
CHART_ONLY = frozenset({"chart"})  # commands whose stages use the chart's kernels alone
KERNELS_VARIABLE = "SHIMMY_KERNELS"  # the groups the workers' fork server loads (comma-separated)


def command_groups(command: str) -> tuple[str, ...]:
    """The kernel groups a command's workers load first: the chart's alone for `shimmy chart`,
    else the brush's (`PRELOADED`)."""
    return ("chart",) if command in CHART_ONLY else PRELOADED


def _index_folders(module: Path) -> list[Path]:
    """Where numba looks for the module's cache: only under NUMBA_CACHE_DIR where it is set,
    else next to the source and in the user's cache folder (numba's subfolder there: the
    source folder's name and a hash of its path)."""
    subfolders = f"{module.parent.name}_*"
    if os.environ.get("NUMBA_CACHE_DIR"):
        return sorted(Path(os.environ["NUMBA_CACHE_DIR"]).glob(subfolders))
    return [module.parent / "__pycache__", *sorted((Path.home() / ".cache" / "numba").glob(subfolders))]


def is_cached(group: str) -> bool:
    """Whether numba's cache holds kernels of the group's module for this Python (an index
    file in any place numba looks; a kernel edited since is still counted as held)."""
    module = GROUPS[group]
    tag = f"py{sys.version_info.major}{sys.version_info.minor}"
    return any(any(folder.glob(f"{module.stem}.*.{tag}.nbi")) for folder in _index_folders(module) if folder.is_dir())


def cold_note(command: str) -> str | None:
    """One line for a command whose kernels are not in the cache yet (None if they are)."""
    missing = [g for g in command_groups(command) if not is_cached(g)]
    if not missing:
        return None
    return (
        f"note: the numba kernels ({', '.join(missing)}) are not in their cache yet: this run compiles them once "
        "(up to a minute; `python -m shimmy_cli.model.warmup` does it ahead, as `make setup` does)"
    )


@functools.cache
def compiled(group: str):
    """The module of a kernel group, imported on its first use: importing it imports numba
    (0.3 s), which a process that computes none of the group's kernels (a chart's main process,
    the figures) should not pay."""
    return importlib.import_module(f"{__package__}.{MODULES[group]}")

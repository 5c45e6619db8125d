"""The pipeline's stages, in dependency order: the one module that imports the stage modules.

To add a stage: write its module with a pure compute function and a `STAGE = Stage(...)`
(name, reads, writes, settings, compute, draw; see `base.Stage`), and list it in `MODULES`.
`ensure`, `ensure_all` and `plan` are the resolver's (`graph`) over these stages. A stage's
module is imported when the stage is first asked for: `shimmy chart` does not pay for the
orbit stages' imports (numba and the contact's kernels among them).
"""

from __future__ import annotations

import functools
import importlib
from collections.abc import Iterator, Mapping

from . import graph
from .base import Stage

# stage name: its module in this package, in dependency order
MODULES = {
    "chart": "chart",
    "hopf": "hopf",
    "curves": "curves",
    "continue": "continuation",
    "fold_curves": "fold_curves",
    "floquet": "floquet",
    "label": "labels",
    "domains": "domains",
    "compare": "compare",
}


class _Stages(Mapping):
    """Stage name → `Stage`, each module imported on first access."""

    def __getitem__(self, name: str) -> Stage:
        if name not in MODULES:
            raise KeyError(name)
        return importlib.import_module(f"{__package__}.{MODULES[name]}").STAGE

    def __iter__(self) -> Iterator[str]:
        return iter(MODULES)

    def __len__(self) -> int:
        return len(MODULES)


STAGES: Mapping[str, Stage] = _Stages()

ensure = functools.partial(graph.ensure, STAGES)
ensure_all = functools.partial(graph.ensure_all, STAGES)
plan = functools.partial(graph.plan, STAGES)

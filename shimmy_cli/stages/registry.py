"""The pipeline's stages, in dependency order: the one module that imports the stage modules.

To add a stage: write its module with a pure compute function and a `STAGE = Stage(...)`
(name, reads, writes, settings, compute, draw; see `base.Stage`), and list the module here.
`ensure`, `ensure_all` and `plan` are the resolver's (`graph`) over these stages.
"""

from __future__ import annotations

import functools

from . import chart, compare, continuation, curves, domains, floquet, fold_curves, graph, hopf, labels

STAGES = {m.STAGE.name: m.STAGE for m in (chart, hopf, curves, continuation, fold_curves, floquet, labels, domains, compare)}

ensure = functools.partial(graph.ensure, STAGES)
ensure_all = functools.partial(graph.ensure_all, STAGES)
plan = functools.partial(graph.plan, STAGES)

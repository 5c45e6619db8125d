"""The pipeline's stages, in dependency order: importing this module fills `graph.REGISTRY`.

To add a stage: write its module with a pure compute function and a `STAGE = Stage(...)`
(name, reads, writes, settings, compute, draw), and list the module here.
"""

from . import chart, compare, continuation, curves, domains, floquet, fold_curves, graph, hopf, labels

for _module in (chart, hopf, curves, continuation, fold_curves, floquet, labels, domains, compare):
    graph.register(_module.STAGE)

STAGES = tuple(graph.REGISTRY)

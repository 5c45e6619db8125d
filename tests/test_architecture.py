"""The package's structure: an import graph without a circle, stages that import no other
stage and read only what they declare."""

import ast
from pathlib import Path

import shimmy_cli
from shimmy_cli.stages import registry

ROOT = Path(shimmy_cli.__file__).parent
# the stage graph's own machinery, which stage modules may import
GRAPH_MODULES = {"shimmy_cli.stages.base", "shimmy_cli.stages.figures", "shimmy_cli.stages.graph"}


def _module_name(path: Path) -> str:
    parts = ["shimmy_cli", *path.relative_to(ROOT).with_suffix("").parts]
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _modules() -> dict[str, Path]:
    return {_module_name(p): p for p in ROOT.rglob("*.py")}


def _imports(name: str, path: Path, known: set[str]) -> set[str]:
    """The package's modules that `name` imports anywhere in its source (also inside functions)."""
    package = name if path.name == "__init__.py" else name.rsplit(".", 1)[0]
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            found |= {a.name for a in node.names if a.name in known}
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.rsplit(".", node.level - 1)[0] if node.level > 1 else package
                target = f"{base}.{node.module}" if node.module else base
            else:
                target = node.module or ""
            for alias in node.names:  # `from pkg import module` names a module
                if f"{target}.{alias.name}" in known:
                    found.add(f"{target}.{alias.name}")
                elif target in known:
                    found.add(target)
    found.discard(name)
    return found


def _graph() -> dict[str, set[str]]:
    modules = _modules()
    return {name: _imports(name, path, set(modules)) for name, path in modules.items()}


def _circles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components with more than one module (Tarjan)."""
    index, low, stack, on_stack, out = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            part = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                part.append(w)
                if w == v:
                    break
            if len(part) > 1:
                out.append(sorted(part))

    for v in graph:
        if v not in index:
            visit(v)
    return out


def test_the_circle_finder_finds_a_planted_circle():
    planted = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}
    assert _circles(planted) == [["a", "b", "c"]]
    assert _circles({"a": {"b"}, "b": set()}) == []


def test_the_import_graph_of_the_package_has_no_circle():
    graph = _graph()
    assert "shimmy_cli.stages.registry" in graph and graph["shimmy_cli.stages.registry"]
    assert _circles(graph) == []


def test_each_registered_stage_is_named_as_its_module_is_listed():
    assert list(registry.STAGES) == list(registry.MODULES)
    assert all(registry.STAGES[name].name == name for name in registry.STAGES)


def test_below_the_front_ends_only_the_registry_imports_stage_modules():
    """No stage module imports another, nor does the graph machinery or anything below the
    stages (analysis, model, numerics): only the registry, and the front ends (the command
    line, the Python API) that print a stage's own summaries, and the design study, which
    resolves the stages of one plane per caster length."""
    graph = _graph()
    stage_modules = {m for m in graph if m.startswith("shimmy_cli.stages.") and m not in GRAPH_MODULES}
    assert "shimmy_cli.stages.chart" in stage_modules
    front_ends = {"shimmy_cli.cli", "shimmy_cli.options", "shimmy_cli.reports", "shimmy_cli.api", "shimmy_cli.preload"}
    front_ends |= {"shimmy_cli.stages.registry", "shimmy_cli.design"}
    for module, imported in graph.items():
        if module not in front_ends:
            assert not (imported & stage_modules), f"{module} imports {sorted(imported & stage_modules)}"


def test_no_stage_module_reaches_through_an_input():
    """A stage reads an input's tables and settings, never that input's own inputs."""
    for path in (ROOT / "stages").glob("*.py"):
        if _module_name(path) in GRAPH_MODULES:
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            assert not (isinstance(node, ast.Attribute) and node.attr == "inputs"), f"{path.name}:{node.lineno}"


def test_a_stage_is_handed_exactly_what_it_reads(tmp_path, monkeypatch):
    """The resolver hands a stage the outputs of its `reads`, each without its own inputs."""
    from shimmy_cli.config import load_config
    from shimmy_cli.executor import SERIAL
    from shimmy_cli.stages import graph

    seen = {}
    hopf = registry.STAGES["hopf"]

    def spy(model, settings, inputs, executor):
        seen.update(inputs)
        return hopf.compute(model, settings, inputs, executor)

    from dataclasses import replace

    stages = dict(registry.STAGES, hopf=replace(hopf, compute=spy))
    monkeypatch.setenv("SHIMMY_CACHE_DIR", str(tmp_path / "cache"))
    config = tmp_path / "c.toml"
    model = Path(__file__).parents[1] / "configs" / "paper-damped.toml"
    text = model.read_text().split("\n[chart]", 1)[0]
    config.write_text(text + "\n[chart]\nv_min = 0.5\nv_max = 0.9\nn_v = 6\nl_min = 0.14\nl_max = 0.16\nn_l = 2\n")
    graph.ensure(stages, "hopf", load_config(config), tmp_path / "out", SERIAL)
    assert set(seen) == set(hopf.reads) == {"chart"}
    assert seen["chart"].inputs == {} and len(seen["chart"]["chart"]) == 12

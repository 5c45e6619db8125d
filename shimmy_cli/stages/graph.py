"""The stage graph's resolver: decides for a stage and everything upstream whether the outputs
in a folder are current, recomputes what is missing or stale (saying which and why) and hands
each stage the outputs of what it reads.

The resolver is given the stage mapping it resolves over (`registry.STAGES` for the product's
own); it imports no stage module. Provenance is by content (`provenance`): the resolver
compares hashes, never clocks, and the same hash keys the joblib cache (`cache`).
"""

from __future__ import annotations

import functools
import time
from collections.abc import Callable, Mapping
from pathlib import Path

from .. import store
from ..cache import cached_compute, in_cache
from ..config import Config
from ..errors import UpstreamNotCurrent
from ..executor import Executor
from ..model.interface import require_sliding_model
from ..model.plane import to_file
from ..provenance import metadata, stable_hash, why_stale
from .base import Stage, StageOutput, file_metadata
from .figures import FigureScheduler

__all__ = ["Resolver", "UpstreamNotCurrent", "ensure", "ensure_all", "plan"]


class Resolver:
    """One resolution over `stages`: every stage resolved at most once (per set of detached
    overrides)."""

    def __init__(
        self, stages: Mapping[str, Stage], config, out_dir, executor, use_cache, upstream, report, dry=False, figures=True
    ):
        self.stages = stages
        self.config, self.out = config, Path(out_dir)
        self.executor, self.use_cache, self.upstream, self.report = executor, use_cache, upstream, report
        self.dry = dry  # only find out what would be computed, and why (self.plan)
        self.done: dict = {}
        self.plan: dict[str, str] = {}
        self.figures = FigureScheduler(config, self.out, executor, figures)
        self._computed: list[str] = []  # the stages computed, in order

    def stage(self, name: str) -> Stage:
        if name not in self.stages:
            raise KeyError(f"no stage {name!r} (stages: {', '.join(self.stages)})")
        return self.stages[name]

    def resolve(
        self, name: str, overrides: dict | None = None, target: bool = False, detached: dict | None = None, started=False
    ):
        """overrides: this stage's settings overrides (the target's from the command line);
        detached: {stage: overrides} of a side computation, not read from nor written to the
        folder; started: a stage with `start` may return before its work is done (the
        caller settles the output)."""
        stage = self.stage(name)
        if stage.sliding:
            require_sliding_model(self.config.model, f"stage {name}")
        detached = detached or {}
        is_detached = self._touches(name, detached)
        memo = (name, stable_hash(detached) if is_detached else "", target)
        if memo in self.done:
            return self.done[memo]
        if (name, memo[1], True) in self.done:  # resolved as a target: what its files will hold
            return self.done[(name, memo[1], True)]
        if target and not (is_detached and name in detached):
            stage.settings(self.config, **_tuples(overrides or {}))  # refuse bad settings before any upstream work
        # a started input (`Stage.start`) goes on while the next ones are resolved
        resolved = {up: self.resolve(up, detached=detached, started=True) for up in stage.reads}
        inputs = {up: out.as_input() for up, out in resolved.items()}
        files = stage.files(self.out)
        metas = [None] * len(files) if is_detached else [file_metadata(f) for f in files]
        old = metas[0]
        if is_detached and name in detached:
            ov = detached[name]
        elif target:
            ov = overrides or {}
        else:  # an upstream stage is rerun as it was run: with its recorded overrides
            ov = (old or {}).get("overrides", {})
        settings = stage.settings(self.config, **_tuples(ov))
        for key, extra in (stage.extra_inputs(settings, inputs) if stage.extra_inputs else {}).items():
            inputs[key] = self.resolve(extra["stage"], detached=extra["overrides"]).as_input()
        meta = self._metadata(stage, settings, ov, inputs)
        if not is_detached:
            if all(m is not None and m.get("input_hash") == meta["input_hash"] for m in metas):
                out = StageOutput(name, metas[0], "current", dict(zip(stage.writes, files, strict=True)), inputs)
                self.plan[name] = "current"
                if not self.dry:
                    self.figures.draw_missing(stage, out)
                return self.done.setdefault(memo, out)
            missing = next((f for f, m in zip(files, metas, strict=True) if m is None), None)
            if missing is not None:
                reason = "missing"
            elif old.get("input_hash") == meta["input_hash"]:  # the set is mixed: another file differs
                reason = "stale: its files were written by different runs"
            else:
                reason = f"stale: {why_stale(stage.name, old, meta)}"
            culprit = missing or files[0]
            self.plan[name] = reason
            if self.dry:
                return self.done.setdefault(memo, StageOutput(name, meta, reason, inputs=inputs))
            if not target and not self.upstream:
                raise UpstreamNotCurrent(f"{culprit} is {reason}")
            if not target:
                self.report(f"{name}: {culprit.name} is {reason}: computing it")
        elif self.dry:
            return self.done.setdefault(memo, StageOutput(name, meta, "detached", inputs=inputs))
        t0 = time.perf_counter()
        self.figures.warm_up()
        compute = functools.partial(stage.compute, self.config.model, settings, inputs, self.executor)
        out = StageOutput(name, meta, "computed", inputs=inputs)
        if started and stage.start is not None and not (self.use_cache and in_cache(name, meta["input_hash"])):
            compute = stage.start(self.config.model, settings, inputs, self.executor)
            mark = len(self._computed)
            out._settle = lambda: self._complete(stage, out, files, compute, t0, is_detached, mark)
        else:
            self._complete(stage, out, files, compute, t0, is_detached)
        return self.done.setdefault(memo, out)

    def _complete(self, stage: Stage, out: StageOutput, files, compute, t0, is_detached, mark=None):
        """Compute (or take from the cache) and write; mark: where a started stage began in
        the list of stages computed (those since then ran beside it, and are named)."""
        tables, hit = cached_compute(stage.name, out.input_hash, compute, self.use_cache)
        if not hit:
            beside = self._computed[mark:] if mark is not None else []
            note = f" (started; {', '.join(beside)} computed meanwhile)" if beside else ""
            self.report(f"{stage.name}: computed in {time.perf_counter() - t0:.1f} s{note}")
            self._computed.append(stage.name)
        out.status, out._tables = ("cached" if hit else "computed"), dict(tables)
        if not is_detached:
            out.files = dict(zip(stage.writes, files, strict=True))  # before writing: drawn from these
            out.paths = self._write(stage, out)

    def _touches(self, name: str, detached: dict) -> bool:
        """Whether the stage or anything upstream of it is overridden by `detached`."""
        return name in detached or any(self._touches(up, detached) for up in self.stage(name).reads)

    def _metadata(self, stage: Stage, settings, overrides: dict, inputs: dict) -> dict:
        hashed = {k: v for k, v in settings.as_dict().items() if k not in stage.unhashed}
        described = stage.describe(settings, inputs) if stage.describe else {}
        return metadata(
            stage.name,
            self.config,
            settings.as_dict() | described,
            hashed=hashed,
            inputs={k: v.input_hash for k, v in inputs.items()},
            overrides=_jsonable(overrides),
            content=stage.content_hash(settings) if stage.content_hash else None,
        )

    def _write(self, stage: Stage, out: StageOutput) -> list[Path]:
        self.figures.remove_old(stage)
        record = out.meta["model"]
        paths = [
            store.write_table(to_file(out[name], record), path, out.meta)
            for name, path in zip(stage.writes, stage.files(self.out), strict=True)
        ]
        self.figures.draw(stage, out)
        return paths

    def finish(self, raise_errors=True):
        self.figures.finish(raise_errors)


def _jsonable(overrides: dict) -> dict:
    return {k: list(v) if isinstance(v, tuple) else v for k, v in overrides.items() if v is not None}


def _tuples(overrides: dict) -> dict:
    return {k: tuple(v) if isinstance(v, list) else v for k, v in overrides.items()}


def ensure(
    stages: Mapping[str, Stage],
    name: str,
    config: Config,
    out_dir,
    executor: Executor | None = None,
    overrides: dict | None = None,
    use_cache: bool = True,
    upstream: bool = True,
    report: Callable[[str], None] | None = None,
    figures: bool | tuple[str, ...] = True,
) -> StageOutput:
    """The outputs of stage `name` in out_dir for this config: current ones are read, missing
    or stale ones (this stage's and upstream) are computed and written.

    overrides: settings overrides of this stage (None values are ignored). upstream=False
    refuses (UpstreamNotCurrent) to recompute a missing or stale upstream stage. report(message)
    is told about every upstream stage that is recomputed, and why. figures: True draws the
    default formats (PNG), False none, a tuple such as ("png", "pdf") those.
    """
    return ensure_all(stages, [(name, overrides)], config, out_dir, executor, use_cache, upstream, report, figures=figures)[0]


def ensure_all(
    stages: Mapping[str, Stage],
    targets: list[tuple[str, dict | None]],
    config: Config,
    out_dir,
    executor: Executor | None = None,
    use_cache: bool = True,
    upstream: bool = True,
    report: Callable[[str], None] | None = None,
    also: tuple[str, ...] = (),
    figures: bool | tuple[str, ...] = True,
) -> list[StageOutput]:
    """`ensure` for several (stage, overrides) targets in turn, in one resolution: a stage
    upstream of several is resolved once, and the figures of each are drawn while the next
    computes (all waited for at the end). also: upstream stages whose outputs (as the targets
    were made from them) are returned after the targets'."""
    resolver = Resolver(
        stages, config, out_dir, executor or Executor(), use_cache, upstream, report or (lambda msg: None), figures=figures
    )
    resolver.figures.here = targets[-1][0] if targets else None  # nothing computes after its figures
    try:
        results = [resolver.resolve(name, _given(overrides), target=True, started=True) for name, overrides in targets]
        results += [resolver.resolve(name) for name in also]
        for out in results:
            out.settle()
    except BaseException:
        resolver.finish(raise_errors=False)  # the stage's own error is the one to report
        raise
    resolver.finish()
    return results


def plan(stages: Mapping[str, Stage], name: str, config: Config, out_dir, overrides: dict | None = None) -> dict[str, str]:
    """What `ensure` would do, computing nothing: {stage: 'current', 'missing' or 'stale: why'}
    for the stage and everything upstream of it."""
    resolver = Resolver(stages, config, out_dir, Executor(jobs=1, progress=False), False, True, lambda msg: None, dry=True)
    resolver.resolve(name, _given(overrides), target=True)
    return resolver.plan


def _given(overrides: dict | None) -> dict:
    """The overrides actually given (a None option is not an override)."""
    return {k: v for k, v in (overrides or {}).items() if v is not None}

"""The stage graph: a declarative registry of the pipeline's stages and one resolver.

Every stage is a `Stage`: a name, the stages whose outputs it reads, the Parquet files it
writes, how its settings are built from a config, a pure `compute` and a `draw` (figures).
`ensure(name, config, out_dir, ...)` decides for the stage and everything upstream whether the
outputs in the folder are current, recomputes what is missing or stale (saying which and why)
and hands the inputs down.

Provenance is by content: every output records `input_hash` = hash(stage, model, the stage's
settings, the input_hash of every input it read, package version) and the resolver compares
hashes, never clocks. The same hash keys the joblib cache.
"""

from __future__ import annotations

import functools
import hashlib
import json
import logging
import pickle
import sys
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from contextlib import contextmanager
from dataclasses import dataclass, field, replace
from datetime import UTC, datetime
from pathlib import Path

import pyarrow.parquet as pq

from .. import __version__, store
from ..config import Config, stable_hash
from ..errors import ShimmyInputError
from ..executor import Executor


class UpstreamNotCurrent(ShimmyInputError):
    """An upstream stage's files are missing or stale and recomputing them was not allowed."""


@dataclass(frozen=True)
class Stage:
    """One stage of the pipeline.

    settings(config, **overrides) -> settings object (with as_dict());
    compute(model, settings, inputs, executor) -> {file name: DataFrame} for every file of `writes`;
    draw(config, tables, inputs, name) -> the matplotlib Figure `name` (one of `figures`);
    describe(settings, inputs) -> extra settings recorded in the metadata (not hashed);
    extra_inputs(settings, inputs) -> {key: {"stage": name, "overrides": {stage: overrides}}}:
    further upstream results the stage needs, computed beside the folder's (not read from or
    written to it), e.g. compare's extra sections, handed to compute as inputs[key];
    content_hash(settings) -> a hash of files the settings name (e.g. a measurement file);
    unhashed: settings left out of the hash (a file's path, where its content is hashed);
    start(model, settings, inputs, executor) -> a function returning compute's tables: the
    stage's work started without waiting for it (on the worker processes), so that the
    stages beside it are resolved meanwhile (compute must equal start(...)()).
    """

    name: str
    reads: tuple[str, ...]
    writes: tuple[str, ...]
    settings: Callable
    compute: Callable
    draw: Callable | None = None
    describe: Callable | None = None
    extra_inputs: Callable | None = None
    content_hash: Callable | None = None
    unhashed: tuple[str, ...] = ()
    figures: tuple[str, ...] = ()
    start: Callable | None = None

    def files(self, out_dir: Path) -> list[Path]:
        return [Path(out_dir) / f"{name}.parquet" for name in self.writes]


REGISTRY: dict[str, Stage] = {}


def register(stage: Stage) -> Stage:
    REGISTRY[stage.name] = stage
    return stage


def _stage(name: str) -> Stage:
    if not REGISTRY:
        from . import registry  # noqa: F401  (fills REGISTRY)
    if name not in REGISTRY:
        raise KeyError(f"no stage {name!r} (stages: {', '.join(REGISTRY)})")
    return REGISTRY[name]


@dataclass
class StageOutput:
    """A stage's result: its tables (read lazily from the folder when current), metadata and
    how it was obtained: 'current' (the folder's files), 'cached' or 'computed'."""

    stage: str
    meta: dict
    status: str
    files: dict[str, Path] = field(default_factory=dict)
    inputs: dict[str, StageOutput] = field(default_factory=dict)
    paths: list[Path] = field(default_factory=list)  # files written by this call
    _tables: dict = field(default_factory=dict)
    _settle: Callable | None = None  # a started stage's completion (`Stage.start`)

    def settle(self) -> StageOutput:
        """Wait for a started stage (its tables, files and figures); the output itself."""
        if self._settle is not None:
            done, self._settle = self._settle, None
            done()
        return self

    @property
    def input_hash(self) -> str:
        return self.meta["input_hash"]

    @property
    def from_cache(self) -> bool:
        return self.status in ("cached", "current")

    def __getitem__(self, name: str):
        self.settle()
        if name not in self._tables:
            self._tables[name] = store.read_table(self.files[name])[0]
        return self._tables[name]

    @property
    def settings(self) -> dict:
        return self.meta["settings"]

    def settings_as(self, cls):
        """The settings this output was made with, as the settings dataclass cls."""
        return cls(**{k: v for k, v in self.settings.items() if k in cls.__dataclass_fields__})


def file_metadata(path: Path) -> dict | None:
    """A stage file's metadata without reading its data; None if missing or unreadable."""
    try:
        raw = (pq.read_schema(path).metadata or {}).get(store.METADATA_KEY)
    except (OSError, ValueError):
        return None
    return json.loads(raw) if raw else {}


@functools.cache
def code_fingerprint() -> str:
    """Hash of the package's source files: a result made by other code (a development edit
    between two runs of one version) is stale."""
    root = Path(__file__).resolve().parents[1]
    h = hashlib.sha256()
    for f in sorted(root.rglob("*.py")):
        h.update(f.relative_to(root).as_posix().encode())
        h.update(f.read_bytes())
    return h.hexdigest()[:16]


def _jsonable(overrides: dict) -> dict:
    return {k: list(v) if isinstance(v, tuple) else v for k, v in overrides.items() if v is not None}


def _why_stale(stage: Stage, old: dict, new: dict) -> str:
    """A short reason why the recorded metadata `old` does not match `new`."""
    if old.get("shimmy_version") != new["shimmy_version"]:
        return f"made by shimmy {old.get('shimmy_version')}"
    if old.get("shimmy_code") != new["shimmy_code"]:
        return "made by other shimmy code (the source files changed)"
    if old.get("model") != new["model"]:
        keys = [k for k in new["model"] if (old.get("model") or {}).get(k) != new["model"][k]]
        return "the [model] table changed" + (f" ({', '.join(keys)})" if keys else "")
    hashed_old, hashed_new = old.get("hashed_settings", {}), new["hashed_settings"]
    changed = [k for k in hashed_new if hashed_old.get(k) != hashed_new[k]]
    if changed:
        k = changed[0]
        return f"{stage.name} setting {k} changed ({hashed_old.get(k)!r} -> {hashed_new[k]!r})"
    for up, h in new["inputs"].items():
        if old.get("inputs", {}).get(up) != h:
            return f"its input {up} changed"
    if old.get("content") != new.get("content"):
        return "an input file changed"
    return "its provenance differs"


class Resolver:
    """One resolution: every stage resolved at most once (per set of detached overrides)."""

    def __init__(self, config, out_dir, executor, use_cache, upstream, report, dry=False):
        self.config, self.out = config, Path(out_dir)
        self.executor, self.use_cache, self.upstream, self.report = executor, use_cache, upstream, report
        self.dry = dry  # only find out what would be computed, and why (self.plan)
        self.done: dict = {}
        self.plan: dict[str, str] = {}
        # Figures are drawn while the next stage computes: by the worker processes where the
        # executor has them (not on this process's interpreter lock, which the next stage's
        # own work needs), else on one background thread; finish() waits for them and lists
        # their files.
        self._figures = None
        self._drawing: list = []
        self._drawn: set[str] = set()  # stages whose figures are drawn (or being drawn)
        self._computed: list[str] = []  # the stages computed, in order

    def resolve(
        self, name: str, overrides: dict | None = None, target: bool = False, detached: dict | None = None, started=False
    ):
        """overrides: this stage's settings overrides (the target's from the command line);
        detached: {stage: overrides} of a side computation, not read from nor written to the
        folder; started: a stage with `start` may return before its work is done (the
        caller settles the output)."""
        stage = _stage(name)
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
        inputs = {up: self.resolve(up, detached=detached, started=True) for up in stage.reads}
        for out in inputs.values():
            out.settle()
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
            inputs[key] = self.resolve(extra["stage"], detached=extra["overrides"])
        meta = self._metadata(stage, settings, ov, inputs)
        if not is_detached:
            if all(m is not None and m.get("input_hash") == meta["input_hash"] for m in metas):
                out = StageOutput(name, metas[0], "current", dict(zip(stage.writes, files, strict=True)), inputs)
                self.plan[name] = "current"
                if not self.dry:
                    self._redraw_missing_figures(stage, out)
                return self.done.setdefault(memo, out)
            missing = next((f for f, m in zip(files, metas, strict=True) if m is None), None)
            if missing is not None:
                reason = "missing"
            elif old.get("input_hash") == meta["input_hash"]:  # the set is mixed: another file differs
                reason = "stale: its files were written by different runs"
            else:
                reason = f"stale: {_why_stale(stage, old, meta)}"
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
            out.files = dict(zip(stage.writes, files, strict=True))  # before _write: drawn from these
            out.paths = self._write(stage, out)

    def _touches(self, name: str, detached: dict) -> bool:
        """Whether the stage or anything upstream of it is overridden by `detached`."""
        return name in detached or any(self._touches(up, detached) for up in _stage(name).reads)

    def _metadata(self, stage: Stage, settings, overrides: dict, inputs: dict) -> dict:
        hashed = {k: v for k, v in settings.as_dict().items() if k not in stage.unhashed}
        content = stage.content_hash(settings) if stage.content_hash else None
        model = self.config.model.as_dict()
        input_hashes = {k: v.input_hash for k, v in inputs.items()}
        input_hash = stable_hash([stage.name, model, hashed, input_hashes, content, __version__, code_fingerprint()])
        described = stage.describe(settings, inputs) if stage.describe else {}
        return {
            "stage": stage.name,
            "config_name": self.config.name,
            "config_hash": self.config.hash,
            "model": model,
            "settings": settings.as_dict() | described,
            "hashed_settings": hashed,
            "overrides": _jsonable(overrides),
            "inputs": input_hashes,
            "content": content,
            "input_hash": input_hash,
            "shimmy_version": __version__,
            "shimmy_code": code_fingerprint(),
            "created": datetime.now(UTC).isoformat(timespec="seconds"),
        }

    def _write(self, stage: Stage, out: StageOutput) -> list[Path]:
        # Old figures go first: a run killed after the tables leaves no figure of the old
        # tables beside them, and the next run redraws the missing ones from the current tables.
        for fig_name in stage.figures:
            for f in self.out.glob(f"{fig_name}.*"):
                if f.suffix in (".png", ".pdf"):
                    f.unlink()
        paths = [
            store.write_table(out[name], path, out.meta) for name, path in zip(stage.writes, stage.files(self.out), strict=True)
        ]
        self._draw(stage, out)
        return paths

    def _draw(self, stage: Stage, out: StageOutput):
        """Start drawing the stage's figures (their files join out.paths in finish()), once
        per resolution."""
        if stage.draw and stage.name not in self._drawn:
            self._drawn.add(stage.name)
            # a worker is sent the output without the tables its files hold; the thread shares them
            source = _portable(out) if self.executor.pooled else out
            tasks = [FigureTask(stage.name, name, self.config, self.out, source) for name in stage.figures]
            if self.executor.pooled:  # a task a figure: a stage's figures drawn side by side
                pending = self.executor.submit(draw_figure, tasks)
                self._drawing.append((out, lambda: [p for paths in pending() for p in paths]))
                return
            if self._figures is None:
                self._figures = ThreadPoolExecutor(max_workers=1, thread_name_prefix="figures")
            futures = [self._figures.submit(draw_figure, task) for task in tasks]
            self._drawing.append((out, lambda: [p for f in futures for p in f.result()]))

    def finish(self, raise_errors=True):
        """Wait for the figures being drawn; the first error in drawing is raised."""
        error = None
        for out, wait in self._drawing:
            try:
                out.paths += wait()
            except Exception as exc:  # noqa: BLE001 - raised below, once every figure is done
                error = error or exc
        self._drawing = []
        if self._figures is not None:
            self._figures.shutdown()
            self._figures = None
        if error is not None and raise_errors:
            raise error

    def _redraw_missing_figures(self, stage: Stage, out: StageOutput):
        if any(not (self.out / f"{n}.png").is_file() for n in stage.figures):
            self._draw(stage, out)


@dataclass(frozen=True)
class FigureTask:
    """One figure of a stage to draw into `folder` from the stage's output (`_portable` for a
    worker process)."""

    stage: str
    figure: str
    config: Config
    folder: Path
    out: StageOutput


def _portable(out: StageOutput) -> StageOutput:
    """out and its inputs without the tables that their files hold (read again where drawn):
    what a worker process is sent to draw from."""
    kept = {} if out.files else out._tables
    return replace(out, inputs={k: _portable(v) for k, v in out.inputs.items()}, paths=[], _tables=kept)


def draw_figure(task: FigureTask) -> list[Path]:
    """Draw and save one figure (in a worker process or on a thread); the paths written."""
    fig = _stage(task.stage).draw(task.config, task.out, task.out.inputs, task.figure)
    return store.save_figure(fig, task.folder / task.figure)


def _tuples(overrides: dict) -> dict:
    return {k: tuple(v) if isinstance(v, list) else v for k, v in overrides.items()}


def ensure(
    name: str,
    config: Config,
    out_dir,
    executor: Executor | None = None,
    overrides: dict | None = None,
    use_cache: bool = True,
    upstream: bool = True,
    report: Callable[[str], None] | None = None,
) -> StageOutput:
    """The outputs of stage `name` in out_dir for this config: current ones are read, missing
    or stale ones (this stage's and upstream) are computed and written.

    overrides: settings overrides of this stage (None values are ignored). upstream=False
    refuses (ShimmyInputError) to recompute a missing or stale upstream stage. report(message)
    is told about every upstream stage that is recomputed, and why.
    """
    return ensure_all([(name, overrides)], config, out_dir, executor, use_cache, upstream, report)[0]


def ensure_all(
    targets: list[tuple[str, dict | None]],
    config: Config,
    out_dir,
    executor: Executor | None = None,
    use_cache: bool = True,
    upstream: bool = True,
    report: Callable[[str], None] | None = None,
) -> list[StageOutput]:
    """`ensure` for several (stage, overrides) targets in turn, in one resolution: a stage
    upstream of several is resolved once, and the figures of each are drawn while the next
    computes (all waited for at the end)."""
    resolver = Resolver(config, out_dir, executor or Executor(), use_cache, upstream, report or (lambda msg: None))
    try:
        results = [resolver.resolve(name, _given(overrides), target=True, started=True) for name, overrides in targets]
        for out in results:
            out.settle()
    except BaseException:
        resolver.finish(raise_errors=False)  # the stage's own error is the one to report
        raise
    resolver.finish()
    return results


def plan(name: str, config: Config, out_dir, overrides: dict | None = None) -> dict[str, str]:
    """What `ensure` would do, computing nothing: {stage: 'current', 'missing' or 'stale: why'}
    for the stage and everything upstream of it."""
    resolver = Resolver(config, out_dir, Executor(jobs=1, progress=False), False, True, lambda msg: None, dry=True)
    resolver.resolve(name, _given(overrides), target=True)
    return resolver.plan


def _given(overrides: dict | None) -> dict:
    """The overrides actually given (a None option is not an override)."""
    return {k: v for k, v in (overrides or {}).items() if v is not None}


def _cached():
    return store.memory(True).cache(_keyed_value, ignore=["compute"])


def in_cache(stage: str, key: str) -> bool:
    """Whether the cache holds a value for (stage, key) (`cached_compute`)."""
    return bool(_cached().check_call_in_cache(stage, key, None))


def cached_compute(stage: str, key: str, compute: Callable, use_cache: bool = True):
    """(value, from_cache) of compute(), cached on (stage, key). A cached value carries the
    key it was computed for and is recomputed if that does not match."""
    if not use_cache:
        return compute(), False
    func = _cached()
    hit = bool(func.check_call_in_cache(stage, key, compute))
    with _joblib_load_failures() as failures:
        try:
            stored = func(stage, key, compute)
        except (EOFError, pickle.UnpicklingError, ValueError, OSError):  # unreadable beyond joblib's own recovery
            failures.append(True)
            stored = (stage, key, compute())
    if failures:  # joblib recomputed it; its traceback was swallowed
        sys.stderr.write(f"note: the cached {stage} result was unreadable: recomputed\n")
        hit = False
    stored_stage, stored_key, value = stored if isinstance(stored, tuple) and len(stored) == 3 else (None, None, None)
    if (stored_stage, stored_key) != (stage, key) or value is None:  # an entry that is not what it claims to be
        sys.stderr.write(f"note: the cached {stage} result does not belong to this computation: recomputed\n")
        value, hit = compute(), False
    return value, hit


@contextmanager
def _joblib_load_failures():
    """Collect (and silence) joblib's 'Exception while loading results' reports, which it logs
    with a traceback before recomputing."""
    failures = []

    class Catch(logging.Filter):
        def filter(self, record):
            if "Exception while loading results" in str(record.getMessage()):
                failures.append(True)
                return False
            return True

    logger = logging.getLogger("joblib")  # joblib's Logger.warn logs there
    catch = Catch()
    logger.addFilter(catch)
    try:
        yield failures
    finally:
        logger.removeFilter(catch)


def _keyed_value(stage: str, key: str, compute: Callable):
    return stage, key, compute()

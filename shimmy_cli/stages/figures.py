"""Figure scheduling: a stage's figures are drawn while the next stage computes, on the
worker processes where the executor has them (not on this process's interpreter lock, which
the next stage's own work needs), else on one background thread. The last target's figures,
after which nothing computes, are drawn on that thread too: matplotlib is imported there while
this process waits for the workers' first results (`warm_up`), so that the workers' fork
server need not import it before it forks any worker."""

from __future__ import annotations

from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, replace
from pathlib import Path

from .. import store
from ..config import Config
from ..figure_formats import DEFAULT_FORMATS, FIGURE_FORMATS
from .base import Stage, StageOutput


@dataclass(frozen=True)
class FigureTask:
    """One figure to draw into `folder` with the stage's `draw` from its output (`_portable`
    for a worker process), saved in each of `formats`."""

    draw: Callable
    figure: str
    config: Config
    folder: Path
    out: StageOutput
    formats: tuple[str, ...] = DEFAULT_FORMATS


def _portable(out: StageOutput) -> StageOutput:
    """out and its inputs without the tables that their files hold (read again where drawn):
    what a worker process is sent to draw from."""
    kept = {} if out.files else out._tables
    return replace(out, inputs={k: _portable(v) for k, v in out.inputs.items()}, paths=[], _tables=kept)


def draw_figure(task: FigureTask) -> list[Path]:
    """Draw and save one figure (in a worker process or on a thread); the paths written."""
    fig = task.draw(task.config, task.out, task.out.inputs, task.figure)
    return store.save_figure(fig, task.folder / task.figure, task.formats)


class FigureScheduler:
    """The figures of one resolution: started with `draw`, waited for with `finish`.
    figures: True (the default formats), False (none drawn; old ones are still removed with
    their tables) or the formats to write."""

    def __init__(self, config: Config, folder: Path, executor, figures: bool | tuple[str, ...] = True):
        self.config, self.folder, self.executor = config, Path(folder), executor
        self.formats = DEFAULT_FORMATS if figures is True else tuple(figures or ())
        self.enabled = bool(self.formats)
        self.here: str | None = None  # the stage whose figures are drawn on this process's thread
        self._thread = None
        self._drawing: list = []
        self._drawn: set[str] = set()  # stages whose figures are drawn (or being drawn)

    def remove_old(self, stage: Stage):
        """Old figures go first: a run killed after the tables leaves no figure of the old tables
        beside them, and the next run redraws the missing ones from the current tables."""
        for fig_name in stage.figures:
            for f in self.folder.glob(f"{fig_name}.*"):
                if f.suffix.lstrip(".") in FIGURE_FORMATS:
                    f.unlink()

    def draw(self, stage: Stage, out: StageOutput):
        """Start drawing the stage's figures (their files join out.paths in finish()), once
        per resolution."""
        if not self.enabled or not stage.draw or stage.name in self._drawn:
            return
        self._drawn.add(stage.name)
        # a worker is sent the output without the tables its files hold; the thread shares them
        on_workers = self.executor.pooled and stage.name != self.here
        source = _portable(out) if on_workers else out
        tasks = [FigureTask(stage.draw, name, self.config, self.folder, source, self.formats) for name in stage.figures]
        if on_workers:  # a task a figure: a stage's figures drawn side by side
            pending = self.executor.submit(draw_figure, tasks)
            self._drawing.append((out, lambda: [p for paths in pending() for p in paths]))
            return
        futures = [self._figure_thread().submit(draw_figure, task) for task in tasks]
        self._drawing.append((out, lambda: [p for f in futures for p in f.result()]))

    def _figure_thread(self) -> ThreadPoolExecutor:
        if self._thread is None:
            self._thread = ThreadPoolExecutor(max_workers=1, thread_name_prefix="figures")
        return self._thread

    def warm_up(self):
        """Import the figures' modules on the figure thread (once), where this process will
        draw the last target's figures; called as a stage starts computing, and done where
        the workers compute it (this process then mostly waits)."""
        if self.executor.pooled and self.enabled and self.here is not None and self._thread is None:
            self._figure_thread().submit(_import_plotting)

    def draw_missing(self, stage: Stage, out: StageOutput):
        if any(not (self.folder / f"{n}.{fmt}").is_file() for n in stage.figures for fmt in self.formats):
            self.draw(stage, out)

    def finish(self, raise_errors=True):
        """Wait for the figures being drawn; the first error in drawing is raised."""
        error = None
        for out, wait in self._drawing:
            try:
                out.paths += wait()
            except Exception as exc:  # noqa: BLE001 - raised below, once every figure is done
                error = error or exc
        self._drawing = []
        if self._thread is not None:
            self._thread.shutdown()
            self._thread = None
        if error is not None and raise_errors:
            raise error


def _import_plotting():
    from .. import plotting  # noqa: F401

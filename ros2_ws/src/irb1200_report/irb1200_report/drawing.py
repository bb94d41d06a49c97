"""The report's figures saved by a pool of forked processes that starts before the bag is
read: while the calling process reads the run and computes the metrics, the workers import
matplotlib, then save the figures drawn from the run alone, then, given the metrics, the
figures that show them. This module imports no matplotlib: only the workers do (`figures`).
No ROS here.

The run reaches the workers pickled once (its arrays: a blink), the metrics with each share;
each worker lists the plots of a phase itself (the same list in each) and takes them one by
one through a shared counter, the last first: the costliest (3-D, the GIF) come last in
report order, and the quick ones then even out the workers' shares. One drawing at a time
per process.
"""

from __future__ import annotations

import multiprocessing
import pickle
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # run imports ROS message code; the figures only need its data classes' shape
    from .run import Run

WORKERS = 2  # processes saving the figures
RUN_ALONE, OF_METRICS = 0, 1  # the phases: figures drawn from the run alone, figures showing the metrics


@dataclass
class _Job:
    """What the forked workers inherit: where and how to draw, and per phase the number of
    plots taken so far."""

    out_dir: Path
    true_mass: float | None
    animate: bool
    taken: tuple


_job: _Job | None = None
_run: Run | None = None  # in a worker: the run, unpickled from its first share


def _import_figures() -> None:
    from . import figures  # noqa: F401  (matplotlib's import, while the bag is read)


def _save_share(phase: int, pickled_run: bytes, metrics: dict) -> list[tuple[tuple[int, int], Path]]:
    """Save the plots of a phase that no worker has taken yet; (place in report order, file) of each."""
    from . import figures
    from .context import PlotContext

    global _run
    if _run is None:
        _run = pickle.loads(pickled_run)
    job = _job
    ctx = PlotContext(_run, metrics, true_mass=job.true_mass, animate=job.animate)
    plots = figures.phase_plots(ctx, of_metrics=phase == OF_METRICS)
    taken = job.taken[phase]
    saved = []
    while True:
        with taken.get_lock():
            k = taken.value
            taken.value += 1
        if k >= len(plots):
            return saved
        place, plot = plots[len(plots) - 1 - k]
        saved.append((place, figures.save(plot, job.out_dir)))


class Drawing:
    """The pool saving a run's figures in out_dir: started here, given the run by `start` and
    the metrics by `finish` (which waits for every figure); a context manager that stops the
    workers on the way out."""

    def __init__(self, out_dir: Path, true_mass: float | None = None, animate: bool = True):
        global _job
        fork = multiprocessing.get_context("fork")
        _job = _Job(Path(out_dir), true_mass, animate, (fork.Value("i", 0), fork.Value("i", 0)))
        Path(out_dir).mkdir(parents=True, exist_ok=True)
        self._pool = fork.Pool(WORKERS, initializer=_import_figures)
        self._shares: list = []
        self._run = b""

    def start(self, run: Run) -> None:
        """The figures drawn from the run alone, from now on."""
        self._run = pickle.dumps(run, protocol=pickle.HIGHEST_PROTOCOL)
        self._shares += [self._pool.apply_async(_save_share, (RUN_ALONE, self._run, {})) for _ in range(WORKERS)]

    def finish(self, metrics: dict) -> list[Path]:
        """The figures that show the metrics too; every figure's file, in report order."""
        self._shares += [self._pool.apply_async(_save_share, (OF_METRICS, self._run, metrics)) for _ in range(WORKERS)]
        saved = [item for share in self._shares for item in share.get()]
        self._pool.close()
        return [path for _, path in sorted(saved)]

    def __enter__(self) -> Drawing:
        return self

    def __exit__(self, *exc) -> None:
        global _job
        self._pool.terminate()
        self._pool.join()
        _job = None

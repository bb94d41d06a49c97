"""The report's figures saved by forked processes that start before the bag is read: while
the calling process reads the run and computes the metrics, a leader process imports
matplotlib once and forks a pool of workers (which share that import), and they save the
figures drawn from the run alone, then, given the metrics, the figures that show them. This
module imports no matplotlib: only the leader does (`figures`). No ROS here.

The run reaches the workers pickled once (its arrays: a blink), the metrics with each share;
each worker lists the plots of a phase itself (the same list in each) and takes them one by
one through a shared counter, the last first: the costliest (3-D, the GIF) come last in
report order, and the quick ones then even out the workers' shares. One drawing at a time
per process.
"""

from __future__ import annotations

import multiprocessing
import pickle
import signal
import traceback
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # run imports ROS message code; the figures only need its data classes' shape
    from .run import Run

WORKERS = 2  # processes saving the figures
RUN_ALONE, OF_METRICS = 0, 1  # the phases: figures drawn from the run alone, figures showing the metrics


@dataclass
class _Job:
    """What the workers inherit: where and how to draw, and per phase the number of plots
    taken so far."""

    out_dir: Path
    true_mass: float | None
    animate: bool
    taken: tuple


_job: _Job | None = None
_run: Run | None = None  # in a worker: the run, unpickled from its first share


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


def _lead(conn, callers_end, out_dir: Path, true_mass: float | None, animate: bool) -> None:
    """The leader: matplotlib's import, the pool, the run and the metrics from `conn`, every
    file back through it in report order (or the traceback of what failed). Only the caller
    holds its end of the pipe, only the leader this one, so that either's end is the other's
    EOFError: the caller gone, the leader leaves and its pool ends with it."""
    from . import figures  # noqa: F401  (once, for every worker)

    global _job
    # the caller's handlers come through the fork (a mission's stop its graph): the pool's
    # SIGTERM must end its workers, and a Ctrl-C is the caller's to act on (its end of the
    # pipe closing ends this), for the leader and the workers it forks alike
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    callers_end.close()
    fork = multiprocessing.get_context("fork")
    _job = _Job(out_dir, true_mass, animate, (fork.Value("i", 0), fork.Value("i", 0)))
    with fork.Pool(WORKERS, initializer=conn.close) as pool:
        try:
            pickled_run = conn.recv_bytes()
            shares = [pool.apply_async(_save_share, (RUN_ALONE, pickled_run, {})) for _ in range(WORKERS)]
            metrics = conn.recv()
            shares += [pool.apply_async(_save_share, (OF_METRICS, pickled_run, metrics)) for _ in range(WORKERS)]
            saved = [item for share in shares for item in share.get()]
        except EOFError:
            return
        except Exception:
            conn.send(traceback.format_exc())
            return
        conn.send([path for _, path in sorted(saved)])


class Drawing:
    """The processes saving a run's figures in out_dir: started here, given the run by
    `start` and the metrics by `finish` (which waits for every figure); a context manager
    that stops them on the way out."""

    def __init__(self, out_dir: Path, true_mass: float | None = None, animate: bool = True):
        Path(out_dir).mkdir(parents=True, exist_ok=True)
        fork = multiprocessing.get_context("fork")
        self._conn, theirs = fork.Pipe()
        self._leader = fork.Process(target=_lead, args=(theirs, self._conn, Path(out_dir), true_mass, animate))
        self._leader.start()
        theirs.close()

    def start(self, run: Run) -> None:
        """The figures drawn from the run alone, from now on."""
        self._conn.send_bytes(pickle.dumps(run, protocol=pickle.HIGHEST_PROTOCOL))

    def finish(self, metrics: dict) -> list[Path]:
        """The figures that show the metrics too; every figure's file, in report order."""
        self._conn.send(metrics)
        answer = self._conn.recv()
        if isinstance(answer, str):
            raise RuntimeError(f"drawing the report's figures failed:\n{answer}")
        return answer

    def __enter__(self) -> Drawing:
        return self

    def __exit__(self, *exc) -> None:
        self._conn.close()
        if exc[0] is not None:  # its workers end with it: their queues' other ends are its
            self._leader.terminate()
        self._leader.join()


def write_plots(run: Run, metrics: dict, out_dir: Path, true_mass: float | None = None,
                animate: bool = True) -> list[Path]:
    """Every figure of figures.FIGURES for this run, saved in out_dir; the files in report order."""
    with Drawing(out_dir, true_mass=true_mass, animate=animate) as drawing:
        drawing.start(run)
        return drawing.finish(metrics)

"""The painter: processes that import matplotlib while a mission flies and then draw its
figures side by side (:class:`Painter`).

It imports nothing heavy at module level; the figures' functions
(:mod:`possearch.report.plotting`) reach its processes by reference.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any


def _plt():
    """matplotlib's pyplot on the Agg backend (imported on first use: the ``[plot]`` extra)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _quiet_worker(parent: int) -> None:
    """A painter's process: it dies with its parent (a ``kill -9`` of the run leaves no
    process holding the run's standard output); matplotlib loaded and its first drawing
    (fonts, the Agg renderer) done now, while the mission flies."""
    import io

    from possearch._process import die_with_parent

    die_with_parent(parent)  # born with the children's signals (born_as_children)
    plt = _plt()
    fig, ax = plt.subplots(figsize=(1, 1))
    ax.plot([0, 1], [0, 1])
    ax.set_title("warm")
    fig.savefig(io.BytesIO(), dpi=20, format="png")
    plt.close(fig)


def draw_side_by_side(jobs: list[tuple[Any, tuple]]) -> list[str]:
    """Each ``f(*args)`` of ``jobs`` at once: the first in this process, each other in a fork
    of it (which dies with it); the names in order, or the first failure as a
    RuntimeError naming the figure and the error."""
    import os

    from possearch._process import die_with_parent

    me = os.getpid()
    kids = []
    for f, args in jobs[1:]:
        r, w = os.pipe()
        pid = os.fork()
        if pid == 0:  # pragma: no cover - measured in the child, which exits here
            os.close(r)
            die_with_parent(me)
            code = 0
            try:
                text = str(f(*args))
            except BaseException as exc:  # noqa: BLE001 - told to the painter in one line
                text, code = f"{Path(args[-1]).name}: {type(exc).__name__}: {exc}", 1
            os.write(w, text.encode("utf-8", "replace"))
            os._exit(code)
        os.close(w)
        kids.append((pid, r))
    names: list[str] = []
    failure = None
    try:
        f, args = jobs[0]
        names.append(f(*args))
    finally:
        for pid, r in kids:
            with os.fdopen(r, "rb") as fh:
                text = fh.read().decode("utf-8", "replace")
            _, status = os.waitpid(pid, 0)
            if os.waitstatus_to_exitcode(status) != 0 and failure is None:
                failure = text or f"a figure's process ended with status {status}"
            names.append(text)
    if failure is not None:
        raise RuntimeError(failure)
    return names


class _Part:
    """One figure's name out of a :func:`draw_side_by_side` result (``.get()`` as an
    AsyncResult's)."""

    def __init__(self, whole: Any, index: int) -> None:
        self.whole, self.index = whole, index

    def get(self) -> str:
        return self.whole.get()[self.index]


class Painter:
    """Processes that load matplotlib while the mission flies and then draw its figures side
    by side (``possearch run``: the figures are most of a warm run's time). Forked, so that a
    worker starts in milliseconds; :meth:`early` draws one figure at once, :meth:`start`
    several side by side, :meth:`draw` collects them in order; :meth:`close` ends them."""

    def __init__(self, workers: int = 2) -> None:
        import multiprocessing
        import os

        from possearch._process import born_as_children, fork_context

        # born with the children's dispositions: Ctrl-C is the parent's, and the parent's
        # terminate() must end a worker at any moment
        context = fork_context()
        with born_as_children():
            self.pool = (context or multiprocessing.get_context()).Pool(
                workers, _quiet_worker, (os.getpid(),)
            )
        self.workers = workers
        self.forks = context is not None
        self.started: dict[Path, Any] = {}

    def early(self, f: Any, *args: Any) -> None:
        """Draw ``f(*args)`` now (its last argument is the file it writes)."""
        self.started[Path(args[-1])] = self.pool.apply_async(f, args)

    def start(self, jobs: list[tuple[Any, tuple]]) -> None:
        """Draw the figures of ``jobs`` not yet started, now and side by side: with one
        painter, in forks of it (matplotlib loaded once: two cores draw two figures)."""
        todo = [(f, args) for f, args in jobs if Path(args[-1]) not in self.started]
        if self.workers > 1 or len(todo) < 2 or not self.forks:
            for f, args in todo:
                self.early(f, *args)
            return
        both = self.pool.apply_async(draw_side_by_side, (todo,))
        for i, (_, args) in enumerate(todo):
            self.started[Path(args[-1])] = _Part(both, i)

    def submit(self, f: Any, *args: Any) -> Any:
        """Run ``f(*args)`` in a painter's process; ``.get()`` of the result waits for it
        (and raises what it raised)."""
        return self.pool.apply_async(f, args)

    def draw(self, jobs: list[tuple[Any, tuple]]) -> list[str]:
        pending = [self.started.pop(Path(args[-1]), None) or self.pool.apply_async(f, args)
                   for f, args in jobs]  # fmt: skip
        return [p.get() for p in pending]

    def close(self) -> None:
        self.pool.terminate()
        self.pool.join()

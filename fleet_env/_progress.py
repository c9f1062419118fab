"""A minimal progress bar on stderr (no extra dependency) and the task runner that reports to it: the CLI,
the benchmark and training share them."""

from __future__ import annotations

import sys


class Progress:
    """``Progress(total, label)``; ``update(n=1, note="")`` after each unit of work (``note``, e.g. a loss,
    is shown after the count). On a terminal the bar redraws in place; in a log it writes a line per 10 %."""

    def __init__(self, total: int, label: str = ""):
        self.total, self.label, self.n, self._last = max(total, 1), label, 0, -1

    def update(self, n: int = 1, note: str = "") -> None:
        self.n += n
        pct = int(100 * self.n / self.total)
        tty = sys.stderr.isatty()
        step = pct if tty else pct // 10  # a log gets a line each time a 10 % mark is passed
        if step != self._last:
            self._last = step
            bar = "#" * (pct // 4) + "." * (25 - pct // 4)
            sys.stderr.write(f"{chr(13) if tty else ''}{self.label} [{bar}] {pct:3d}% ({self.n}/{self.total}){' ' + note if note else ''}{'' if tty else chr(10)}")
            sys.stderr.flush()

    def close(self) -> None:
        if sys.stderr.isatty():
            sys.stderr.write("\n")


def _ignore_interrupts() -> None:
    """A worker's initializer: Ctrl-C at a terminal reaches the whole process group; the parent alone acts on it."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)


def run_tasks(fn, tasks: list, workers: int = 1, label: str = "", progress: bool = True) -> list:
    """``[fn(t) for t in tasks]``, in order, in this process (``workers`` <= 1) or in ``workers`` processes
    (``fn`` and the tasks must pickle), with a progress bar labelled ``label`` unless ``progress`` is off.
    The workers ignore SIGINT; when the parent is interrupted (or a task fails) the queued tasks are
    dropped and the workers, this call's own, are stopped at once."""
    from concurrent.futures import ProcessPoolExecutor

    bar = Progress(len(tasks), label) if progress else None
    out = []
    if workers <= 1:
        results = map(fn, tasks)
        pool = None
    else:
        pool = ProcessPoolExecutor(workers, initializer=_ignore_interrupts)
        results = pool.map(fn, tasks, chunksize=1)
    try:
        for r in results:
            out.append(r)
            if bar:
                bar.update()
    except BaseException:
        if pool is not None:
            for proc in list((getattr(pool, "_processes", None) or {}).values()):  # (the executor's own workers)
                proc.terminate()
        raise
    finally:
        if pool is not None:
            pool.shutdown(cancel_futures=True)
    if bar:
        bar.close()
    return out

"""A minimal progress bar on stderr (no extra dependency): the CLI, the benchmark and training share it."""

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

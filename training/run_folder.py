"""Run folders of the train commands: which ``--out`` a command may write into, and ending a run on a signal.

A train command writes only into an empty or new folder, or one that holds an earlier run of the same
command (its ``config.json``, ``model.json`` or ``runs/*/config.json`` names the algorithm); any other
non-empty folder needs ``overwrite``, and even then nothing in it is deleted: the command's own files are
replaced (each written under a temporary name and renamed), the others are left as they are.
"""

from __future__ import annotations

import json
import signal
import threading
from pathlib import Path

from fleet_env._files import output_folder
from fleet_env._validate import UsageError


class Interrupted(Exception):
    """A run ended early by SIGINT or SIGTERM; the message says what was kept."""


def _names_algo(path: Path, algo: str) -> bool:
    try:
        return json.loads(path.read_text()).get("algo") == algo
    except (OSError, ValueError, AttributeError):
        return False


def is_run_of(out: Path, algo: str) -> bool:
    """Whether the folder ``out`` holds a run of ``fleet-env train ALGO``."""
    marks = [out / "config.json", out / "model.json", *sorted(out.glob("runs/*/config.json"))]
    return any(_names_algo(p, algo) for p in marks if p.is_file())


def claim(out, algo: str, overwrite: bool = False) -> Path:
    """``out`` as a Path once the command ``train ALGO`` may write there (see the module docstring); raises
    :class:`UsageError` otherwise. Creates nothing."""
    out = output_folder(out)
    if out.is_dir() and any(out.iterdir()) and not overwrite and not is_run_of(out, algo):
        raise UsageError(f"--out {out} is not empty and holds no earlier `fleet-env train {algo}` run: choose another folder, "
                         "or pass --overwrite to write into it (nothing in it is deleted; files of the run's names are replaced)")
    return out


class StopRequest:
    """``with StopRequest() as stop:`` the first SIGINT or SIGTERM sets ``stop.requested`` (the run ends at
    its next safe point) and gives the signals back their earlier handlers, so a second one acts at once.
    Outside the main thread nothing is installed."""

    def __init__(self) -> None:
        self.requested = None  # the signal's name once one arrived
        self._old: dict = {}

    def _handle(self, sig, _frame) -> None:
        self.requested = signal.Signals(sig).name
        self._restore()

    def _restore(self) -> None:
        for s, handler in self._old.items():
            signal.signal(s, handler)
        self._old = {}

    def __enter__(self) -> "StopRequest":
        if threading.current_thread() is threading.main_thread():
            self._old = {s: signal.signal(s, self._handle) for s in (signal.SIGINT, signal.SIGTERM)}
        return self

    def __exit__(self, *exc) -> None:
        self._restore()


class RaiseOnTerm:
    """``with RaiseOnTerm():`` SIGTERM raises KeyboardInterrupt as SIGINT does, so a run that keeps nothing
    until its end stops at once either way (main thread only)."""

    def __enter__(self) -> "RaiseOnTerm":
        self._old = None
        if threading.current_thread() is threading.main_thread():
            self._old = signal.signal(signal.SIGTERM, signal.default_int_handler)
        return self

    def __exit__(self, *exc) -> None:
        if self._old is not None:
            signal.signal(signal.SIGTERM, self._old)

"""Files the commands write: checked before any work, written under a temporary name and renamed.

``write_atomic(path, data)`` writes ``data`` to a temporary file beside ``path`` and renames it onto
``path`` (``os.replace``): a reader sees the old file or the new one, never half of one, and an interrupted
write leaves the old file as it was. ``output_folder(path, option)`` checks, before a command does any
work, that ``path`` is a folder the command can write (made if missing). ``signals_deferred()``
holds SIGINT / SIGTERM while a group of files is renamed into place, so a model is never half-replaced.
"""

from __future__ import annotations

import contextlib
import os
import signal
import stat
import tempfile
from pathlib import Path

from fleet_env._validate import UsageError

_UMASK = os.umask(0o022)
os.umask(_UMASK)  # (read once: the process's file-creation mask)


def write_atomic(path: str | Path, data: bytes | str) -> Path:
    """Write ``data`` (bytes, or text as UTF-8) to ``path`` through a temporary file in the same folder
    and a rename; returns ``path``. The folder must exist."""
    path = Path(path)
    raw = data.encode() if isinstance(data, str) else bytes(data)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        os.chmod(tmp, stat.S_IMODE(os.stat(path).st_mode) if path.exists() else 0o666 & ~_UMASK)  # the old file's, or open()'s
        with os.fdopen(fd, "wb") as fh:
            fh.write(raw)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)  # our own temporary file, never the target
        raise
    return path


def output_folder(path: str | Path, option: str = "--out") -> Path:
    """``path`` as a Path once it is known that the command can write there, before it does any work: the
    folder is made if missing (with its parents) and a temporary file is made and removed in it. Raises
    :class:`UsageError` naming ``option`` otherwise (an existing file, a place that cannot be written)."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise UsageError(f"{option} {path} is an existing file, not a folder")
    try:
        path.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=path):
            pass
    except OSError as exc:
        raise UsageError(f"{option} {path} cannot be written: {exc.strerror or exc}") from None
    return path


@contextlib.contextmanager
def signals_deferred():
    """Hold SIGINT and SIGTERM for the duration of the block (in the main thread; elsewhere a no-op);
    a signal that arrived meanwhile is delivered when the block ends."""
    import threading

    if threading.current_thread() is not threading.main_thread():
        yield
        return
    got: list[int] = []
    old = {s: signal.signal(s, lambda sig, _frame: got.append(sig)) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for s, handler in old.items():
            signal.signal(s, handler)
        for s in got[:1]:
            signal.raise_signal(s)

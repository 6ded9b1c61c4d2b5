"""Folder locks (flock; a no-op where the OS has none): one process writes an output folder, one
task works on a sweep case, at a time."""

from __future__ import annotations

from pathlib import Path

from .errors import UserError

try:
    import fcntl
except ImportError:           # not POSIX: no locks
    fcntl = None

LOCK_NAME = ".taichirod.lock"      # inside a run's output folder (ignored when the folder is checked or wiped)


class FolderLock:
    """An exclusive lock on an output folder; a second taichirod process is refused (`UserError`)."""

    def __init__(self, out: Path):
        self.path = Path(out) / LOCK_NAME
        self.fh = None
        if fcntl is None:
            return
        fh = open(self.path, "a+")
        try:
            fcntl.flock(fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            fh.close()
            raise UserError(f"output folder {out} is being written by another taichirod process "
                            f"(lock {self.path})") from None
        self.fh = fh

    def release(self) -> None:
        if self.fh is not None:
            try:
                self.path.unlink()
            except OSError:
                pass
            self.fh.close()
            self.fh = None


class CaseLock:
    """A blocking lock on the file `path` (a sweep's DIR/.sweep/<case>.lock): a second task waits."""

    def __init__(self, path: Path):
        self.fh = None
        if fcntl is None:
            return
        path = Path(path)
        path.parent.mkdir(exist_ok=True)
        self.fh = open(path, "a+")
        fcntl.flock(self.fh.fileno(), fcntl.LOCK_EX)

    def release(self) -> None:
        if self.fh is not None:
            self.fh.close()            # closing drops the flock; the file stays (unlinking it would race)
            self.fh = None

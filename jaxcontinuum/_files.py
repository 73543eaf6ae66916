"""Files written in full or not at all, for every writer of the package (sweep chunks,
the command line's outputs, its cache of exported programs)."""

import os
import tempfile
from pathlib import Path


class WriteError(OSError):
    """A file that cannot be written; the message names the path and the reason."""


class AtomicFile:
    """`with AtomicFile(path, mode) as f:` writes a temporary file next to `path`, renamed
    onto it on success and deleted on failure, so a file at `path` is always complete.

    The temporary file is created on entry, so an unwritable path fails *before* the
    (possibly long) computation of what goes in it. `WriteError` (an `OSError`) names the
    path: a directory, a missing parent, or the system's reason. The file gets the
    permissions of a plain `open()` (the temporary file's are 0600).
    """

    def __init__(self, path, mode: str = "w", fsync: bool = True):
        self.path = Path(path)
        self.mode = mode
        self.fsync = fsync
        self.file = None

    def __enter__(self):
        path = self.path
        if path.is_dir():
            raise WriteError(f"cannot write {str(path)!r}: it is a directory.")
        parent = path.parent
        if not parent.is_dir():
            raise WriteError(f"cannot write {str(path)!r}: directory {str(parent)!r} does not exist.")
        try:
            fd, self._tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=parent)
        except OSError as e:
            raise WriteError(f"cannot write {str(path)!r}: {e.strerror}.") from None
        self.file = os.fdopen(fd, self.mode)
        return self.file

    def __exit__(self, exc_type, exc, tb):
        try:
            if exc_type is None:
                try:
                    self.file.flush()
                    if self.fsync:
                        os.fsync(self.file.fileno())
                    self.file.close()
                    umask = os.umask(0)
                    os.umask(umask)
                    os.chmod(self._tmp, 0o666 & ~umask)
                    os.replace(self._tmp, self.path)
                except OSError as e:
                    raise WriteError(f"cannot write {str(self.path)!r}: {e.strerror}.") from None
        finally:
            self.file.close()
            if os.path.exists(self._tmp):
                os.unlink(self._tmp)
        return False


def write_atomic(path, data: bytes | str, fsync: bool = True) -> None:
    """Write `data` (bytes or text) to `path` atomically (`AtomicFile`)."""
    with AtomicFile(path, "wb" if isinstance(data, bytes) else "w", fsync=fsync) as f:
        f.write(data)

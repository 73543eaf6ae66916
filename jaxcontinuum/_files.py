"""Files written in full or not at all, for every writer of the package (sweep chunks,
the command line's outputs, its cache of exported programs)."""

import errno
import os
import stat
import tempfile
from pathlib import Path


class WriteError(OSError):
    """A file that cannot be written; the message names the path and the reason."""


# Errors of writing itself (full disk, quota, file size limit, device error): reported as
# a `WriteError` naming the output, whichever statement in the `with` body raised them.
_WRITE_ERRNOS = {errno.ENOSPC, errno.EDQUOT, errno.EFBIG, errno.EIO}


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OverflowError, ValueError):
        return True  # another user's process, or not a PID: leave its file alone
    return True


def _remove_stale(target: Path) -> None:
    """Deletes the temporary files that writers of `target` killed before they could
    clean up left beside it (their names carry the writer's PID, see `AtomicFile`)."""
    for tmp in target.parent.glob(f".{target.name}.*.tmp"):
        parts = tmp.name[len(target.name) + 2 :].split(".")
        if len(parts) == 3 and parts[0].isdigit() and not _pid_alive(int(parts[0])):
            try:
                tmp.unlink()
            except OSError:
                pass


def _error(path, reason: str) -> WriteError:
    return WriteError(f"cannot write {str(path)!r}: {reason}")


def check_writable(path) -> tuple[Path, os.stat_result | None]:
    """Checks that `path` can be (re)written as a regular file, resolving a symbolic link:
    returns the target path and its `os.stat` (None if it does not exist yet); raises
    `WriteError` for a directory, a device, FIFO or socket, or a missing parent."""
    path = Path(path)
    target = Path(os.path.realpath(path))
    via = f" (the target of the link, {str(target)!r})" if target != path.absolute() else ""
    try:
        st = os.stat(target)
    except FileNotFoundError:
        st = None
    except OSError as e:
        raise _error(path, f"{e.strerror}.") from None
    if st is not None and stat.S_ISDIR(st.st_mode):
        raise _error(path, f"it{via} is a directory.")
    if st is not None and not stat.S_ISREG(st.st_mode):
        raise _error(path, f"it{via} is not a regular file (a device, FIFO or socket); give a file path.")
    if not target.parent.is_dir():
        raise _error(path, f"directory {str(target.parent)!r} does not exist.")
    return target, st


class AtomicFile:
    """`with AtomicFile(path, mode) as f:` writes a temporary file next to `path`, renamed
    onto it on success and deleted on failure, so a file at `path` is always complete
    and an earlier one survives a failed write.

    The temporary file is created on entry, so an unusable path fails *before* the
    (possibly long) computation of what goes in it. `WriteError` (an `OSError`) names the
    path: a directory, a device, FIFO or socket (never replaced by a regular file), a
    missing parent, a full disk, or the system's reason. A symbolic link is written
    through: its target is replaced and the link stays. The file keeps the permissions of
    the file it replaces, else gets those of a plain `open()` (the temporary file's are
    0600). Temporary files left by killed writers of the same path are removed.
    """

    def __init__(self, path, mode: str = "w", fsync: bool = True):
        self.path = Path(path)
        self.mode = mode
        self.fsync = fsync
        self.file = None

    def _error(self, reason: str) -> WriteError:
        return _error(self.path, reason)

    def __enter__(self):
        target, st = check_writable(self.path)
        self._target = target
        self._mode = None if st is None else stat.S_IMODE(st.st_mode)
        _remove_stale(target)
        try:
            fd, self._tmp = tempfile.mkstemp(prefix=f".{target.name}.{os.getpid()}.", suffix=".tmp", dir=target.parent)
        except OSError as e:
            raise self._error(f"{e.strerror}.") from None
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
                    if self._mode is None:
                        umask = os.umask(0)
                        os.umask(umask)
                        mode = 0o666 & ~umask
                    else:
                        mode = self._mode
                    os.chmod(self._tmp, mode)
                    os.replace(self._tmp, self._target)
                except OSError as e:
                    raise self._error(f"{e.strerror}.") from None
        finally:
            try:
                self.file.close()
            except OSError:
                pass  # closing flushes: a full disk fails here again, already reported
            if os.path.exists(self._tmp):
                os.unlink(self._tmp)
        if isinstance(exc, OSError) and not isinstance(exc, WriteError) and exc.errno in _WRITE_ERRNOS:
            raise self._error(f"{exc.strerror}.") from exc
        return False


def write_atomic(path, data: bytes | str, fsync: bool = True) -> None:
    """Write `data` (bytes or text) to `path` atomically (`AtomicFile`)."""
    with AtomicFile(path, "wb" if isinstance(data, bytes) else "w", fsync=fsync) as f:
        f.write(data)

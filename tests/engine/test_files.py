"""`AtomicFile`: every writer's output is complete or absent, earlier files survive a failed
write, and paths that are not regular files are refused before anything is computed."""

import errno
import os
import socket

import pytest

from jaxcontinuum._files import AtomicFile, write_atomic, WriteError


def _leftovers(folder):
    return sorted(p.name for p in folder.iterdir() if p.name.endswith(".tmp"))


def test_writes_complete_file_and_keeps_the_replaced_files_mode(tmp_path):
    path = tmp_path / "out.json"
    write_atomic(path, "first")
    os.chmod(path, 0o640)
    write_atomic(path, b"second")
    assert path.read_bytes() == b"second"
    assert (os.stat(path).st_mode & 0o777) == 0o640
    assert _leftovers(tmp_path) == []


def test_a_failing_body_leaves_the_earlier_file_and_no_temporary(tmp_path):
    path = tmp_path / "out.json"
    write_atomic(path, "earlier")
    with pytest.raises(RuntimeError):
        with AtomicFile(path) as f:
            f.write("half")
            raise RuntimeError("computation failed")
    assert path.read_text() == "earlier"
    assert _leftovers(tmp_path) == []


@pytest.mark.parametrize("where", ["body", "fsync"])
def test_a_full_disk_is_a_write_error_naming_the_path(tmp_path, monkeypatch, where):
    path = tmp_path / "out.json"
    write_atomic(path, "earlier")
    full = OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
    with pytest.raises(WriteError, match=r"out\.json.*No space left on device"):
        with AtomicFile(path) as f:
            f.write("new")
            if where == "body":
                raise full

            def fsync(fd):
                raise full

            monkeypatch.setattr(os, "fsync", fsync)
    assert path.read_text() == "earlier"
    assert _leftovers(tmp_path) == []


def test_a_fifo_or_socket_is_refused_and_left_as_it_is(tmp_path):
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    with pytest.raises(WriteError, match="not a regular file"):
        AtomicFile(fifo).__enter__()
    assert fifo.is_fifo()
    sock_path = tmp_path / "sock"
    with socket.socket(socket.AF_UNIX) as sock:
        sock.bind(str(sock_path))
        with pytest.raises(WriteError, match="not a regular file"):
            write_atomic(sock_path, "x")
        assert sock_path.is_socket()
    assert _leftovers(tmp_path) == []


def test_a_device_is_refused():
    # Checked before any temporary file is made: nothing is created in /dev.
    with pytest.raises(WriteError, match="not a regular file"):
        AtomicFile("/dev/null").__enter__()
    assert os.path.exists("/dev/null") and not os.path.isfile("/dev/null")


def test_directories_and_missing_parents_are_refused(tmp_path):
    with pytest.raises(WriteError, match="is a directory"):
        write_atomic(tmp_path, "x")
    with pytest.raises(WriteError, match="does not exist"):
        write_atomic(tmp_path / "missing" / "out.json", "x")


def test_a_symlink_is_written_through(tmp_path):
    target = tmp_path / "real.json"
    target.write_text("old")
    link = tmp_path / "link.json"
    link.symlink_to(target)
    write_atomic(link, "new")
    assert link.is_symlink() and os.readlink(link) == str(target)
    assert target.read_text() == "new"
    # A link to a FIFO is refused like the FIFO itself, naming both.
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    to_fifo = tmp_path / "to_fifo"
    to_fifo.symlink_to(fifo)
    with pytest.raises(WriteError, match="target of the link.*not a regular file"):
        write_atomic(to_fifo, "x")
    assert fifo.is_fifo()


def test_temporaries_of_killed_writers_are_removed_live_ones_kept(tmp_path):
    path = tmp_path / "out.json"
    dead = tmp_path / ".out.json.999999999.abcd1234.tmp"  # above any PID the kernel hands out
    live = tmp_path / f".out.json.{os.getpid()}.abcd1234.tmp"
    other = tmp_path / ".other.json.999999999.abcd1234.tmp"
    for p in (dead, live, other):
        p.write_text("")
    write_atomic(path, "x")
    assert not dead.exists()
    assert live.exists() and other.exists()  # a writer still running; another path's file

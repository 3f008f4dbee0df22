"""One writer per output file, and writes that cannot destroy what is there.

Every command that writes a result takes :func:`output_lock` on it first: an exclusive
``flock`` on a sidecar file ``<out>.lock`` holding the writer's pid, taken before the output is
opened, read or truncated, and held until the command is done. A second command aimed at the same
file is refused (:class:`~orchestrator.config.study.StudyError`, exit code 2) with the holder's pid, and
never touches the file, ``--overwrite`` or not. The lock is released by the kernel when its holder
dies, however it dies, so a SIGKILLed run never leaves a file locked.

A fresh file is written under :func:`temporary_path` (a hidden name in the same folder) and
renamed into place with :func:`os.replace`, which is atomic on one file system: a reader sees the
old file or the new one, never half of one. Temporary files left by a killed writer are removed by
the next holder of the lock.
"""

from __future__ import annotations

import contextlib
import fcntl
import logging
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path

from ..errors import StudyError

logger = logging.getLogger(__name__)

__all__ = ["output_lock", "temporary_path", "check_output_folder", "lock_path"]


def lock_path(path: str | Path) -> Path:
    """The sidecar lock file of ``path`` (``<name>.lock`` beside it)."""
    path = Path(path)
    return path.with_name(path.name + ".lock")


def temporary_path(path: str | Path) -> Path:
    """A hidden temporary name in the folder of ``path``, private to this process."""
    path = Path(path)
    return path.with_name(f".{path.name}.{os.getpid()}.tmp")


def check_output_folder(path: str | Path, setting: str) -> Path:
    """Create the folder of an output ``path`` or refuse, naming ``setting``.

    Raises
    ------
    StudyError
        A parent of ``path`` is an existing file, or the folder cannot be created.
    """
    path = Path(path)
    for parent in path.parents:
        if parent.exists() and not parent.is_dir():
            raise StudyError(setting, f"{path}: {parent} is a file, not a folder")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise StudyError(setting, f"{path}: cannot create the folder {path.parent} "
                                  f"({exc.strerror or exc})") from None
    try:  # permissions alone do not tell (root, read-only mounts, /proc)
        with tempfile.TemporaryFile(dir=path.parent):
            pass
    except OSError as exc:
        raise StudyError(setting, f"{path}: cannot write in {path.parent} "
                                  f"({exc.strerror or exc})") from None
    return path


def _holder(fd: int) -> str:
    try:
        text = os.pread(fd, 64, 0).decode(errors="replace").strip()
    except OSError:
        return ""
    return text if text.isdigit() else ""


@contextlib.contextmanager
def output_lock(path: str | Path, setting: str = "out") -> Iterator[Path]:
    """Hold the exclusive write lock of ``path`` for the body of a ``with`` block.

    Parameters
    ----------
    path : str or Path
        The output file (it need not exist).
    setting : str
        The option that named it, for the error message.

    Yields
    ------
    Path
        ``path``.

    Raises
    ------
    StudyError
        Another process holds the lock (its pid is named), or the folder is not writable.
    """
    path = check_output_folder(path, setting)
    lock = lock_path(path)
    while True:
        try:
            fd = os.open(lock, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o644)
        except OSError as exc:
            raise StudyError(setting, f"{path}: cannot write in {path.parent} "
                                      f"({exc.strerror or exc})") from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            pid = _holder(fd)
            os.close(fd)
            who = f"process {pid}" if pid else "another process"
            raise StudyError(setting, f"{path} is being written by {who} (lock {lock}); "
                                      "wait for it to finish or choose another `out` "
                                      "(`overwrite` never takes a file from a running "
                                      "command)") from None
        try:  # the previous holder may have removed the lock file after we opened it
            same = os.stat(lock).st_ino == os.fstat(fd).st_ino
        except FileNotFoundError:
            same = False
        if same:
            break
        os.close(fd)
    try:
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        stale_files = [*path.parent.glob(f".{path.name}.*.tmp"),
                       *path.parent.glob(f"..{path.name}.*.tmp.*.tmp")]
        for stale in stale_files:
            logger.info("removing %s, left by an interrupted writer", stale)
            stale.unlink(missing_ok=True)
        yield path
    finally:
        with contextlib.suppress(OSError):
            os.unlink(lock)
        os.close(fd)

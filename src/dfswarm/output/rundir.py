"""Writing outputs safely: atomic files, and run directories that are complete or untouched.

:func:`run_directory` writes into a staging directory beside the target and moves it into
place with one rename, under a lock (a file holding the writer's pid) that keeps a second
writer out; an old run is kept until the new one is in place.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

SUMMARY = "summary.json"
TRAJECTORY = "trajectory.nc"
FIGURE = "figure.png"


# ------------------------------------------------------------------ atomic writing
@contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """Yield a temporary path next to ``path``; on success move it there, else delete it."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    os.close(fd)
    tmp_path = Path(tmp)
    try:
        yield tmp_path
        os.chmod(tmp_path, 0o666 & ~_umask())  # mkstemp makes 0600; give the usual mode
        os.replace(tmp_path, path)
    except BaseException:
        tmp_path.unlink(missing_ok=True)
        raise


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def write_atomic(path: str | Path, write: Callable[[Path], object]) -> Path:
    """Call ``write(tmp)`` and move the result to ``path`` only if it returns."""
    with atomic_path(path) as tmp:
        write(tmp)
    return Path(path)


def _make_dirs(directory: Path) -> list[Path]:
    """mkdir -p, returning the directories it created (deepest last)."""
    created = []
    d = directory
    while not d.exists():
        created.append(d)
        d = d.parent
    directory.mkdir(parents=True, exist_ok=True)
    return created[::-1]


# ------------------------------------------------------------------ run directories
# A run directory is complete or untouched: everything is written into a hidden staging
# directory beside the target and moved into place with one rename; an old run is renamed
# aside first and deleted only once the new one is in place. A lock file beside the target
# (flock, released by the kernel even on SIGKILL) keeps two writers apart.
RUN_MARKERS = (SUMMARY, TRAJECTORY, FIGURE, "REPRODUCTION.md", "comparison.json")  # dfswarm outputs


class OutputError(ValueError):
    """An output path that cannot be used (one line naming the path and the problem)."""


class OutputBusy(OutputError):
    """Another process is writing the same run directory (``pid`` names it, if known)."""

    def __init__(self, path: Path, pid: int | None) -> None:
        self.pid = pid
        who = f"pid {pid}" if pid is not None else "another process"
        super().__init__(f"{path}: another dfswarm run ({who}) is writing this directory")


def _is_run_dir(path: Path) -> bool:
    return any((path / m).is_file() for m in RUN_MARKERS)


def check_output_dir(path: str | os.PathLike, overwrite: bool = False) -> Path:
    """Refuse, before any work, an output directory that cannot be used; returns the path to
    write (a symbolic link to a directory is followed).

    Refused: an empty name, a dangling link, an existing file, an existing run without
    ``overwrite``, a non-empty directory that is not a dfswarm output (never replaced), and a
    place whose nearest existing parent is not a writable directory.
    """
    if not str(path).strip():
        raise OutputError("the output directory name is empty")
    p = Path(path)
    if p.is_symlink():
        if not p.exists():
            raise OutputError(f"{p}: is a dangling symbolic link")
        p = Path(os.path.realpath(p))
    p = Path(os.path.abspath(p))  # "." and "runs/.." name their directory too
    cwd = Path.cwd()
    if p.exists() and (cwd == p or p in cwd.parents):  # it would be renamed under our feet
        raise OutputError(f"{p}: is the current directory or contains it; give another one")
    if p.exists():
        if not p.is_dir():
            raise OutputError(f"{p}: exists and is not a directory")
        if any(p.iterdir()):
            if not _is_run_dir(p):
                raise OutputError(
                    f"{p}: exists and is not a dfswarm run directory; not replacing it"
                )
            if not overwrite:
                raise OutputError(
                    f"{p}: already holds a run; pass --overwrite to replace it "
                    "(the old run stays until the new one is complete)"
                )
    parent = p.parent
    while not parent.exists():
        if parent.is_symlink():
            raise OutputError(f"{p}: {parent} is a dangling symbolic link")
        parent = parent.parent
    if not parent.is_dir():
        raise OutputError(f"{p}: {parent} is not a directory")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise OutputError(f"{p}: {parent} is not writable")
    return p


def check_output_file(path: str | os.PathLike) -> Path:
    """Refuse, before any work, a file name that cannot be written (a directory, a dangling
    link, an empty name, a parent that is not a writable directory). Files are written with
    :func:`write_atomic`, so an interrupted write leaves the old file."""
    if not str(path).strip():
        raise OutputError("the output file name is empty")
    p = Path(path)
    if p.is_dir():
        raise OutputError(f"{p}: is a directory (give a file name, e.g. {p / 'plot.png'})")
    if p.is_symlink() and not p.exists():
        raise OutputError(f"{p}: is a dangling symbolic link")
    parent = p.parent
    while not parent.exists():
        parent = parent.parent
    if not parent.is_dir():
        raise OutputError(f"{p}: {parent} is not a directory")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise OutputError(f"{p}: {parent} is not writable")
    return p


def _lock(path: Path) -> int:
    """Take the lock file of run directory ``path``; returns its descriptor."""
    import fcntl

    lock = path.parent / f".{path.name}.lock"
    while True:
        fd = os.open(lock, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            pid = _holder(fd)
            os.close(fd)
            raise OutputBusy(path, pid) from None
        try:  # the file may have been removed by the holder just before we locked it
            same = os.stat(lock).st_ino == os.fstat(fd).st_ino
        except FileNotFoundError:
            same = False
        if same:
            os.ftruncate(fd, 0)
            os.write(fd, str(os.getpid()).encode())
            return fd
        os.close(fd)


def _holder(fd: int) -> int | None:
    """The pid in a lock file that another process holds. It writes its pid just after
    taking the lock, so an empty file is read again for a moment before giving up."""
    import time

    for _ in range(50):
        text = os.pread(fd, 32, 0).decode(errors="replace").strip()
        if text.isdigit():
            return int(text)
        time.sleep(0.01)
    return None


def _unlock(path: Path, fd: int) -> None:
    (path.parent / f".{path.name}.lock").unlink(missing_ok=True)
    os.close(fd)


def _clean_stale(path: Path) -> None:
    """Under the lock: remove what a killed writer left (staging dirs); put back an old run
    renamed aside whose replacement never arrived."""
    import re
    import shutil

    mine = re.compile(rf"\.{re.escape(path.name)}\.[^.]+\.(staging|old)")
    leftovers = [p for p in path.parent.iterdir() if mine.fullmatch(p.name)]
    for stage in (p for p in leftovers if p.name.endswith(".staging")):
        shutil.rmtree(stage, ignore_errors=True)
    for old in sorted(p for p in leftovers if p.name.endswith(".old")):
        if not path.exists():
            os.rename(old, path)
        else:
            shutil.rmtree(old, ignore_errors=True)


@contextmanager
def _signals_held() -> Iterator[None]:
    """Hold SIGINT/SIGTERM for a few renames, so that a run is never half moved."""
    import signal
    import threading

    sigs = {signal.SIGINT, signal.SIGTERM}
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = signal.pthread_sigmask(signal.SIG_BLOCK, sigs)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


@contextmanager
def run_directory(path: str | os.PathLike, overwrite: bool = False) -> Iterator[Path]:
    """Write a run directory completely or not at all.

    Checks ``path`` (:func:`check_output_dir`), takes its lock (:class:`OutputBusy` if another
    process holds it) and yields an empty staging directory beside it. When the block ends
    normally the staging directory becomes ``path`` in one rename (an old run, allowed by
    ``overwrite``, is renamed aside first and deleted after); if the block raises, or is
    interrupted, the staging directory is deleted and ``path`` is as it was.
    """
    import shutil

    target = check_output_dir(path, overwrite)
    created = _make_dirs(target.parent)
    try:
        fd = _lock(target)
    except BaseException:
        _remove_empty(created)
        raise
    stage: Path | None = None
    try:
        _clean_stale(target)
        stage = Path(
            tempfile.mkdtemp(dir=target.parent, prefix=f".{target.name}.", suffix=".staging")
        )
        os.chmod(stage, 0o777 & ~_umask())
        yield stage
        check_output_dir(target, overwrite)  # again, under the lock: it may have changed
        old = None
        with _signals_held():
            if target.exists() and any(target.iterdir()):
                old = target.parent / f".{target.name}.{os.getpid()}.old"
                os.rename(target, old)
            os.rename(stage, target)  # also replaces an empty directory
            stage = None
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
    except BaseException:
        if stage is not None:
            shutil.rmtree(stage, ignore_errors=True)
        _unlock(target, fd)
        fd = -1
        _remove_empty(created)
        raise
    finally:
        if fd >= 0:
            _unlock(target, fd)


def _remove_empty(created: list[Path]) -> None:
    for d in reversed(created):
        try:
            d.rmdir()  # only succeeds when empty
        except OSError:
            break

"""Output folders written whole or not at all, one run at a time, never replacing what was not there.

A command that writes several files (``pincal calibrate``, ``pincal demo``) writes them into a
temporary folder next to the destination and swaps it into place only when every file is
there: a failure or an interrupt leaves no partial folder. The destination is *reserved* when
the command starts (:func:`check_output_folder`):

- a lock file ``.<name>.lock`` beside it (``flock``, released by the system if the process
  dies) lets one run at a time write it; a second run stops with an error naming the first;
- a previous result that a killed run had moved aside is put back first, then what the
  destination is gets recorded (absent, or a pincal result folder: empty or holding a
  ``report.json``), and only then checked (so ``--force`` is still needed to replace it). The
  final swap replaces exactly that: a folder that appeared during the run, or a result folder
  that changed, is never replaced;
- the swap is one atomic ``renameat2(RENAME_EXCHANGE)`` where Linux has it (the destination is
  the old folder or the new one at every instant, even under SIGKILL); elsewhere two renames,
  the old folder moved aside into ``.<name>.<pid>.*.old`` until the new one is in place, which
  the next run (or :func:`~pincal.output.result_files.load_calibration`) puts back if the run
  died between them (:func:`recover_interrupted_swap`);
- temporary folders of runs that died (``.<name>.<pid>.*.tmp`` / ``.old`` of a process that is
  gone) are removed;
- a destination that is the current folder or one of its parents is refused.

An existing folder is replaced only when asked (``force``) and only if it looks like a pincal
result, so that a mistyped ``--out`` cannot delete unrelated files. Single files written whole
or not at all, and the guard of single output files (:func:`check_output_file`): :mod:`pincal.files`.
"""

from __future__ import annotations

import contextlib
import ctypes
import errno
import fcntl
import os
import shutil
import tempfile
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

from pincal.exceptions import InputError
from pincal.files import (
    RESULT_MARKER,
    check_interrupt,
    check_output_file,
    current_umask,
    dead_temporary,
    file_kind,
    protected_files,
    resolved,
    same_file,
)

__all__ = [
    "RESULT_MARKER",
    "check_output_file",
    "check_output_folder",
    "exchange",
    "output_folder",
    "recover_interrupted_swap",
    "release_all",
    "rename_no_replace",
]


# ---------------------------------------------------------------------- reservations
@dataclass
class _Reservation:
    """A destination held by this process: its lock and what it was when the run began."""

    root: Path
    lock_path: Path
    lock_fd: int
    before: tuple | None
    created: list[Path] = field(default_factory=list)


_RESERVED: dict[Path, _Reservation] = {}


def _identity(path: Path) -> tuple | None:
    """What ``path`` is now: None if absent, else its inode, mtime and the marker's inode, size and mtime."""
    try:
        st = os.lstat(path)
    except FileNotFoundError:
        return None
    try:
        m = os.lstat(path / RESULT_MARKER)
        marker: tuple | None = (m.st_ino, m.st_size, m.st_mtime_ns)
    except OSError:
        marker = None
    return (st.st_dev, st.st_ino, st.st_mtime_ns, marker)


def _reserve(path: Path) -> _Reservation:
    """Take the lock of ``path`` (creating its parent folders), recover a killed run's swap."""
    root = resolved(path)
    if root in _RESERVED:
        return _RESERVED[root]
    created: list[Path] = []
    for folder in reversed(root.parents):
        if not folder.exists():
            try:
                folder.mkdir()
            except OSError as exc:
                _remove_created(created)
                raise InputError(f"{path}: cannot create the folder {folder}: {exc.strerror or exc}") from exc
            created.append(folder)
    lock_path = root.parent / f".{root.name}.lock"
    while True:
        try:
            fd = os.open(lock_path, os.O_RDWR | os.O_CREAT, 0o666 & ~current_umask())
        except OSError as exc:
            _remove_created(created)
            raise InputError(f"{path}: cannot create the lock file {lock_path}: {exc.strerror or exc}") from exc
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            holder = os.read(fd, 64).decode("ascii", "replace").strip() or "unknown"
            os.close(fd)
            raise InputError(
                f"{path}: another pincal run (pid {holder}) is writing this folder; wait for it or choose another --out"
            ) from None
        try:
            same = os.fstat(fd).st_ino == os.lstat(lock_path).st_ino
        except FileNotFoundError:
            same = False
        if same:  # else the holder removed the file between our open and flock: take the new one
            break
        os.close(fd)
    os.ftruncate(fd, 0)
    os.write(fd, f"{os.getpid()}\n".encode("ascii"))
    recover_interrupted_swap(root)
    reservation = _Reservation(root, lock_path, fd, _identity(root), created)
    _RESERVED[root] = reservation
    return reservation


def _remove_created(created: list[Path]) -> None:
    for folder in reversed(created):
        with contextlib.suppress(OSError):
            folder.rmdir()


def _release(reservation: _Reservation, success: bool) -> None:
    _RESERVED.pop(reservation.root, None)
    with contextlib.suppress(OSError):
        os.unlink(reservation.lock_path)
    os.close(reservation.lock_fd)
    if not success:
        _remove_created(reservation.created)


def release_all() -> None:
    """Release every reservation of this process (the command line calls it when a command ends)."""
    for reservation in list(_RESERVED.values()):
        _release(reservation, success=False)


def recover_interrupted_swap(path: str | Path) -> list[Path]:
    """Put back a previous result a killed run had moved aside; remove the temporary folders of dead runs.

    Beside ``path``, ``.<name>.<pid>.*.tmp`` and ``.old`` folders of a process that is gone are
    removed; an ``.old`` folder still holding the previous result while ``path`` is absent (the
    run died between its two renames, where no atomic swap exists) is renamed back first.

    Returns:
        The folders removed.
    """
    root = resolved(path, "folder")
    prefix = f".{root.name}."
    removed = []
    with contextlib.suppress(OSError):
        for item in sorted(root.parent.iterdir()):
            if dead_temporary(item.name, prefix, (".tmp", ".old")) and item.is_dir() and not item.is_symlink():
                previous = item / root.name
                if item.name.endswith(".old") and previous.is_dir() and not os.path.lexists(root):
                    with contextlib.suppress(OSError):
                        rename_no_replace(previous, root)
                shutil.rmtree(item, ignore_errors=True)
                removed.append(item)
    return removed


# ---------------------------------------------------------------------- checks
def check_output_folder(path: str | Path, force: bool = False, inputs: Iterable[str | Path] = ()) -> Path:
    """Check that ``path`` may be written as an output folder and reserve it; return it as a ``Path``.

    The reservation (lock, a previous result of a killed run put back, and the record of what
    ``path`` is now) lasts until :func:`output_folder` renames the result into place, or
    :func:`release_all`.

    Args:
        path: the destination folder.
        force: allow replacing an existing pincal result folder.
        inputs: files the command reads; none may be ``path`` or lie inside it (replacing the
            folder would delete them), nor may what a result folder among them names
            (:func:`pincal.files.protected_files`).

    Raises:
        InputError: the path is a file (or a device, ...), exists without ``force``, is a folder
            that is not a pincal result, holds one of the inputs, holds the current folder, or
            another run is writing it.
    """
    path = Path(path)
    root = resolved(path)
    if file_kind(root) not in (None, "folder"):
        raise InputError(f"{path}: exists and is not a folder; choose another --out")
    cwd = Path.cwd().resolve()
    if root == cwd or root in cwd.parents:
        raise InputError(f"{path}: is the current folder or holds it; choose another --out")
    for name, given in protected_files(inputs):
        if same_file(given, root) or root in given.parents:
            raise InputError(f"{name}: the input lies inside the output folder {path}; choose another --out")
    reservation = _reserve(path)
    try:
        if root.is_dir():
            if not force:
                raise InputError(f"{path}: the output folder exists; use --force to replace it")
            if any(root.iterdir()) and not (root / RESULT_MARKER).is_file():
                raise InputError(f"{path}: not a pincal result folder (no {RESULT_MARKER}); refusing to replace it")
    except BaseException:
        _release(reservation, success=False)
        raise
    return path


# ---------------------------------------------------------------------- renames
_libc: ctypes.CDLL | None | bool = False


def _renameat2() -> ctypes.CDLL | None:
    global _libc
    if _libc is False:
        try:
            lib = ctypes.CDLL(None, use_errno=True)
            _libc = lib if hasattr(lib, "renameat2") else None
        except OSError:  # pragma: no cover - no C library to load
            _libc = None
    return _libc if isinstance(_libc, ctypes.CDLL) else None


_RENAME_NOREPLACE, _RENAME_EXCHANGE = 1, 2


def _renameat2_flags(src: str | Path, dst: str | Path, flags: int) -> bool:
    """``renameat2(src, dst, flags)``; False where the system or file system lacks it, ``OSError`` on failure."""
    lib = _renameat2()
    if lib is None:
        return False
    at_fdcwd = -100
    if lib.renameat2(at_fdcwd, os.fsencode(src), at_fdcwd, os.fsencode(dst), flags) == 0:
        return True
    err = ctypes.get_errno()
    if err in (errno.ENOSYS, errno.EINVAL):  # EINVAL: the file system lacks the flag
        return False
    raise OSError(err, os.strerror(err), str(dst))


def rename_no_replace(src: str | Path, dst: str | Path) -> None:
    """Rename ``src`` to ``dst``; ``FileExistsError`` if ``dst`` exists (atomic on Linux: ``RENAME_NOREPLACE``).

    A plain ``rename`` silently replaces an empty folder at ``dst``; this never does.
    """
    if _renameat2_flags(src, dst, _RENAME_NOREPLACE):
        return
    if os.path.lexists(dst):
        raise FileExistsError(errno.EEXIST, os.strerror(errno.EEXIST), str(dst))
    os.rename(src, dst)


def exchange(a: str | Path, b: str | Path) -> bool:
    """Swap ``a`` and ``b`` in one atomic step (``renameat2(RENAME_EXCHANGE)``); False where that does not exist."""
    return _renameat2_flags(a, b, _RENAME_EXCHANGE)


def _same_folder(a: tuple | None, b: tuple | None) -> bool:
    return a is not None and b is not None and a[:2] == b[:2]


@contextlib.contextmanager
def output_folder(path: str | Path, force: bool = False, inputs: Iterable[str | Path] = ()) -> Iterator[Path]:
    """A temporary folder that becomes ``path`` when the ``with`` block ends without error.

    The temporary folder is created next to ``path`` (same file system, so the final rename
    is atomic). On success, if ``path`` was a result folder when it was reserved and is still
    that folder, the two are swapped (:func:`exchange`; else the old one is moved aside and the
    new one renamed into place) and the old one deleted;
    if ``path`` was absent, the new folder is renamed into place only if nothing appeared there.
    On any error (or Ctrl-C) the temporary folder is deleted and ``path`` is left as it was.

    Args:
        path: the destination folder; its parent folders are created if needed.
        force: allow replacing an existing pincal result folder.
        inputs: files the command reads (see :func:`check_output_folder`).

    Yields:
        The temporary folder to write into.

    Raises:
        InputError: as :func:`check_output_folder`, or ``path`` changed during the run.
    """
    path = Path(path)
    if resolved(path) not in _RESERVED:
        check_output_folder(path, force, inputs)
    reservation = _reserve(path)
    root = reservation.root
    success = False
    try:
        try:
            prefix = f".{root.name}.{os.getpid()}."
            tmp = Path(tempfile.mkdtemp(prefix=prefix, suffix=".tmp", dir=root.parent))
        except OSError as exc:
            raise InputError(f"{path}: cannot create the output folder: {exc.strerror or exc}") from exc
        try:
            try:
                yield tmp
            except OSError as exc:  # e.g. the disk is full: one line, exit 2, nothing written
                raise InputError(
                    f"{path}: cannot write the result ({exc.strerror or exc}); nothing was written"
                ) from exc
            # mkdtemp/mkstemp make 0700/0600: give the folder and its files the usual modes.
            mask = current_umask()
            os.chmod(tmp, 0o777 & ~mask)
            for item in tmp.rglob("*"):
                os.chmod(item, (0o777 if item.is_dir() else 0o666) & ~mask)
            check_interrupt()
            _put_in_place(tmp, path, reservation, prefix)
            success = True
        finally:
            if tmp.exists():
                shutil.rmtree(tmp, ignore_errors=True)
    finally:
        _release(reservation, success)


def _put_in_place(tmp: Path, path: Path, reservation: _Reservation, prefix: str) -> None:
    """Rename ``tmp`` to ``path``, replacing only what ``path`` was when the run began."""
    root, before = reservation.root, reservation.before
    changed = InputError(
        f"{path}: changed during the run (another program wrote there); it was left as it is and "
        "this run's result was not written"
    )
    if before is None:
        try:
            rename_no_replace(tmp, root)
        except FileExistsError:
            raise changed from None
        return
    if _identity(root) != before:
        raise changed
    if exchange(tmp, root):  # one step: root is the old folder or the new one at every instant
        if not _same_folder(_identity(tmp), before):  # not the folder we checked: swap back
            exchange(tmp, root)
            raise changed
        shutil.rmtree(tmp, ignore_errors=True)  # the previous result
        return
    old = Path(tempfile.mkdtemp(prefix=prefix, suffix=".old", dir=root.parent))
    aside = old / root.name
    try:
        os.rename(root, aside)
    except BaseException:
        old.rmdir()
        raise
    if not _same_folder(_identity(aside), before):  # not the folder we checked: put it back
        try:
            rename_no_replace(aside, root)
        except OSError:
            raise InputError(f"{path}: changed during the run; what was there is now {aside}") from None
        old.rmdir()
        raise changed
    try:  # a kill here leaves the previous result in `old`: the next run puts it back
        rename_no_replace(tmp, root)
    except BaseException:
        rename_no_replace(aside, root)  # put the previous folder back
        old.rmdir()
        raise
    shutil.rmtree(old, ignore_errors=True)

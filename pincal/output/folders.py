"""Output folders written whole or not at all, one run at a time, never replacing what was not there.

A command that writes several files (``pincal calibrate``, ``pincal demo``) writes them into a
temporary folder next to the destination and renames it into place only when every file is
there: a failure or an interrupt leaves no partial folder. The destination is *reserved* when
the command starts (:func:`check_output_folder`):

- a lock file ``.<name>.lock`` beside it (``flock``, released by the system if the process
  dies) lets one run at a time write it; a second run stops with an error naming the first;
- what the destination was is recorded (absent, or a pincal result folder: empty or holding a
  ``report.json``). The final rename replaces exactly that: a folder that appeared during the
  run, or a result folder that changed, is never replaced (the rename of a new folder uses
  ``renameat2(RENAME_NOREPLACE)`` where Linux has it);
- temporary folders of runs that died (``.<name>.<pid>.*.tmp`` / ``.old`` of a process that is
  gone) are removed, after putting back a previous result that a killed run had moved aside;
- a destination that is the current folder or one of its parents is refused.

An existing folder is replaced only when asked (``force``) and only if it looks like a pincal
result, so that a mistyped ``--out`` cannot delete unrelated files. Single files written whole
or not at all: :mod:`pincal.files`; the checks of single output files: :func:`check_output_file`.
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
from pincal.files import check_interrupt, current_umask

#: The file whose presence marks a folder as a pincal result that ``--force`` may replace.
RESULT_MARKER = "report.json"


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
    """Take the lock of ``path`` (creating its parent folders), clean stale temporary folders."""
    root = path.resolve()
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
    _remove_stale_temporaries(root)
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


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _remove_stale_temporaries(root: Path) -> list[Path]:
    """Remove ``.<name>.<pid>.*.tmp`` / ``.old`` folders beside ``root`` whose process is gone.

    An ``.old`` folder still holding the previous result while ``root`` is absent (the run died
    between its two renames) is put back first.
    """
    prefix = f".{root.name}."
    removed = []
    with contextlib.suppress(OSError):
        for item in root.parent.iterdir():
            name = item.name
            if not (name.startswith(prefix) and name.endswith((".tmp", ".old")) and item.is_dir()):
                continue
            pid = name[len(prefix) :].split(".", 1)[0]
            if pid.isdigit() and int(pid) != os.getpid() and not _pid_alive(int(pid)):
                previous = item / root.name
                if name.endswith(".old") and previous.is_dir() and not os.path.lexists(root):
                    # killed between moving the previous result aside and renaming the new one in
                    with contextlib.suppress(OSError):
                        rename_no_replace(previous, root)
                shutil.rmtree(item, ignore_errors=True)
                removed.append(item)
    return removed


# ---------------------------------------------------------------------- checks
def check_output_folder(path: str | Path, force: bool = False, inputs: Iterable[str | Path] = ()) -> Path:
    """Check that ``path`` may be written as an output folder and reserve it; return it as a ``Path``.

    The reservation (lock and the record of what ``path`` is now) lasts until
    :func:`output_folder` renames the result into place, or :func:`release_all`.

    Args:
        path: the destination folder.
        force: allow replacing an existing pincal result folder.
        inputs: files the command reads; none may lie inside ``path`` (replacing the folder
            would delete them).

    Raises:
        InputError: the path is a file, exists without ``force``, is a folder that is not a
            pincal result, holds one of the inputs, holds the current folder, or another run
            is writing it.
    """
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise InputError(f"{path}: exists and is not a folder; choose another --out")
    root = path.resolve()
    cwd = Path.cwd().resolve()
    if root == cwd or root in cwd.parents:
        raise InputError(f"{path}: is the current folder or holds it; choose another --out")
    if path.is_dir():
        if not force:
            raise InputError(f"{path}: the output folder exists; use --force to replace it")
        if any(path.iterdir()) and not (path / RESULT_MARKER).is_file():
            raise InputError(f"{path}: not a pincal result folder (no {RESULT_MARKER}); refusing to replace it")
    for item in inputs:
        resolved = Path(item).resolve()
        if resolved == root or root in resolved.parents:
            raise InputError(f"{item}: the input lies inside the output folder {path}; choose another --out")
    _reserve(path)
    return path


def check_output_file(
    path: str | Path,
    force: bool = False,
    inputs: Iterable[str | Path | None] = (),
    option: str = "--out",
) -> Path:
    """Check that the single file ``path`` may be written; return it as a ``Path``.

    Refused even with ``force``: one of the command's ``inputs`` (or a file inside an input
    folder), a file that a pincal result folder's ``report.json`` names (or the report), a folder.

    Raises:
        InputError: naming ``option`` and what is wrong.
    """
    path = Path(path)
    resolved = path.resolve()
    for item in inputs:
        if item is None:
            continue
        given = Path(item).resolve()
        if resolved == given or given in resolved.parents:
            raise InputError(f"{option} {path}: would replace the input {item}; choose another file")
    if path.is_dir():
        raise InputError(f"{option} {path}: is a folder; give a file name")
    if path.exists() and not force:
        raise InputError(f"{option} {path}: exists; use --force to replace it")
    if os.path.lexists(path) and resolved in _result_files(resolved.parent):
        raise InputError(f"{option} {path}: is a file of the result folder {resolved.parent}; choose another file")
    if not path.parent.is_dir():
        raise InputError(f"{option} {path}: the folder {str(path.parent)!r} does not exist")
    return path


def _result_files(folder: Path) -> set[Path]:
    """The files a result folder's report names (and the report itself); empty if ``folder`` is no result."""
    from pincal.files import read_json_file

    marker = folder / RESULT_MARKER
    if not marker.is_file():
        return set()
    names: set[str] = {RESULT_MARKER}
    try:
        files = read_json_file(marker, "report").get("files") or {}
    except (InputError, AttributeError):
        files = {}
    for value in files.values() if isinstance(files, dict) else ():
        for name in value if isinstance(value, list) else [value]:
            if isinstance(name, str):
                names.add(name)
    return {(folder / name).resolve() for name in names}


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


def rename_no_replace(src: str | Path, dst: str | Path) -> None:
    """Rename ``src`` to ``dst``; ``FileExistsError`` if ``dst`` exists (atomic on Linux: ``RENAME_NOREPLACE``).

    A plain ``rename`` silently replaces an empty folder at ``dst``; this never does.
    """
    lib = _renameat2()
    if lib is not None:
        at_fdcwd, rename_noreplace = -100, 1
        if lib.renameat2(at_fdcwd, os.fsencode(src), at_fdcwd, os.fsencode(dst), rename_noreplace) == 0:
            return
        err = ctypes.get_errno()
        if err not in (errno.ENOSYS, errno.EINVAL):  # EINVAL: the file system lacks the flag
            raise OSError(err, os.strerror(err), str(dst))
    if os.path.lexists(dst):
        raise FileExistsError(errno.EEXIST, os.strerror(errno.EEXIST), str(dst))
    os.rename(src, dst)


def _same_folder(a: tuple | None, b: tuple | None) -> bool:
    return a is not None and b is not None and a[:2] == b[:2]


@contextlib.contextmanager
def output_folder(path: str | Path, force: bool = False, inputs: Iterable[str | Path] = ()) -> Iterator[Path]:
    """A temporary folder that becomes ``path`` when the ``with`` block ends without error.

    The temporary folder is created next to ``path`` (same file system, so the final rename
    is atomic). On success, if ``path`` was a result folder when it was reserved and is still
    that folder, it is moved aside, the new folder renamed into place, and the old one deleted;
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
    if path.resolve() not in _RESERVED:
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
    try:
        rename_no_replace(tmp, root)
    except BaseException:
        rename_no_replace(aside, root)  # put the previous folder back
        old.rmdir()
        raise
    shutil.rmtree(old, ignore_errors=True)

"""Writing files whole or not at all: a temporary file beside the destination, then a rename.

A rename within one folder is atomic, so a reader sees the old file or the new one, never a
partial one, and a failure (or an interrupt) leaves no temporary file behind. Every writer here
gives the file the permissions it had, or those of a new file (``0o666`` minus the umask), not
the temporary file's ``0o600``:

- :func:`write_files_atomically` (several files, optionally checked together before any is
  renamed), :func:`write_bytes_atomic`, :func:`write_text_atomic` and
  :func:`write_json_atomic` (one file) also flush the data to disk;
- :func:`replaced_on_success` hands out a temporary path, for writers that want a file name
  (such as matplotlib's ``savefig``).

Folders written whole or not at all: :mod:`pincal.output.folders`.
"""

from __future__ import annotations

import contextlib
import json
import os
import stat
import tempfile
import threading
from collections.abc import Callable, Iterator, Mapping
from pathlib import Path
from typing import Any

from pincal.exceptions import InputError

#: Set by the command line's SIGINT handler. Writers check it before their final rename, so that
#: a Ctrl-C that a dependency caught and swallowed still leaves no replaced output.
INTERRUPTED = threading.Event()


def check_interrupt() -> None:
    """Raise ``KeyboardInterrupt`` if Ctrl-C was pressed (:data:`INTERRUPTED`), even if someone swallowed it."""
    if INTERRUPTED.is_set():
        raise KeyboardInterrupt


def current_umask() -> int:
    """The process's umask (read without changing it)."""
    mask = os.umask(0)
    os.umask(mask)
    return mask


def require_folder(path: Path, where: str | None = None) -> None:
    """Check that the folder ``path`` is to be written in exists.

    Raises:
        InputError: it does not; the message starts with ``where`` (default ``path``).
    """
    if not path.parent.is_dir():
        where = str(path) if where is None else where
        raise InputError(f"{where}: cannot write, the folder {str(path.parent)!r} does not exist")


# ---------------------------------------------------------------------- flushed, permissions kept
def write_files_atomically(files: Mapping[Path, bytes], check: Callable[[dict[Path, Path]], Any] | None = None) -> Any:
    """Write several files whole or not at all: temporary files in their folders, ``check``, then renames.

    Args:
        files: path -> content.
        check: optional ``check({path: temporary path}) -> value`` run before anything is
            renamed (e.g. reload and verify); an exception there leaves no file behind.

    Returns:
        What ``check`` returned (None without one).

    Raises:
        InputError: a file cannot be written.
    """
    staged: dict[Path, Path] = {}
    try:
        for path, content in files.items():
            staged[path] = _stage(path, content)
        value = check(staged) if check is not None else None
        check_interrupt()
        for path, tmp in staged.items():
            os.replace(tmp, path)
        return value
    except OSError as exc:
        raise InputError(f"cannot write {', '.join(map(str, files))}: {exc.strerror or exc}") from exc
    finally:
        for tmp in staged.values():
            with contextlib.suppress(OSError):
                tmp.unlink()


def write_bytes_atomic(data: bytes, path: Path) -> Path:
    """Write one file whole or not at all, flushed to disk, keeping its permissions (as :func:`write_files_atomically`).

    Raises:
        OSError: the file cannot be written (the caller names the file in its own error).
    """
    tmp = _stage(path, data)
    try:
        check_interrupt()
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise
    return path


def _stage(path: Path, content: bytes) -> Path:
    """A temporary file beside ``path`` holding ``content``, flushed to disk, with the mode ``path`` will have.

    That mode is the existing file's, or ``0o666`` minus the umask for a new file (what
    ``open`` would give), not the ``0o600`` of ``mkstemp``. On failure the temporary file is removed.
    """
    mode = _final_mode(path)
    fd, name = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(content)
            f.flush()
            os.fsync(f.fileno())
        os.chmod(name, mode)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(name)
        raise
    return Path(name)


# ---------------------------------------------------------------------- for writers that want a path
def _final_mode(path: Path) -> int:
    """The mode a file written at ``path`` should get: the existing file's, else a new file's."""
    try:
        return stat.S_IMODE(path.stat().st_mode)
    except OSError:
        return 0o666 & ~current_umask()


@contextlib.contextmanager
def replaced_on_success(path: str | Path, *, prefix: str | None = None, suffix: str = ".tmp") -> Iterator[Path]:
    """A new empty temporary file beside ``path``, renamed over it when the ``with`` block ends without error.

    Args:
        path: the destination.
        prefix: of the temporary file's name; default ``.<name>.``.
        suffix: of the temporary file's name (a writer may infer the format from it).

    Yields:
        The temporary file's path; it is removed if the block (or the rename) fails.
    """
    path = Path(path)
    fd, name = tempfile.mkstemp(prefix=f".{path.name}." if prefix is None else prefix, suffix=suffix, dir=path.parent)
    os.close(fd)
    try:
        yield Path(name)
        check_interrupt()
        os.chmod(name, _final_mode(path))
        os.replace(name, path)
    finally:
        if os.path.exists(name):
            os.unlink(name)


def write_text_atomic(text: str, path: str | Path) -> Path:
    """Write UTF-8 text to ``path`` whole or not at all (as :func:`write_bytes_atomic`)."""
    return write_bytes_atomic(text.encode("utf-8"), Path(path))


def write_json_atomic(data: Any, path: str | Path) -> Path:
    """Write JSON to ``path`` whole or not at all (as :func:`write_bytes_atomic`)."""
    return write_text_atomic(json.dumps(data, indent=1, allow_nan=False) + "\n", path)


# ---------------------------------------------------------------------- reading JSON
#: Reports and sidecars larger than this are refused before parsing [bytes].
MAX_JSON_BYTES = 50_000_000


def read_json_file(path: Path, what: str) -> Any:
    """Parse a JSON file pincal wrote; any failure is one ``InputError`` naming the file.

    Refuses what is not a regular file (a FIFO, a device), files over :data:`MAX_JSON_BYTES`,
    invalid UTF-8 or JSON, ``NaN``/``Infinity`` literals and nesting deep enough to exhaust the stack.
    """
    try:
        if not path.is_file():
            raise InputError(f"{path}: no such {what} file")
        if path.stat().st_size > MAX_JSON_BYTES:
            raise InputError(f"{path}: {path.stat().st_size} bytes, larger than any {what} pincal writes")
        text = path.read_text(encoding="utf-8")
        return json.loads(text, parse_constant=_reject_constant)
    except InputError:
        raise
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise InputError(f"{path}: not a JSON {what} ({exc})") from exc
    except RecursionError:
        raise InputError(f"{path}: not a JSON {what} (nested too deeply)") from None


def _reject_constant(name: str) -> Any:
    raise ValueError(f"{name} is not a number pincal writes")

"""Output folders written whole or not at all.

A command that writes several files (``pincal calibrate``, ``pincal demo``) writes them into a
temporary folder next to the destination and renames it into place only when every file is
there: a failure or an interrupt leaves no partial folder, and an existing folder is replaced
only when asked (``force``) and only if it looks like a pincal result (empty, or holding a
``report.json``), so that a mistyped ``--out`` cannot delete unrelated files. Single files
written whole or not at all: :mod:`pincal.files`.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
from collections.abc import Iterable, Iterator
from pathlib import Path

from .exceptions import InputError
from .files import current_umask

#: The file whose presence marks a folder as a pincal result that ``--force`` may replace.
RESULT_MARKER = "report.json"


def check_output_folder(path: str | Path, force: bool = False, inputs: Iterable[str | Path] = ()) -> Path:
    """Check that ``path`` may be written as an output folder; return it as a ``Path``.

    Args:
        path: the destination folder.
        force: allow replacing an existing pincal result folder.
        inputs: files the command reads; none may lie inside ``path`` (replacing the folder
            would delete them).

    Raises:
        InputError: the path is a file, exists without ``force``, is a folder that is not a
            pincal result, or holds one of the inputs.
    """
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise InputError(f"{path}: exists and is not a folder; choose another --out")
    if path.is_dir():
        if not force:
            raise InputError(f"{path}: the output folder exists; use --force to replace it")
        if any(path.iterdir()) and not (path / RESULT_MARKER).is_file():
            raise InputError(f"{path}: not a pincal result folder (no {RESULT_MARKER}); refusing to replace it")
    root = path.resolve()
    for item in inputs:
        resolved = Path(item).resolve()
        if resolved == root or root in resolved.parents:
            raise InputError(f"{item}: the input lies inside the output folder {path}; choose another --out")
    return path


@contextlib.contextmanager
def output_folder(path: str | Path, force: bool = False, inputs: Iterable[str | Path] = ()) -> Iterator[Path]:
    """A temporary folder that becomes ``path`` when the ``with`` block ends without error.

    The temporary folder is created next to ``path`` (same file system, so the final rename
    is atomic). On success an existing ``path`` (allowed by :func:`check_output_folder`) is
    moved aside, the new folder renamed into place, and the old one deleted. On any error,
    the temporary folder is deleted and ``path`` is left as it was.

    Args:
        path: the destination folder; its parent folders are created if needed.
        force: allow replacing an existing pincal result folder.
        inputs: files the command reads (see :func:`check_output_folder`).

    Yields:
        The temporary folder to write into.
    """
    path = check_output_folder(path, force, inputs)
    parent = path.resolve().parent
    try:
        parent.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=f".{path.name}.", suffix=".tmp", dir=parent))
    except OSError as exc:
        raise InputError(f"{path}: cannot create the output folder: {exc.strerror or exc}") from exc
    try:
        yield tmp
        # mkdtemp/mkstemp make 0700/0600: give the folder and its files the usual modes.
        mask = current_umask()
        os.chmod(tmp, 0o777 & ~mask)
        for item in tmp.rglob("*"):
            os.chmod(item, (0o777 if item.is_dir() else 0o666) & ~mask)
        if path.exists():
            old = Path(tempfile.mkdtemp(prefix=f".{path.name}.", suffix=".old", dir=parent))
            os.replace(path, old / path.name)
            try:
                os.replace(tmp, path)
            except BaseException:
                os.replace(old / path.name, path)  # put the previous folder back
                raise
            finally:
                shutil.rmtree(old, ignore_errors=True)
        else:
            os.replace(tmp, path)
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)

"""Writing files whole or not at all, and what an output may replace (one guard for every command).

A rename within one folder is atomic, so a reader sees the old file or the new one, never a
partial one; a failure (or an interrupt) leaves no temporary file behind. The writers keep the
file's permissions (a new file: ``0o666`` minus the umask) and flush the data to disk:
:func:`write_files_atomically` (several files, optionally checked together before any rename),
:func:`write_bytes_atomic`, :func:`write_text_atomic`, :func:`write_json_atomic`, and
:func:`replaced_on_success` (a temporary path, for writers such as matplotlib's ``savefig``).

What an output may replace (:func:`check_output_file`; the folders of
:mod:`pincal.output.folders` use the same :func:`protected_files`): only a regular file (a
symlink is followed, a loop refused), never a device, FIFO, socket or folder, never an input or
what a result folder among the inputs names (its files, the inputs its report records), compared
by inode after symlinks. Every writer checks the destination again just before its rename.

Several files written together (a URDF and its sidecar) are one unit: between their renames a
journal ``.<name>.pincal-journal`` beside each lists them, and the next command that writes or
reads one of them completes the renames of a killed run (:func:`complete_interrupted_writes`).
"""

from __future__ import annotations

import contextlib
import json
import os
import stat
import tempfile
import threading
from collections.abc import Callable, Iterable, Iterator, Mapping
from pathlib import Path
from typing import Any

from pincal.exceptions import InputError
from pincal.json_files import MAX_JSON_BYTES, read_json_file  # noqa: F401 (importable from here too)

#: Set by the command line's SIGINT handler. Writers check it before their final rename, so that
#: a Ctrl-C that a dependency caught and swallowed still leaves no replaced output.
INTERRUPTED = threading.Event()

#: The file whose presence marks a folder as a pincal result that ``--force`` may replace.
RESULT_MARKER = "report.json"
#: Suffix of the journal of several files renamed together (``.<name>.pincal-journal``).
JOURNAL_SUFFIX = ".pincal-journal"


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


def pid_alive(pid: int) -> bool:
    """Whether a process ``pid`` exists (one of another user counts)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


# ---------------------------------------------------------------------- what an output may replace
def resolved(path: str | os.PathLike[str], option: str = "--out") -> Path:
    """``path`` with every symlink followed; a symlink loop is an ``InputError`` naming ``option``."""
    try:
        return Path(path).resolve()
    except (RuntimeError, OSError) as exc:  # Python 3.11 raises RuntimeError on a loop
        raise InputError(f"{option} {path}: a symlink loop, or a path that cannot be resolved ({exc})") from None


_KINDS: tuple[tuple[Callable[[int], bool], str], ...] = ((stat.S_ISREG, "file"), (stat.S_ISDIR, "folder"))
_KINDS += ((stat.S_ISFIFO, "FIFO"), (stat.S_ISSOCK, "socket"), (stat.S_ISCHR, "character device"))
_KINDS += ((stat.S_ISBLK, "block device"),)


def file_kind(path: Path) -> str | None:
    """What ``path`` is, symlinks followed: None (absent), ``"file"``, ``"folder"``, ``"FIFO"``, a device, a socket."""
    try:
        mode = os.stat(path).st_mode
    except FileNotFoundError:
        return None
    except OSError as exc:
        raise InputError(f"{path}: cannot be examined ({exc.strerror or exc})") from None
    return next((kind for test, kind in _KINDS if test(mode)), "special file")


def same_file(a: Path, b: Path) -> bool:
    """Whether ``a`` and ``b`` are one file: the same inode when both exist (hard links, bind mounts), else one path."""
    try:
        sa, sb = os.stat(a), os.stat(b)
    except OSError:
        return a == b
    return (sa.st_dev, sa.st_ino) == (sb.st_dev, sb.st_ino)


def protected_files(inputs: Iterable[str | os.PathLike[str] | None]) -> list[tuple[str, Path]]:
    """What no output may replace: each input, and what a result folder (or report) among them names.

    ``(name, resolved path)`` pairs. For a result folder: its files and its report's recorded
    inputs. A report's recorded inputs are its ``inputs`` list, ``robot.urdf`` and the files of
    ``data.identification_source``/``validation_source`` (relative ones resolved from the
    current folder and from the result folder's parent).
    """
    out: list[tuple[str, Path]] = []
    for item in inputs:
        if item is None:
            continue
        path = resolved(item, "input")
        out.append((str(item), path))
        report = path / RESULT_MARKER if path.is_dir() else path
        if report.name == RESULT_MARKER and report.is_file():
            out += [(f"{name} (named by {report})", named) for name, named in _report_names(report)]
    return out


def _report_names(report: Path) -> list[tuple[str, Path]]:
    """The files a report names: its result folder's files, the inputs it records (see :func:`protected_files`)."""
    try:
        data = read_json_file(report, "report")
    except InputError:
        return []
    data = data if isinstance(data, dict) else {}
    robot, sources, files = ({} if not isinstance(data.get(k), dict) else data[k] for k in ("robot", "data", "files"))
    names: list[Any] = [RESULT_MARKER, robot.get("urdf_copy")]
    for value in files.values():
        names += value if isinstance(value, list) else [value]
    out = [(name, report.parent / name) for name in names if isinstance(name, str)]
    inputs = data.get("inputs")
    recorded = [*(inputs if isinstance(inputs, list) else []), robot.get("urdf")]
    for key in ("identification_source", "validation_source"):
        text = sources.get(key)
        if isinstance(text, str):  # "PATH" or "simulated, read from PATH: description"
            text = text.removeprefix("simulated, read from ")
            recorded += [text, text.split(": ", 1)[0]]
    for name in recorded:
        if isinstance(name, str) and name and "\x00" not in name:
            for base in (Path.cwd(), report.parent.parent):
                with contextlib.suppress(InputError):
                    out.append((name, resolved(base / name, "input")))
    return out


def check_output_file(
    path: str | os.PathLike[str],
    force: bool = False,
    inputs: Iterable[str | os.PathLike[str] | None] = (),
    option: str = "--out",
) -> Path:
    """Check that the single file ``path`` may be written (the guard of every command); return it as a ``Path``.

    Refused even with ``force``: anything but a regular file (a folder, a device, a FIFO, a
    socket, a symlink loop), one of :func:`protected_files` of ``inputs`` (same inode after
    symlinks) or a file inside one of them, a file that a result folder's ``report.json`` beside
    it names (or the report). Without ``force``, an existing file. A journal of an interrupted
    write of ``path`` is completed first (:func:`complete_interrupted_writes`).

    Raises:
        InputError: naming ``option`` and what is wrong.
    """
    path = Path(path)
    target = resolved(path, option)
    kind = file_kind(target)
    if kind not in (None, "file"):
        what = "a folder; give a file name" if kind == "folder" else f"a {kind}, not a regular file"
        raise InputError(f"{option} {path}: is {what}; it was left as it is")
    for name, given in protected_files(inputs):
        if same_file(target, given) or given in target.parents:
            raise InputError(f"{option} {path}: would replace the input {name}; choose another file")
    if os.path.lexists(path) and target in {p for _, p in _report_names(target.parent / RESULT_MARKER)}:
        raise InputError(f"{option} {path}: is a file of the result folder {target.parent}; choose another file")
    if not target.parent.is_dir():
        raise InputError(f"{option} {path}: the folder {str(path.parent)!r} does not exist")
    complete_interrupted_writes(target)
    if file_kind(target) is not None and not force:
        hint = "use --force" if option.startswith("--") else "pass overwrite=True"
        raise InputError(f"{option} {path}: exists; {hint} to replace it")
    return path


def destination(path: str | os.PathLike[str]) -> Path:
    """The file a writer replaces for ``path`` (a symlink's target), checked just before the rename.

    Raises:
        InputError: it exists and is not a regular file (a folder, a device, a FIFO, a socket).
    """
    target = resolved(path, "output")
    kind = file_kind(target)
    if kind not in (None, "file"):
        raise InputError(f"{path}: is a {kind}, not a regular file; it was left as it is")
    return target


# ---------------------------------------------------------------------- flushed, permissions kept
def write_files_atomically(files: Mapping[Path, bytes], check: Callable[[dict[Path, Path]], Any] | None = None) -> Any:
    """Write several files whole or not at all: temporary files in their folders, ``check``, then renames.

    With more than one file, a journal beside each destination lists the renames while they
    run, so that a run killed between two renames is completed by the next one
    (:func:`complete_interrupted_writes`).

    Args:
        files: path -> content.
        check: optional ``check({path: temporary path}) -> value`` run before anything is
            renamed (e.g. reload and verify); an exception there leaves no file behind.

    Returns:
        What ``check`` returned (None without one).

    Raises:
        InputError: a file cannot be written, or a destination is not a regular file.
    """
    targets = {path: destination(path) for path in files}
    for target in targets.values():
        complete_interrupted_writes(target)
    staged: dict[Path, Path] = {}
    journals: list[Path] = []
    try:
        for path, content in files.items():
            staged[path] = _stage(targets[path], content)
        value = check(staged) if check is not None else None
        check_interrupt()
        renames = [(staged[path], targets[path]) for path in files]
        if len(renames) > 1:
            journals = _write_journals(renames)
        for tmp, target in renames:
            destination(target)
            os.replace(tmp, target)
        for journal in journals:
            journal.unlink()
        return value
    except OSError as exc:
        raise InputError(f"cannot write {', '.join(map(str, files))}: {exc.strerror or exc}") from exc
    finally:
        if not journals or not any(j.exists() for j in journals):  # a journal left: its renames are still due
            for tmp in staged.values():
                with contextlib.suppress(OSError):
                    tmp.unlink()


def write_bytes_atomic(data: bytes, path: Path) -> Path:
    """Write one file whole or not at all, flushed to disk, keeping its permissions (as :func:`write_files_atomically`).

    Raises:
        OSError: the file cannot be written (the caller names the file in its own error).
        InputError: ``path`` exists and is not a regular file.
    """
    target = destination(path)
    tmp = _stage(target, data)
    try:
        check_interrupt()
        destination(target)
        os.replace(tmp, target)
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise
    return path


def _temporary_prefix(path: Path) -> str:
    """``.<name>.<pid>.``: temporary files of a process, removed by a later run once it is gone."""
    return f".{path.name}.{os.getpid()}."


def _stage(path: Path, content: bytes) -> Path:
    """A temporary file beside ``path`` holding ``content``, flushed to disk, with the mode ``path`` will have.

    That mode is the existing file's, or ``0o666`` minus the umask for a new file (what
    ``open`` would give), not the ``0o600`` of ``mkstemp``. On failure the temporary file is removed.
    """
    mode = _final_mode(path)
    fd, name = tempfile.mkstemp(dir=path.parent, prefix=_temporary_prefix(path), suffix=".tmp")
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


# ---------------------------------------------------------------------- journals of several files
def _journal_of(path: Path) -> Path:
    return path.parent / f".{path.name}{JOURNAL_SUFFIX}"


def _write_journals(renames: list[tuple[Path, Path]]) -> list[Path]:
    """Write, beside each destination, the journal of ``renames`` (flushed, folder too); returns them."""
    text = json.dumps({"pid": os.getpid(), "renames": [[str(tmp), str(dst)] for tmp, dst in renames]})
    journals = []
    for _, target in renames:
        journal = _journal_of(target)
        os.replace(_stage(journal, text.encode("utf-8")), journal)
        journals.append(journal)
        with contextlib.suppress(OSError):  # the renames' order reaches the disk before the renames
            fd = os.open(target.parent, os.O_RDONLY)
            os.fsync(fd)
            os.close(fd)
    return journals


def complete_interrupted_writes(path: str | os.PathLike[str]) -> list[Path]:
    """Finish what a killed pincal run left for ``path``: its journal's renames; then its temporary files.

    The journals are written once every new file is whole on disk, all of them before the first
    rename. So with every journal of the set present, completing the renames gives the new set
    of files; with one missing, no rename had started and the temporary files are removed
    (the old set stays). A journal of a process still running is left alone.

    Returns:
        The files renamed into place (empty if nothing was interrupted).
    """
    path = Path(path)
    journal = _journal_of(path)
    done = []
    try:
        entry = json.loads(journal.read_text(encoding="utf-8"))
        pid, renames = int(entry["pid"]), [(Path(a), Path(b)) for a, b in entry["renames"]]
    except FileNotFoundError:
        pid, renames = os.getpid(), []
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise InputError(f"{journal}: the journal of an interrupted pincal write is unreadable ({exc})") from None
    if renames and not (pid != os.getpid() and pid_alive(pid)):
        complete = all(_journal_of(target).is_file() for _, target in renames)
        for tmp, target in renames:
            if tmp.is_file():
                if complete:
                    os.replace(tmp, target)
                    done.append(target)
                else:
                    tmp.unlink()
        for _, target in renames:
            with contextlib.suppress(FileNotFoundError):
                _journal_of(target).unlink()
    _remove_dead_temporaries(path)
    _remove_dead_temporaries(journal)
    return done


def _remove_dead_temporaries(path: Path) -> None:
    """Remove the temporary files ``.<name>.<pid>.*.tmp`` beside ``path`` of processes that are gone."""
    prefix = f".{path.name}."
    with contextlib.suppress(OSError):
        for item in path.parent.iterdir():
            if dead_temporary(item.name, prefix, (".tmp",)) and item.is_file() and not item.is_symlink():
                with contextlib.suppress(OSError):
                    item.unlink()


def dead_temporary(name: str, prefix: str, suffixes: tuple[str, ...]) -> bool:
    """Whether ``name`` is ``<prefix><pid>.<random><suffix>`` of a process that is gone (not this one)."""
    parts = name[len(prefix) :].split(".") if name.startswith(prefix) else []
    if len(parts) != 3 or f".{parts[2]}" not in suffixes or not parts[0].isdigit():
        return False
    return int(parts[0]) != os.getpid() and not pid_alive(int(parts[0]))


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
        path: the destination (a regular file or absent; a symlink's target is replaced).
        prefix: of the temporary file's name; default ``.<name>.<pid>.``.
        suffix: of the temporary file's name (a writer may infer the format from it).

    Yields:
        The temporary file's path; it is removed if the block (or the rename) fails.
    """
    target = destination(path)
    fd, name = tempfile.mkstemp(
        prefix=_temporary_prefix(target) if prefix is None else prefix, suffix=suffix, dir=target.parent
    )
    os.close(fd)
    try:
        yield Path(name)
        check_interrupt()
        os.chmod(name, _final_mode(target))
        destination(target)
        os.replace(name, target)
    finally:
        if os.path.exists(name):
            os.unlink(name)


def write_text_atomic(text: str, path: str | Path) -> Path:
    """Write UTF-8 text to ``path`` whole or not at all (as :func:`write_bytes_atomic`)."""
    return write_bytes_atomic(text.encode("utf-8"), Path(path))


def write_json_atomic(data: Any, path: str | Path) -> Path:
    """Write JSON to ``path`` whole or not at all (as :func:`write_bytes_atomic`)."""
    return write_text_atomic(json.dumps(data, indent=1, allow_nan=False) + "\n", path)

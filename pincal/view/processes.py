"""Independent figures drawn side by side: the drawing jobs split over forked processes.

A result folder's figures do not depend on each other, and drawing them (matplotlib's Agg
renderer, mostly text) is most of a ``pincal demo``'s time. :func:`draw_in_processes` runs the
jobs in up to :data:`PLOT_PROCESSES` forked children, each drawing its share and writing its
files, and returns the files in the jobs' order. A fork inherits everything computed so far (the
result, the errors, the imported matplotlib), so nothing is sent to the children but their
share's index; each sends back the paths it wrote, or its traceback, which the parent raises.

The jobs run in this process, one after the other, where forking is not safe or not worth it:
one job, one core, a platform without ``fork`` (macOS and Windows spawn), or another thread
running (a fork copies only the calling thread; a lock another thread held would stay locked).
"""

from __future__ import annotations

import multiprocessing
import os
import sys
import threading
import traceback
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from pincal.exceptions import InputError

#: Processes drawing at once (default: the cores, at most 2); ``PINCAL_PLOT_PROCESSES=1`` draws
#: every figure in the calling process.
PLOT_PROCESSES_VARIABLE = "PINCAL_PLOT_PROCESSES"

#: A drawing job: draws and writes its figures, returns their files.
Job = Callable[[], list[Path]]


class DrawingError(RuntimeError):
    """A figure failed in a drawing process (the message holds that process's traceback).

    Like the exception the same figure raises when drawn in the calling process, it is a fault,
    not bad input: the command ends with its traceback, and the result folder is not written.
    """


def plot_processes() -> int:
    """The processes :func:`draw_in_processes` may use: ``PINCAL_PLOT_PROCESSES`` if set, else min(cores, 2).

    Raises:
        InputError: the variable is set to something other than a positive integer.
    """
    text = os.environ.get(PLOT_PROCESSES_VARIABLE)
    if text is None:
        return max(1, min(os.cpu_count() or 1, 2))
    if not text.strip().isdigit() or int(text) < 1:
        raise InputError(f"{PLOT_PROCESSES_VARIABLE}={text!r}: expected a positive integer")
    return int(text)


def can_fork() -> bool:
    """Forking is safe here: Linux (``fork`` start method) and no other Python thread running."""
    return (
        sys.platform.startswith("linux")
        and "fork" in multiprocessing.get_all_start_methods()
        and threading.active_count() == 1
    )


def draw_in_processes(jobs: Sequence[Job], processes: int | None = None) -> list[Path]:
    """Run the drawing jobs, split round-robin over forked processes; their files in the jobs' order.

    Args:
        jobs: the drawing jobs (each writes its own files).
        processes: at most this many processes (default :func:`plot_processes`); 1, or a
            platform where forking is unsafe (:func:`can_fork`), runs them here in turn.

    Raises:
        DrawingError: a job raised in a drawing process (its traceback in the message), or the
            process died without a word.
        KeyboardInterrupt: a drawing process was interrupted (as the calling process would be).
    """
    n = min(processes if processes is not None else plot_processes(), len(jobs))
    if n <= 1 or not can_fork():
        return [path for job in jobs for path in job()]
    context = multiprocessing.get_context("fork")
    shares = [list(range(k, len(jobs), n)) for k in range(n)]
    running = []
    for share in shares:
        receive, send = context.Pipe(duplex=False)
        child = context.Process(target=_draw_share, args=(jobs, share, send), daemon=True)
        child.start()
        send.close()
        running.append((child, receive))
    written: dict[int, list[Path]] = {}
    failures, interrupted = [], False
    for child, receive in running:
        try:
            status, payload = receive.recv()
        except EOFError:
            status, payload = "error", "the drawing process ended without a result"
        receive.close()
        child.join()
        if status == "ok":
            written.update({k: [Path(p) for p in paths] for k, paths in payload.items()})
        elif status == "interrupted":
            interrupted = True
        else:
            failures.append(str(payload))
    if interrupted:
        raise KeyboardInterrupt
    if failures:
        raise DrawingError("a figure could not be drawn:\n" + "\n".join(failures))
    return [path for k in range(len(jobs)) for path in written[k]]


def one_figure(draw: Callable[..., Path], *args: object) -> list[Path]:
    """The body of a job that draws one figure: ``draw(*args)``'s file, as a list."""
    return [draw(*args)]


def _draw_share(jobs: Sequence[Job], share: list[int], send: Any) -> None:
    """In a drawing process: run this share's jobs and send back their files (or the traceback)."""
    try:
        send.send(("ok", {k: [str(p) for p in jobs[k]()] for k in share}))
    except KeyboardInterrupt:  # Ctrl-C (the whole process group gets it) or the interrupt flag, inherited
        send.send(("interrupted", ""))
    except BaseException:  # everything else is reported to the parent, which raises it
        send.send(("error", traceback.format_exc()))
    finally:
        send.close()

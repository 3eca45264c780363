"""Regenerate the measured blocks of docs/benchmarks.md and README.md: each is what its script prints now.

A page holds generated blocks between two HTML comments (invisible in the rendered page)::

    <!-- generated: python scripts/benchmark.py --repeats 5 -->

    Printed by `python scripts/benchmark.py --repeats 5` on 2025-06-01 21:05 UTC, 2 cores (AMD EPYC), ...

    ```text
    (the command's standard output, verbatim)
    ```

    <!-- end generated -->

The marker may also span lines, one command a line (their outputs follow each other in one block)::

    <!-- generated:
    python scripts/reproduce_paper.py --summary
    python scripts/benchmark_stress.py --summary
    -->

For every block this runs its command(s) from the repository root with this interpreter
(``python`` stands for ``sys.executable``; no shell), and replaces the block's content by a
header line (the command, the date, this machine: cores, CPU model, Python and numpy versions,
the 1-minute load average before and after, the command's wall time) and the standard output in
a ```text fence (trailing blanks of each line dropped). An argument naming a path outside the
repository (the real data, e.g. ``../shared/data/irb120``) must exist: if it does not, the block
keeps its old content and the tool says so (not a failure). A command that fails leaves the old
block; the tool goes on with the others and exits 1 naming it. Each page is rewritten whole
(a temporary file renamed over it) after each block, re-read first so that edits made meanwhile
stay; an interrupted run loses only the block it was running.

``--check`` runs nothing: it exits 1 if a marker is malformed or a command is not
``python scripts/NAME.py ...`` with that script present (absent data folders are only reported).

Usage: python scripts/update_benchmarks.py [PAGE ...] [--only PATTERN] [--list] [--check] [--max-load L]
(default pages: docs/benchmarks.md and README.md; ``--only``: blocks whose command matches the
regular expression; ``--max-load L``: before each command wait, up to ``--wait`` seconds, for the
1-minute load average to fall below L, else keep the block and count it as failed).
"""

from __future__ import annotations

import argparse
import datetime
import os
import platform
import re
import shlex
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PAGES = (ROOT / "docs" / "benchmarks.md", ROOT / "README.md")
START = re.compile(r"<!-- generated:(.*?)(-->)?\s*")
END = "<!-- end generated -->"
FENCE = re.compile(r"(`{3,}|~{3,})")


class MarkerError(ValueError):
    """A page whose generated-block markers do not pair up, or a block without a command."""


@dataclass(frozen=True)
class Block:
    """A generated block: its commands and where its content lies (line indices, end exclusive)."""

    page: Path
    commands: tuple[str, ...]
    start: int  # the line after the opening marker
    end: int  # the line of the closing marker

    @property
    def label(self) -> str:
        """The block's commands, joined for messages."""
        return " ; ".join(self.commands)

    def where(self, first_line: int) -> str:
        """``page:line`` of the opening marker."""
        try:
            name = self.page.relative_to(ROOT)
        except ValueError:
            name = self.page
        return f"{name}:{first_line + 1}"


def parse_blocks(page: Path, lines: list[str]) -> list[tuple[int, Block]]:
    """The page's generated blocks with the index of their opening line; markers inside code fences are text.

    Raises:
        MarkerError: an opening marker inside a block, a closing one outside, an unclosed block
            or marker, or a block without a command.
    """
    blocks: list[tuple[int, Block]] = []
    fence: str | None = None
    opened: int | None = None
    commands: list[str] = []
    k = 0
    while k < len(lines):
        line = lines[k].strip()
        match = FENCE.match(line)
        if fence is not None:
            if match and line.startswith(fence) and set(line) == {fence[0]}:
                fence = None
        elif match:
            fence = match.group(1)
        elif START.fullmatch(line):
            if opened is not None:
                raise MarkerError(f"{page}:{k + 1}: a generated block opens inside the one of line {opened + 1}")
            opened, commands, first = k, [], START.fullmatch(line)
            assert first is not None
            text, closed = first.group(1).strip(), first.group(2) is not None
            if text:
                commands.append(text)
            while not closed:
                k += 1
                if k == len(lines):
                    raise MarkerError(f"{page}:{opened + 1}: the generated marker is never closed by '-->'")
                text = lines[k].strip()
                closed = text.endswith("-->")
                text = text.removesuffix("-->").strip()
                if text:
                    commands.append(text)
            if not commands:
                raise MarkerError(f"{page}:{opened + 1}: a generated block without a command")
            blocks.append((opened, Block(page, tuple(commands), k + 1, -1)))
        elif line == END:
            if opened is None:
                raise MarkerError(f"{page}:{k + 1}: '{END}' without a generated block open")
            first_line, block = blocks[-1]
            blocks[-1] = (first_line, Block(page, block.commands, block.start, k))
            opened = None
        k += 1
    if opened is not None:
        raise MarkerError(f"{page}:{opened + 1}: the generated block is never closed by '{END}'")
    return blocks


@dataclass(frozen=True)
class Command:
    """One command of a block, split: the script (or ``-c``/``-m`` form) and its arguments."""

    text: str
    argv: tuple[str, ...]  # after "python"

    @classmethod
    def parse(cls, text: str) -> Command:
        """Split ``python ...`` (shell quoting, no shell features).

        Raises:
            MarkerError: not a ``python`` command.
        """
        try:
            words = shlex.split(text)
        except ValueError as error:
            raise MarkerError(f"{text!r}: {error}") from None
        if not words or words[0] != "python" or len(words) < 2:
            raise MarkerError(f"{text!r}: expected 'python scripts/NAME.py [ARGS]'")
        return cls(text, tuple(words[1:]))

    @property
    def script(self) -> Path | None:
        """The script run (``scripts/NAME.py`` from the repository root), None for ``-c``/``-m``."""
        if self.argv[0].startswith("-"):
            return None
        return ROOT / self.argv[0]

    def problem(self) -> str | None:
        """Why ``--check`` refuses this command (None: it is a script of scripts/ that exists)."""
        script = self.script
        if script is None or script.parent != ROOT / "scripts" or script.suffix != ".py":
            return f"{self.text!r}: not 'python scripts/NAME.py [ARGS]'"
        if not script.is_file():
            return f"{self.text!r}: {script.relative_to(ROOT)} does not exist"
        return None

    def absent_inputs(self) -> list[str]:
        """Arguments naming a path outside the repository that does not exist (the real data)."""
        absent = []
        for word in self.argv[1:]:
            value = word.split("=", 1)[1] if word.startswith("--") and "=" in word else word
            if value.startswith("-") or "/" not in value:
                continue
            path = (ROOT / value).resolve()
            if not path.is_relative_to(ROOT.resolve()) and not path.exists():
                absent.append(value)
        return absent


def cpu_model() -> str:
    """The CPU's model name from /proc/cpuinfo (else what platform says)."""
    try:
        for line in Path("/proc/cpuinfo").read_text(encoding="utf-8").splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine() or "unknown CPU"


def numpy_version() -> str:
    """The numpy version of this interpreter (the one the commands run with)."""
    try:
        import numpy
    except ImportError:
        return "none"
    return numpy.__version__


def header(commands: tuple[str, ...], load_before: float, load_after: float, wall_s: float) -> str:
    """The line above a generated block's output: what ran, when, on what, at what load, how long."""
    what = f"`{commands[0]}`" if len(commands) == 1 else "the commands in this block's marker, in turn"
    date = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    return (
        f"Printed by {what} on {date}: {os.cpu_count()} cores ({cpu_model()}), Python {platform.python_version()}, "
        f"numpy {numpy_version()}; load average {load_before:.2f} before, {load_after:.2f} after; {wall_s:.1f} s."
    )


def fenced(output: str) -> list[str]:
    """The output in a ```text fence, each line's trailing blanks dropped (a longer fence if it holds ```)."""
    lines = [line.rstrip() for line in output.rstrip("\n").splitlines()]
    longest = max((len(m) for line in lines for m in re.findall(r"`{3,}", line)), default=0)
    fence = "`" * max(3, longest + 1)
    return [f"{fence}text", *lines, fence]


class CommandFailed(RuntimeError):
    """A block's command exited non-zero (its message: the exit status and the end of its stderr)."""


def run(command: Command, timeout_s: float | None) -> str:
    """The command's standard output, run from the repository root with this interpreter.

    Raises:
        CommandFailed: a non-zero exit or a timeout.
    """
    try:
        done = subprocess.run(
            [sys.executable, *command.argv], cwd=ROOT, capture_output=True, text=True, timeout=timeout_s
        )
    except subprocess.TimeoutExpired:
        raise CommandFailed(f"{command.text!r} took more than {timeout_s:g} s") from None
    if done.returncode != 0:
        tail = "\n    ".join(done.stderr.strip().splitlines()[-5:])
        raise CommandFailed(f"{command.text!r} exited {done.returncode}:\n    {tail}")
    return done.stdout


def replace_block(page: Path, index: int, commands: tuple[str, ...], content: list[str]) -> None:
    """Write ``content`` as the page's ``index``-th generated block, the page re-read and rewritten whole.

    The text goes to a temporary file next to the page, renamed over it: the page is either
    the old one or the new one, never a part.

    Raises:
        CommandFailed: that block no longer runs ``commands`` (the page changed meanwhile).
    """
    text = page.read_text(encoding="utf-8")
    lines = text.splitlines()
    blocks = parse_blocks(page, lines)
    if index >= len(blocks) or blocks[index][1].commands != commands:
        raise CommandFailed(f"{page}: its generated blocks changed during the run; run again")
    _, block = blocks[index]
    new = [*lines[: block.start], "", *content, "", *lines[block.end :]]
    out = "\n".join(new) + ("\n" if text.endswith("\n") else "")
    handle, name = tempfile.mkstemp(dir=page.parent, prefix=f".{page.name}.", suffix=".tmp")
    try:
        with os.fdopen(handle, "w", encoding="utf-8") as stream:
            stream.write(out)
        os.chmod(name, page.stat().st_mode & 0o777)
        os.replace(name, page)
    except BaseException:
        Path(name).unlink(missing_ok=True)
        raise


def wait_for_load(limit: float | None, wait_s: float) -> float | None:
    """The 1-minute load average once below ``limit`` (polled every 5 s up to ``wait_s``); None if it stays above."""
    load = os.getloadavg()[0]
    if limit is None:
        return load
    deadline = time.monotonic() + wait_s
    while load >= limit and time.monotonic() < deadline:
        time.sleep(min(5.0, max(deadline - time.monotonic(), 0.0)))
        load = os.getloadavg()[0]
    return load if load < limit else None


def regenerate(
    page: Path, pattern: re.Pattern[str] | None, max_load: float | None, wait_s: float, timeout_s: float | None
) -> tuple[list[str], list[str]]:
    """Regenerate the page's blocks that match; returns the messages of kept and of failed blocks."""
    kept, failed = [], []
    blocks = parse_blocks(page, page.read_text(encoding="utf-8").splitlines())
    for index, (first_line, block) in enumerate(blocks):
        where = block.where(first_line)
        if pattern is not None and not any(pattern.search(c) for c in block.commands):
            continue
        commands = [Command.parse(c) for c in block.commands]
        absent = [path for c in commands for path in c.absent_inputs()]
        if absent:
            kept.append(f"{where}: kept, {', '.join(absent)} absent ({block.label})")
            print(kept[-1], flush=True)
            continue
        print(f"{where}: {block.label} ...", flush=True)
        outputs, loads, wall = [], [], 0.0
        try:
            for command in commands:
                load = wait_for_load(max_load, wait_s)
                if load is None:
                    raise CommandFailed(f"the load average stayed at {os.getloadavg()[0]:.2f}, not below {max_load}")
                loads.append(load)
                start = time.perf_counter()
                outputs.append(run(command, timeout_s))
                wall += time.perf_counter() - start
            output = "\n".join(out.rstrip("\n") for out in outputs)
            content = [header(block.commands, loads[0], os.getloadavg()[0], wall), "", *fenced(output)]
            replace_block(page, index, block.commands, content)
        except CommandFailed as error:
            failed.append(f"{where}: kept the old block: {error}")
            print(failed[-1], file=sys.stderr, flush=True)
            continue
        print(f"{where}: regenerated in {wall:.1f} s (load average before {loads[0]:.2f})", flush=True)
    return kept, failed


def check(pages: list[Path]) -> list[str]:
    """What ``--check`` finds wrong: malformed markers, commands that are not existing scripts of scripts/."""
    problems = []
    for page in pages:
        try:
            blocks = parse_blocks(page, page.read_text(encoding="utf-8").splitlines())
        except MarkerError as error:
            problems.append(str(error))
            continue
        for first_line, block in blocks:
            for text in block.commands:
                try:
                    problem = Command.parse(text).problem()
                except MarkerError as error:
                    problem = str(error)
                if problem is not None:
                    problems.append(f"{block.where(first_line)}: {problem}")
    return problems


def listing(pages: list[Path]) -> list[str]:
    """One line per block: where, its commands, and the data it lacks on this machine."""
    lines = []
    for page in pages:
        for first_line, block in parse_blocks(page, page.read_text(encoding="utf-8").splitlines()):
            absent = [p for c in block.commands for p in Command.parse(c).absent_inputs()]
            note = f"  (absent here: {', '.join(absent)})" if absent else ""
            lines.append(f"{block.where(first_line)}: {block.label}{note}")
    return lines


def main(argv: list[str] | None = None) -> int:
    """Regenerate, list or check the pages' generated blocks; the exit status (0: all went well)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("pages", nargs="*", type=Path, help="pages to update (default: docs/benchmarks.md, README.md)")
    parser.add_argument("--only", metavar="PATTERN", help="only the blocks with a command matching this regex")
    parser.add_argument("--list", action="store_true", help="list the blocks and their commands; run nothing")
    parser.add_argument("--check", action="store_true", help="check the markers and that every script exists")
    parser.add_argument("--max-load", type=float, help="run a command only once the 1-minute load is below this")
    parser.add_argument("--wait", type=float, default=600.0, help="with --max-load: seconds to wait (default: 600)")
    parser.add_argument("--timeout", type=float, default=3600.0, help="seconds per command (default: 3600)")
    args = parser.parse_args(argv)
    pages = [p.resolve() for p in args.pages] or list(PAGES)
    missing = [str(p) for p in pages if not p.is_file()]
    if missing:
        print(f"update_benchmarks: no such page: {', '.join(missing)}", file=sys.stderr)
        return 2
    if args.check:
        problems = check(pages)
        for problem in problems:
            print(problem, file=sys.stderr)
        if not problems:
            print("every generated block is well formed and runs a script of scripts/ that exists")
        return 1 if problems else 0
    try:
        if args.list:
            print("\n".join(listing(pages)))
            return 0
        pattern = re.compile(args.only) if args.only else None
        kept, failed = [], []
        for page in pages:
            k, f = regenerate(page, pattern, args.max_load, args.wait, args.timeout)
            kept += k
            failed += f
    except MarkerError as error:
        print(f"update_benchmarks: {error}", file=sys.stderr)
        return 1
    if kept:
        print(f"{len(kept)} block(s) kept: their data are absent on this machine")
    if failed:
        print(f"{len(failed)} block(s) failed and kept their old content:", file=sys.stderr)
        for message in failed:
            print(f"  {message}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())

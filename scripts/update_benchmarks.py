"""Regenerate the measured blocks of docs/benchmarks.md and README.md: each is what its script prints now.

A page holds generated blocks between two HTML comments (invisible in the rendered page)::

    <!-- generated: python scripts/benchmark.py --repeats 5 -->

    Printed by `python scripts/benchmark.py --repeats 5` on 2025-06-01 21:05 UTC: 2 cores (AMD EPYC), ...

    ```text
    (the command's standard output, verbatim)
    ```

    <!-- end generated -->

The marker may also span lines, one command a line (their outputs follow each other in one block)::

    <!-- generated:
    python scripts/reproduce_paper.py --summary
    python scripts/benchmark_stress.py --summary
    -->

A command is ``python scripts/NAME.py [ARGS]`` (shell quoting, no shell features) naming a
script of the repository's scripts/. Markers inside code fences are text, not markers.

For every block this runs its command(s) from the repository root with this interpreter
(``python`` stands for ``sys.executable``) and replaces the block's content by a header line
(the commands, the date, this machine: cores, CPU model, Python and numpy versions, the 1-minute
load average before and after, the commands' wall time) and their standard output in a ```text
fence (trailing blanks of each line dropped; the repository's absolute path written ``.``, since
a page must not depend on where it was checked out). An argument naming a path outside the repository
(the real data, e.g. ``../shared/data/irb120``) must exist: if it does not, the block keeps its
old content and the tool says so (not a failure). A command that fails leaves the old block; the
tool goes on with the others and exits 1 naming it. The rest of the page is kept byte for byte.
Each page is rewritten whole (a temporary file renamed over it) after each block, re-read first
so that edits made meanwhile stay; an interrupted run loses only the block it was running.

``--check`` runs nothing: it exits 1 if a marker is malformed or a command is not
``python scripts/NAME.py ...`` with that script present (absent data folders are only listed
by ``--list``).

Usage: python scripts/update_benchmarks.py [PAGE ...] [--only PATTERN] [--list] [--check] [--max-load L]
(default pages: docs/benchmarks.md and README.md; ``--only``: blocks with a command matching the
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
PAGES = ("docs/benchmarks.md", "README.md")
START = re.compile(r"<!-- generated:(.*?)(-->)?")
END = "<!-- end generated -->"
FENCE = re.compile(r"`{3,}|~{3,}")


class MarkerError(ValueError):
    """A malformed generated-block marker; the message names the page and line."""


@dataclass(frozen=True)
class Command:
    """One command of a block: its text as the marker gives it, and the words after ``python``."""

    text: str
    argv: tuple[str, ...]

    @classmethod
    def parse(cls, text: str) -> Command:
        """Split ``python ARGS`` (shell quoting, no shell features).

        Raises:
            ValueError: not ``python`` followed by at least one word, or unbalanced quotes.
        """
        words = shlex.split(text)
        if len(words) < 2 or words[0] != "python":
            raise ValueError(f"{text!r}: expected 'python scripts/NAME.py [ARGS]'")
        return cls(text, tuple(words[1:]))

    def problem(self, root: Path) -> str | None:
        """Why this command is refused (None: it runs a script of ``root``/scripts/ that exists)."""
        script = root / self.argv[0]
        if self.argv[0].startswith("-") or script.parent != root / "scripts" or script.suffix != ".py":
            return f"{self.text!r}: not 'python scripts/NAME.py [ARGS]'"
        if not script.is_file():
            return f"{self.text!r}: {self.argv[0]} does not exist"
        return None

    def absent_inputs(self, root: Path) -> list[str]:
        """Arguments naming a path outside ``root`` that does not exist (the real data)."""
        absent = []
        for word in self.argv[1:]:
            value = word.split("=", 1)[1] if word.startswith("--") and "=" in word else word
            if value.startswith("-") or "/" not in value:
                continue
            path = (root / value).resolve()
            if not path.is_relative_to(root.resolve()) and not path.exists():
                absent.append(value)
        return absent


@dataclass(frozen=True)
class Block:
    """A generated block of a page: its commands and where its content lies."""

    page: Path
    line: int  # the opening marker's line number (1-based)
    commands: tuple[Command, ...]
    start: int  # index of the first line after the opening marker
    end: int  # index of the closing marker's line

    @property
    def label(self) -> str:
        """The block's commands, joined for messages."""
        return " ; ".join(c.text for c in self.commands)

    def where(self, root: Path) -> str:
        """``page:line`` of the opening marker, the page relative to ``root`` where it lies inside."""
        page = self.page.resolve()
        name = page.relative_to(root.resolve()) if page.is_relative_to(root.resolve()) else self.page
        return f"{name}:{self.line}"


def parse_blocks(page: Path, lines: list[str]) -> list[Block]:
    """The generated blocks of a page's lines (line ends kept or not); markers inside code fences are text.

    Raises:
        MarkerError: naming ``page:line``: an opening marker inside a block, a closing one outside,
            an unclosed block or marker, a block without a command, or a command that is not
            ``python ARGS``.
    """
    blocks: list[Block] = []
    fence: str | None = None  # the open code fence's characters
    opened: int | None = None  # the index of the open block's marker
    commands: list[Command] = []
    content_start = 0
    k = 0
    while k < len(lines):
        line = lines[k].strip()
        fence_match = FENCE.match(line)
        start_match = START.fullmatch(line)
        if fence is not None:
            if fence_match and line.startswith(fence) and set(line) == {fence[0]}:
                fence = None
        elif fence_match:
            fence = fence_match.group(0)
        elif start_match:
            if opened is not None:
                raise MarkerError(f"{page}:{k + 1}: a generated block opens inside the one of line {opened + 1}")
            opened, commands = k, []
            texts, closed = [start_match.group(1)], start_match.group(2) is not None
            while not closed:
                k += 1
                if k == len(lines):
                    raise MarkerError(f"{page}:{opened + 1}: the generated marker is never closed by '-->'")
                text = lines[k].strip()
                closed = text.endswith("-->")
                texts.append(text.removesuffix("-->"))
            for number, text in enumerate(texts, start=opened + 1):
                if text.strip():
                    try:
                        commands.append(Command.parse(text.strip()))
                    except ValueError as error:
                        raise MarkerError(f"{page}:{number}: {error}") from None
            if not commands:
                raise MarkerError(f"{page}:{opened + 1}: a generated block without a command")
            content_start = k + 1
        elif line == END:
            if opened is None:
                raise MarkerError(f"{page}:{k + 1}: '{END}' without a generated block open")
            blocks.append(Block(page, opened + 1, tuple(commands), content_start, k))
            opened = None
        k += 1
    if opened is not None:
        raise MarkerError(f"{page}:{opened + 1}: the generated block is never closed by '{END}'")
    return blocks


def read_page(page: Path) -> tuple[str, list[str]]:
    """A page's text exactly as stored (no newline translation) and its lines with their ends."""
    text = page.read_bytes().decode("utf-8")
    return text, text.splitlines(keepends=True)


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


def header(commands: tuple[Command, ...], load_before: float, load_after: float, wall_s: float) -> str:
    """The line above a generated block's output: what ran, when, on what, at what load, how long."""
    what = ", then ".join(f"`{c.text}`" for c in commands)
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
    """A block that could not be regenerated (a command failed, timed out, or the page changed meanwhile)."""


def run(command: Command, root: Path, timeout_s: float | None) -> str:
    """The command's standard output, run from ``root`` with this interpreter.

    Raises:
        CommandFailed: a non-zero exit or a timeout.
    """
    try:
        done = subprocess.run(
            [sys.executable, *command.argv], cwd=root, capture_output=True, text=True, timeout=timeout_s
        )
    except subprocess.TimeoutExpired:
        raise CommandFailed(f"{command.text!r} took more than {timeout_s:g} s") from None
    if done.returncode != 0:
        tail = "\n    ".join(done.stderr.strip().splitlines()[-5:])
        raise CommandFailed(f"{command.text!r} exited {done.returncode}:\n    {tail}")
    return done.stdout


def replace_block(page: Path, index: int, commands: tuple[Command, ...], content: list[str]) -> None:
    """Write ``content`` as the page's ``index``-th generated block; every other byte of the page stays.

    The page is re-read first; the text goes to a temporary file next to it, renamed over it:
    the page is either the old one or the new one, never a part.

    Raises:
        CommandFailed: that block no longer runs ``commands`` (the page changed meanwhile).
    """
    text, lines = read_page(page)
    blocks = parse_blocks(page, lines)
    if index >= len(blocks) or blocks[index].commands != commands:
        raise CommandFailed(f"{page}: its generated blocks changed during the run; run again")
    block = blocks[index]
    marker = lines[block.start - 1]
    newline = "\r\n" if marker.endswith("\r\n") else "\n"
    body = "".join(f"{line}{newline}" for line in ["", *content, ""])
    new = "".join(lines[: block.start]) + body + "".join(lines[block.end :])
    handle, name = tempfile.mkstemp(dir=page.parent, prefix=f".{page.name}.", suffix=".tmp")
    try:
        with os.fdopen(handle, "w", encoding="utf-8", newline="") as stream:
            stream.write(new)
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


@dataclass
class Outcome:
    """What a run did, one message per block: regenerated, kept (data absent here), failed (old block kept)."""

    regenerated: list[str]
    kept: list[str]
    failed: list[str]


def regenerate_block(
    block: Block, index: int, root: Path, max_load: float | None, wait_s: float, timeout_s: float
) -> tuple[float, float]:
    """Run the block's commands and write their output into its page; the load before and the wall time [s].

    Raises:
        CommandFailed: a command refused, failed or timed out, or the load stayed above ``max_load``.
    """
    problems = [p for c in block.commands if (p := c.problem(root)) is not None]
    if problems:
        raise CommandFailed("; ".join(problems))
    outputs, loads, wall = [], [], 0.0
    for command in block.commands:
        load = wait_for_load(max_load, wait_s)
        if load is None:
            raise CommandFailed(f"the load average stayed at {os.getloadavg()[0]:.2f}, not below {max_load}")
        loads.append(load)
        start = time.perf_counter()
        outputs.append(run(command, root, timeout_s))
        wall += time.perf_counter() - start
    output = "\n".join(out.rstrip("\n") for out in outputs).replace(str(root.resolve()), ".")
    content = [header(block.commands, loads[0], os.getloadavg()[0], wall), "", *fenced(output)]
    replace_block(block.page, index, block.commands, content)
    return loads[0], wall


def regenerate(
    page: Path,
    root: Path,
    pattern: re.Pattern[str] | None = None,
    max_load: float | None = None,
    wait_s: float = 600.0,
    timeout_s: float = 3600.0,
) -> Outcome:
    """Regenerate the page's blocks (those with a command matching ``pattern``), each written as it ends."""
    outcome = Outcome([], [], [])
    for index, block in enumerate(parse_blocks(page, read_page(page)[1])):
        where = block.where(root)
        if pattern is not None and not any(pattern.search(c.text) for c in block.commands):
            continue
        absent = [path for c in block.commands for path in c.absent_inputs(root)]
        if absent:
            outcome.kept.append(f"{where}: kept, {', '.join(absent)} absent ({block.label})")
            print(outcome.kept[-1], flush=True)
            continue
        print(f"{where}: {block.label} ...", flush=True)
        try:
            load, wall = regenerate_block(block, index, root, max_load, wait_s, timeout_s)
        except CommandFailed as error:
            outcome.failed.append(f"{where}: kept the old block: {error}")
            print(outcome.failed[-1], file=sys.stderr, flush=True)
            continue
        outcome.regenerated.append(f"{where}: regenerated in {wall:.1f} s (load average before {load:.2f})")
        print(outcome.regenerated[-1], flush=True)
    return outcome


def check(pages: list[Path], root: Path) -> list[str]:
    """What ``--check`` finds wrong: malformed markers, commands that are not existing scripts of scripts/."""
    problems = []
    for page in pages:
        try:
            blocks = parse_blocks(page, read_page(page)[1])
        except MarkerError as error:
            problems.append(str(error))
            continue
        problems += [f"{b.where(root)}: {p}" for b in blocks for c in b.commands if (p := c.problem(root)) is not None]
    return problems


def listing(pages: list[Path], root: Path) -> list[str]:
    """One line per block: where, its commands, and the data it lacks on this machine."""
    lines = []
    for page in pages:
        for block in parse_blocks(page, read_page(page)[1]):
            absent = [p for c in block.commands for p in c.absent_inputs(root)]
            note = f"  (absent here: {', '.join(absent)})" if absent else ""
            lines.append(f"{block.where(root)}: {block.label}{note}")
    return lines


def main(argv: list[str] | None = None, root: Path = ROOT) -> int:
    """Regenerate, list or check the pages' generated blocks (commands run from ``root``); the exit status."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("pages", nargs="*", type=Path, help="pages to update (default: docs/benchmarks.md, README.md)")
    parser.add_argument("--only", metavar="PATTERN", help="only the blocks with a command matching this regex")
    parser.add_argument("--list", action="store_true", help="list the blocks and their commands; run nothing")
    parser.add_argument("--check", action="store_true", help="check the markers and that every script exists")
    parser.add_argument("--max-load", type=float, help="run a command only once the 1-minute load is below this")
    parser.add_argument("--wait", type=float, default=600.0, help="with --max-load: seconds to wait (default: 600)")
    parser.add_argument("--timeout", type=float, default=3600.0, help="seconds per command (default: 3600)")
    args = parser.parse_args(argv)
    pages = [p.resolve() for p in args.pages] or [root / p for p in PAGES]
    missing = [str(p) for p in pages if not p.is_file()]
    if missing:
        print(f"update_benchmarks: no such page: {', '.join(missing)}", file=sys.stderr)
        return 2
    try:
        pattern = re.compile(args.only) if args.only else None
    except re.error as error:
        print(f"update_benchmarks: --only {args.only!r}: {error}", file=sys.stderr)
        return 2
    if args.check:
        problems = check(pages, root)
        if problems:
            print("\n".join(problems), file=sys.stderr)
            return 1
        print("every generated block is well formed and runs a script of scripts/ that exists")
        return 0
    try:
        if args.list:
            print("\n".join(listing(pages, root)))
            return 0
        outcomes = [regenerate(page, root, pattern, args.max_load, args.wait, args.timeout) for page in pages]
    except MarkerError as error:
        print(f"update_benchmarks: {error}", file=sys.stderr)
        return 1
    failed = [message for outcome in outcomes for message in outcome.failed]
    done, kept = (sum(len(getattr(o, name)) for o in outcomes) for name in ("regenerated", "kept"))
    print(f"{done} block(s) regenerated, {kept} kept (their data are absent here), {len(failed)} failed")
    for message in failed:
        print(f"  {message}", file=sys.stderr)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())

"""Write into the README and the docs what their examples print on the current code.

Every ```python block of the README and of docs/ runs (in a temporary folder, as
tests/test_docs.py runs it); the ```text block right after it is replaced by what it printed
(one is added where a block prints and its page shows nothing). The ```text block after the
README's and getting-started's ``pincal demo`` is replaced by what ``pincal demo`` prints.
tests/test_docs.py then checks every page against the code with its documented tolerances;
run this after a change that changes what an example prints, and read the diff.

Usage: python scripts/update_docs_outputs.py [--check]   (--check: only list the blocks that differ)
"""

from __future__ import annotations

import argparse
import contextlib
import io
import os
import re
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
FENCE = re.compile(r"^```(\w*)[^\n]*\n(.*?)^```[ \t]*$", flags=re.S | re.M)


def pages() -> list[Path]:
    """The README and every docs page."""
    return [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]


def run_python(code: str, name: str) -> str:
    """What a block prints, run in a fresh temporary folder."""
    printed = io.StringIO()
    before = os.getcwd()
    with tempfile.TemporaryDirectory() as where:
        os.chdir(where)
        try:
            with contextlib.redirect_stdout(printed):
                exec(compile(code, name, "exec"), {"__name__": "__docs__"})
        finally:
            os.chdir(before)
        # Temporary folders as the pages show them ("..." matches any text within a line).
        out = printed.getvalue().replace(os.path.realpath(where), "...").replace(where, "...")
    return re.sub(r"/tmp/tmp[\w]+", "...", out)


def run_demo() -> str:
    """What ``pincal demo`` prints on stdout, in a fresh temporary folder."""
    from pincal.cli import main

    out, err = io.StringIO(), io.StringIO()
    before = os.getcwd()
    with tempfile.TemporaryDirectory() as where:
        os.chdir(where)
        try:
            with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
                code = main(["demo"])
        finally:
            os.chdir(before)
    if code != 0:
        raise SystemExit(f"pincal demo exited {code}: {err.getvalue().strip()}")
    return out.getvalue()


def updated(text: str, name: str, demo: list[str]) -> str:
    """The page's text with each example's output block replaced by what the example prints."""
    pieces, last = [], 0
    blocks = list(FENCE.finditer(text))
    k = 0
    while k < len(blocks):
        block = blocks[k]
        kind, code = block.group(1), block.group(2)
        following = blocks[k + 1] if k + 1 < len(blocks) and blocks[k + 1].group(1) == "text" else None
        printed = None
        if kind == "python":
            printed = run_python(code, f"{name}:{text.count(chr(10), 0, block.start()) + 1}")
        elif kind == "bash" and following is not None and code.strip().split(" && ")[-1] == "pincal demo":
            if not demo:
                demo.append(run_demo())
            printed = demo[0]
        if printed is None or (following is None and not printed):
            k += 1
            continue
        lines = [line.rstrip() for line in printed.rstrip("\n").splitlines()]  # tables pad their last column
        new_block = "```text\n" + "\n".join(lines) + "\n```"
        if following is not None:
            pieces.append(text[last : following.start()] + new_block)
            last = following.end()
            k += 2
        else:
            pieces.append(text[last : block.end()] + "\n\nIt prints:\n\n" + new_block)
            last = block.end()
            k += 1
    pieces.append(text[last:])
    return "".join(pieces)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="list the pages whose output blocks would change")
    args = parser.parse_args()
    demo: list[str] = []
    changed = []
    for page in pages():
        text = page.read_text(encoding="utf-8")
        new = updated(text, str(page.relative_to(ROOT)), demo)
        if new != text:
            changed.append(page.relative_to(ROOT))
            if not args.check:
                page.write_text(new, encoding="utf-8")
    verb = "would change" if args.check else "updated"
    print(f"{verb}: {', '.join(map(str, changed))}" if changed else "every output block is what its example prints")


if __name__ == "__main__":
    main()

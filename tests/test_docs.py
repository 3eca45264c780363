"""The README stays short; every README and docs example runs and prints what its page shows; the docs hook works.

An example's printed output is compared with the ```text block that follows it on the page
(doctest-style), line by line, with these documented tolerances:

- whitespace: trailing spaces are ignored and runs of spaces compare as one (table columns
  may widen);
- ``...`` in the page matches any text within a line (temporary paths);
- timings are not compared: a number in a table column headed ``time [s]`` or ``[ms]``, or a
  number followed by the unit ``s`` or ``ms``;
- a number in the page below 1e-6 in magnitude stands for round-off and matches any printed
  number below 1e-6;
- other numbers match within one unit of their last digit shown (``0.0161`` matches
  0.0160-0.0162; integers exactly).

A block that prints must show its output; a ```text block must follow a block the tests run
(a ```python block, or the ```bash block of ``pincal demo``, whose output the session's one
demo run gives). The ```text blocks inside generated blocks (``<!-- generated: COMMAND -->`` ...
``<!-- end generated -->``: a script's figures) are scripts/update_benchmarks.py's, not checked here.
"""

from __future__ import annotations

import contextlib
import importlib.util
import io
import re
import sys
from pathlib import Path
from typing import NamedTuple

import pytest
from conftest import load_script

ROOT = Path(__file__).resolve().parent.parent
README = ROOT / "README.md"
DOCS = ROOT / "docs"
README_MAX_LINES = 200
FENCE = re.compile(r"^```(\w*)[^\n]*\n(.*?)^```[ \t]*$", flags=re.S | re.M)
NUMBER = r"[-+]?\d+(?:\.\d+)?(?:[eE][-+]?\d+)?"
#: A number standing alone (not part of a name such as poe42, x200, k1 or 6n).
LONE_NUMBER = re.compile(rf"(?<![\w.]){NUMBER}(?![\w])")
#: A timing outside a table: a number followed by the unit s or ms.
TIMING = re.compile(rf"(?<![\w.]){NUMBER}(?= ?m?s\b)")
ROUND_OFF = 1e-6


def _doc_pages() -> list[Path]:
    return sorted(DOCS.rglob("*.md"))


class Block(NamedTuple):
    """A fenced block of a page: its language, its text, the page and its first line."""

    kind: str
    text: str
    page: Path
    line: int

    @property
    def name(self) -> str:
        """The block's place, ``page:line``."""
        return f"{self.page.relative_to(ROOT)}:{self.line}"


def page_blocks(page: Path) -> list[Block]:
    """The fenced blocks of a page, in order."""
    text = page.read_text(encoding="utf-8")
    return [Block(m.group(1), m.group(2), page, text.count("\n", 0, m.start()) + 1) for m in FENCE.finditer(text)]


def examples() -> list[tuple[Block, Block | None]]:
    """Every ```python block of the README and the docs, with the ```text block that follows it (or None)."""
    pairs = []
    for page in [README, *_doc_pages()]:
        blocks = page_blocks(page)
        for k, block in enumerate(blocks):
            if block.kind == "python":
                shown = blocks[k + 1] if k + 1 < len(blocks) and blocks[k + 1].kind == "text" else None
                pairs.append((block, shown))
    return pairs


def page_outputs(page: Path) -> list[tuple[Block, Block | None]]:
    """The ```text blocks of a page outside its generated blocks, each with the block before it (or None)."""
    tool = load_script("update_benchmarks")
    generated = [range(g.start + 1, g.end + 1) for g in tool.parse_blocks(page, tool.read_page(page)[1])]
    blocks = page_blocks(page)
    return [
        (b, blocks[k - 1] if k else None)
        for k, b in enumerate(blocks)
        if b.kind == "text" and not any(b.line in lines for lines in generated)
    ]


def shown_outputs() -> list[tuple[Block, Block | None]]:
    """Every ```text block of the README and the docs outside generated blocks, with the block before it (or None)."""
    return [pair for page in [README, *_doc_pages()] for pair in page_outputs(page)]


def _mask_table_timings(lines: list[str]) -> list[str]:
    """Lines with the cells of a table's time column replaced by ``TIME``.

    A table (pincal.kinematics.tables.format_table) is a header, a rule of dashes, then rows;
    a row is a line whose characters at the rule's column gaps are blanks.
    """
    out = list(lines)
    for k, rule in enumerate(lines):
        if k == 0 or not re.fullmatch(r" *-+( +-+)+ *", rule):
            continue
        spans = [m.span() for m in re.finditer(r"-+", rule)]
        header = lines[k - 1]
        timed = [(a, b) for a, b in spans if re.search(r"\bm?s\]|\btime\b", header[a:b])]
        gaps = [i for i in range(spans[0][1], spans[-1][0]) if rule[i] == " "]
        for j in range(k + 1, len(lines)):
            row = lines[j]
            if not row.strip() or any(i < len(row) and row[i] != " " for i in gaps):
                break
            for a, b in timed:
                if row[a:b].strip():
                    row = row[:a] + "TIME".rjust(b - a) + row[b:]
            out[j] = row
    return out


def _line_pattern(shown: str) -> tuple[re.Pattern[str], list[str]]:
    """A regex for a shown line (TIME, ..., numbers captured), and the numbers shown in order."""
    parts, numbers = [], []
    for token in re.split(rf"(TIME|\.\.\.|{LONE_NUMBER.pattern})", shown):
        if token == "TIME":
            parts.append(f"(?:TIME|{NUMBER})")
        elif token == "...":
            parts.append(".*?")
        elif token and LONE_NUMBER.fullmatch(token):
            parts.append(f"({NUMBER})")
            numbers.append(token)
        elif token:
            parts.append(re.escape(token))
    return re.compile("".join(parts)), numbers


def _close(printed: str, shown: str) -> bool:
    """A printed number against the one shown (the module docstring's rules)."""
    value, target = float(printed), float(shown)
    if abs(target) < ROUND_OFF:
        return abs(value) < ROUND_OFF
    mantissa, _, exponent = shown.lower().partition("e")
    decimals = len(mantissa.partition(".")[2])
    if not decimals and not exponent:
        return printed == shown
    unit = 10.0 ** (int(exponent or 0) - decimals)
    return abs(value - target) <= unit * (1 + 1e-9)


def output_differences(printed: str, shown: str) -> list[str]:
    """How printed output differs from the page's block (empty: they agree)."""

    def prepared(text: str) -> list[str]:
        lines = [line.rstrip() for line in text.rstrip("\n").splitlines()]
        lines = _mask_table_timings(lines)
        return [re.sub(r"\s+", " ", TIMING.sub("TIME", line)) for line in lines]

    got, want = prepared(printed), prepared(shown)
    if len(got) != len(want):
        return [f"{len(got)} lines printed, {len(want)} shown:\n" + "\n".join(got)]
    problems = []
    for k, (g, w) in enumerate(zip(got, want, strict=True), start=1):
        pattern, numbers = _line_pattern(w)
        match = pattern.fullmatch(g)
        if match is None:
            problems.append(f"line {k}: printed {g!r}, shown {w!r}")
        elif not all(_close(a, b) for a, b in zip(match.groups(), numbers, strict=True)):
            problems.append(f"line {k}: printed {g!r}, shown {w!r} (numbers)")
    return problems


def _load_hooks():
    spec = importlib.util.spec_from_file_location("pincal_docs_hooks", DOCS / "hooks.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


def test_readme_is_short():
    """The README holds at most 200 lines: the rest lives in docs/."""
    n_lines = len(README.read_text().splitlines())
    assert n_lines <= README_MAX_LINES, f"README.md has {n_lines} lines (at most {README_MAX_LINES})"


def test_readme_keeps_the_ci_blocks():
    """The README keeps the two marker blocks .ci/run executes."""
    text = README.read_text()
    for marker in ("<!-- ci:install -->\n```bash\n", "<!-- ci:test -->\n```bash\n"):
        assert marker in text, f"README.md lost {marker.splitlines()[0]}"


def test_readme_links_resolve():
    """Every relative link and image of the README names a file of the repository."""
    targets = re.findall(r"\]\(([^)#\s]+)(?:#[^)]*)?\)", README.read_text())
    relative = [target for target in targets if "://" not in target]
    assert relative, "the README links into no page"
    missing = [target for target in relative if not (ROOT / target).is_file()]
    assert missing == [], f"README.md links to missing files: {missing}"


def test_docs_pages_have_python_examples():
    """The README and docs hold Python examples, and outputs shown (so the tests below cannot pass on an empty list)."""
    assert len(examples()) >= 8 and sum(b.page == README for b, _ in examples()) >= 1
    assert len(shown_outputs()) >= 3


@pytest.mark.parametrize(("block", "shown"), examples(), ids=lambda x: x.name if isinstance(x, Block) else "")
def test_python_blocks_print_what_the_page_shows(block, shown, tmp_path, monkeypatch):
    """Each ```python block runs, and what it prints is the ```text block that follows it (the module's tolerances)."""
    monkeypatch.chdir(tmp_path)
    printed = io.StringIO()
    with contextlib.redirect_stdout(printed):
        exec(compile(block.text, block.name, "exec"), {"__name__": "__docs__"})
    if shown is None:
        assert printed.getvalue() == "", f"{block.name} prints but its page shows no ```text output after it"
    else:
        assert output_differences(printed.getvalue(), shown.text) == [], shown.name


@pytest.mark.parametrize(("shown", "before"), shown_outputs(), ids=lambda x: x.name if isinstance(x, Block) else "")
def test_every_output_shown_is_checked(shown, before, demo_run):
    """Each ```text block follows a block the tests run: a ```python block, or `pincal demo` (compared here)."""
    assert before is not None and before.kind in ("python", "bash"), f"{shown.name}: no block before it"
    if before.kind == "bash":
        command = before.text.strip().split(" && ")[-1]
        assert command == "pincal demo", f"{shown.name}: the output of {command!r}, which no test runs"
        assert output_differences(demo_run.out, shown.text) == [], shown.name


def test_outputs_inside_generated_blocks_are_left_to_the_tool(tmp_path):
    """A ```text block inside a generated block is not an example's output; one after it and one in a fence are."""
    page = tmp_path / "page.md"
    page.write_text(
        "```python\nprint(1)\n```\n\n```text\n1\n```\n\n"
        "<!-- generated: python scripts/x.py -->\n\nPrinted by ...\n\n```text\nfigures\n```\n\n"
        "<!-- end generated -->\n\n```text\nstray\n```\n"
    )
    pairs = [(shown.text, before.kind) for shown, before in page_outputs(page)]
    assert pairs == [("1\n", "python"), ("stray\n", "text")]


@pytest.mark.parametrize(
    ("printed", "shown", "agree"),
    [
        ("x 0.0161 mm", "x 0.0162 mm", True),  # one unit of the last digit
        ("x 0.0160 mm", "x 0.0162 mm", False),
        ("160 poses", "161 poses", False),  # integers exactly
        ("total 0.311 s; ok", "total 9.999 s; ok", True),  # a timing
        ("wrote /tmp/a1/x.urdf (a)", "wrote .../x.urdf (a)", True),
        ("max 9.50e-16 m", "max 1.43e-15 m", True),  # round-off
        ("max 2.00e-06 m", "max 1.43e-15 m", False),
        ("poe42 x200", "poe43 x200", False),  # names are text
        ("a  b   c   ", "a b c", True),
        ("a\nb", "a", False),
        (
            "t  time [s]  n\n-  --------  -\nx     0.014  1\n* total",
            "t  time [s]  n\n-  --------  -\nx     1.000  1\n* total",
            True,
        ),
        ("t  time [s]  n\n-  --------  -\nx     0.014  1", "t  time [s]  n\n-  --------  -\nx     0.014  2", False),
    ],
)
def test_output_comparison_rules(printed, shown, agree):
    """The comparison follows the documented tolerances, and fails where they do not apply."""
    assert (output_differences(printed, shown) == []) is agree


def test_hook_names_a_public_function_without_docstring(tmp_path):
    """docs/hooks.py lists a public function, method and property without a docstring, and only those."""
    pytest.importorskip("griffe")
    hooks = _load_hooks()
    package = tmp_path / "demo_pkg"
    package.mkdir()
    (package / "__init__.py").write_text('"""A package."""\n')
    (package / "stage.py").write_text(
        '"""A stage."""\n'
        "from dataclasses import dataclass\n"
        "from os.path import join\n\n"
        "def documented():\n"
        '    """Documented."""\n\n'
        "def bare():\n"
        "    pass\n\n"
        "def _private():\n"
        "    pass\n\n"
        "@dataclass\n"
        "class Settings:\n"
        "    x: int = 0\n\n"
        "class Thing:\n"
        '    """A thing."""\n\n'
        "    def method(self):\n"
        "        pass\n\n"
        "    @property\n"
        "    def size(self):\n"
        "        return 1\n\n"
        "    def _helper(self):\n"
        "        pass\n"
    )
    missing = hooks.missing_docstrings(["demo_pkg.stage"], [tmp_path])
    names = sorted(entry.split(" ")[0] for entry in missing)
    assert names == [
        "demo_pkg.stage.Settings",
        "demo_pkg.stage.Thing.method",
        "demo_pkg.stage.Thing.size",
        "demo_pkg.stage.bare",
    ]


def test_hook_reads_the_api_pages():
    """The API pages name one module per '::: module' line, and every stage has its page."""
    hooks = _load_hooks()
    modules = hooks.documented_modules(DOCS)
    for stage in ("kinematics", "measurements", "identification", "output", "view", "cli"):
        assert (DOCS / "reference" / "api" / f"{stage}.md").is_file()
        assert any(m == f"pincal.{stage}" or m.startswith(f"pincal.{stage}.") for m in modules), stage


def test_every_module_has_an_api_page():
    """Every public module and package of pincal is named by a '::: module' line of an API page."""
    hooks = _load_hooks()
    documented = set(hooks.documented_modules(DOCS))
    modules = set()
    for path in (ROOT / "pincal").rglob("*.py"):
        parts = path.relative_to(ROOT).with_suffix("").parts
        parts = parts[:-1] if parts[-1] == "__init__" else parts
        if not any(part.startswith("_") for part in parts):
            modules.add(".".join(parts))
    assert sorted(modules - documented) == []
    assert sorted(documented - modules) == []


def test_every_documented_public_object_has_a_docstring():
    """No public function, class, method or property of a documented module lacks a docstring."""
    pytest.importorskip("griffe")
    hooks = _load_hooks()
    assert hooks.missing_docstrings(hooks.documented_modules(DOCS), [ROOT]) == []


def test_docs_build_leaves_no_trace_for_git_and_no_hook_in_the_site():
    """`mkdocs build` writes site/, which git ignores, and does not copy docs/hooks.py into it."""
    ignored = (ROOT / ".gitignore").read_text().split()
    assert "/site/" in ignored or "site/" in ignored
    config = (ROOT / "mkdocs.yml").read_text()
    excluded = config.split("exclude_docs: |", 1)[1].split("\n\n", 1)[0] if "exclude_docs: |" in config else ""
    assert "hooks.py" in excluded.split()


def test_no_page_points_to_a_numbered_method_section():
    """docs/method.md has no numbered sections: no page nor the embedded data's header cites one."""
    texts = [README.read_text(), *(page.read_text() for page in _doc_pages())]
    texts.append((ROOT / "pincal" / "measurements" / "data" / "tx60_table2_simulated.csv").read_text()[:2000])
    for text in texts:
        assert not re.search(r"method\.md,? section \d", text)


def test_simulate_header_points_to_a_page_that_exists(tmp_path):
    """The simulate command's Table 2 header names docs/benchmarks.md's section on the embedded data, which exists."""
    from pincal.cli import main

    out = tmp_path / "s.csv"
    assert main(["simulate", "--poses", "3", "--out", str(out), "--quiet"]) == 0
    header = out.read_text()
    assert "method.md section" not in header and "docs/benchmarks.md#the-embedded-simulated-data" in header
    assert "## The embedded SIMULATED data" in (DOCS / "benchmarks.md").read_text()

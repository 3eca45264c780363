"""scripts/update_benchmarks.py: its markers, what it rewrites and keeps, its exit status, the repository's pages."""

from __future__ import annotations

from pathlib import Path

import pytest
from conftest import load_script

tool = load_script("update_benchmarks")

#: A tiny script for a temporary repository: prints its arguments (with trailing blanks), fails on "fail".
TINY = """import sys
if "fail" in sys.argv[1:]:
    print("tiny failed", file=sys.stderr)
    sys.exit(3)
print("tiny says", *sys.argv[1:], "   ")
print("second line")
if "where" in sys.argv[1:]:
    import os
    print("from", os.getcwd())
"""


@pytest.fixture
def repo(tmp_path: Path) -> Path:
    """A temporary repository root holding scripts/tiny.py."""
    (tmp_path / "scripts").mkdir()
    (tmp_path / "scripts" / "tiny.py").write_text(TINY)
    return tmp_path


def blocks_of(text: str) -> list:
    """The generated blocks of a page text."""
    return tool.parse_blocks(Path("page.md"), text.splitlines(keepends=True))


def test_single_line_marker():
    """A one-line marker gives its command's words and the content lines between the markers."""
    text = "# Title\n<!-- generated: python scripts/a.py --x 'two words' -->\nold\n<!-- end generated -->\ntail\n"
    (block,) = blocks_of(text)
    assert block.line == 2 and (block.start, block.end) == (2, 3)
    assert [c.argv for c in block.commands] == [("scripts/a.py", "--x", "two words")]


def test_multi_line_marker():
    """A marker spanning lines gives one command per line, in order, and its content starts after the '-->' line."""
    text = "<!-- generated:\npython scripts/a.py\n  python scripts/b.py --summary\n-->\nold\n<!-- end generated -->\n"
    (block,) = blocks_of(text)
    assert [c.text for c in block.commands] == ["python scripts/a.py", "python scripts/b.py --summary"]
    assert (block.start, block.end) == (4, 5)


def test_markers_inside_code_fences_are_text():
    """Markers inside ``` or ~~~ fences (a longer fence holding a shorter one too) are not blocks."""
    text = (
        "```markdown\n<!-- generated: python scripts/a.py -->\n<!-- end generated -->\n```\n"
        "~~~\n<!-- end generated -->\n~~~\n"
        "````\n```\n<!-- generated: python scripts/b.py -->\n```\n````\n"
        "<!-- generated: python scripts/c.py -->\n<!-- end generated -->\n"
    )
    assert [b.commands[0].text for b in blocks_of(text)] == ["python scripts/c.py"]


@pytest.mark.parametrize(
    ("text", "line", "says"),
    [
        ("a\n<!-- generated: python scripts/a.py -->\nold\n", 2, "never closed"),
        ("a\nb\n<!-- end generated -->\n", 3, "without a generated block open"),
        ("<!-- generated: python scripts/a.py -->\n<!-- generated: python scripts/b.py -->\n", 2, "opens inside"),
        ("<!-- generated:\npython scripts/a.py\n", 1, "never closed by '-->'"),
        ("x\n<!-- generated: -->\n<!-- end generated -->\n", 2, "without a command"),
        ("<!-- generated:\npython scripts/a.py\nbash run.sh\n-->\n<!-- end generated -->\n", 3, "expected 'python"),
        ("<!-- generated: python scripts/a.py 'open -->\n<!-- end generated -->\n", 1, "quotation"),
    ],
)
def test_malformed_markers_name_page_and_line(text, line, says):
    """Each malformed marker raises MarkerError naming page:line and what is wrong."""
    with pytest.raises(tool.MarkerError, match=f"page.md:{line}: .*{says}"):
        blocks_of(text)


def test_regenerating_replaces_only_that_block(repo):
    """--only regenerates the matching block with a header and the output fenced; every other byte stays."""
    head = "# Page  \n\ntext before, with trailing blanks   \n<!-- generated: python scripts/tiny.py hello -->\n"
    middle = "<!-- end generated -->\nbetween\n\n<!-- generated: python scripts/other.py -->\nother old\n"
    tail = "<!-- end generated -->\n\ntext after\n"
    page = repo / "page.md"
    page.write_bytes((head + "old content\n\nmore old\n" + middle + tail).encode())
    assert tool.main([str(page), "--only", "tiny"], root=repo) == 0
    text = page.read_bytes().decode()
    assert text.startswith(head) and text.endswith(middle + tail)
    body = text[len(head) : -len(middle + tail)].split("\n")
    assert body[0] == "" and body[1].startswith("Printed by `python scripts/tiny.py hello` on ")
    assert "load average" in body[1] and body[2:] == ["", "```text", "tiny says hello", "second line", "```", "", ""]


def test_the_repository_path_is_written_dot(repo):
    """The command runs from the repository root, and its absolute path in the output is written '.'."""
    page = repo / "page.md"
    page.write_text("<!-- generated: python scripts/tiny.py where -->\n<!-- end generated -->\n")
    assert tool.main([str(page)], root=repo) == 0
    assert "\nfrom .\n" in page.read_text() and str(repo.resolve()) not in page.read_text()


def test_a_crlf_page_keeps_its_line_ends(repo):
    """A page with CRLF line ends and no final newline keeps them; the new lines get CRLF too."""
    page = repo / "page.md"
    page.write_bytes(b"a\r\n<!-- generated: python scripts/tiny.py -->\r\nold\r\n<!-- end generated -->\r\nz")
    assert tool.main([str(page)], root=repo) == 0
    data = page.read_bytes()
    assert data.startswith(b"a\r\n<!-- generated") and data.endswith(b"```\r\n\r\n<!-- end generated -->\r\nz")
    assert b"\n" not in data.replace(b"\r\n", b"")


def test_a_multi_line_block_runs_its_commands_in_turn(repo):
    """A block of two commands shows both outputs in order under one header naming both."""
    page = repo / "page.md"
    marker = "<!-- generated:\npython scripts/tiny.py one\npython scripts/tiny.py two\n-->\n"
    page.write_text(marker + "<!-- end generated -->\n")
    assert tool.main([str(page)], root=repo) == 0
    text = page.read_text()
    assert "`python scripts/tiny.py one`, then `python scripts/tiny.py two`" in text
    assert "tiny says one\nsecond line\ntiny says two\nsecond line\n```" in text


def test_a_failing_command_keeps_its_block_and_exits_1(repo, capsys):
    """A failing command's block stays as it was, the next block is still regenerated, and the exit status is 1."""
    page = repo / "page.md"
    failing = "<!-- generated: python scripts/tiny.py fail -->\nold figures\n<!-- end generated -->\n"
    page.write_text(failing + "<!-- generated: python scripts/tiny.py ok -->\n<!-- end generated -->\n")
    assert tool.main([str(page)], root=repo) == 1
    text = page.read_text()
    assert text.startswith(failing) and "tiny says ok" in text
    err = capsys.readouterr().err
    assert "page.md:1: kept the old block" in err and "exited 3" in err and "tiny failed" in err


def test_a_command_outside_scripts_is_refused(repo):
    """A block whose command is not an existing script of scripts/ is kept and the exit status is 1."""
    (repo / "elsewhere.py").write_text(TINY)
    page = repo / "page.md"
    text = "<!-- generated: python elsewhere.py -->\nold\n<!-- end generated -->\n"
    page.write_text(text)
    assert tool.main([str(page)], root=repo) == 1
    assert page.read_text() == text


def test_absent_outside_data_keeps_the_block_and_exits_0(repo, capsys):
    """A block whose data folder outside the repository is absent keeps its content, and that is no failure."""
    page = repo / "page.md"
    text = "<!-- generated: python scripts/tiny.py ../no-such-data/irb120 fail -->\nREAL\n<!-- end generated -->\n"
    page.write_text(text)
    assert tool.main([str(page)], root=repo) == 0
    assert page.read_text() == text
    assert "kept, ../no-such-data/irb120 absent" in capsys.readouterr().out


def test_check_refuses_a_missing_script(repo, capsys):
    """--check exits 1 naming page:line when a block names a script that does not exist, and runs nothing."""
    page = repo / "page.md"
    page.write_text("x\n<!-- generated: python scripts/tiny.py -->\n<!-- end generated -->\n")
    page.write_text(page.read_text() + "<!-- generated: python scripts/nope.py -->\n<!-- end generated -->\n")
    before = page.read_text()
    assert tool.main([str(page), "--check"], root=repo) == 1
    assert "page.md:4: 'python scripts/nope.py': scripts/nope.py does not exist" in capsys.readouterr().err
    assert page.read_text() == before


def test_check_passes_on_the_repository_pages(capsys):
    """--check passes on docs/benchmarks.md and README.md, which hold generated blocks of both pages."""
    assert tool.main(["--check"]) == 0, capsys.readouterr().err
    listed = tool.listing([tool.ROOT / p for p in tool.PAGES], tool.ROOT)
    assert sum(line.startswith("docs/benchmarks.md:") for line in listed) >= 10
    assert sum(line.startswith("README.md:") for line in listed) >= 2

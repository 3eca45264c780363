"""The README stays short, every README and docs Python example runs, and the docs hook finds missing docstrings."""

import importlib.util
import re
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
README = ROOT / "README.md"
DOCS = ROOT / "docs"
README_MAX_LINES = 200
PYTHON_BLOCK = re.compile(r"^```python\n(.*?)^```", flags=re.S | re.M)


def _doc_pages() -> list[Path]:
    return sorted(DOCS.rglob("*.md"))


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
    """The docs hold Python examples (so the next test cannot pass on an empty list)."""
    blocks = [page for page in _doc_pages() for _ in PYTHON_BLOCK.findall(page.read_text())]
    assert len(blocks) >= 5, f"only {len(blocks)} ```python blocks in docs/"


@pytest.mark.parametrize("page", _doc_pages(), ids=lambda p: str(p.relative_to(ROOT)))
def test_python_blocks_run(page, tmp_path, monkeypatch):
    """Every ```python block of the docs page executes without error (the README's: tests/test_readme.py)."""
    monkeypatch.chdir(tmp_path)
    for block in PYTHON_BLOCK.findall(page.read_text()):
        exec(compile(block, str(page), "exec"), {"__name__": "__docs__"})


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

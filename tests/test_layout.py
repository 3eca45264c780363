"""The package's folders follow the data flow: imports only run down the stages, and no module imports in a circle."""

from __future__ import annotations

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "pincal"

#: pincal's stages in the order data flows through them (README: model -> measurements ->
#: identification -> calibrated model -> export / view); the foundation modules (errors,
#: warnings, atomic files, BLAS threads) come first.
STAGES = ("foundation", "kinematics", "measurements", "identification", "output", "view", "cli")
FOUNDATION = {
    "pincal._version",
    "pincal.exceptions",
    "pincal.diagnostics",
    "pincal.files",
    "pincal.json_files",
    "pincal.limits",
    "pincal.threads",
}
MAX_LINES = 450  # the "~400": no module much over it


def _module_name(path: Path, package: Path = PACKAGE) -> str:
    parts = list(path.relative_to(package.parent).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _stage(module: str) -> str | None:
    """The stage of a module (None for the package root and ``__main__``, which may import anything)."""
    if module in FOUNDATION:
        return "foundation"
    parts = module.split(".")
    if len(parts) >= 2 and parts[1] in STAGES:
        return parts[1]
    return None


def _is_type_checking(node: ast.If) -> bool:
    test = node.test
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"
    )


def _imports(path: Path, package_dir: Path = PACKAGE, type_checking: bool = False) -> set[str]:
    """Every pincal module a file imports, at any depth (function-level too); TYPE_CHECKING ones if asked."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    found: set[str] = set()
    me = _module_name(path, package_dir)
    package = me.split(".") if path.name == "__init__.py" else me.split(".")[:-1]

    def visit(node: ast.AST) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.If) and _is_type_checking(child) and not type_checking:
                for other in child.orelse:
                    visit(other)
                continue
            if isinstance(child, ast.ImportFrom):
                base = package[: len(package) - child.level + 1] if child.level else []
                module = ".".join(base + ([child.module] if child.module else []))
                if module.startswith("pincal"):
                    for alias in child.names:  # "from pincal.kinematics import lie" imports a module
                        candidate = f"{module}.{alias.name}"
                        found.add(candidate if _exists(candidate, package_dir) else module)
            elif isinstance(child, ast.Import):
                found.update(a.name for a in child.names if a.name.startswith("pincal"))
            visit(child)

    visit(tree)
    return {m for m in found if m != me}


def _exists(module: str, package: Path = PACKAGE) -> bool:
    relative = Path(*module.split(".")[1:])
    return (package / relative).with_suffix(".py").is_file() or (package / relative / "__init__.py").is_file()


def _graph(package: Path = PACKAGE, type_checking: bool = False) -> dict[str, set[str]]:
    return {_module_name(p, package): _imports(p, package, type_checking) for p in sorted(package.rglob("*.py"))}


def _private_imports(package: Path = PACKAGE) -> list[str]:
    """Each ``from pincal... import _name`` (a private name taken from another module), as "module: source._name"."""
    found = []
    for path in sorted(package.rglob("*.py")):
        me = _module_name(path, package)
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if not isinstance(node, ast.ImportFrom):
                continue
            source = ("." * node.level) + (node.module or "")
            if node.level == 0 and not source.startswith("pincal"):
                continue
            for alias in node.names:
                if alias.name.startswith("_") and not alias.name.startswith("__"):
                    found.append(f"{me}: {source}.{alias.name}")
    return found


def _upward_imports(graph: dict[str, set[str]]) -> list[str]:
    """Each import from a later stage, as "module (stage) imports other (stage)"."""
    order = {name: k for k, name in enumerate(STAGES)}
    upward = []
    for module, imported in graph.items():
        mine = _stage(module)
        if mine is None:
            continue
        for other in imported:
            theirs = _stage(other)
            if theirs is not None and order[theirs] > order[mine]:
                upward.append(f"{module} ({mine}) imports {other} ({theirs})")
    return sorted(upward)


def _cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One import circle of the graph (its modules, the first repeated at the end), or None."""
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(module: str) -> list[str] | None:
        state[module] = 1
        stack.append(module)
        for other in sorted(graph.get(module, ())):
            if other not in graph:
                continue
            if state.get(other) == 1:
                return stack[stack.index(other) :] + [other]
            if other not in state and (found := visit(other)) is not None:
                return found
        stack.pop()
        state[module] = 2
        return None

    for module in graph:
        if module not in state and (found := visit(module)) is not None:
            return found
    return None


def test_every_module_lives_in_a_stage():
    """Each module's folder names its stage (foundation modules stay at the top, by name)."""
    loose = [m for m in _graph() if _stage(m) is None and m not in ("pincal", "pincal.__main__")]
    assert not loose, f"modules outside the stages: {loose}"


def test_imports_only_run_down_the_flow():
    """No module imports from a later stage (kinematics < measurements < identification < output < view < cli)."""
    upward = _upward_imports(_graph())
    assert not upward, "\n".join(upward)


def test_no_import_circles():
    """The module import graph (lazy imports included) has no cycle."""
    cycle = _cycle(_graph())
    assert cycle is None, "import circle: " + " -> ".join(cycle or [])


def test_no_import_circles_even_for_the_type_checker():
    """Imports under ``if TYPE_CHECKING:`` make no circle either: the files' own dependencies run one way."""
    cycle = _cycle(_graph(type_checking=True))
    assert cycle is None, "import circle (TYPE_CHECKING imports included): " + " -> ".join(cycle or [])


def test_no_private_name_is_imported_across_modules():
    """What one module takes from another is public (no ``_name``): the names say what a module offers."""
    private = _private_imports()
    assert not private, "\n".join(private)


def test_no_module_is_much_over_400_lines():
    """Every module stays readable in one sitting (the issue's ~400 lines; at most MAX_LINES)."""
    long = {
        _module_name(p): n
        for p in PACKAGE.rglob("*.py")
        if (n := len(p.read_text(encoding="utf-8").splitlines())) > MAX_LINES
    }
    assert not long, f"modules over {MAX_LINES} lines: {long}"


def test_the_checks_see_an_upward_import_and_a_circle(tmp_path):
    """The checks are not vacuous: on a small package written to disk they report a lazy upward import and a circle."""
    package = tmp_path / "pincal"
    files = {
        "__init__.py": "",
        "exceptions.py": "",
        "kinematics/__init__.py": "",
        "kinematics/poe.py": "from pincal.exceptions import X\n\ndef f():\n    from ..view import plots\n",
        "view/__init__.py": "",
        "view/plots.py": "from pincal.kinematics import poe\nif TYPE_CHECKING:\n    from pincal.cli import main\n",
        "cli/__init__.py": "from pincal.view.plots import g\n",
        "measurements/__init__.py": "",
        "measurements/sets.py": "import pincal.identification.lm\nfrom pincal.kinematics import poe\n",  # one stage up
    }
    for name, text in files.items():
        (package / name).parent.mkdir(parents=True, exist_ok=True)
        (package / name).write_text(text)
    graph = _graph(package)
    assert graph["pincal.kinematics.poe"] == {"pincal.exceptions", "pincal.view.plots"}  # relative, in a function
    assert graph["pincal.view.plots"] == {"pincal.kinematics.poe"}  # TYPE_CHECKING imports aside
    assert _upward_imports(graph) == [
        "pincal.kinematics.poe (kinematics) imports pincal.view.plots (view)",
        "pincal.measurements.sets (measurements) imports pincal.identification.lm (identification)",
    ]
    cycle = _cycle(graph)
    assert cycle is not None and cycle[0] == cycle[-1]
    assert sorted(cycle[1:]) == ["pincal.kinematics.poe", "pincal.view.plots"]
    (package / "kinematics/poe.py").write_text("from pincal.exceptions import X\n")
    (package / "measurements/sets.py").write_text("from pincal.kinematics import poe\n")
    graph = _graph(package)
    assert _upward_imports(graph) == [] and _cycle(graph) is None
    # the circle through a TYPE_CHECKING import, and a private name taken across modules
    (package / "cli/__init__.py").write_text("from ..view.plots import _g\n")
    assert _cycle(_graph(package)) is None
    assert _cycle(_graph(package, type_checking=True)) is not None
    assert _private_imports(package) == ["pincal.cli: ..view.plots._g"]

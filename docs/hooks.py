"""MkDocs hook: the build fails when a public object of a documented module has no docstring.

The API pages (``docs/reference/api/*.md``) name their modules with mkdocstrings' ``::: module``
lines. Before the build, every such module is loaded with griffe (the static analyser
mkdocstrings itself uses, so dataclasses and NamedTuples are judged by their own docstrings,
not the signature Python generates for them), and every public function, class, method and
property (a name not starting with ``_``, defined in that module, not imported into it) must
have a docstring. Attributes and dataclass fields are not checked: their documentation is the
class docstring's ``Attributes:`` section.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

API_PAGES = Path("reference") / "api"
DIRECTIVE = re.compile(r"^:::\s*([A-Za-z_][\w.]*)\s*$", re.M)


def documented_modules(docs_dir: Path) -> list[str]:
    """The module paths named by ``::: module`` lines of the API pages, in page order.

    Args:
        docs_dir: the MkDocs ``docs_dir``.

    Returns:
        Dotted module paths, without repeats.
    """
    modules: list[str] = []
    for page in sorted((docs_dir / API_PAGES).glob("*.md")):
        for path in DIRECTIVE.findall(page.read_text(encoding="utf-8")):
            if path not in modules:
                modules.append(path)
    return modules


def _is_public_callable(member: Any) -> bool:
    kind = member.kind.value
    return kind in ("function", "class") or (kind == "attribute" and "property" in member.labels)


def _collect(obj: Any, missing: list[str]) -> None:
    for name, member in obj.members.items():
        if name.startswith("_") or member.is_alias or not _is_public_callable(member):
            continue
        if member.docstring is None or not member.docstring.value.strip():
            missing.append(f"{member.path} ({member.filepath}:{member.lineno})")
        if member.kind.value == "class":
            _collect(member, missing)


def missing_docstrings(modules: list[str], search_paths: list[Path]) -> list[str]:
    """Public functions, classes, methods and properties without a docstring.

    Args:
        modules: dotted module paths (as in ``documented_modules``).
        search_paths: folders holding the top-level packages (the source tree, so the check
            reads the code being documented, not an installed copy).

    Returns:
        One ``path (file:line)`` entry per object without a docstring (a module without one
        is listed too); empty when every one has a docstring.
    """
    import griffe  # mkdocstrings-python's dependency: installed with the docs extra

    packages: dict[str, Any] = {}
    missing: list[str] = []
    for path in modules:
        top, _, rest = path.partition(".")
        if top not in packages:
            packages[top] = griffe.load(top, search_paths=[str(p) for p in search_paths], resolve_aliases=False)
        module = packages[top][rest] if rest else packages[top]
        if module.docstring is None or not module.docstring.value.strip():
            missing.append(f"{module.path} ({module.filepath}: the module)")
        _collect(module, missing)
    return missing


def on_pre_build(config: Any, **kwargs: Any) -> None:
    """Fail the build, naming each one, when a documented public object has no docstring.

    Args:
        config: the MkDocs configuration (``docs_dir`` is read).
        **kwargs: what MkDocs passes besides (unused).

    Raises:
        mkdocs.exceptions.PluginError: some public object has no docstring.
    """
    from mkdocs.exceptions import PluginError

    docs_dir = Path(config["docs_dir"])
    modules = documented_modules(docs_dir)
    if not modules:
        raise PluginError(f"docs/hooks.py: no '::: module' line in {docs_dir / API_PAGES}")
    missing = missing_docstrings(modules, [docs_dir.parent])
    if missing:
        raise PluginError(
            f"docs/hooks.py: {len(missing)} public object(s) without a docstring:\n  " + "\n  ".join(missing)
        )

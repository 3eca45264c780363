r"""xacro robot descriptions: expanded into URDF text by the ``xacro`` package, without ROS.

ROS robot descriptions (ur_description, franka_description, the vendors' packages) are xacro
files: XML with properties, macros, arguments and includes that the ``xacro`` tool expands into
a URDF. :func:`expand_xacro` runs that expansion through the ``xacro`` package from PyPI (the
ROS tool itself, not a re-implementation), with the arguments ``name:=value`` of
``xacro file.xacro name:=value``. :func:`pincal.kinematics.robots.load_urdf` uses it for every
file whose name ends in ``.xacro``.

``$(find pkg)`` asks ROS's package index where a package lives. With ROS 2 sourced
(``ament_index_python`` importable and the package in it) that answer is used; otherwise the
package is the nearest folder above the xacro file, or beside one of those folders (a colcon
workspace's ``src/``), whose ``package.xml`` names it: a clone of Universal_Robots_ROS2_Description
expands as it is.

The ``xacro`` module is imported only when a xacro file is expanded (``import pincal`` stays
cheap).
"""

from __future__ import annotations

import contextlib
import hashlib
import re
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

from pincal.exceptions import InputError

#: A robot description whose file name ends with this is expanded by xacro.
XACRO_SUFFIX = ".xacro"

_ARGUMENT = re.compile(r"^(?P<name>[A-Za-z_][\w.-]*):=(?P<value>.*)$", re.S)
_PACKAGE_NAME = re.compile(r"<name>\s*([^<\s]+)\s*</name>")


def is_xacro(path: str | Path) -> bool:
    """Whether ``path`` names a xacro file (its name ends in ``.xacro``, e.g. ``ur.urdf.xacro``)."""
    return Path(path).name.lower().endswith(XACRO_SUFFIX)


def parse_xacro_arguments(items: Sequence[str] | None) -> dict[str, str]:
    """``["ur_type:=ur5", "name:=ur"]`` as ``{"ur_type": "ur5", "name": "ur"}`` (the values stay text).

    Raises:
        InputError: an item is not ``name:=value``, or a name is given twice.
    """
    out: dict[str, str] = {}
    for item in items or ():
        match = _ARGUMENT.match(item)
        if match is None:
            raise InputError(f"--xacro-arg {item!r}: expected name:=value (as on xacro's command line)")
        if match["name"] in out:
            raise InputError(f"--xacro-arg {match['name']}: given twice")
        out[match["name"]] = match["value"]
    return out


def expand_xacro(path: str | Path, arguments: Mapping[str, str] | None = None) -> str:
    """The URDF text that ``xacro path name:=value ...`` writes.

    Args:
        path: the xacro file.
        arguments: the xacro arguments (``<xacro:arg>``), ``{name: value}``; values are text.

    Raises:
        InputError: the file is missing, or xacro cannot expand it (its message, one line).
    """
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: no such xacro file")
    import xacro

    mappings = {str(k): str(v) for k, v in (arguments or {}).items()}
    try:
        with _find_packages_near(path.resolve()):
            document = xacro.process_file(str(path), mappings=mappings)
    except Exception as exc:  # xacro raises XacroException, expat errors, NameError, ... from the file's own code
        raise InputError(f"{path}: xacro cannot expand it ({_one_line(exc)})") from exc
    text: str = document.toprettyxml(indent="  ")
    return text


def description_text(path: str | Path, xacro_args: Mapping[str, str] | None = None) -> str:
    """A robot description's URDF text: a URDF file as it is, a xacro file expanded.

    Raises:
        InputError: the file is missing, unreadable, or xacro arguments were given for a plain URDF.
    """
    path = Path(path)
    if is_xacro(path):
        return expand_xacro(path, xacro_args)
    if xacro_args:
        raise InputError(f"{path}: xacro arguments apply to a .xacro file, and this is a URDF")
    try:
        return path.read_text(encoding="utf-8-sig")
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"{path}: cannot read it ({exc})") from exc


def xacro_record(path: str | Path, arguments: Mapping[str, str] | None) -> dict[str, Any]:
    """What ``report.json`` keeps of a xacro source: the file's SHA-256 and the arguments given."""
    return {
        "sha256": hashlib.sha256(Path(path).read_bytes()).hexdigest(),
        "arguments": dict(arguments or {}),
    }


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def find_package(name: str, start: Path) -> str:
    """Folder of ROS package ``name`` for ``$(find name)``: ROS's index, else a folder near ``start``.

    Raises:
        InputError: no such package is found (the message says where it looked).
    """
    with contextlib.suppress(Exception):  # no ROS 2, or the package is not in its index
        from ament_index_python.packages import get_package_share_directory

        return str(get_package_share_directory(name))
    for folder in start.parents:
        for candidate in (folder, *_subfolders(folder)):
            if _package_name(candidate) == name:
                return str(candidate)
    raise InputError(
        f"$(find {name}): not in ROS's package index (ament_index_python) and no folder above {start} "
        f"or beside one of them has a package.xml naming {name!r}"
    )


def _subfolders(folder: Path) -> list[Path]:
    try:
        return sorted(p for p in folder.iterdir() if p.is_dir())
    except OSError:
        return []


def _package_name(folder: Path) -> str | None:
    manifest = folder / "package.xml"
    try:
        match = _PACKAGE_NAME.search(manifest.read_text(encoding="utf-8", errors="replace"))
    except OSError:
        return None
    return match[1] if match else None


@contextlib.contextmanager
def _find_packages_near(path: Path) -> Iterator[None]:
    """Let xacro's ``$(find pkg)`` use :func:`find_package` while one file is expanded.

    xacro 2.x resolves ``$(find)`` through ``substitution_args._eval_find`` (ROS's package
    index only); it is replaced for the expansion and restored after.
    """
    from xacro import substitution_args

    original = getattr(substitution_args, "_eval_find", None)
    table = getattr(substitution_args, "_eval_dict", None)
    if original is None or not isinstance(table, dict):  # another xacro layout: its own $(find)
        yield
        return

    def find(pkg: str) -> str:
        return find_package(pkg, path)

    original_eval = table.get("find")
    substitution_args._eval_find = find
    table["find"] = find
    try:
        yield
    finally:
        substitution_args._eval_find = original
        table["find"] = original_eval

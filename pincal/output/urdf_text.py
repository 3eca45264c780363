r"""The text of a URDF: locating each joint's ``<origin>`` tag, rewriting it, and the numbers written there.

:func:`read_urdf_text` finds the ``<origin ...>`` start tag of every top-level joint in the file's
own text (lxml finds the elements, a regular expression over the text with comments, CDATA and
processing instructions masked finds the tags, and the two must agree), so that
:meth:`_UrdfText.with_origins` can replace only those tags and copy every other byte. Numbers
are written at full round-trip precision (:func:`_number`, ``repr``); rotations as URDF
roll-pitch-yaw, :math:`R = R_z(y) R_y(p) R_x(r)` (:func:`rpy_from_matrix`, exact to a few ulps
at every pitch, and :func:`matrix_from_rpy`). :func:`pincal.output.export.export_urdf` uses this to
write the calibrated URDF.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike

from pincal.exceptions import InputError
from pincal.kinematics.lie import Array


# ---------------------------------------------------------------------- URDF numbers
def rpy_from_matrix(R: Array) -> Array:
    r"""URDF roll, pitch, yaw of a rotation, :math:`R = R_z(y) R_y(p) R_x(r)`, accurate at gimbal lock.

    Pitch is :math:`\mathrm{atan2}(-R_{20}, \sqrt{R_{00}^2 + R_{10}^2})` (exact near
    :math:`\pm\pi/2`, where an arcsine is not), yaw :math:`\mathrm{atan2}(R_{10}, R_{00})`, and roll
    is read from :math:`R_y(p)^T R_z(y)^T R`, which makes up for whatever yaw the ill-conditioned
    first column gave: the three angles rebuild ``R`` to a few ulps for every pitch.
    """
    R = np.asarray(R, dtype=float)
    pitch = math.atan2(-R[2, 0], math.hypot(R[0, 0], R[1, 0]))
    yaw = math.atan2(R[1, 0], R[0, 0])
    M = _rot("y", pitch).T @ _rot("z", yaw).T @ R
    roll = math.atan2(M[2, 1], M[1, 1])
    return np.array([roll, pitch, yaw])


def matrix_from_rpy(rpy: ArrayLike) -> Array:
    """:math:`R_z(y) R_y(p) R_x(r)`, the URDF convention (as Pinocchio's ``rpy.rpyToMatrix``)."""
    r, p, y = (float(a) for a in np.asarray(rpy, dtype=float).reshape(3))
    return _rot("z", y) @ _rot("y", p) @ _rot("x", r)


def _rot(axis: str, angle: float) -> Array:
    c, s = math.cos(angle), math.sin(angle)
    i, j = {"x": (1, 2), "y": (2, 0), "z": (0, 1)}[axis]
    R = np.eye(3)
    R[i, i], R[i, j], R[j, i], R[j, j] = c, -s, s, c
    return R


def _number(x: float) -> str:
    """Shortest text that reads back to the same double (``repr``), without a negative zero."""
    return repr(float(x) + 0.0)


# ---------------------------------------------------------------------- editing the URDF text
_HIDDEN = re.compile(r"<!--.*?-->|<!\[CDATA\[.*?\]\]>|<\?.*?\?>", re.S)
_START_TAG = re.compile(
    r"""<(?P<name>joint|origin)(?P<attrs>(?:\s+[\w:.-]+\s*=\s*(?:"[^"]*"|'[^']*'))*)(?P<space>\s*)(?P<end>/?>)"""
)


@dataclass(frozen=True)
class _UrdfText:
    """A URDF's text with the position of every top-level joint's ``<origin>`` start tag.

    Attributes:
        text: the file as read.
        origin_tags: joint name -> ``(start, end)`` of its ``<origin ...>`` tag, or of the
            joint's own start tag when it has no origin (an identity origin).
        has_origin: joint name -> whether it has an ``<origin>`` element.
        origins: joint name -> the origin as written.
    """

    text: str
    origin_tags: dict[str, tuple[int, int]]
    has_origin: dict[str, bool]
    origins: dict[str, pin.SE3]

    def with_origins(self, origins: Mapping[str, pin.SE3], note: str) -> str:
        """The text with these joints' origins rewritten and ``note`` as a comment after the XML declaration."""
        edits = []
        for name, M in origins.items():
            start, end = self.origin_tags[name]
            values = {"xyz": _numbers(M.translation), "rpy": _numbers(rpy_from_matrix(M.rotation))}
            tag = self.text[start:end]
            if self.has_origin[name]:
                edits.append((start, end, _set_attributes(tag, values)))
            else:
                edits.append((end, end, f'<origin xyz="{values["xyz"]}" rpy="{values["rpy"]}"/>'))
        text = self.text
        for start, end, new in sorted(edits, reverse=True):
            text = text[:start] + new + text[end:]
        declaration = re.match(r"\s*<\?xml[^>]*\?>[ \t]*\r?\n?", text)
        cut = declaration.end() if declaration else 0
        newline = "\r\n" if "\r\n" in text else "\n"
        return text[:cut] + f"<!-- {note.replace('--', '- -')} -->" + newline + text[cut:]


def _numbers(values: Array) -> str:
    return " ".join(_number(x) for x in values)


def _set_attributes(tag: str, values: Mapping[str, str]) -> str:
    """``tag`` with the values of its ``xyz``/``rpy`` attributes replaced (added when missing)."""
    for name, value in values.items():
        pattern = re.compile(rf"""(\s{name}\s*=\s*)(["'])[^"']*\2""")
        match = pattern.search(tag)
        if match:
            tag = tag[: match.start()] + f"{match[1]}{match[2]}{value}{match[2]}" + tag[match.end() :]
        else:
            tag = tag.replace("<origin", f'<origin {name}="{value}"', 1)
    return tag


def read_urdf_text(path: Path) -> _UrdfText:
    """Read a URDF and locate each top-level joint's ``<origin>`` in its text (lxml finds the elements)."""
    from lxml import etree

    raw = path.read_bytes()
    try:
        text = raw.decode("utf-8-sig")
        root = etree.fromstring(raw, etree.XMLParser(resolve_entities=False, no_network=True))
    except (UnicodeDecodeError, etree.XMLSyntaxError) as exc:
        raise InputError(f"{path}: not a UTF-8 XML file ({exc})") from exc
    masked = _HIDDEN.sub(lambda m: re.sub(r"[^\n]", " ", m[0]), text)
    tags = list(_START_TAG.finditer(masked))
    elements = list(root.iter("joint", "origin"))
    lines = [masked.count("\n", 0, m.end()) + 1 for m in tags]
    if [m["name"] for m in tags] != [e.tag for e in elements] or lines != [e.sourceline for e in elements]:
        raise InputError(f"{path}: cannot match the <joint> and <origin> tags of the text to its XML elements")
    span = {id(e): (m.start(), m.end()) for e, m in zip(elements, tags, strict=True)}
    origin_tags, has_origin, origins = {}, {}, {}
    for joint in root.findall("joint"):
        name = joint.get("name")
        origin = joint.find("origin")
        has_origin[name] = origin is not None
        origin_tags[name] = span[id(origin if origin is not None else joint)]
        if origin is None:
            origins[name] = pin.SE3.Identity()
            continue
        xyz = [float(x) for x in origin.get("xyz", "0 0 0").split()]
        rpy = [float(x) for x in origin.get("rpy", "0 0 0").split()]
        origins[name] = pin.SE3(matrix_from_rpy(rpy), np.array(xyz))
    return _UrdfText(text, origin_tags, has_origin, origins)

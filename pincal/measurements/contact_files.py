"""Measurement files of rows without a reading: touch probes, pointed tools, ball bars.

Such a file has the joint columns, ``target`` (the feature's label), ``feature`` (``point``,
``sphere``, ``plane`` or ``pair``), and ``radius`` (spheres) and ``length`` (pairs) in a length
unit; no ``x, y, z`` (docs/reference/csv-formats.md, "Touch probe and ball-bar files").
:func:`contact_features` checks what the rows say about each feature (one kind per label, a
radius on every row of a sphere and only there, the same radius throughout, exactly two rows at
different joints per pair, ...) and names the file, line and column of the first problem;
:func:`contact_cells` writes a set's rows back in the same columns.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from pincal.measurements.csv_format import DataError
from pincal.measurements.features import FEATURE_KINDS, Feature

if TYPE_CHECKING:
    from pincal.measurements.sets import MeasurementSet

_SIZE = {"sphere": "radius", "pair": "length"}


@dataclass(frozen=True)
class ContactRows:
    """What a contact file's rows say, cell by cell (SI), before the features are checked.

    Attributes:
        lines: ``(N,)`` line number of each row.
        labels: each row's feature label.
        kinds: each row's feature kind.
        radii: ``(N,)`` radius [m], NaN where the cell is empty or the column absent.
        lengths: ``(N,)`` length [m], NaN likewise.
        headers: the header text of the ``feature``, ``target``, ``radius`` and ``length`` columns
            (those present).
    """

    lines: np.ndarray
    labels: list[str]
    kinds: list[str]
    radii: np.ndarray
    lengths: np.ndarray
    headers: dict[str, str]


def parse_feature_kind(cell: str, where: str, line: int, header: str) -> str:
    """A ``feature`` cell: one of :data:`~pincal.measurements.features.FEATURE_KINDS` (case as written)."""
    if cell not in FEATURE_KINDS:
        raise DataError(
            where,
            f"{cell!r}: expected a feature kind, one of {', '.join(FEATURE_KINDS)}"
            + (" (empty: every row touches a feature)" if not cell else ""),
            line=line,
            columns=header,
        )
    return cell


def contact_features(where: str, rows: ContactRows, joints: np.ndarray, weights: np.ndarray) -> dict[str, Feature]:
    """The feature of each label, checked against every row that touches it.

    Raises:
        DataError: a label with two kinds, a sphere row without a radius (or a radius elsewhere),
            radii or lengths that differ within a feature, a pair without exactly two rows, a
            pair's two rows at the same joints or with different weights.
    """
    headers = rows.headers
    first: dict[str, int] = {}
    for r, (label, kind) in enumerate(zip(rows.labels, rows.kinds, strict=True)):
        k = first.setdefault(label, r)
        if rows.kinds[k] != kind:
            raise DataError(
                where,
                f"feature {label!r} is a {rows.kinds[k]} on line {rows.lines[k]} and a {kind} here; a feature has one "
                "kind (give different features different target labels)",
                line=int(rows.lines[r]),
                columns=headers["feature"],
            )
        for size, values in (("radius", rows.radii), ("length", rows.lengths)):
            _check_size(where, rows, r, k, size, values)
    features: dict[str, Feature] = {}
    for label, k in first.items():
        kind = rows.kinds[k]
        radius = float(rows.radii[k]) if kind == "sphere" else None
        length = float(rows.lengths[k]) if kind == "pair" else None
        features[label] = Feature(kind, radius_m=radius, length_m=length)
        if kind == "pair":
            _check_pair(where, rows, label, joints, weights)
    return features


def _check_size(where: str, rows: ContactRows, r: int, k: int, size: str, values: np.ndarray) -> None:
    """Row ``r``'s radius or length cell against its feature (whose first row is ``k``)."""
    kind, label, line = rows.kinds[r], rows.labels[r], int(rows.lines[r])
    needs = _SIZE.get(kind) == size
    value = float(values[r])
    header = rows.headers.get(size)
    if needs and math.isnan(value):
        where_given = f"the {header!r} cell is empty" if header else f"the file has no {size} column"
        raise DataError(
            where,
            f"a {kind} row needs its {size} ({where_given}); give e.g. {size}[mm]",
            line=line,
            columns=header or rows.headers["feature"],
        )
    if not needs and not math.isnan(value):
        raise DataError(
            where,
            f"a {kind} takes no {size} (only a {'sphere' if size == 'radius' else 'pair'} does); leave the cell empty",
            line=line,
            columns=header or (),
        )
    if needs and not value > 0:
        raise DataError(where, f"a {size} must be positive", line=line, columns=header or ())
    if needs and value != float(values[k]):
        raise DataError(
            where,
            f"{kind} {label!r}: {size} {value * 1e3:.6g} mm here, {float(values[k]) * 1e3:.6g} mm on line "
            f"{int(rows.lines[k])}; a feature has one {size}",
            line=line,
            columns=header or (),
        )


def _check_pair(where: str, rows: ContactRows, label: str, joints: np.ndarray, weights: np.ndarray) -> None:
    """A pair: exactly two rows, at different joint values, with one weight."""
    members = [r for r, other in enumerate(rows.labels) if other == label]
    lines = [int(rows.lines[r]) for r in members]
    target = rows.headers.get("target", rows.headers["feature"])
    if len(members) != 2:
        raise DataError(
            where,
            f"pair {label!r} has {_rows(lines)}; a pair needs exactly 2: label each pair in the target column",
            line=lines[min(2, len(lines) - 1)],
            columns=target,
        )
    a, b = members
    if np.array_equal(joints[a], joints[b]):
        raise DataError(
            where,
            f"pair {label!r}: both rows at the same joint values (lines {lines[0]} and {lines[1]}); its two tool "
            "points are measured at two configurations",
            line=lines[1],
        )
    if weights[a] != weights[b]:
        raise DataError(
            where,
            f"pair {label!r}: weights {weights[a]:g} (line {lines[0]}) and {weights[b]:g}; both rows of a pair carry "
            "the pair's weight",
            line=lines[1],
            columns="weight",
        )


def contact_cells(mset: MeasurementSet, length_unit: str, scale: float) -> tuple[list[str], list[list[str]]]:
    """The ``target, feature`` (and ``radius``, ``length``) header cells and row cells of rows without a reading.

    Args:
        mset: rows without a reading.
        length_unit: the unit the radius and length are written in (``"m"``, ``"mm"``, ``"um"``).
        scale: SI size of one ``length_unit``.
    """
    suffix = "" if length_unit == "m" else f"[{length_unit}]"
    kinds = {feature.kind for feature in mset.features}
    header = ["target", "feature"]
    sizes = [name for kind, name in _SIZE.items() if kind in kinds]
    header += [f"{name}{suffix}" for name in sizes]
    cells = []
    for k in np.asarray(mset.targets).tolist():
        feature = mset.features[k]
        row = [mset.target_labels[k], feature.kind]
        for name in sizes:
            value = feature.radius_m if name == "radius" else feature.length_m
            row.append("" if value is None else repr(value / scale))
        cells.append(row)
    return header, cells


def _rows(lines: list[int]) -> str:
    """``1 row (line 8)`` or ``3 rows (lines 4, 7, 9)``."""
    if len(lines) == 1:
        return f"1 row (line {lines[0]})"
    return f"{len(lines)} rows (lines {', '.join(map(str, lines))})"

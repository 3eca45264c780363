"""Labels of reflectors and features: their natural order, and the dense indices a set keeps in ``targets``."""

from __future__ import annotations

import re

import numpy as np

from pincal.exceptions import InputError, ShapeError


def natural_key(label: str) -> tuple[tuple[int, int | str], ...]:
    """Sort key that orders ``SMR2`` before ``SMR10`` and ``-1`` before ``2`` before ``10``."""
    if re.fullmatch(r"-?\d+", label):
        return ((0, int(label)),)
    return tuple((0, int(part)) if part.isdigit() else (1, part) for part in re.split(r"(\d+)", label) if part)


def target_indices(targets: object, labels: tuple[str, ...], N: int) -> tuple[np.ndarray, tuple[str, ...]]:
    """Dense indices into the labels, and the labels, of the ``targets`` argument of a set."""
    if targets is None:
        if labels and len(labels) != 1:
            raise InputError(f"target_labels {labels!r} given without targets")
        return np.zeros(N, dtype=int), tuple(labels) or ("0",)
    values = np.asarray(targets)
    if values.shape != (N,):
        raise ShapeError("targets", f"({N},)", values.shape)
    if labels:
        labels = tuple(str(label) for label in labels)
        if len(set(labels)) != len(labels):
            raise InputError(f"target_labels {labels!r}: labels must be distinct")
        if N and not np.issubdtype(values.dtype, np.integer):
            raise InputError(f"with target_labels, targets are indices into them; got an array of dtype {values.dtype}")
        if N and (values.min() < 0 or values.max() >= len(labels)):
            k = int(np.flatnonzero((values < 0) | (values >= len(labels)))[0])
            raise InputError(f"row {k}: target index {int(values[k])} outside the {len(labels)} target_labels")
        return values.astype(int), labels
    if N and values.dtype.kind == "f":
        if not np.all(np.isfinite(values)) or not np.all(values == np.round(values)):
            raise InputError("numeric targets must be integers (reflector labels such as 1, 2, 3)")
        values = values.astype(np.int64)
    if N and values.dtype.kind not in "iu" + "UO":
        raise InputError(f"targets must be integers or names (reflector labels), got an array of dtype {values.dtype}")
    text = [str(v).strip() for v in values.tolist()]
    if any(not t for t in text):
        k = next(i for i, t in enumerate(text) if not t)
        raise InputError(f"row {k}: empty target label")
    unique = tuple(sorted(set(text), key=natural_key)) or ("0",)
    position = {label: k for k, label in enumerate(unique)}
    return np.array([position[t] for t in text], dtype=int), unique

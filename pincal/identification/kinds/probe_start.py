r"""Closed-form start values of a touch probe: the tool point and every feature, on the nominal model.

The tool point :math:`t` comes from, in this order: the user (``tool_points=``, ``--tool-point``);
the pivot calibration of the rows on fixed points (:func:`.contact_geometry.pivot_calibration`,
exact least squares); or, for spheres, planes and pairs only, alternated fits from the tool
origin: the features fitted to the current tool points, then :math:`t` by linear least squares
with the features held, :data:`ROUNDS` times. The linear equations for :math:`t`, with
:math:`x_j = R_j t + p_j`:

- plane: :math:`n^T R_j\, t = d - n\cdot p_j`;
- sphere: :math:`|R_j t + p_j - c|^2 = \rho^2` is linear in :math:`(t, s = |t|^2)`:
  :math:`2 (p_j - c)^T R_j\, t + s = \rho^2 - |p_j - c|^2`;
- pair: one Gauss-Newton row at the current :math:`t`, :math:`u^T (R_a - R_b)\,\delta t = L - |x_a - x_b|`.

The features then get their closed-form fits at the final tool point. Levenberg-Marquardt on
every nuisance parameter (:func:`~pincal.identification.preparation.registered_nominal`) refines
the whole start.
"""

from __future__ import annotations

import numpy as np

from pincal.exceptions import InputError
from pincal.identification.kinds.contact_geometry import (
    MIN_ROWS,
    FeatureGeometry,
    fit_plane,
    fit_point,
    fit_sphere,
    pivot_calibration,
)
from pincal.kinematics.lie import Array
from pincal.measurements.features import Feature
from pincal.measurements.sets import MeasurementSet

#: Rounds of alternated feature fits and tool-point updates (no pivot rows, no given tool point).
ROUNDS = 30


def fit_feature(feature: Feature, x: Array) -> FeatureGeometry:
    """The closed-form fit of one feature to its rows' tool points ``(M, 3)`` [m]."""
    if feature.kind == "point":
        return FeatureGeometry("point", centre=fit_point(x))
    if feature.kind == "sphere":
        assert feature.radius_m is not None
        return FeatureGeometry("sphere", centre=fit_sphere(x, feature.radius_m))
    if feature.kind == "plane":
        n, d = fit_plane(x)
        return FeatureGeometry("plane", normal=n, offset=d)
    return FeatureGeometry("pair")


def fit_features(T: Array, t: Array, mset: MeasurementSet) -> dict[str, FeatureGeometry]:
    """Every feature fitted to the tool points ``T_j t`` of its rows.

    Raises:
        InputError: a feature with fewer rows than its fit needs (named, with the count).
    """
    x = T[:, :3, :3] @ t + T[:, :3, 3]
    targets = np.asarray(mset.targets)
    out = {}
    for k, (label, feature) in enumerate(zip(mset.target_labels, mset.features, strict=True)):
        rows = np.flatnonzero(targets == k)
        if rows.size == 0:
            continue
        if rows.size < MIN_ROWS[feature.kind]:
            raise InputError(
                f"{mset.source}: feature {label!r} ({feature.kind}) has {rows.size} row(s); "
                f"a {feature.kind} needs {MIN_ROWS[feature.kind]} or more (more rows than unknowns tell the "
                "kinematics something)"
            )
        try:
            out[label] = fit_feature(feature, x[rows])
        except InputError as exc:
            raise InputError(f"{mset.source}: feature {label!r}: {exc}") from None
    return out


def _tool_point_step(T: Array, t: Array, mset: MeasurementSet, geometry: dict[str, FeatureGeometry]) -> Array:
    """The tool point by linear least squares with the features held (module docstring)."""
    R, p = T[:, :3, :3], T[:, :3, 3]
    rows: list[Array] = []
    rhs: list[float] = []
    spheres = any(f.kind == "sphere" for f in mset.features)
    targets = np.asarray(mset.targets)
    x = R @ t + p
    for k, (label, feature) in enumerate(zip(mset.target_labels, mset.features, strict=True)):
        members = np.flatnonzero(targets == k)
        g = geometry.get(label)
        if feature.kind == "point" and g is not None and g.centre is not None:
            for j in members:
                rows += list(np.c_[R[j], np.zeros((3, int(spheres)))])
                rhs += list(g.centre - p[j])
        elif feature.kind == "plane" and g is not None and g.normal is not None and g.offset is not None:
            for j in members:
                rows.append(np.r_[g.normal @ R[j], np.zeros(int(spheres))])
                rhs.append(g.offset - g.normal @ p[j])
        elif feature.kind == "sphere" and g is not None and g.centre is not None:
            for j in members:
                w = p[j] - g.centre
                rows.append(np.r_[2 * w @ R[j], 1.0])
                rhs.append(float(feature.radius_m) ** 2 - w @ w)  # type: ignore[arg-type]
        elif feature.kind == "pair" and members.size == 2:
            a, b = members
            w = x[a] - x[b]
            u = w / np.linalg.norm(w)
            row = u @ (R[a] - R[b])
            rows.append(np.r_[row, np.zeros(int(spheres))])
            rhs.append(float(feature.length_m) - float(np.linalg.norm(w)) + row @ t)  # type: ignore[arg-type]
    solution = np.linalg.lstsq(np.array(rows), np.array(rhs), rcond=None)[0]
    return solution[:3]


def start_geometry(
    T: Array, mset: MeasurementSet, tool_point: Array | None
) -> tuple[Array, dict[str, FeatureGeometry]]:
    """The start tool point ``(3,)`` [m] and feature geometry on the poses ``T`` (module docstring).

    Args:
        T: ``(N, 4, 4)`` tool poses of the rows (the nominal model's).
        mset: the rows (without readings).
        tool_point: the user's tool point, or None.
    """
    targets = np.asarray(mset.targets)
    kinds = [mset.features[k].kind for k in targets.tolist()]
    on_points = np.flatnonzero(np.array([kind == "point" for kind in kinds], dtype=bool))
    if tool_point is not None:
        t = np.asarray(tool_point, dtype=float)
    elif on_points.size:
        labels = sorted({int(targets[j]) for j in on_points})
        index = {k: i for i, k in enumerate(labels)}
        try:
            t, _ = pivot_calibration(T[on_points], np.array([index[int(targets[j])] for j in on_points]), len(labels))
        except InputError as exc:
            raise InputError(f"{mset.source}: {exc}") from None
    else:
        t = np.zeros(3)
        for _ in range(ROUNDS):
            step = _tool_point_step(T, t, mset, fit_features(T, t, mset))
            if np.linalg.norm(step - t) < 1e-12:
                break
            t = step
    return t, fit_features(T, t, mset)


def pair_rows(mset: MeasurementSet, whole: bool = True) -> tuple[np.ndarray, Array]:
    """``(P, 2)`` the two rows of each pair the rows hold, and the pairs' lengths ``(P,)`` [m].

    Args:
        mset: rows without a reading.
        whole: a pair with one row here is an error (else it is left out: a sample of configurations).

    Raises:
        InputError: a pair with other than two rows (one, with ``whole``), or both at the same joints.
    """
    targets = np.asarray(mset.targets)
    pairs, lengths = [], []
    for k, feature in enumerate(mset.features):
        members = np.flatnonzero(targets == k)
        if feature.kind != "pair" or members.size == 0 or (members.size == 1 and not whole):
            continue
        label = mset.target_labels[k]
        if members.size != 2:
            lines = ", ".join(str(int(line)) for line in np.asarray(mset.rows)[members])
            raise InputError(
                f"{mset.source}: pair {label!r} has {members.size} of its 2 rows (lines {lines}); a pair needs both"
            )
        if np.array_equal(mset.joints[members[0]], mset.joints[members[1]]):
            raise InputError(f"{mset.source}: pair {label!r}: both rows at the same joints")
        pairs.append(members)
        lengths.append(feature.length_m)
    return np.array(pairs, dtype=int).reshape(-1, 2), np.array(lengths, dtype=float)


def fit_unseen(
    mset: MeasurementSet, x: Array, seen: set[str], geometry: dict[str, FeatureGeometry]
) -> dict[str, FeatureGeometry]:
    """Every feature of the rows: its fitted ``geometry`` where ``seen`` (and pairs), else fitted to tool points ``x``.

    The validation rows of a calibration (:meth:`~.probe.TouchProbe.carry`): a feature only they
    touch is fitted to where the calibrated model puts their tool points ``(N, 3)``.

    Raises:
        InputError: such a feature with fewer rows than its closed-form fit needs.
    """
    targets = np.asarray(mset.targets)
    out = {}
    for k, (label, feature) in enumerate(zip(mset.target_labels, mset.features, strict=True)):
        if label in seen or feature.kind == "pair":
            out[label] = geometry.get(label, FeatureGeometry("pair"))
            continue
        rows = np.flatnonzero(targets == k)
        if len(rows) < MIN_ROWS[feature.kind]:
            raise InputError(
                f"{mset.source}: feature {label!r} ({feature.kind}) only in the validation rows, with {len(rows)} "
                f"row(s); fitting it needs {MIN_ROWS[feature.kind]}"
            )
        out[label] = fit_feature(feature, x[rows])
    return out

r"""Candidates for a touch probe or a ball bar: configurations that touch given features, and their rows.

Pose selection (:mod:`pincal.identification.pose_selection`) needs the rows a kind would record at
candidate configurations. For rows without a reading a random configuration touches nothing: the
tool point must be *on* a feature. The features to plan around are given in the base frame as
:class:`~pincal.identification.kinds.drawing.Feature`: a pivot (``"point"``, its ``centre``), a
sphere (``centre``, ``radius``: the tool point's distance from the centre), a plane's face
(``centre``: a point on it, ``normal``, ``extent``: how far from that point the face may be
touched); a ball bar by its length.

:func:`plan_contacts` (the kinds' ``candidate_configurations``) shares the candidates between
the features in turn, and the bar: a point is drawn on the feature (the pivot itself; the upper
half of a sphere, as :func:`~pincal.measurements.contact_simulation.upper_directions`; uniformly
in the disc of radius ``extent`` about a face's point) and the joints that put the nominal tool
point there are found as the simulation finds them, by damped least-squares inverse kinematics
from the random configurations whose tool point is nearest
(:func:`~pincal.measurements.contact_simulation.configurations_reaching`), so that the
orientations vary; a bar placement is a random configuration at one end and the other end
``length`` away in a random direction
(:func:`~pincal.measurements.contact_simulation.bar_placements`), its two configurations
consecutive. Points the arm cannot reach within the limits (and the workspace box) are left out.

:func:`contact_rows` (the kinds' ``candidate_rows``): a row for each candidate and feature on
which the nominal model puts the tool point, within ``tolerance_m`` (default
:data:`CONTACT_TOLERANCE_M`; a face: and within its ``extent`` of its point), and a ball-bar
pair for each two consecutive candidates that touch no feature and whose tool points lie the
bar's length apart within the same tolerance (scanned in order, a candidate in one pair at
most). Planned candidates touch exactly (to the solver's 1e-10 m); configurations taught on the
real robot touch only within the robot's errors: give a tolerance of that size (e.g. 2 mm;
``select-poses --contact-tolerance``), at the price of an odd false contact (a tool point that
happens to pass within it of another feature, two neighbours that happen to lie a bar's length
apart). The selection uses the rows' Jacobian, not their residuals, so a taught contact's miss
does not matter. A pair's two candidates form one *unit*, chosen together
(:attr:`~.base.CandidateRows.candidate_units`).
"""

from __future__ import annotations

import re
from collections.abc import Callable, Sequence

import numpy as np
from numpy.typing import ArrayLike

from pincal.exceptions import InputError
from pincal.identification.kinds.base import CandidateRows, MeasurementKind
from pincal.identification.kinds.contact_geometry import FeatureGeometry, orthonormal_basis
from pincal.identification.kinds.drawing import Feature
from pincal.kinematics import lie
from pincal.kinematics.lie import Array
from pincal.kinematics.poe import PoeModel
from pincal.measurements.contact_simulation import bar_placements, configurations_reaching, upper_directions
from pincal.measurements.features import MAX_FEATURE_LENGTH_M
from pincal.measurements.features import Feature as Contact
from pincal.measurements.sets import MeasurementSet
from pincal.measurements.simulation import tool_in_box

#: A candidate touches a feature when the nominal model puts its tool point this close to it [m] (default).
CONTACT_TOLERANCE_M = 1e-6
#: The shapes a probe plans around (a ball bar is given by its length).
PLANNED_SHAPES = ("point", "sphere", "plane")


def checked_features(features: Sequence[Feature] | None, length_m: float | None) -> tuple[Feature, ...]:
    """The features to plan around, checked (a plane's normal made unit), and the bar's length.

    Raises:
        InputError: neither features nor a length; a feature of another shape, without a
            finite centre, with a radius, normal or extent that is not usable; labels repeated
            or taken by the bar's placements (``bar1``, ``bar2``, ...).
    """
    given = tuple(features or ())
    if not given and length_m is None:
        raise InputError(
            "a touch probe plans its poses around the features it touches: give them (select-poses --feature LABEL "
            "point|sphere|plane ... [mm], --ball-bar L [mm]; features=(Feature, ...), length_m= in Python)"
        )
    if length_m is not None and not 0 < float(length_m) < MAX_FEATURE_LENGTH_M:
        raise InputError(f"ball bar: expected a positive length below {MAX_FEATURE_LENGTH_M:g} m, got {length_m!r}")
    out, labels = [], set()
    for f in given:
        where = f"feature {f.label!r}"
        if not f.label or f.label in labels:
            raise InputError(f"{where}: labels must be distinct and not empty")
        if length_m is not None and re.fullmatch(r"bar\d+", f.label):
            raise InputError(f"{where}: the label is taken by the ball bar's placements (bar1, bar2, ...)")
        labels.add(f.label)
        if f.shape not in PLANNED_SHAPES:
            raise InputError(f"{where}: a probe plans around a {', '.join(PLANNED_SHAPES)}, not a {f.shape}")
        centre = np.asarray(f.centre, dtype=float)
        if centre.shape != (3,) or not np.all(np.isfinite(centre)):
            raise InputError(f"{where}: expected a finite point X Y Z")
        if f.shape == "sphere" and not 0 < f.radius < MAX_FEATURE_LENGTH_M:
            raise InputError(f"{where}: a sphere needs a positive radius, got {f.radius * 1e3:g} mm")
        normal = np.asarray(f.normal, dtype=float)
        if f.shape == "plane":
            norm = float(np.linalg.norm(normal)) if normal.shape == (3,) and np.all(np.isfinite(normal)) else 0.0
            if not norm > 0 or not f.extent > 0:
                raise InputError(f"{where}: a plane needs a non-zero normal NX NY NZ and a positive extent")
            normal = normal / norm
        out.append(Feature(f.label, f.shape, centre, f.radius, normal, f.extent))
    return tuple(out)


def _tool_point(tool_points: ArrayLike | None) -> Array:
    t = np.zeros(3) if tool_points is None else np.asarray(tool_points, dtype=float).reshape(-1)
    if t.shape != (3,) or not np.all(np.isfinite(t)):
        raise InputError(f"tool_points: expected one tool point (3 numbers [m]), got {t.size} numbers")
    return t


def distance_m(feature: Feature, x: Array, tolerance_m: float = CONTACT_TOLERANCE_M) -> Array:
    """``(M,)`` distance of points ``(M, 3)`` from a planned feature [m] (a face: inf beyond its extent + tolerance)."""
    w = x - feature.centre
    if feature.shape == "point":
        return np.linalg.norm(w, axis=1)
    if feature.shape == "sphere":
        return np.abs(np.linalg.norm(w, axis=1) - feature.radius)
    height = w @ feature.normal
    along = np.linalg.norm(w - height[:, None] * feature.normal, axis=1)
    return np.where(along <= feature.extent + tolerance_m, np.abs(height), np.inf)


def contact_rows(
    cls: Callable[..., MeasurementKind],
    nominal: PoeModel,
    Q: Array,
    features: Sequence[Feature] | None = None,
    tool_points: ArrayLike | None = None,
    length_m: float | None = None,
    tolerance_m: float | None = None,
) -> CandidateRows:
    """The kind ``cls`` on noise-free rows at candidates ``Q`` (module docstring), started at the given geometry.

    Returns:
        The kind (its zero nuisance: the nominal tool point, the given features), the candidate
        of each item and the unit of each candidate (a pair's two: the first one's index).

    Raises:
        InputError: as :func:`checked_features`, a tolerance that is not positive, or no candidate
            touches anything.
    """
    planned = checked_features(features, length_m)
    tolerance = CONTACT_TOLERANCE_M if tolerance_m is None else float(tolerance_m)
    if not 0 < tolerance < 1.0:
        raise InputError(f"contact tolerance: expected a positive length below 1 m, got {tolerance!r}")
    t = _tool_point(tool_points)
    Q = np.asarray(Q, dtype=float)
    x = lie.act(nominal.forward(Q), np.broadcast_to(t, (len(Q), 3)))
    row_candidate: list[int] = []
    labels: list[str] = []
    described: dict[str, Contact] = {}
    geometry: dict[str, FeatureGeometry] = {}
    for f in planned:
        on = np.flatnonzero(distance_m(f, x, tolerance) <= tolerance)
        if not len(on):
            continue
        row_candidate += on.tolist()
        labels += [f.label] * len(on)
        described[f.label] = Contact(f.shape, radius_m=f.radius if f.shape == "sphere" else None)
        if f.shape == "plane":
            geometry[f.label] = FeatureGeometry("plane", normal=f.normal, offset=float(f.normal @ f.centre))
        else:
            geometry[f.label] = FeatureGeometry(f.shape, centre=f.centre)
    units = np.arange(len(Q))
    if length_m is not None:
        free = np.ones(len(Q), dtype=bool)
        free[row_candidate] = False  # a bar's ends touch no other feature
        c = 0
        while c + 1 < len(Q):
            if free[c] and free[c + 1] and abs(np.linalg.norm(x[c] - x[c + 1]) - length_m) <= tolerance:
                label = f"bar{int(np.sum(units != np.arange(len(Q)))) + 1}"
                described[label] = Contact("pair", length_m=length_m)
                row_candidate += [c, c + 1]
                labels += [label, label]
                units[c + 1] = c
                c += 2
            else:
                c += 1
    if not row_candidate:
        raise InputError(
            f"none of the {len(Q)} candidates puts the nominal tool point on a feature (within {tolerance * 1e3:g} mm)"
            f"{' or two of them a bar length apart' if length_m else ''}"
        )
    rows = MeasurementSet.from_contacts(
        Q[row_candidate],
        labels,
        described,
        joint_names=nominal.joint_names,
        source="simulated: noise-free contacts of the nominal model at candidate configurations",
    )
    kind = cls(rows, t, True, geometry, nominal)
    return CandidateRows(kind, np.asarray(row_candidate, dtype=int)[kind.layout.item_rows[:, 0]], units)


def plan_contacts(
    nominal: PoeModel,
    n: int,
    rng: np.random.Generator,
    workspace: tuple[Array, Array] | None,
    joint_bounds: tuple[Array, Array] | None,
    features: Sequence[Feature] | None = None,
    tool_points: ArrayLike | None = None,
    length_m: float | None = None,
    tolerance_m: float | None = None,
) -> Array:
    """Up to ``n`` configurations touching the features in turn, then the bar's placements (module docstring).

    ``tolerance_m`` is :func:`contact_rows`' (planned contacts are exact).

    Returns:
        ``(n', n_joints)`` joint values, ``n' <= n``, a placement's two ends consecutive.

    Raises:
        InputError: as :func:`checked_features`, ``n`` below 1, or nothing reachable at all.
    """
    planned = checked_features(features, length_m)
    t = _tool_point(tool_points)
    if n < 1:
        raise InputError(f"plan at least one candidate, got {n}")
    shares = np.full(len(planned) + (length_m is not None), n // (len(planned) + (length_m is not None)))
    shares[: n - int(shares.sum())] += 1
    found = []
    for f, m in zip(planned, shares, strict=False):
        points = _points_on(f, int(m), rng)
        Q, _, reached = configurations_reaching(nominal, t, points, rng, workspace, 10, joint_bounds)
        found.append(Q[reached])
    if length_m is not None and shares[-1] >= 2:
        Q_a, _, Q_b, _ = bar_placements(nominal, t, int(shares[-1]) // 2, length_m, 0.0, rng, workspace, strict=False)
        found.append(np.stack([Q_a, Q_b], axis=1).reshape(-1, nominal.n_joints))
    Q = np.vstack(found) if found else np.zeros((0, nominal.n_joints))
    keep = np.ones(len(Q), dtype=bool)
    if joint_bounds is not None:
        keep &= np.all((Q >= joint_bounds[0]) & (Q <= joint_bounds[1]), axis=1)
    if workspace is not None:
        keep &= tool_in_box(nominal, Q, workspace)
    n_single = len(Q) - (len(found[-1]) if length_m is not None and shares[-1] >= 2 else 0)
    ends = keep[n_single:].reshape(-1, 2).all(axis=1)  # a placement goes whole or not at all
    keep[n_single:] = np.repeat(ends, 2)
    if not keep.any():
        where = " and the workspace box" if workspace is not None else ""
        raise InputError(
            f"no configuration within the joint limits{where} puts the tool point on a feature: check the features' "
            "positions (base frame, mm) and --tool-point"
        )
    return Q[keep]


def _points_on(feature: Feature, n: int, rng: np.random.Generator) -> Array:
    """``(n, 3)`` points to touch on a feature (module docstring)."""
    if feature.shape == "point":
        return np.tile(feature.centre, (n, 1))
    if feature.shape == "sphere":
        return feature.centre + feature.radius * upper_directions(n, rng)
    U = orthonormal_basis(feature.normal)
    angle = rng.uniform(0.0, 2 * np.pi, n)
    r = feature.extent * np.sqrt(rng.uniform(size=n))  # uniform in the disc
    return feature.centre + (r * np.cos(angle))[:, None] * U[:, 0] + (r * np.sin(angle))[:, None] * U[:, 1]

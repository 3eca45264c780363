"""Which rows of a touch-probe set touch which feature, and what the probe's helper modules read of it.

:class:`ProbeIndex` is the bookkeeping :class:`~pincal.identification.kinds.probe.TouchProbe`
builds once from its rows (:func:`probe_index`): the rows of each kind of feature, the centre or
plane each of them touches, the spheres' radii and the ball-bar pairs. :class:`ProbeKind` is the
part of a touch probe its helpers (:mod:`.probe_state`, :mod:`.probe_drawing`,
:mod:`.probe_candidates`, :mod:`.tool_point`) read: they take it instead of importing the kind
that imports them.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
from numpy.typing import ArrayLike

from pincal.identification.kinds.base import KindLayout
from pincal.identification.kinds.contact_geometry import FeatureGeometry
from pincal.identification.kinds.probe_start import pair_rows
from pincal.kinematics.lie import Array
from pincal.measurements.features import Feature
from pincal.measurements.sets import MeasurementSet


@dataclass(frozen=True, eq=False)
class ProbeIndex:
    """The rows of each kind of feature and what each of them touches.

    Attributes:
        centre_of: the index of each point's or sphere's centre (its label's) among the centres.
        plane_of: the index of each plane among the planes.
        rows: per kind (``"point"``, ``"sphere"``, ``"plane"``), the rows touching one.
        point_centre: per point row, the centre it touches.
        sphere_centre: per sphere row, the sphere's centre.
        radius: per sphere row, the sphere's radius [m].
        plane: per plane row, the plane it touches.
        pairs: ``(P, 2)`` the two rows of each ball-bar pair.
        length: ``(P,)`` each pair's length [m].
    """

    centre_of: dict[str, int]
    plane_of: dict[str, int]
    rows: dict[str, np.ndarray]
    point_centre: np.ndarray
    sphere_centre: np.ndarray
    radius: Array
    plane: np.ndarray
    pairs: np.ndarray
    length: Array


def probe_index(
    measurements: MeasurementSet,
    centre_labels: Sequence[str],
    plane_labels: Sequence[str],
    whole_pairs: bool = True,
) -> ProbeIndex:
    """The index of rows without a reading, given the labels of the centres and the planes in parameter order.

    Args:
        measurements: the rows (``measurements.features`` per label).
        centre_labels: the labels of the points and spheres, in the order of their centres.
        plane_labels: the labels of the planes, in order.
        whole_pairs: a pair with one row here is an error (else left out: a sample of rows).
    """
    features, labels = measurements.features, measurements.target_labels
    centre_of = {k: i for i, k in enumerate(centre_labels)}
    plane_of = {k: i for i, k in enumerate(plane_labels)}
    targets = np.asarray(measurements.targets)
    kinds = np.array([features[k].kind for k in targets.tolist()], dtype=object)
    label_of = [labels[k] for k in targets.tolist()]
    rows = {kind: np.flatnonzero(kinds == kind) for kind in ("point", "sphere", "plane")}
    pairs, length = pair_rows(measurements, whole_pairs)
    return ProbeIndex(
        centre_of=centre_of,
        plane_of=plane_of,
        rows=rows,
        point_centre=np.array([centre_of[label_of[j]] for j in rows["point"]], dtype=int),
        sphere_centre=np.array([centre_of[label_of[j]] for j in rows["sphere"]], dtype=int),
        radius=np.array([features[targets[j]].radius_m for j in rows["sphere"]], dtype=float),
        plane=np.array([plane_of[label_of[j]] for j in rows["plane"]], dtype=int),
        pairs=pairs,
        length=length,
    )


class ProbeKind(Protocol):
    """What the probe's helper modules read of a touch probe (:class:`~.probe.TouchProbe` is one)."""

    labels: tuple[str, ...]
    features: tuple[Feature, ...]
    measurements: MeasurementSet
    estimate_points: bool
    fixes_scale: bool
    spread0: float | None
    index: ProbeIndex

    @property
    def param_names(self) -> tuple[str, ...]:
        """The nuisance parameters' names."""

    @property
    def param_units(self) -> tuple[str, ...]:
        """Their units."""

    @property
    def layout(self) -> KindLayout:
        """The items and their rows."""

    def geometry(self, nu: Array) -> tuple[Array, Array, Array, Array, Array]:
        """Tool point, centres, unit normals, offsets and the normals' unnormalised lengths."""

    def solution(self, nu: ArrayLike) -> tuple[Array, dict[str, FeatureGeometry]]:
        """The tool point and each feature's geometry by label."""

    def state(self, nu: Array) -> dict[str, Any]:
        """The fitted tool point and features (SI)."""

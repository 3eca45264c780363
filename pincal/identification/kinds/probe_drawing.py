r"""What a touch probe's rows look like: the fitted features and, per item, the tool point against its place.

:func:`probe_drawing` is :meth:`TouchProbe.drawing
<pincal.identification.kinds.probe.TouchProbe.drawing>` (:mod:`.drawing`). Per item, in the
kind's layout order (point rows, sphere rows, plane rows, pairs), the predicted tool point
:math:`x = T t` and the point the measurement says it should be at:

- a pivot: the point :math:`c`;
- a sphere: :math:`c + \rho\,(x - c)/|x - c|`, the nearest point of the sphere;
- a plane: :math:`x + (d - n\cdot x)\,n`, the foot of the perpendicular;
- a ball-bar pair: the predicted tool point at the pair's first row :math:`x_a` against
  :math:`x_b + L\,u_{ab}`, the end the bar's length puts it at along the pair's direction
  :math:`u_{ab} = (x_a - x_b)/|x_a - x_b|` from the second row's predicted tool point.

Each distance is the length of the item's error vector (:meth:`~.probe.TouchProbe.errors`:
:math:`|c - x|`, :math:`|\rho - |x - c||`, :math:`|d - n\cdot x|`, :math:`|L - |x_a - x_b||`).
The features, in the order of the rows' labels: the pivots as points, the spheres at their
radius, each plane as a square about the foot of the touched points' mean, wide enough to hold
every touched point's foot, each bar placement as the segment from :math:`x_b` to
:math:`x_b + L u_{ab}` (its spread stated with the other placements', as ``"ball bar"``).
"""

from __future__ import annotations

import numpy as np

from pincal.identification.kinds.drawing import Drawing, Feature
from pincal.identification.kinds.probe_index import ProbeKind
from pincal.kinematics.lie import Array

#: The summary every ball-bar placement's spread is stated in.
BAR_GROUP = "ball bar"


def probe_drawing(kind: ProbeKind, T: Array, nu: Array) -> Drawing:
    """The drawing of a probe's rows at tool poses ``T`` ``(N, 4, 4)`` and nuisance ``nu`` (module docstring)."""
    t, c, n, d, _ = kind.geometry(np.asarray(nu, dtype=float))
    x = np.einsum("nij,j->ni", T[:, :3, :3], t) + T[:, :3, 3]
    rows = kind.index.rows
    radius = kind.index.radius
    features: list[Feature] = []
    index: dict[str, int] = {}

    def feature_index(feature: Feature) -> int:
        if feature.label not in index:
            index[feature.label] = len(features)
            features.append(feature)
        return index[feature.label]

    centre_label = {i: label for label, i in kind.index.centre_of.items()}
    plane_label = {i: label for label, i in kind.index.plane_of.items()}
    predicted, expected, feature_of = [], [], []
    for j, i in zip(rows["point"], kind.index.point_centre, strict=True):
        predicted.append(x[j])
        expected.append(c[i])
        feature_of.append(feature_index(Feature(centre_label[i], "point", c[i].copy())))
    for j, i, rho in zip(rows["sphere"], kind.index.sphere_centre, radius, strict=True):
        w = x[j] - c[i]
        predicted.append(x[j])
        expected.append(c[i] + rho * w / np.linalg.norm(w))
        feature_of.append(feature_index(Feature(centre_label[i], "sphere", c[i].copy(), radius=float(rho))))
    for i in sorted(plane_label):
        on = rows["plane"][kind.index.plane == i]
        feet = x[on] + (d[i] - x[on] @ n[i])[:, None] * n[i]
        centre = feet.mean(axis=0)
        extent = float(np.linalg.norm(feet - centre, axis=1).max())
        feature_index(Feature(plane_label[i], "plane", centre, normal=n[i].copy(), extent=extent))
    for j, i in zip(rows["plane"], kind.index.plane, strict=True):
        predicted.append(x[j])
        expected.append(x[j] + (d[i] - x[j] @ n[i]) * n[i])
        feature_of.append(index[plane_label[i]])
    row_of = [*rows["point"], *rows["sphere"], *rows["plane"]]
    targets = np.asarray(kind.measurements.targets)
    for (a, b), length in zip(kind.index.pairs, kind.index.length, strict=True):
        u = (x[a] - x[b]) / np.linalg.norm(x[a] - x[b])
        end = x[b] + length * u
        predicted.append(x[a])
        expected.append(end)
        row_of.append(a)
        midpoint = 0.5 * (x[b] + end)
        bar = Feature(kind.labels[targets[a]], "bar", midpoint, normal=u, extent=0.5 * length, group=BAR_GROUP)
        feature_of.append(feature_index(bar))
    order = sorted(range(len(features)), key=lambda f: kind.labels.index(features[f].label))  # the rows' order
    renumbered = np.argsort(order)
    return Drawing(
        np.array(predicted, dtype=float).reshape(-1, 3),
        np.array(expected, dtype=float).reshape(-1, 3),
        np.array(row_of, dtype=int),
        tuple(features[f] for f in order),
        renumbered[np.array(feature_of, dtype=int)] if feature_of else np.zeros(0, dtype=int),
        expected_label="feature",
        expected_name="the tool point's place on its feature (fitted)",
        predicted_name="predicted tool point",
    )

r"""What a kind's rows look like: fixed features and, per item, predicted points against expected ones.

:meth:`MeasurementKind.drawing <pincal.identification.kinds.base.MeasurementKind.drawing>` turns
tool poses and nuisance parameters into a :class:`Drawing`, in the robot's base frame [m]:

- the *fixed features* the rows measure (:class:`Feature`): a point (a target a sensor reads, a
  pivot a probe touches), a sphere of known radius, a plane (with the extent to draw it over), a
  bar (one placement of a ball bar, as a segment); none for rows measured in a fixed frame;
- per item one or more *predicted points* (where the model puts the tool point, or the reading)
  and, for each, where the measurement says it should be (*expected*): the measured point; the
  target's centre; the nearest point of a sphere or a plane; the bar's far end. The distance
  between the two is the item's position error (the length of :meth:`MeasurementKind.errors`'
  vector).

The view (:mod:`pincal.view`) and the plots draw any kind from its drawing alone, without asking
which kind it is; :meth:`Drawing.feature_rms_m` is the spread of the predicted points about each
feature, :meth:`Drawing.summary_rms_m` the same per *summary* (a feature alone, or a group of
features stated together: every placement of a ball bar, each of which holds one point).
:func:`~pincal.identification.kinds.model_drawing.model_drawing` draws one model's
identification and validation rows together.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from pincal.kinematics import lie
from pincal.kinematics.lie import Array

#: The shapes a :class:`Feature` can have.
SHAPES = ("point", "sphere", "plane", "bar")


@dataclass(frozen=True, eq=False)
class Feature:
    """A fixed feature the rows measure, in the frame of the drawing [m].

    Attributes:
        label: the rows' label of it (their ``target`` column).
        shape: ``"point"``, ``"sphere"``, ``"plane"`` or ``"bar"``.
        centre: ``(3,)`` the point, the sphere's centre, the centre of the plane's drawn square or
            the bar's midpoint [m].
        radius: the sphere's radius [m]; 0 for the other shapes.
        normal: ``(3,)`` the plane's unit normal, or the bar's unit direction; zeros for a point or a sphere.
        extent: half the side of the plane's drawn square, or half the bar's length [m]; 0 for a
            point or a sphere.
        group: the summary this feature's spread is stated in together with the others of the
            same group (``"ball bar"``: its placements), or empty: alone, by its label.
    """

    label: str
    shape: str
    centre: Array
    radius: float = 0.0
    normal: Array = field(default_factory=lambda: np.zeros(3))
    extent: float = 0.0
    group: str = ""

    def __post_init__(self) -> None:
        if self.shape not in SHAPES:
            raise ValueError(f"feature {self.label!r}: shape {self.shape!r} is not one of {', '.join(SHAPES)}")

    def moved(self, X: Array) -> Feature:
        """The feature in another frame: ``X`` ``(4, 4)`` maps this frame's points to the other's."""
        return replace(self, centre=lie.act(X, self.centre), normal=X[:3, :3] @ self.normal)


@dataclass(frozen=True, eq=False)
class Drawing:
    """Fixed features and the predicted and expected points of every item, in the frame of the drawing [m].

    Attributes:
        predicted: ``(P, 3)`` where the model puts each point (a tool point, a reading) [m].
        expected: ``(P, 3)`` where the measurement says it should be [m].
        rows: ``(P,)`` the row each point belongs to (its configuration).
        features: the fixed features (empty for rows measured in a fixed frame).
        feature_of: ``(P,)`` index into ``features`` of each point's feature, -1 for none.
        expected_label: a short label of the expected points (``"measured"``, ``"target"``).
        expected_name: what the expected points are, for legends (``"measured point"``).
        predicted_name: what the predicted points are, for legends.
    """

    predicted: Array
    expected: Array
    rows: np.ndarray
    features: tuple[Feature, ...] = ()
    feature_of: np.ndarray | None = None
    expected_label: str = "measured"
    expected_name: str = "measured point"
    predicted_name: str = "the model's prediction"

    def __post_init__(self) -> None:
        if self.feature_of is None:
            object.__setattr__(self, "feature_of", np.full(len(self.predicted), -1, dtype=int))

    @property
    def n_points(self) -> int:
        """Number of drawn points (one per row for the kinds whose items read one row)."""
        return len(self.predicted)

    @property
    def features_of(self) -> np.ndarray:
        """``(P,)`` the feature index of each point (-1 for none)."""
        assert self.feature_of is not None
        return self.feature_of

    def errors_m(self) -> Array:
        """``(P,)`` distance of each predicted point to where it should be [m]."""
        return np.linalg.norm(self.predicted - self.expected, axis=1)

    def feature_rms_m(self) -> Array:
        """``(F,)`` per feature, the RMS distance of its predicted points to where they should be [m] (nan: none)."""
        return _rms_by(self.errors_m(), self.features_of, len(self.features))

    @property
    def summaries(self) -> tuple[str, ...]:
        """The names spreads are stated under, in order: ``"<expected_label> <label>"`` per feature, or its group."""
        return tuple(dict.fromkeys(f.group or f"{self.expected_label} {f.label}" for f in self.features))

    @property
    def summary_of(self) -> np.ndarray:
        """``(P,)`` index into :attr:`summaries` of each point (-1 for none)."""
        names = self.summaries
        index = np.array([names.index(f.group or f"{self.expected_label} {f.label}") for f in self.features], dtype=int)
        out = np.full(self.n_points, -1, dtype=int)
        marked = self.features_of >= 0
        out[marked] = index[self.features_of[marked]]
        return out

    def summary_rms_m(self) -> Array:
        """``(S,)`` per summary (:attr:`summaries`), the RMS distance of its points to where they should be [m]."""
        return _rms_by(self.errors_m(), self.summary_of, len(self.summaries))

    def moved(self, X: Array) -> Drawing:
        """The drawing in another frame: ``X`` ``(4, 4)`` maps this frame's points to the other's."""
        return replace(
            self,
            predicted=lie.act(X, self.predicted),
            expected=lie.act(X, self.expected),
            features=tuple(f.moved(X) for f in self.features),
        )

    def joined(self, other: Drawing, row_offset: int) -> Drawing:
        """This drawing and ``other`` (whose rows follow, from ``row_offset``); features merged by label."""
        labels = [f.label for f in self.features]
        features = list(self.features)
        index = np.empty(len(other.features), dtype=int)
        for k, feature in enumerate(other.features):
            if feature.label not in labels:
                labels.append(feature.label)
                features.append(feature)
            index[k] = labels.index(feature.label)
        theirs = np.full(other.n_points, -1, dtype=int)
        marked = other.features_of >= 0
        theirs[marked] = index[other.features_of[marked]]
        return replace(
            self,
            predicted=np.vstack([self.predicted, other.predicted]),
            expected=np.vstack([self.expected, other.expected]),
            rows=np.concatenate([self.rows, np.asarray(other.rows) + row_offset]),
            features=tuple(features),
            feature_of=np.concatenate([self.features_of, theirs]).astype(int),
        )


def _rms_by(errors: Array, index: np.ndarray, n: int) -> Array:
    """``(n,)`` RMS of ``errors`` per value of ``index`` (nan where none)."""
    out = np.full(n, np.nan)
    for k in range(n):
        mine = errors[index == k]
        if len(mine):
            out[k] = float(np.sqrt(np.mean(mine**2)))
    return out

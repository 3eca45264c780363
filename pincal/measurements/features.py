"""What a row without a reading says: the fixed feature its tool point touches.

A touch probe, a pointed tool or a ball-bar socket gives no reading: the row says only that at
these joint values the tool point lay on a feature. Each feature is labelled (the rows'
``target``) and is one of :data:`FEATURE_KINDS`:

- ``"point"``: a fixed point the tool point pivots about (its position unknown);
- ``"sphere"``: a sphere of known radius (its centre unknown); the radius is the distance of
  the *tool point* from the centre, so a ball tip of radius r on a sphere of radius R gives
  R + r;
- ``"plane"``: a plane (its normal and offset unknown); a ball tip's radius only shifts the
  unknown offset;
- ``"pair"``: one placement of a ball bar (or any gauge of known length): exactly two rows whose
  tool points lie ``length_m`` apart.

A sphere's radius or a pair's length is a known length and fixes the scale of the calibration;
points and planes alone do not (:attr:`Feature.fixes_scale`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from pincal.exceptions import InputError

__all__ = ["FEATURE_KINDS", "MAX_FEATURE_LENGTH_M", "Feature", "check_readings", "joined_units"]

#: The kinds of feature a row without a reading can touch.
FEATURE_KINDS = ("point", "sphere", "plane", "pair")
#: Radii and lengths must be below this [m] (no sphere or ball bar is 1 km long).
MAX_FEATURE_LENGTH_M = 1e3


@dataclass(frozen=True)
class Feature:
    """One fixed feature the tool point touches (module docstring).

    Attributes:
        kind: one of :data:`FEATURE_KINDS`.
        radius_m: a sphere's radius [m] (the tool point's distance from its centre); None otherwise.
        length_m: a pair's distance between the two tool points [m]; None otherwise.
    """

    kind: str
    radius_m: float | None = None
    length_m: float | None = None

    def __post_init__(self) -> None:
        if self.kind not in FEATURE_KINDS:
            raise InputError(f"feature kind {self.kind!r}: expected one of {', '.join(FEATURE_KINDS)}")
        for name, owner in (("radius_m", "sphere"), ("length_m", "pair")):
            value = getattr(self, name)
            if self.kind == owner:
                if value is None or not (0 < float(value) < MAX_FEATURE_LENGTH_M) or not math.isfinite(value):
                    raise InputError(
                        f"a {owner} needs a positive finite {name.removesuffix('_m')} [m] below "
                        f"{MAX_FEATURE_LENGTH_M:g}, got {value!r}"
                    )
                object.__setattr__(self, name, float(value))
            elif value is not None:
                raise InputError(f"a {self.kind} takes no {name.removesuffix('_m')} (only a {owner} does)")

    @property
    def fixes_scale(self) -> bool:
        """The feature holds a known length (a sphere's radius, a pair's length)."""
        return self.kind in ("sphere", "pair")

    @property
    def n_rows(self) -> int | None:
        """Rows the feature needs exactly (2 for a pair), or None for any number."""
        return 2 if self.kind == "pair" else None

    def describe(self) -> str:
        """The feature in words, lengths in mm."""
        if self.kind == "sphere":
            return f"sphere of radius {self.radius_m * 1e3:g} mm"  # type: ignore[operator]
        if self.kind == "pair":
            return f"pair {self.length_m * 1e3:g} mm apart"  # type: ignore[operator]
        return self.kind


def joined_units(configuration_ids: np.ndarray, targets: np.ndarray, features: Sequence[Feature]) -> np.ndarray:
    """``(N,)`` configuration ids with the configurations of each pair's rows joined, renumbered 0, 1, ... in order.

    Args:
        configuration_ids: ``(N,)`` configuration number of each row.
        targets: ``(N,)`` each row's feature index into ``features``.
        features: the features (rows of a ``"pair"`` go together).
    """
    ids = np.asarray(configuration_ids, dtype=int)
    pairs = [k for k, feature in enumerate(features) if feature.kind == "pair"]
    if not pairs:
        return ids.copy()
    parent = np.arange(int(ids.max()) + 1 if len(ids) else 0)

    def root(a: int) -> int:
        while parent[a] != a:
            a = int(parent[a])
        return a

    for k in pairs:
        joined = [root(int(c)) for c in ids[targets == k]]
        for c in joined[1:]:
            parent[c] = joined[0]
    first: dict[int, int] = {}
    return np.array([first.setdefault(root(int(c)), len(first)) for c in ids], dtype=int)


def check_readings(positions: object, rotations: object, features: Sequence[Feature], source: str) -> None:
    """A set's rows have readings (positions) or features, never both; rotations need positions.

    Raises:
        InputError: what is missing or extra, naming the set's ``source``.
    """
    if positions is None:
        if rotations is not None:
            raise InputError(f"{source}: rotations without positions; rows without a reading have neither")
        if not features:
            raise InputError(
                f"{source}: no positions and no features; rows without a reading need the feature they "
                "touched (MeasurementSet.from_contacts)"
            )
    elif features:
        raise InputError(f"{source}: features are for rows without a reading; these rows have positions")

"""Measurement data: joint readings and the tool poses or points a tracker measured at them.

A :class:`MeasurementSet` holds ``N`` rows. Each row has the chain's joint values and either a
full tool pose (position and orientation) or, for position-only data, a point; rows may name
the reflector (``target``) they measured, so that one configuration can appear once per
reflector. Rows *without a reading* (a touch probe, a pointed tool, a ball bar) have no
position at all (``positions is None``): their ``target`` names the feature the tool point
touched, and ``features`` says what each feature is (:mod:`pincal.measurements.features`).
Everything is SI inside: joint values [rad or m], positions [m], rotations as matrices.
:meth:`MeasurementSet.split` draws the identification/validation splits of the paper (110 of
160 configurations identify, the rest validate).

The CSV format (docs, "Measurement files") lives in
:mod:`pincal.measurements.measurement_files`; :mod:`pincal.measurements` exports both.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike

from pincal.diagnostics import Diagnostic
from pincal.exceptions import InputError, ShapeError
from pincal.kinematics import lie
from pincal.kinematics.lie import Array
from pincal.measurements.features import Feature, check_readings, joined_units
from pincal.measurements.labels import natural_key, target_indices

__all__ = ["IDENTIFICATION_SHARE", "MeasurementSet"]

#: Row weights must lie in [1 / MAX_WEIGHT, MAX_WEIGHT] (beyond, the least-squares scaling breaks down).
MAX_WEIGHT = 1e6
#: Measured positions must be smaller than this [m] (no tracker measures 1000 km).
MAX_POSITION_M = 1e6

#: Default share of configurations that identify: the paper uses 110 of its 160 poses.
IDENTIFICATION_SHARE = 110 / 160


@dataclass(frozen=True, eq=False)
class MeasurementSet:
    """Joint values and tool measurements, one row per measurement.

    Attributes:
        joints: ``(N, n)`` joint values [rad or m], chain order.
        positions: ``(N, 3)`` measured tool origin (or reflector point) [m], or ``None`` for rows
            without a reading (then ``features`` says what each row's tool point touched).
        rotations: ``(N, 3, 3)`` measured tool orientation, or ``None`` for position-only data.
        targets: ``(N,)`` reflector of each row (the feature, for rows without a reading), as an
            index into ``target_labels``. Given without ``target_labels``, the values themselves
            are the labels (any integers, gaps allowed, or names such as ``"SMR1"``) and are
            replaced by indices into the sorted labels.
        weights: ``(N,)`` per-row weights multiplying the row's residual (1 by default).
        joint_names: the chain's joint names, in column order.
        source: where the rows came from (a file path, or a label starting with "simulated").
        rows: ``(N,)`` file line number of each row (1-based, header and comments counted);
            ``arange(1, N + 1)`` for sets built in memory.
        target_labels: the reflectors' labels as given (``"1"``, ``"SMR1"``), in natural sort
            order; ``("0",)`` for a set that names no reflector.
        warnings: what reading the set found suspect but accepted (e.g. joint values just
            outside the URDF limits); a calibration reports them.
        features: for rows without a reading, the :class:`~pincal.measurements.features.Feature`
            of each label of ``target_labels`` (in that order); empty for rows with readings.
            :meth:`from_contacts` builds such a set from labels.
    """

    joints: Array
    positions: Array | None
    rotations: Array | None = None
    targets: np.ndarray | None = None
    weights: Array | None = None
    joint_names: tuple[str, ...] = ()
    source: str = "in memory"
    rows: np.ndarray | None = None
    target_labels: tuple[str, ...] = ()
    warnings: tuple[Diagnostic, ...] = ()
    features: tuple[Feature, ...] = ()

    @classmethod
    def from_contacts(
        cls,
        joints: ArrayLike,
        targets: ArrayLike,
        features: dict[str, Feature],
        *,
        weights: ArrayLike | None = None,
        joint_names: Sequence[str] = (),
        source: str = "in memory",
        rows: ArrayLike | None = None,
    ) -> MeasurementSet:
        """Rows without a reading: at each row's joints the tool point touched the feature ``targets[j]``.

        Args:
            joints: ``(N, n)`` joint values [rad or m].
            targets: ``(N,)`` each row's feature label (a key of ``features``).
            features: the features by label.
            weights: ``(N,)`` per-row weights, or None.
            joint_names: the chain's joint names.
            source: where the rows came from.
            rows: ``(N,)`` file line numbers, or None.

        Raises:
            InputError: a row names a feature that ``features`` does not hold.
        """
        labels = [str(t) for t in np.asarray(targets).tolist()]
        unknown = sorted(set(labels) - set(features))
        if unknown:
            raise InputError(f"{source}: rows touch feature(s) {', '.join(map(repr, unknown))} that are not described")
        ordered = tuple(sorted(features, key=natural_key))
        index = {label: k for k, label in enumerate(ordered)}
        return cls(
            joints=np.asarray(joints, dtype=float),
            positions=None,
            targets=np.array([index[label] for label in labels], dtype=int),
            target_labels=ordered,
            weights=None if weights is None else np.asarray(weights, dtype=float),
            joint_names=tuple(joint_names),
            source=source,
            rows=None if rows is None else np.asarray(rows, dtype=int),
            features=tuple(features[label] for label in ordered),
        )

    @classmethod
    def from_poses(
        cls,
        joints: ArrayLike,
        poses: ArrayLike | Sequence[pin.SE3],
        *,
        weights: ArrayLike | None = None,
        joint_names: Sequence[str] = (),
        source: str = "in memory",
    ) -> MeasurementSet:
        """Full-pose rows from measured tool poses: ``(N, 4, 4)`` homogeneous matrices or ``pin.SE3`` objects.

        Args:
            joints: ``(N, n)`` joint values [rad or m].
            poses: the measured tool poses in the base (or tracker) frame [m].
            weights: ``(N,)`` per-row weights, or None.
            joint_names: the chain's joint names.
            source: where the rows came from.

        Raises:
            ShapeError: poses that are not ``(N, 4, 4)``.
            InputError: a pose whose rotation is not orthonormal within 1e-6 (or is a reflection).
        """
        T = _as_matrices(poses)
        R = T[:, :3, :3]
        _require_finite("poses", T)
        bad = (np.abs(np.swapaxes(R, 1, 2) @ R - np.eye(3)).max(axis=(1, 2)) > 1e-6) | (np.linalg.det(R) < 0)
        if np.any(bad):
            raise InputError(f"pose {int(np.flatnonzero(bad)[0])}: the rotation is not orthonormal (within 1e-6)")
        return cls(
            joints=np.asarray(joints, dtype=float),
            positions=T[:, :3, 3],
            rotations=R,
            weights=None if weights is None else np.asarray(weights, dtype=float),
            joint_names=tuple(joint_names),
            source=source,
        )

    def __post_init__(self) -> None:
        if _is_se3_list(self.positions):
            raise InputError(
                "positions: got pin.SE3 poses; build the set with MeasurementSet.from_poses(joints, poses)"
            )
        joints = np.asarray(self.joints, dtype=float)
        if joints.ndim != 2:
            raise ShapeError("joints", "(N, n)", joints.shape)
        N = len(joints)
        _require_finite("joints", joints)
        object.__setattr__(self, "joints", joints)
        if self.positions is not None:
            positions = np.asarray(self.positions, dtype=float)
            if positions.shape != (N, 3):
                raise ShapeError("positions", f"({N}, 3)", positions.shape)
            _require_finite(f"{self.source}: positions", positions, MAX_POSITION_M)
            object.__setattr__(self, "positions", positions)
        check_readings(self.positions, self.rotations, self.features, self.source)
        if self.rotations is not None:
            rotations = np.asarray(self.rotations, dtype=float)
            if rotations.shape != (N, 3, 3):
                raise ShapeError("rotations", f"({N}, 3, 3)", rotations.shape)
            _require_finite("rotations", rotations)
            lie.check_rotations(rotations, f"{self.source}: rotations")
            object.__setattr__(self, "rotations", rotations)
        targets, labels = target_indices(self.targets, self.target_labels, N)
        object.__setattr__(self, "targets", targets)
        object.__setattr__(self, "target_labels", labels)
        object.__setattr__(self, "features", tuple(self.features))
        if self.positions is None and len(self.features) != len(labels):
            raise InputError(
                f"{self.source}: {len(self.features)} features for the {len(labels)} labels "
                f"{', '.join(labels)} (one Feature per label, in label order; MeasurementSet.from_contacts)"
            )
        object.__setattr__(self, "warnings", tuple(self.warnings))
        weights = np.ones(N) if self.weights is None else np.asarray(self.weights, dtype=float)
        if weights.shape != (N,):
            raise ShapeError("weights", f"({N},)", weights.shape)
        if not np.all((weights >= 1 / MAX_WEIGHT) & (weights <= MAX_WEIGHT)):
            raise InputError(f"{self.source}: weights must be finite, between {1 / MAX_WEIGHT:g} and {MAX_WEIGHT:g}")
        object.__setattr__(self, "weights", weights)
        rows = np.arange(1, N + 1) if self.rows is None else np.asarray(self.rows, dtype=int)
        if rows.shape != (N,):
            raise ShapeError("rows", f"({N},)", rows.shape)
        object.__setattr__(self, "rows", rows)
        if self.joint_names and len(self.joint_names) != joints.shape[1]:
            raise ShapeError("joint_names", f"{joints.shape[1]} names", (len(self.joint_names),))
        object.__setattr__(self, "joint_names", tuple(self.joint_names))

    # ------------------------------------------------------------------ properties
    def __len__(self) -> int:
        return len(self.joints)

    @property
    def has_orientation(self) -> bool:
        """True when every row carries a measured orientation (full pose)."""
        return self.rotations is not None

    @property
    def has_readings(self) -> bool:
        """True when the rows carry readings (points or poses); False for touch-probe and ball-bar rows."""
        return self.positions is not None

    @property
    def readings(self) -> Array:
        """``(N, 3)`` the measured positions [m] (:attr:`positions`, for code that needs readings).

        Raises:
            InputError: rows without a reading (touch probe, ball bar) have none.
        """
        if self.positions is None:
            raise InputError(f"{self.source}: rows without a reading (touch probe, ball bar) have no measured points")
        return self.positions

    @property
    def n_targets(self) -> int:
        """Number of distinct reflectors (targets) measured in the set."""
        return int(len(np.unique(np.asarray(self.targets))))

    @property
    def used_labels(self) -> tuple[str, ...]:
        """Labels of the reflectors the rows measure, in label order."""
        used = set(np.asarray(self.targets).tolist())
        return tuple(label for k, label in enumerate(self.target_labels) if k in used)

    def target_index(self, labels: tuple[str, ...] | list[str]) -> np.ndarray:
        """``(N,)`` index of each row's reflector in ``labels`` (e.g. the labels a calibration fitted).

        Raises:
            InputError: a row measures a reflector that ``labels`` does not name.
        """
        position = {label: k for k, label in enumerate(labels)}
        missing = [label for label in self.used_labels if label not in position]
        if missing:
            raise InputError(
                f"{self.source}: reflector(s) {', '.join(map(repr, missing))} not among the calibrated ones "
                f"({', '.join(map(repr, labels))}); their points in the tool frame are unknown"
            )
        lookup = np.array([position.get(label, -1) for label in self.target_labels], dtype=int)
        return lookup[np.asarray(self.targets)]

    @property
    def is_simulated(self) -> bool:
        """True for sets produced by pincal's simulator (their ``source`` says so)."""
        return self.source.lower().startswith("simulated")

    @functools.cached_property
    def configuration_ids(self) -> Array:
        """``(N,)`` configuration number of each row, 0, 1, ... in order of first appearance (read-only).

        Rows with identical joint values (several reflectors measured at one pose) share a number.
        Computed once per set: the model choice, its folds and the checks all ask for it.
        """
        first: dict[tuple[float, ...], int] = {}
        ids = np.array([first.setdefault(tuple(q), len(first)) for q in self.joints.tolist()], dtype=int)
        ids.setflags(write=False)
        return ids

    @property
    def n_configurations(self) -> int:
        """Number of distinct joint-value rows (robot poses) in the set."""
        ids = self.configuration_ids
        return int(ids.max()) + 1 if len(ids) else 0

    @functools.cached_property
    def split_units(self) -> Array:
        """``(N,)`` what :meth:`split` keeps together: the configuration, with a pair's two configurations joined.

        Numbered 0, 1, ... in order of first appearance; equal to :attr:`configuration_ids` for
        sets without ball-bar pairs (a pair split in two would leave each side one row short).
        """
        units = joined_units(self.configuration_ids, np.asarray(self.targets), self.features)
        units.setflags(write=False)
        return units

    @property
    def n_split_units(self) -> int:
        """Number of :attr:`split_units` (the configurations, a pair's two counted once)."""
        units = self.split_units
        return int(units.max()) + 1 if len(units) else 0

    # ------------------------------------------------------------------ selection
    def subset(self, indices: ArrayLike) -> MeasurementSet:
        """The rows at ``indices`` (an index array or boolean mask), in that order."""
        idx = np.asarray(indices)
        if idx.dtype == bool:
            idx = np.flatnonzero(idx)
        elif idx.size == 0:
            idx = idx.astype(int)
        targets, weights, rows = self.targets, self.weights, self.rows
        if targets is None or weights is None or rows is None:  # pragma: no cover - set by __post_init__
            raise RuntimeError("MeasurementSet was not initialised")
        return dataclasses.replace(
            self,
            joints=self.joints[idx],
            positions=None if self.positions is None else self.positions[idx],
            rotations=None if self.rotations is None else self.rotations[idx],
            targets=targets[idx],
            weights=weights[idx],
            rows=rows[idx],
        )

    def split(self, n_identification: int | None = None, seed: int = 0) -> tuple[MeasurementSet, MeasurementSet]:
        """A seeded random identification/validation split by configuration.

        The unit of splitting is the configuration: all rows measured at one set of joint
        values (one row per reflector) go to the same side, and so do the two configurations
        of a ball-bar pair (:attr:`split_units`; they then count as one). Rows keep their order
        on each side.

        Args:
            n_identification: number of *configurations* that identify; ``None`` takes
                ``round(n_configurations * 110 / 160)``, the paper's 110 of 160 poses.
            seed: seed of ``np.random.default_rng``, which permutes the configurations.

        Returns:
            ``(identification, validation)`` sets.

        Raises:
            InputError: fewer than 2 configurations, or ``n_identification`` not an integer in
                ``[1, n_configurations - 1]``.
        """
        n_id = self._n_identification(n_identification)
        chosen = self._identification_configurations(n_id, seed)
        mask = np.isin(self.split_units, chosen)
        return self.subset(mask), self.subset(~mask)

    def random_splits(
        self, k: int, n_identification: int | None = None, seed: int = 0
    ) -> list[tuple[MeasurementSet, MeasurementSet]]:
        """``k`` distinct identification/validation splits, as the paper's five 110/50 splits.

        Split ``i`` is ``split(n_identification, seed + j)`` for the ``i``-th seed ``j`` in
        ``0, 1, 2, ...`` whose identification configurations differ from those of the splits
        before it; unless the set has only a handful of configurations, ``j = i``.

        Args:
            k: number of splits, ``>= 1``.
            n_identification: configurations that identify, as in :meth:`split`.
            seed: first seed.

        Returns:
            A list of ``k`` ``(identification, validation)`` pairs.

        Raises:
            InputError: ``k`` is not a positive integer or exceeds the number of distinct
                splits the set allows; or as :meth:`split`.
        """
        if not _is_int(k) or k < 1:
            raise InputError(f"k = {k!r}: expected a positive integer number of splits")
        n_id = self._n_identification(n_identification)
        n_possible = math.comb(self.n_split_units, n_id)
        if k > n_possible:
            raise InputError(
                f"k = {k} splits: only {n_possible} distinct splits of {n_id} identification configurations "
                f"out of {self.n_split_units} exist"
            )
        seen: set[tuple[int, ...]] = set()
        splits: list[tuple[MeasurementSet, MeasurementSet]] = []
        j = seed
        while len(splits) < k:
            chosen = self._identification_configurations(n_id, j)
            j += 1
            key = tuple(chosen.tolist())
            if key in seen:
                continue
            seen.add(key)
            mask = np.isin(self.split_units, chosen)
            splits.append((self.subset(mask), self.subset(~mask)))
        return splits

    def _n_identification(self, n_identification: int | None) -> int:
        n_conf = self.n_split_units
        paired = " (a ball-bar pair's two counted once)" if n_conf != self.n_configurations else ""
        if n_conf < 2:
            raise InputError(
                f"a split needs at least 2 configurations; the set has {n_conf}{paired} in {len(self)} rows"
            )
        if n_identification is None:
            n_identification = round(n_conf * IDENTIFICATION_SHARE)
        if not _is_int(n_identification) or not 1 <= n_identification < n_conf:
            raise InputError(
                f"n_identification = {n_identification!r}: expected an integer number of configurations in "
                f"[1, {n_conf - 1}] (the set has {n_conf} configurations{paired} in {len(self)} rows)"
            )
        return int(n_identification)

    def _identification_configurations(self, n_identification: int, seed: int) -> Array:
        order = np.random.default_rng(seed).permutation(self.n_split_units)
        return np.sort(order[:n_identification])


# ---------------------------------------------------------------------- helpers
def _is_se3_list(values: object) -> bool:
    return isinstance(values, (list, tuple)) and len(values) > 0 and all(isinstance(v, pin.SE3) for v in values)


def _as_matrices(poses: ArrayLike | Sequence[pin.SE3]) -> Array:
    if isinstance(poses, pin.SE3):
        poses = [poses]
    if _is_se3_list(poses):
        T = np.array([pose.homogeneous for pose in poses])  # type: ignore[union-attr]
    else:
        T = np.asarray(poses, dtype=float)
    if T.ndim != 3 or T.shape[1:] != (4, 4):
        raise ShapeError("poses", "(N, 4, 4) or a list of pin.SE3", T.shape)
    return T


def _is_int(value: object) -> bool:
    return isinstance(value, (int, np.integer)) and not isinstance(value, bool)


def _require_finite(what: str, values: Array, bound: float = math.inf) -> None:
    bad = ~np.all(np.abs(values) < bound, axis=tuple(range(1, values.ndim)))  # NaN fails too
    if np.any(bad):
        k = int(np.flatnonzero(bad)[0])
        limit = "" if bound == math.inf else f" (and below {bound:g} in size)"
        raise InputError(f"{what} must be finite; row {k} holds {values[k].tolist()}{limit}")

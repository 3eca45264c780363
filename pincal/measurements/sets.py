"""Measurement data: joint readings and the tool poses or points a tracker measured at them.

A :class:`MeasurementSet` holds ``N`` rows. Each row has the chain's joint values and either a
full tool pose (position and orientation) or, for position-only data, a point; rows may name
the reflector (``target``) they measured, so that one configuration can appear once per
reflector. Everything is SI inside: joint values [rad or m], positions [m], rotations as
matrices. :meth:`MeasurementSet.split` draws the identification/validation splits of the paper
(110 of 160 configurations identify, the rest validate).

The CSV format (docs, "Measurement files") lives in
:mod:`pincal.measurements.measurement_files`; :mod:`pincal.measurements` exports both.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import re
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike

from pincal.diagnostics import Diagnostic
from pincal.exceptions import InputError, ShapeError
from pincal.kinematics import lie
from pincal.kinematics.lie import Array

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
        positions: ``(N, 3)`` measured tool origin (or reflector point) [m].
        rotations: ``(N, 3, 3)`` measured tool orientation, or ``None`` for position-only data.
        targets: ``(N,)`` reflector of each row, as an index into ``target_labels``. Given without
            ``target_labels``, the values themselves are the labels (any integers, gaps allowed,
            or names such as ``"SMR1"``) and are replaced by indices into the sorted labels.
        weights: ``(N,)`` per-row weights multiplying the row's residual (1 by default).
        joint_names: the chain's joint names, in column order.
        source: where the rows came from (a file path, or a label starting with "simulated").
        rows: ``(N,)`` file line number of each row (1-based, header and comments counted);
            ``arange(1, N + 1)`` for sets built in memory.
        target_labels: the reflectors' labels as given (``"1"``, ``"SMR1"``), in natural sort
            order; ``("0",)`` for a set that names no reflector.
        warnings: what reading the set found suspect but accepted (e.g. joint values just
            outside the URDF limits); a calibration reports them.
    """

    joints: Array
    positions: Array
    rotations: Array | None = None
    targets: np.ndarray | None = None
    weights: Array | None = None
    joint_names: tuple[str, ...] = ()
    source: str = "in memory"
    rows: np.ndarray | None = None
    target_labels: tuple[str, ...] = ()
    warnings: tuple[Diagnostic, ...] = ()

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
        positions = np.asarray(self.positions, dtype=float)
        if positions.shape != (N, 3):
            raise ShapeError("positions", f"({N}, 3)", positions.shape)
        _require_finite("joints", joints)
        _require_finite(f"{self.source}: positions", positions, MAX_POSITION_M)
        object.__setattr__(self, "joints", joints)
        object.__setattr__(self, "positions", positions)
        if self.rotations is not None:
            rotations = np.asarray(self.rotations, dtype=float)
            if rotations.shape != (N, 3, 3):
                raise ShapeError("rotations", f"({N}, 3, 3)", rotations.shape)
            _require_finite("rotations", rotations)
            lie.check_rotations(rotations, f"{self.source}: rotations")
            object.__setattr__(self, "rotations", rotations)
        targets, labels = _target_indices(self.targets, self.target_labels, N)
        object.__setattr__(self, "targets", targets)
        object.__setattr__(self, "target_labels", labels)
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
            positions=self.positions[idx],
            rotations=None if self.rotations is None else self.rotations[idx],
            targets=targets[idx],
            weights=weights[idx],
            rows=rows[idx],
        )

    def split(self, n_identification: int | None = None, seed: int = 0) -> tuple[MeasurementSet, MeasurementSet]:
        """A seeded random identification/validation split by configuration.

        The unit of splitting is the configuration: all rows measured at one set of joint
        values (one row per reflector) go to the same side. Rows keep their order on each side.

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
        mask = np.isin(self.configuration_ids, chosen)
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
        n_possible = math.comb(self.n_configurations, n_id)
        if k > n_possible:
            raise InputError(
                f"k = {k} splits: only {n_possible} distinct splits of {n_id} identification configurations "
                f"out of {self.n_configurations} exist"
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
            mask = np.isin(self.configuration_ids, chosen)
            splits.append((self.subset(mask), self.subset(~mask)))
        return splits

    def _n_identification(self, n_identification: int | None) -> int:
        n_conf = self.n_configurations
        if n_conf < 2:
            raise InputError(f"a split needs at least 2 configurations; the set has {n_conf} in {len(self)} rows")
        if n_identification is None:
            n_identification = round(n_conf * IDENTIFICATION_SHARE)
        if not _is_int(n_identification) or not 1 <= n_identification < n_conf:
            raise InputError(
                f"n_identification = {n_identification!r}: expected an integer number of configurations in "
                f"[1, {n_conf - 1}] (the set has {n_conf} configurations in {len(self)} rows)"
            )
        return int(n_identification)

    def _identification_configurations(self, n_identification: int, seed: int) -> Array:
        order = np.random.default_rng(seed).permutation(self.n_configurations)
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


def natural_key(label: str) -> tuple[tuple[int, int | str], ...]:
    """Sort key that orders ``SMR2`` before ``SMR10`` and ``-1`` before ``2`` before ``10``."""
    if re.fullmatch(r"-?\d+", label):
        return ((0, int(label)),)
    return tuple((0, int(part)) if part.isdigit() else (1, part) for part in re.split(r"(\d+)", label) if part)


def _target_indices(targets: object, labels: tuple[str, ...], N: int) -> tuple[np.ndarray, tuple[str, ...]]:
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


def _require_finite(what: str, values: Array, bound: float = math.inf) -> None:
    bad = ~np.all(np.abs(values) < bound, axis=tuple(range(1, values.ndim)))  # NaN fails too
    if np.any(bad):
        k = int(np.flatnonzero(bad)[0])
        limit = "" if bound == math.inf else f" (and below {bound:g} in size)"
        raise InputError(f"{what} must be finite; row {k} holds {values[k].tolist()}{limit}")

r"""The interface every kind of measurement implements: what a row says about the tool pose.

A calibration problem (:class:`~pincal.identification.residuals.CalibrationProblem`) is a
kinematic chain, whose tool poses :math:`T_j = g(\theta_j; p)` (eq. 1) it computes with their
spatial Jacobian (eq. 7), and a *measurement kind*, which turns those poses into residuals.
A kind knows nothing of joints or error models; the chain knows nothing of trackers, sensors or
probes. A kind provides:

- its *nuisance parameters* (the tracker frame, reflector points, a sensor's mounting, the
  fixed targets, ...) with names and units (:attr:`param_names`, :attr:`param_units`), and
  closed-form *start values* on the nominal model (:meth:`started`);
- the *residuals* of the rows (:meth:`residuals`, SI: metres and radians, before weighting) and
  the *error vectors* the metrics report (:meth:`errors`: a position error vector per item in
  the base frame, whose length is the residual's, and an attitude error where measured);
- their *linearisation* (:meth:`linearise`): the residuals' derivative with respect to a spatial
  twist of each row's tool pose, :math:`\delta T\,T^{-1} = \hat\xi`, and with respect to the
  nuisance parameters;
- the *gauge*: whether the data fix the base frame and the length scale (:attr:`fixes_base`,
  :attr:`fixes_scale`), and how the nuisance parameters change when the base frame is moved
  (:meth:`rebase`) or every length is scaled (:meth:`rescale`), so that a solution can be
  re-expressed nearest the nominal base and scale (:mod:`pincal.identification.gauge` tests
  both numerically);
- what the view draws (:meth:`drawing`: fixed features, predicted and expected points,
  :mod:`.drawing`) and the kind rebuilt from its fitted quantities (:meth:`from_state`, the
  inverse of :meth:`state`: a result folder's ``report.json`` ``kind_state``);
- for choosing poses, noise-free rows at candidate configurations (:meth:`candidate_rows`) and,
  where random configurations would not do (a sensor must see its target), candidates of its own
  (:meth:`candidate_configurations`).

Residuals come in *items*: one per row for most kinds (a reflector reading, a pose), one per pair
of rows for a ball bar. Item ``m`` owns the residual components
``item_offsets[m]:item_offsets[m + 1]`` and reads the rows ``item_rows[m]``; cross-validation
holds out items together with every other item that reads one of their configurations.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from pincal.exceptions import InputError
from pincal.identification.kinds.drawing import Drawing
from pincal.kinematics.lie import Array
from pincal.kinematics.poe import PoeModel
from pincal.measurements.sets import MeasurementSet
from pincal.measurements.simulation import configurations_in_box


@dataclass(frozen=True, eq=False)
class ChainTerm:
    r"""How a block of residual components depends on one row's tool pose.

    Attributes:
        rows: ``(M,)`` the row whose pose item m of the block reads, or None for rows ``0..M-1``
            in order (one item per row).
        G: ``(M, d, 6)``: :math:`\partial r_{m} / \partial\xi` for a spatial twist
            :math:`\xi = (v, \omega)` of that row's tool pose (Pinocchio order).
    """

    rows: np.ndarray | None
    G: Array


@dataclass(frozen=True, eq=False)
class ResidualBlock:
    """A run of items with ``d`` components each, and the chain terms they depend on.

    Attributes:
        start: first residual component of the block.
        n_items: items in the block.
        dimension: components per item.
        terms: the chain terms (their derivatives add up: a ball-bar item reads two rows).
    """

    start: int
    n_items: int
    dimension: int
    terms: tuple[ChainTerm, ...]

    @property
    def stop(self) -> int:
        """One past the last residual component of the block."""
        return self.start + self.n_items * self.dimension


@dataclass(frozen=True, eq=False)
class Linearisation:
    r"""The residuals of a kind at given tool poses and nuisance parameters, with their derivatives.

    Attributes:
        residuals: ``(R,)`` unweighted residual components [m or rad].
        blocks: the chain terms, block by block (together they cover every component).
        nuisance: ``(R, n_nu)`` derivative with respect to the nuisance parameters.
        coupling: a rank-one dependence on every row's pose, or None: ``(u, v)`` with ``u``
            ``(R,)`` and ``v`` ``(N, 6)`` adds :math:`u \sum_j v_j^T \xi_j` to the residuals'
            change (a normalisation by a quantity of all rows, e.g. a touch probe's spread).
    """

    residuals: Array
    blocks: tuple[ResidualBlock, ...]
    nuisance: Array
    coupling: tuple[Array, Array] | None = None


@dataclass(frozen=True, eq=False)
class KindLayout:
    """Where each item's components lie and which rows it reads (see the module docstring).

    Attributes:
        item_offsets: ``(M + 1,)`` component offsets of the items.
        item_rows: ``(M, r)`` rows each item reads.
        component_angles: ``(R,)`` True where the component is an angle [rad], else a length [m].
        item_weights: ``(M,)`` weight of each item's residual (from the rows' weights).
    """

    item_offsets: np.ndarray
    item_rows: np.ndarray
    component_angles: np.ndarray
    item_weights: Array
    _component_item: np.ndarray | None = field(default=None, repr=False)

    @property
    def n_items(self) -> int:
        """Number of items."""
        return len(self.item_offsets) - 1

    @property
    def n_components(self) -> int:
        """Number of residual components."""
        return int(self.item_offsets[-1])

    @property
    def component_item(self) -> np.ndarray:
        """``(R,)`` the item of every residual component."""
        if self._component_item is None:
            sizes = np.diff(self.item_offsets)
            object.__setattr__(self, "_component_item", np.repeat(np.arange(self.n_items), sizes))
        assert self._component_item is not None
        return self._component_item

    @classmethod
    def rows(cls, n_rows: int, dimension: int, angles: Sequence[bool], weights: Array | None) -> KindLayout:
        """One item of ``dimension`` components per row; ``angles`` ``(dimension,)`` marks the angle components."""
        return cls(
            item_offsets=np.arange(n_rows + 1) * dimension,
            item_rows=np.arange(n_rows)[:, None],
            component_angles=np.tile(np.asarray(angles, dtype=bool), n_rows),
            item_weights=np.ones(n_rows) if weights is None else np.asarray(weights, dtype=float),
        )


def state_array(state: Mapping[str, Any], key: str, shape: tuple[int, ...]) -> Array:
    """``state[key]`` as a float array of ``shape`` (-1: any length), checked (:meth:`MeasurementKind.from_state`).

    Raises:
        InputError: missing, not numbers, not finite or of another shape (``kind_state.<key>`` named).
    """
    if key not in state or state[key] is None:
        raise InputError(f"kind_state.{key}: missing")
    try:
        array = np.array(state[key], dtype=float)
    except (TypeError, ValueError) as exc:
        raise InputError(f"kind_state.{key}: expected numbers ({exc})") from exc
    fits = array.ndim == len(shape) and all(s in (-1, a) for s, a in zip(shape, array.shape, strict=True))
    if not fits or not np.all(np.isfinite(array)):
        wanted = "(" + ", ".join("K" if s == -1 else str(s) for s in shape) + ")"
        raise InputError(f"kind_state.{key}: expected finite numbers of shape {wanted}, got {array.shape}")
    return array


@dataclass(frozen=True, eq=False)
class CandidateRows:
    """Noise-free rows of a kind at candidate configurations, predicted by the nominal model (SIMULATED).

    Attributes:
        kind: the kind on those rows; its zero nuisance vector is the simulated truth (a started kind).
        item_candidate: ``(M,)`` the candidate configuration (index into those given) each item
            belongs to; a candidate no item belongs to is one the kind cannot measure there.
        candidate_units: ``(C,)`` candidates chosen together share a number (a ball-bar pair's
            two ends: the first one's index); None: each candidate alone.
    """

    kind: MeasurementKind
    item_candidate: np.ndarray
    candidate_units: np.ndarray | None = None


class MeasurementKind(ABC):
    """A kind of measurement: its nuisance parameters, residuals, their derivatives and its gauge.

    Instances are immutable: they hold the rows and the nuisance parameters' start values;
    :meth:`with_measurements` and :meth:`started` return new ones.
    """

    #: Name of the kind (``calibrate(frame=...)``, ``report.json`` ``frame``).
    name: ClassVar[str]
    #: The data tell where the robot's base frame is (readings in a known frame).
    fixes_base: ClassVar[bool] = True
    #: The data hold a length (a reading, a radius, a distance) and so fix the scale (a kind may
    #: set it per instance: a touch probe's spheres fix it, its planes do not).
    fixes_scale: bool = True

    def __init__(self, measurements: MeasurementSet) -> None:
        self.measurements = measurements

    @classmethod
    def from_options(cls, measurements: MeasurementSet, **options: Any) -> MeasurementKind:
        """The kind from :func:`pincal.calibrate`'s options (``tool_points``, ``estimate_points``, ...).

        Options this kind does not take must be None (or False).

        Raises:
            InputError: an option this kind does not take.
        """
        taken = cls.options()
        extra = [
            name for name, value in options.items() if name not in taken and value is not None and value is not False
        ]
        if extra:
            raise InputError(f"frame {cls.name!r} takes no {', '.join(extra)} (it takes {', '.join(taken) or 'none'})")
        return cls(measurements, **{name: value for name, value in options.items() if name in taken})

    @classmethod
    def options(cls) -> tuple[str, ...]:
        """The :func:`pincal.calibrate` options this kind takes (keyword arguments of its constructor)."""
        return ()

    # ------------------------------------------------------------------ layout
    @property
    @abstractmethod
    def param_names(self) -> tuple[str, ...]:
        """``"block.label [unit]"`` of every nuisance parameter."""

    @property
    @abstractmethod
    def param_units(self) -> tuple[str, ...]:
        """``"m"`` or ``"rad"`` of every nuisance parameter."""

    @property
    def n_params(self) -> int:
        """Number of nuisance parameters."""
        return len(self.param_names)

    @property
    def priority(self) -> np.ndarray:
        """The nuisance parameters in the order the identifiability scan offers them a place (default: as laid out)."""
        return np.arange(self.n_params)

    @property
    @abstractmethod
    def layout(self) -> KindLayout:
        """Items, their components and their rows."""

    @property
    def has_orientation(self) -> bool:
        """The residuals include attitude components."""
        return bool(np.any(self.layout.component_angles))

    # ------------------------------------------------------------------ math
    @abstractmethod
    def residuals(self, T: Array, nu: Array) -> Array:
        """Unweighted residual components ``(..., R)`` of tool poses ``(..., N, 4, 4)`` and nuisance ``(..., n_nu)``."""

    @abstractmethod
    def errors(self, T: Array, nu: Array) -> tuple[Array, Array | None]:
        """Per item, the position error vector ``(..., M, 3)`` [m] and attitude error ``(..., M, 3)`` [rad] or None."""

    def evaluate(self, T: Array, nu: Array) -> tuple[Array, Array, Array | None]:
        """:meth:`residuals` and :meth:`errors` together (a kind may share the work between them)."""
        dp, dphi = self.errors(T, nu)
        return self.residuals(T, nu), dp, dphi

    def error_norms_soa(self, R: list[list[Array]], t: list[Array], nu: Array) -> tuple[Array, Array | None]:
        """Per item, the length of the position error [m] and the attitude error angle [rad] (or None).

        From tool poses in structure-of-arrays form (``R[a][b]``, ``t[a]``, each ``(..., N)``, as
        :func:`~pincal.kinematics.products.poe_forward_soa` gives them): the hot loop of eq. 13 and
        of cross-validation, which need the norms, not the vectors. The default assembles the
        poses and takes the norms of :meth:`errors`; a kind may work on the components directly.
        """
        T = np.zeros(R[0][0].shape + (4, 4))
        for a in range(3):
            for b in range(3):
                T[..., a, b] = R[a][b]
            T[..., a, 3] = t[a]
        T[..., 3, 3] = 1.0
        dp, dphi = self.errors(T, nu)
        return np.linalg.norm(dp, axis=-1), None if dphi is None else np.linalg.norm(dphi, axis=-1)

    @abstractmethod
    def linearise(self, T: Array, nu: Array) -> Linearisation:
        """Residuals and derivatives at one set of tool poses ``(N, 4, 4)`` and nuisance ``(n_nu,)``."""

    # ------------------------------------------------------------------ start, gauge, state
    @abstractmethod
    def with_measurements(self, measurements: MeasurementSet) -> MeasurementKind:
        """The same kind (start values, settings) on other rows."""

    @abstractmethod
    def started(self, nominal: PoeModel) -> MeasurementKind:
        """A copy whose start values are closed-form estimates on the nominal model (registration, points)."""

    def rebase(self, nu: Array, X: Array) -> Array:
        r"""Nuisance parameters that keep every prediction when the base frame moves by ``X``.

        The kinematics re-expressed in a base moved by ``X`` (twists :math:`\mathrm{Ad}(X)\xi`,
        tool :math:`X g_{SH}`) give tool poses :math:`X T_j`; the returned parameters make the
        residuals of those poses equal to the residuals of :math:`T_j` under ``nu`` (up to the
        rotation of a 3-component residual that lives in the base frame, such as a pivot's:
        every item's length is kept).

        Raises:
            NotImplementedError: a kind whose data fix the base frame has no such freedom.
        """
        raise NotImplementedError(f"{self.name} data fix the base frame")

    def rescale(self, nu: Array, s: float) -> Array:
        r"""Nuisance parameters that keep every residual's ratio when every length is scaled by ``s``.

        The kinematics scaled by ``s`` (every twist's :math:`v`, the tool's translation) give tool
        poses with positions :math:`s\,p_j`; the returned parameters scale the nuisance lengths
        (a tool point, a feature's centre) so that, for data without a length of their own, the
        residuals are :math:`s` times those of ``nu``.

        Raises:
            NotImplementedError: a kind whose data hold a length (a reading) has no such freedom.
        """
        raise NotImplementedError(f"{self.name} data fix the scale")

    def for_validation(self, measurements: MeasurementSet) -> MeasurementKind:
        """The kind on validation rows (default :meth:`with_measurements`; its nuisance layout may differ).

        A kind whose nuisance parameters belong to what the rows saw (e.g. fixed targets) may
        take validation rows of things the identification never saw; :meth:`carry` then fits them.
        """
        return self.with_measurements(measurements)

    def carry(self, nu: Array, T: Array, validation: MeasurementKind) -> Array:
        """The validation kind's nuisance from the fitted one, at the validation rows' tool poses ``T``.

        Default: the same parameters (the validation kind is this one on other rows). A kind
        whose validation rows may see what the identification did not (a new target) fits that
        part here with the model held fixed.
        """
        return nu

    #: The motions of the whole workspace that :meth:`workspace`'s prediction is stated modulo:
    #: ``"rigid"`` (the data fix no frame: the points are compared after a rigid alignment) and
    #: ``"scale"`` (nor a length); empty when its points live in a frame the data fix.
    aligned: tuple[str, ...] = ()

    def workspace(self, Q: Array) -> MeasurementKind | None:
        """The same kind (same nuisance layout) on position-only rows at configurations ``Q``, or None.

        Its residual is the point whose predicted accuracy
        :func:`~pincal.identification.uncertainty.parameter_uncertainty` reports.
        """
        return None

    @abstractmethod
    def state(self, nu: Array) -> dict[str, Any]:
        """The fitted nuisance quantities by name (SI, numpy arrays), for the result and the report."""

    def describe(self) -> str:
        """One line: what the rows measure."""
        return self.name

    # ------------------------------------------------------------------ drawing
    @classmethod
    def from_state(cls, measurements: MeasurementSet, state: Mapping[str, Any]) -> MeasurementKind:
        """The kind on ``measurements`` whose zero nuisance vector holds ``state`` (the inverse of :meth:`state`).

        ``state`` as :meth:`state` returns it, or as ``report.json`` ``kind_state`` holds it
        (lists for arrays): the view draws a result folder's rows with it.

        Raises:
            InputError: a quantity missing or of the wrong shape (named).
            NotImplementedError: a kind that cannot be rebuilt yet.
        """
        raise NotImplementedError(f"frame {cls.name!r} cannot be rebuilt from its fitted quantities yet")

    def drawing(self, T: Array, nu: Array) -> Drawing:
        """What the rows look like at tool poses ``(N, 4, 4)`` and nuisance ``(n_nu,)`` (:mod:`.drawing`, base frame).

        Raises:
            NotImplementedError: a kind the view cannot draw yet.
        """
        raise NotImplementedError(f"frame {self.name!r} has no drawing yet")

    # ------------------------------------------------------------------ choosing poses
    @classmethod
    def candidate_options(cls) -> tuple[str, ...]:
        """The options of :meth:`candidate_rows` and :meth:`candidate_configurations` this kind takes."""
        return ()

    @classmethod
    def candidate_settings(cls, **options: Any) -> dict[str, Any]:
        """The options this kind takes (:meth:`candidate_options`); the others must be None (or False).

        Raises:
            InputError: an option this kind does not take.
        """
        taken = cls.candidate_options()
        extra = [n for n, v in options.items() if n not in taken and v is not None and v is not False]
        if extra:
            raise InputError(
                f"frame {cls.name!r} plans with no {', '.join(extra)} (it takes {', '.join(taken) or 'none'})"
            )
        return {name: value for name, value in options.items() if name in taken}

    @classmethod
    def candidate_rows(cls, nominal: PoeModel, Q: Array, **options: Any) -> CandidateRows:
        """Noise-free rows at candidate configurations ``Q`` ``(M, n)``, as the nominal model predicts them.

        Options as :meth:`candidate_options` names them (e.g. the targets a sensor must see).

        Raises:
            NotImplementedError: a kind that cannot plan poses yet.
        """
        raise NotImplementedError(f"frame {cls.name!r} cannot choose poses yet")

    @classmethod
    def candidate_configurations(
        cls,
        nominal: PoeModel,
        n: int,
        rng: np.random.Generator,
        workspace: tuple[Array, Array] | None = None,
        joint_bounds: tuple[Array, Array] | None = None,
        **options: Any,
    ) -> Array:
        """``(n, n_joints)`` candidate configurations; default random inside the joint limits and the workspace box.

        Args:
            nominal: the nominal model.
            n: how many.
            rng: the random generator.
            workspace: ``(lower, upper)`` box [m] of the tool origin in the base frame, or None.
            joint_bounds: ``(lower, upper)`` joint ranges, or None for the model's limits.
            **options: as :meth:`candidate_rows`.
        """
        return configurations_in_box(nominal, n, rng, workspace, joint_bounds)

r"""Gauges said out loud: the directions in parameter space that the data cannot see, found numerically.

Relative data leave some motions of the whole solution invisible. Moving the base frame by
:math:`X` (the kinematics re-expressed as :math:`\mathrm{Ad}(X)\xi_i`, :math:`X g_{SH}`, the
nuisance moved by :meth:`~pincal.identification.kinds.base.MeasurementKind.rebase`) keeps every
residual of a tracker, a sensor on the hand or a touch probe; scaling every length by
:math:`s` (each twist's :math:`v`, the tool's translation, the nuisance lengths by
:meth:`~pincal.identification.kinds.base.MeasurementKind.rescale`) scales the residuals of data
that hold no length (pivots, planes) by :math:`s`, so that the fit could shrink the robot.

:func:`survey` computes the seven candidate directions :math:`g_i = dp/d\epsilon_i` by central
differences (base translation and rotation along each axis: :math:`X = \exp(\epsilon e_i)`;
the scale: :math:`s = 1 + \epsilon`). A direction is *unobservable* when moving the solution
along it keeps what the gauge keeps: every item's cost :math:`|r_m|^2` for a base motion (the
residual itself may turn: a pivot's 3-component residual lives in the base frame), one common
factor of it for the scale (:math:`s^2`, or 1 for residuals normalised by the robot's size), or
when the Jacobian does not see it at all. :func:`survey` measures it on exact moves of the
solution, relative to the size
:math:`|D g|` of the direction (:math:`D` the column norms, as the identifiability scan scales
them), and :func:`find_gauge` calls a direction unobservable below :data:`GAUGE_TOLERANCE`. A
kind that fixes the base or the scale (data in a known frame, readings that are lengths) has no
rebase or rescale: its nuisance is held and the test finds the direction observed.

The identifiability scan holds one kinematic parameter per unobservable direction its QR cannot
see (:func:`pinned_parameters`: a pivot's residual turns with the base, so :math:`J g` is small
but not zero and no column would look dependent; the scale always); the result is then
re-expressed in the base frame and scale nearest the nominal model's (:func:`nearest_similarity`),
and :class:`Gauge` says which directions were fixed and how.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from pincal.diagnostics import Diagnostic
from pincal.identification.residuals import CalibrationProblem
from pincal.identification.tracker import axis_points, rebase
from pincal.kinematics import lie
from pincal.kinematics.lie import Array
from pincal.kinematics.poe import PoeModel

#: The candidate gauge directions, in the order of :attr:`Survey.directions`.
DIRECTIONS = (
    "base translation x",
    "base translation y",
    "base translation z",
    "base rotation x",
    "base rotation y",
    "base rotation z",
    "scale",
)
#: A direction whose Jacobian miss (module docstring) is below this is unobservable.
GAUGE_TOLERANCE = 1e-6
#: Central-difference step of the directions [m, rad, or relative scale].
_STEP = 1e-6
#: Step of the (exact) moves that test them.
_TEST_STEP = 1e-2


def rescaled(poe: PoeModel, s: float) -> PoeModel:
    """The robot with every length times ``s``: each twist's linear part and the tool's translation."""
    twists = poe.twists.copy()
    twists[:, :3] *= s
    tool = poe.tool_matrix.copy()
    tool[:3, 3] *= s
    return poe.replace_kinematics(twists, tool)


def _moved(
    problem: CalibrationProblem, p: Array, direction: int, epsilon: float, poe: PoeModel | None = None
) -> Array | None:
    """The parameters of the solution moved along one candidate direction, or None where it cannot be.

    ``poe``: the rigid model of ``p`` if already built (a survey moves it 14 times).
    """
    em, kind = problem.error_model, problem.kind
    poe = em.poe(problem.kinematic(p)) if poe is None else poe
    nu = problem.nuisance(p)
    out = p.copy()
    try:
        if direction < 6:
            X = lie.exp6(epsilon * np.eye(6)[direction])
            out[problem.kinematic_block] = em.parameters_of(rebase(poe, X))
            moved_nu = _or_held(lambda: kind.rebase(nu, X), nu)
        else:
            out[problem.kinematic_block] = em.parameters_of(rescaled(poe, 1.0 + epsilon))
            moved_nu = _or_held(lambda: kind.rescale(nu, 1.0 + epsilon), nu)
    except ValueError:  # an error model that cannot hold the moved robot (a prismatic joint's gain)
        return None
    out[problem.nuisance_block] = moved_nu
    return out


def _or_held(move: Callable[[], Array], nu: Array) -> Array:
    try:
        return np.asarray(move(), dtype=np.float64)
    except NotImplementedError:  # the kind's data fix this direction: its nuisance cannot follow
        return nu


@dataclass(frozen=True, eq=False)
class Survey:
    """The candidate directions at one parameter vector and how the data see each (:func:`survey`).

    Attributes:
        directions: ``(7, B)`` :math:`g_i` (rows of NaN where a direction cannot be formed: an
            error model that cannot hold the moved robot).
        misses: ``(7,)`` the relative miss of each (module docstring; inf where not formed).
        turns: ``(7,)`` :math:`|J g| / |D g|`: zero for a tracker's base motion, about the
            residuals' size for a pivot's (its residual turns with the base) or for a scale.
    """

    directions: Array
    misses: Array
    turns: Array


def survey(problem: CalibrationProblem, p: ArrayLike, J: Array) -> Survey:
    r"""Form each candidate direction, then test those the Jacobian sees on exact moves of the solution.

    :math:`g` is the central difference of moves by :math:`\pm` :data:`_STEP`. A direction with
    :math:`|J g| / |D g|` below :data:`GAUGE_TOLERANCE` is unobservable already (a tracker's base
    motion). The others are moved by :math:`\pm` :data:`_TEST_STEP`, exactly: every item's
    weighted cost :math:`c_m = |r_m|^2` must stay (a base motion; a 3-component residual in the
    base frame may turn, its length may not) or change by one common factor (the scale:
    :math:`s^2` for residuals that scale with the robot, 1 for those normalised by its size). The
    miss is :math:`\sqrt{\sum_m |\Delta c_m|} / (\epsilon\,|D g|)`: for a direction the data
    see, about :math:`|J g| / |D g|` or more.
    """
    p = np.asarray(p, dtype=float)
    norms = np.linalg.norm(J, axis=0)
    G = np.full((len(DIRECTIONS), problem.n_params), np.nan)
    misses, turns = np.full(len(DIRECTIONS), np.inf), np.full(len(DIRECTIONS), np.inf)
    cost0: Array | None = None
    poe = problem.error_model.poe(problem.kinematic(p))
    for i in range(len(DIRECTIONS)):
        plus, minus = _moved(problem, p, i, _STEP, poe), _moved(problem, p, i, -_STEP, poe)
        if plus is None or minus is None:
            continue
        G[i] = (plus - minus) / (2 * _STEP)
        size = float(np.linalg.norm(norms * G[i]))
        if not size > 0:
            continue
        turns[i] = float(np.linalg.norm(J @ G[i])) / size
        if turns[i] < GAUGE_TOLERANCE:
            misses[i] = turns[i]
            continue
        if cost0 is None:
            cost0 = problem.item_norms(p) ** 2
        change = 0.0
        for epsilon in (_TEST_STEP, -_TEST_STEP):
            moved = _moved(problem, p, i, epsilon, poe)
            if moved is None:
                change = np.inf
                break
            cost = problem.item_norms(moved) ** 2
            factor = float(cost.sum() / max(cost0.sum(), 1e-300)) if DIRECTIONS[i] == "scale" else 1.0
            change += float(np.sum(np.abs(cost - factor * cost0)))
        misses[i] = np.sqrt(change) / (_TEST_STEP * size)
    return Survey(G, misses, turns)


@dataclass(frozen=True)
class Gauge:
    """Which directions the data leave unobservable, and how the result fixed them.

    Attributes:
        misses: per direction of :data:`DIRECTIONS`, the relative miss (module docstring); empty
            when not surveyed (a kind whose data fix the base frame and the scale).
        unobservable: the directions whose miss is below :data:`GAUGE_TOLERANCE`.
        scale: the factor the result was scaled by to match the nominal model (1 when the scale
            is observed).
    """

    misses: dict[str, float]
    unobservable: tuple[str, ...]
    scale: float = 1.0

    @property
    def base_free(self) -> tuple[str, ...]:
        """The unobservable directions of the base frame."""
        return tuple(d for d in self.unobservable if d.startswith("base"))

    @property
    def scale_free(self) -> bool:
        """The data hold no length: the scale is not observed."""
        return "scale" in self.unobservable

    def describe(self) -> str:
        """One line for the table (empty when every direction is observed)."""
        parts = []
        if self.base_free:
            parts.append(f"the base frame ({_short(self.base_free)}): expressed in the base nearest the nominal one")
        if self.scale_free:
            parts.append(f"the scale: the nominal model's (scaled by {self.scale:.9g} to match its joint axes)")
        return "gauge: the data do not fix " + "; nor ".join(parts) if parts else ""

    def to_dict(self) -> dict[str, object]:
        """JSON-ready: ``unobservable``, ``fixed_by``, ``misses`` (the report's ``gauge``)."""
        fixed_by = {}
        if self.base_free:
            fixed_by["base_frame"] = "the base frame nearest the nominal one (a rigid fit of the joint axes)"
        if self.scale_free:
            fixed_by["scale"] = "the nominal model's scale (a similarity fit of the joint axes)"
        return {
            "unobservable": list(self.unobservable),
            "fixed_by": fixed_by,
            "scale_factor": self.scale,
            "misses": {k: (None if not np.isfinite(v) else float(v)) for k, v in self.misses.items()},
            "tolerance": GAUGE_TOLERANCE,
        }

    def diagnostics(self) -> list[Diagnostic]:
        """The ``scale-unobservable`` warning, when the data hold no length."""
        if not self.scale_free:
            return []
        return [
            Diagnostic(
                code="scale-unobservable",
                message=(
                    "the data hold no length (points and planes only): the calibrated robot's scale is the nominal "
                    "model's, not measured"
                ),
                evidence=(
                    f"scaling the robot, the tool point and the features changes the residuals only in proportion "
                    f"(relative miss {self.misses['scale']:.2g}, below {GAUGE_TOLERANCE:g}); one length parameter was "
                    f"fixed and the result scaled by {self.scale:.9g} to the nominal model's joint axes"
                ),
                fix=(
                    "add a ball-bar length (pairs of rows a known distance apart, feature 'pair') or touch a sphere "
                    "of known radius (feature 'sphere') to fix the scale"
                ),
            )
        ]


def find_gauge(problem: CalibrationProblem, p: ArrayLike, jacobian: tuple[Array, Array] | None = None) -> Gauge:
    """The gauge of a problem at ``p`` (``jacobian``: its ``(r, J)`` there, if computed).

    A kind whose nuisance follows neither a base move nor a scale (readings in the robot's base
    frame) is not surveyed: its data fix both, and :attr:`Gauge.misses` is empty.
    """
    p = np.asarray(p, dtype=float)
    if not follows(problem, p):  # readings in a known frame that are lengths: nothing to test
        return gauge_of(None)
    _, J = problem.jacobian(p) if jacobian is None else jacobian
    return gauge_of(survey(problem, p, J))


def gauge_of(found: Survey | None) -> Gauge:
    """The :class:`Gauge` a survey finds (None: a kind that was not surveyed, which fixes both)."""
    if found is None:
        return Gauge({}, ())
    unobservable = tuple(d for d, m in zip(DIRECTIONS, found.misses, strict=True) if m < GAUGE_TOLERANCE)
    return Gauge(dict(zip(DIRECTIONS, found.misses.tolist(), strict=True)), unobservable)


def pinned_parameters(
    problem: CalibrationProblem, p: Array, J: Array, tolerance: float, found: Survey | None = None
) -> np.ndarray:
    r"""Kinematic parameters to hold at their start so that the unobservable directions the QR cannot see are fixed.

    The identifiability scan's QR finds a gauge whose :math:`J g` is zero (a tracker's base
    motion). Where the gauge changes the residuals, :math:`J g` is as small as the residuals but
    not zero and hides it from the QR: a base rotation turning the 3-component residuals of
    pivots (:math:`J g = \omega\times r`); and the scale, which is pinned in every case: data
    without a length fall toward a robot shrunk to a point, and even residuals normalised by the
    robot's size are best held by a parameter that cuts the scale squarely. One parameter per such
    direction, those that carry most of them: the first pivots of a column-pivoted QR of the
    directions' column-scaled kinematic components (Golub and Van Loan, section 5.4.2).

    Args:
        problem: the calibration problem.
        p: where to look.
        J: its Jacobian there.
        tolerance: the scan's tolerance (a direction that turns the residuals less is left to the QR).
        found: the survey of this chain and kind if already made (the unobservable directions
            are the kind's and the error model's, not the point's: one survey serves a
            calibration's every scan of that error model).

    Returns:
        The indices of the parameters to hold (empty when every gauge is left to the QR).
    """
    if found is None:
        if not follows(problem, p):  # nothing follows a base move or a scale: any gauge has J g = 0, the QR's
            return np.zeros(0, dtype=int)
        found = survey(problem, p, J)
    unobservable = found.misses < GAUGE_TOLERANCE
    hidden = unobservable & ((np.array(DIRECTIONS) == "scale") | (found.turns > tolerance))
    if not hidden.any():
        return np.zeros(0, dtype=int)
    import scipy.linalg  # here, not at import: `import pincal` leaves scipy.linalg unloaded (tests/test_threads.py)

    directions = found.directions[hidden][:, : problem.n_kinematic]  # a compliance block's entries: none
    weights = np.linalg.norm(J[:, problem.kinematic_block], axis=0) * directions
    _, _, pivots = scipy.linalg.qr(weights, pivoting=True, mode="economic")
    return np.asarray(pivots[: int(hidden.sum())], dtype=int)


def follows(problem: CalibrationProblem, p: Array) -> bool:
    """The kind's nuisance follows a base move or a scale (it has :meth:`rebase` or :meth:`rescale`)."""
    nu = problem.nuisance(p)
    for move in (lambda: problem.kind.rebase(nu, np.eye(4)), lambda: problem.kind.rescale(nu, 1.0)):
        try:
            move()
            return True
        except NotImplementedError:
            continue
    return False


def similarity_fit(A: ArrayLike, B: ArrayLike) -> tuple[float, Array]:
    r"""Scale ``s`` and rigid ``X`` minimising :math:`\sum_i |b_i - X (s a_i)|^2` over points ``(M, 3)``.

    Umeyama's closed form (IEEE PAMI 13(4), 1991, eqs. 40-42): the rotation of the SVD of the
    cross-covariance, then :math:`s = \mathrm{tr}(\Sigma D) / \sigma_a^2`.
    """
    A, B = np.asarray(A, dtype=float), np.asarray(B, dtype=float)
    ca, cb = A.mean(axis=0), B.mean(axis=0)
    U, S, Vt = np.linalg.svd((B - cb).T @ (A - ca) / len(A))
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(U @ Vt))])
    R = U @ D @ Vt
    s = float(np.trace(np.diag(S) @ D) / np.mean(np.sum((A - ca) ** 2, axis=1)))
    X = np.eye(4)
    X[:3, :3], X[:3, 3] = R, cb - s * R @ ca
    return s, X


def nearest_similarity(calibrated: PoeModel, nominal: PoeModel, reach: float = 0.1) -> tuple[float, Array]:
    r"""Scale ``s`` and rigid ``X``, :math:`x \mapsto X (s x)`, bringing the calibrated joint axes nearest the nominal.

    :func:`similarity_fit` of the points that pin down the joint axes and the tool frame
    (:func:`~pincal.identification.tracker.align_to_nominal`'s).
    """
    A = axis_points(calibrated, calibrated.calibrated_joint_frames(), reach)
    B = axis_points(nominal, nominal.joint_frames, reach)
    return similarity_fit(A, B)


def _short(directions: tuple[str, ...]) -> str:
    axes = {
        kind: "".join(d[-1] for d in directions if d.startswith(f"base {kind}")) for kind in ("translation", "rotation")
    }
    return ", ".join(f"{kind} {', '.join(a)}" for kind, a in axes.items() if a)

r"""Choosing the poses to measure: k of a candidate set that maximise an observability index.

The identification Jacobian of a pose set stacks one block :math:`J_i` per pose: the residual
rows of what the measurement kind reads there (6 or 3 per reflector for a tracker, per target a
sensor on the hand sees; none where it sees nothing), over the kinematic parameters and the
kind's own nuisance parameters (a tracker frame, a sensor's mounting, the targets). The kind
provides noise-free rows of the nominal model at the candidates
(:meth:`~pincal.identification.kinds.base.MeasurementKind.candidate_rows`), so that the
selection never asks which kind it has. Its information matrix is :math:`A = \sum_{i\in S} J_i^T J_i` and the indices of
:mod:`pincal.identification.observability` are functions of its eigenvalues :math:`s_j^2`:

- ``"O1"`` (geometric mean of the singular values) is maximised with :math:`\log\det A`
  (D-optimality). Greedy: add the candidate with the largest
  :math:`\log\det(I + J_i A^{-1} J_i^T)`, evaluated for all candidates at once;
- ``"O4"`` (noise amplification, :math:`s_L^2 / s_1`): greedy on O4 itself once the set has full
  rank (before that, D-optimal steps, as O4 is 0 for every candidate).

After the greedy pass, exchange sweeps swap a selected pose for a candidate while that raises
the index (Fedorov's exchange, simplified). The Jacobian is taken at the nominal model, with the
unit column scaling of :func:`pincal.identification.observability.scaled_jacobian` computed once over all
candidates (so that the objective does not change with the selection). A small ridge
(1e-9 of the mean diagonal) keeps the early, rank-deficient steps defined.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from pincal.exceptions import InputError
from pincal.identification.identifiability import observable_parameters
from pincal.identification.kinds import KINDS, CandidateRows
from pincal.identification.observability import ObservabilityIndices, indices_from_singular_values
from pincal.identification.residuals import CalibrationProblem, Weighting
from pincal.kinematics.error_model import ErrorModel, make_error_model
from pincal.kinematics.lie import Array
from pincal.kinematics.poe import PoeModel
from pincal.threads import numeric_threads

INDICES = ("O1", "O4")


@dataclass(frozen=True, eq=False)
class PoseSelection:
    """The chosen poses and how observable they make the parameters.

    Attributes:
        indices: ``(k,)`` indices into the candidate configurations.
        configurations: ``(k, n)`` the chosen joint values.
        index: the index maximised (``"O1"`` or ``"O4"``).
        observability: O1..O5 of the chosen set (unit column scaling).
        random_observability: O1..O5 of a random set of the same size, for comparison.
        n_candidates: size of the candidate set.
        wall_time_s: elapsed time [s].
        n_measurable: candidates at which the kind measures something (a sensor sees its target).
    """

    indices: Array
    configurations: Array
    index: str
    observability: ObservabilityIndices
    random_observability: ObservabilityIndices
    n_candidates: int
    wall_time_s: float
    n_measurable: int


def _blocks(rows: CandidateRows, n_candidates: int, error_model: ErrorModel, weighting: Weighting | None) -> Array:
    """Unit-column-scaled Jacobian blocks ``(M, m, B)`` of every candidate, identifiable columns only.

    The kind's Jacobian (kinematic and nuisance columns) at the nominal model, over its simulated
    rows; the parameters the candidate set cannot identify
    (:mod:`pincal.identification.identifiability`) are left out, as calibration would fix them.
    Candidate ``c``'s block holds the residual components of the items it owns, padded with zero
    rows to the largest block (a zero row adds no information); a candidate that owns none has
    an all-zero block.
    """
    problem = CalibrationProblem(error_model, rows.kind, weighting)
    _, J = problem.jacobian(problem.zero())
    J = J[:, observable_parameters(problem, jacobian=J)]
    norms = np.linalg.norm(J, axis=0)
    J = J / np.where(norms > 0, norms, 1.0)
    owner = np.asarray(rows.item_candidate)[rows.kind.layout.component_item]  # candidate of each component
    counts = np.bincount(owner, minlength=n_candidates)
    order = np.argsort(owner, kind="stable")
    slot = np.arange(len(owner)) - np.repeat(np.cumsum(counts) - counts, counts)  # place within its block
    blocks = np.zeros((n_candidates, max(int(counts.max()), 1), J.shape[1]))
    blocks[owner[order], slot] = J[order]
    return blocks


def _objective(A: Array, index: str) -> Array:
    """O1's log-determinant or O4 of information matrices ``(..., B, B)``."""
    eig = np.clip(np.linalg.eigvalsh(A), 0.0, None)
    if index == "O1":
        return np.sum(np.log(np.maximum(eig, 1e-300)), axis=-1)
    return eig[..., 0] / np.sqrt(np.maximum(eig[..., -1], 1e-300))  # s_L^2 / s_1


@numeric_threads
def select_poses(
    nominal: PoeModel,
    candidates: ArrayLike,
    k: int,
    index: str = "O1",
    error_model: str = "poe42",
    orientation: bool = True,
    tool_points: ArrayLike | None = None,
    weighting: Weighting | None = None,
    exchange_sweeps: int = 2,
    seed: int = 0,
    frame: str = "base",
    **options: Any,
) -> PoseSelection:
    """Choose ``k`` of the candidate configurations that maximise an observability index.

    The information is that of the measurement kind ``frame`` on noise-free rows at the
    candidates (:meth:`MeasurementKind.candidate_rows
    <pincal.identification.kinds.base.MeasurementKind.candidate_rows>`), with its own nuisance
    parameters (a tracker frame, a sensor's mounting, fixed targets); a candidate at which the
    kind measures nothing (a sensor that does not see its target) is never chosen.

    Args:
        nominal: the nominal model.
        candidates: ``(M, n)`` candidate joint values [rad or m].
        k: how many to choose.
        index: ``"O1"`` (D-optimal) or ``"O4"``.
        error_model: the error model the poses must identify (``"poe42"`` or ``"revolute"``).
        orientation: full-pose measurements (True) or position only.
        tool_points: ``(K, 3)`` reflector points in the tool frame [m] (position-only data).
        weighting: residual weighting (default eq. 13).
        exchange_sweeps: exchange passes after the greedy selection.
        seed: seed of the random comparison set.
        frame: the kind of measurement (``"base"``, ``"tracker"``, ``"hand"``, ...).
        **options: the kind's other options (:meth:`MeasurementKind.candidate_options`), e.g.
            ``targets``, ``sensor_pose`` and ``range_m`` for ``"hand"``.

    Raises:
        InputError: an unknown index or frame, an option the kind does not take, ``k`` outside
            1 .. the candidates the kind can measure.
    """
    start = time.perf_counter()
    if index not in INDICES:
        raise InputError(f"unknown index {index!r}; choose one of {', '.join(INDICES)}")
    if frame not in KINDS:
        raise InputError(f"unknown frame {frame!r}; choose one of {', '.join(KINDS)}")
    Q = np.asarray(candidates, dtype=float)
    if Q.ndim != 2 or Q.shape[1] != nominal.n_joints:
        raise InputError(f"candidates: expected (M, {nominal.n_joints}) joint values, got shape {Q.shape}")
    M = len(Q)
    if not 1 <= k <= M:
        raise InputError(f"k = {k}: choose between 1 and the {M} candidates")
    kind = KINDS[frame]
    settings = kind.candidate_settings(orientation=orientation, tool_points=tool_points, **options)
    try:
        rows = kind.candidate_rows(nominal, Q, **settings)
    except NotImplementedError as exc:
        raise InputError(f"select-poses: {exc}") from exc
    measurable = np.zeros(M, dtype=bool)
    measurable[np.asarray(rows.item_candidate)] = True
    if k > measurable.sum():
        raise InputError(f"k = {k}: only {int(measurable.sum())} of the {M} candidates measure anything ({frame})")
    blocks = _blocks(rows, M, make_error_model(error_model, nominal), weighting)
    info = np.einsum("mrb,mrc->mbc", blocks, blocks)  # (M, B, B) per-candidate information
    B = info.shape[-1]
    ridge = 1e-9 * np.trace(info.sum(axis=0)) / (B * M) * np.eye(B)
    chosen: list[int] = []
    A = ridge.copy()
    available = measurable.copy()
    for _ in range(k):
        full_rank = len(chosen) * blocks.shape[1] >= B and np.linalg.matrix_rank(A - ridge) == B
        if index == "O1" or not full_rank:
            A_inv = np.linalg.inv(A)
            gain = np.linalg.slogdet(np.eye(blocks.shape[1]) + blocks @ A_inv @ np.swapaxes(blocks, 1, 2))[1]
        else:
            gain = _objective(A + info, index)
        gain = np.where(available, gain, -np.inf)
        best = int(np.argmax(gain))
        chosen.append(best)
        available[best] = False
        A = A + info[best]
    eye = np.eye(blocks.shape[1])
    for _ in range(exchange_sweeps):
        improved = False
        for slot in range(k):
            base = A - info[chosen[slot]]
            if index == "O1":  # log det(base + J^T J) = log det(base) + log det(I + J base^-1 J^T)
                pool = blocks[available]
                logdet_base = np.linalg.slogdet(base)[1]
                values = logdet_base + np.linalg.slogdet(eye + pool @ np.linalg.inv(base) @ np.swapaxes(pool, 1, 2))[1]
            else:
                values = _objective(base + info[available], index)
            current = float(_objective(A, index))
            j = int(np.argmax(values))
            if values[j] > current * (1 + 1e-9) + 1e-12:
                new = int(np.flatnonzero(available)[j])
                available[chosen[slot]], available[new] = True, False
                chosen[slot] = new
                A = base + info[new]
                improved = True
        if not improved:
            break
    indices = np.array(chosen)

    def indices_of(sel: np.ndarray) -> ObservabilityIndices:
        J = blocks[sel].reshape(-1, B)
        return indices_from_singular_values(np.linalg.svd(J, compute_uv=False), len(sel), "unit")

    random = np.random.default_rng(seed).choice(np.flatnonzero(measurable), size=k, replace=False)
    return PoseSelection(
        indices=indices,
        configurations=Q[indices],
        index=index,
        observability=indices_of(indices),
        random_observability=indices_of(random),
        n_candidates=M,
        n_measurable=int(measurable.sum()),
        wall_time_s=time.perf_counter() - start,
    )

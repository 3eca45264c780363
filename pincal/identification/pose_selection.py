r"""Choosing the poses to measure: k of a candidate set that maximise an observability index.

The identification Jacobian of a pose set stacks one block :math:`J_i` (6 or 3 rows) per pose;
its information matrix is :math:`A = \sum_{i\in S} J_i^T J_i` and the indices of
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

import numpy as np
from numpy.typing import ArrayLike

from pincal.exceptions import InputError
from pincal.identification.identifiability import observable_parameters
from pincal.identification.kinds import BaseFrame
from pincal.identification.observability import ObservabilityIndices, indices_from_singular_values
from pincal.identification.residuals import CalibrationProblem, Weighting
from pincal.kinematics.error_model import make_error_model
from pincal.kinematics.lie import Array
from pincal.kinematics.poe import PoeModel
from pincal.measurements.sets import MeasurementSet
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
    """

    indices: Array
    configurations: Array
    index: str
    observability: ObservabilityIndices
    random_observability: ObservabilityIndices
    n_candidates: int
    wall_time_s: float


def _blocks(
    nominal: PoeModel,
    Q: Array,
    error_model: str,
    orientation: bool,
    tool_points: ArrayLike | None,
    weighting: Weighting | None,
) -> Array:
    """Unit-column-scaled Jacobian blocks ``(M, m, B)`` of every candidate pose, identifiable columns only.

    As in :func:`pincal.calibrate`: position-only data estimate the reflector points, and the
    parameters the candidate set cannot identify (:mod:`pincal.identification.identifiability`) are left out.
    """
    T = nominal.forward(Q)
    points = np.zeros((1, 3)) if tool_points is None else np.asarray(tool_points, dtype=float).reshape(-1, 3)
    K = len(points)
    joints = np.repeat(Q, K, axis=0)
    targets = np.tile(np.arange(K), len(Q))
    T_rows = np.repeat(T, K, axis=0)
    positions = np.einsum("nij,nj->ni", T_rows[:, :3, :3], points[targets]) + T_rows[:, :3, 3]
    mset = MeasurementSet(joints, positions, T_rows[:, :3, :3] if orientation else None, targets=targets)
    kind = BaseFrame(mset, points, estimate_points=not orientation)
    problem = CalibrationProblem(make_error_model(error_model, nominal), kind, weighting)
    _, J = problem.jacobian(problem.zero())
    J = J[:, observable_parameters(problem)]  # what calibration would fix is not selected for
    norms = np.linalg.norm(J, axis=0)
    J = J / np.where(norms > 0, norms, 1.0)
    rows = problem.n_residuals // len(Q)
    return J.reshape(len(Q), rows, -1)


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
) -> PoseSelection:
    """Choose ``k`` of the candidate configurations that maximise an observability index.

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
    """
    start = time.perf_counter()
    if index not in INDICES:
        raise InputError(f"unknown index {index!r}; choose one of {', '.join(INDICES)}")
    Q = np.asarray(candidates, dtype=float)
    if Q.ndim != 2 or Q.shape[1] != nominal.n_joints:
        raise InputError(f"candidates: expected (M, {nominal.n_joints}) joint values, got shape {Q.shape}")
    M = len(Q)
    if not 1 <= k <= M:
        raise InputError(f"k = {k}: choose between 1 and the {M} candidates")
    blocks = _blocks(nominal, Q, error_model, orientation, tool_points, weighting)
    info = np.einsum("mrb,mrc->mbc", blocks, blocks)  # (M, B, B) per-candidate information
    B = info.shape[-1]
    ridge = 1e-9 * np.trace(info.sum(axis=0)) / (B * M) * np.eye(B)
    chosen: list[int] = []
    A = ridge.copy()
    available = np.ones(M, dtype=bool)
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

    random = np.random.default_rng(seed).choice(M, size=k, replace=False)
    return PoseSelection(
        indices=indices,
        configurations=Q[indices],
        index=index,
        observability=indices_of(indices),
        random_observability=indices_of(random),
        n_candidates=M,
        wall_time_s=time.perf_counter() - start,
    )

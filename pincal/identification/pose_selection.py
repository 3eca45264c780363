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
the index (Fedorov's exchange, simplified). Candidates the kind measures together (a ball-bar
pair's two ends, :attr:`~pincal.identification.kinds.base.CandidateRows.candidate_units`) are
one element of the selection: added, exchanged (for another pair) and counted (two of the
``k`` configurations) together. The Jacobian is taken at the nominal model, with the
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
from pincal.identification.kinds import KINDS, CandidateRows, MeasurementKind
from pincal.identification.observability import ObservabilityIndices, indices_from_singular_values
from pincal.identification.residuals import CalibrationProblem, Weighting
from pincal.kinematics.error_model import ErrorModel, make_error_model
from pincal.kinematics.lie import Array
from pincal.kinematics.poe import PoeModel
from pincal.limits import CANDIDATES
from pincal.threads import numeric_threads

INDICES = ("O1", "O4")


@dataclass(frozen=True, eq=False)
class PoseSelection:
    """The chosen poses and how observable they make the parameters.

    Attributes:
        indices: ``(k,)`` indices into the candidate configurations (a ball-bar pair's two
            ends chosen together, consecutive).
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


def _blocks(
    kind: MeasurementKind, item_owner: np.ndarray, n_owners: int, error_model: ErrorModel, weighting: Weighting | None
) -> Array:
    """Unit-column-scaled Jacobian blocks ``(U, m, B)`` of every unit of candidates, identifiable columns only.

    The kind's Jacobian (kinematic and nuisance columns) at the nominal model, over its simulated
    rows; the parameters the candidate set cannot identify
    (:mod:`pincal.identification.identifiability`) are left out, as calibration would fix them.
    Unit ``u``'s block holds the residual components of the items it owns (``item_owner``),
    padded with zero rows to the largest block (a zero row adds no information); a unit that owns
    none has an all-zero block.
    """
    problem = CalibrationProblem(error_model, kind, weighting)
    _, J = problem.jacobian(problem.zero())
    J = J[:, observable_parameters(problem, jacobian=J)]
    norms = np.linalg.norm(J, axis=0)
    J = J / np.where(norms > 0, norms, 1.0)
    owner = np.asarray(item_owner)[kind.layout.component_item]  # unit of each component
    counts = np.bincount(owner, minlength=n_owners)
    order = np.argsort(owner, kind="stable")
    slot = np.arange(len(owner)) - np.repeat(np.cumsum(counts) - counts, counts)  # place within its block
    blocks = np.zeros((n_owners, max(int(counts.max()), 1), J.shape[1]))
    blocks[owner[order], slot] = J[order]
    return blocks


def _units(rows: CandidateRows, n_candidates: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(C,)`` each candidate's unit (0, 1, ...), ``(U,)`` each unit's size and whether it measures anything."""
    units = np.arange(n_candidates) if rows.candidate_units is None else np.asarray(rows.candidate_units)
    unit_of = np.unique(units, return_inverse=True)[1].reshape(-1)
    size = np.bincount(unit_of)
    useful = np.zeros(len(size), dtype=bool)
    useful[unit_of[np.asarray(rows.item_candidate)]] = True
    return unit_of, size, useful


def random_candidates(rows: CandidateRows, n_candidates: int, k: int, rng: np.random.Generator) -> np.ndarray:
    """Up to ``k`` of ``n_candidates`` drawn at random as the selection counts them: whole units that measure something.

    Units in random order, each taken while its configurations fit into ``k`` (a ball-bar pair's
    two ends together, consecutive): the random set a chosen one is compared with.
    """
    unit_of, size, useful = _units(rows, n_candidates)
    if np.all(size == 1):  # every candidate alone: a plain draw without replacement
        measurable = np.flatnonzero(useful[unit_of])
        return rng.choice(measurable, size=min(k, len(measurable)), replace=False)
    taken, left = [], k
    for u in rng.permutation(np.flatnonzero(useful)).tolist():
        if size[u] <= left:
            taken.append(u)
            left -= int(size[u])
    return np.concatenate([np.flatnonzero(unit_of == u) for u in taken]) if taken else np.zeros(0, dtype=int)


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
    orientation: bool | None = None,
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
        orientation: full-pose measurements (True) or position only (False); None: the kind's
            default (full poses where the kind reads them).
        tool_points: ``(K, 3)`` reflector points in the tool frame [m] (position-only data).
        weighting: residual weighting (default eq. 13).
        exchange_sweeps: exchange passes after the greedy selection.
        seed: seed of the random comparison set.
        frame: the kind of measurement (``"base"``, ``"tracker"``, ``"hand"``, ...).
        **options: the kind's other options (:meth:`MeasurementKind.candidate_options`), e.g.
            ``targets``, ``sensor_pose`` and ``range_m`` for ``"hand"``.

    Raises:
        InputError: an unknown index or frame, an option the kind does not take, more candidates
            than :data:`pincal.limits.CANDIDATES`, ``k`` outside
            1 .. the candidates the kind can measure (or odd where only pairs are left).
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
    CANDIDATES.check(M, "candidates")  # the API refuses what the CLI refuses
    if not 1 <= k <= M:
        raise InputError(f"k = {k}: choose between 1 and the {M} candidates")
    kind = KINDS[frame]
    settings = kind.candidate_settings(orientation=orientation, tool_points=tool_points, **options)
    rows = kind.candidate_rows(nominal, Q, **settings)  # every kind in KINDS plans (tests/test_drawing.py)
    # units: candidates chosen together (a ball-bar pair's two ends), the selection's elements
    unit_of, size, useful = _units(rows, M)
    measurable = useful[unit_of]
    if k > measurable.sum():
        raise InputError(f"k = {k}: only {int(measurable.sum())} of the {M} candidates measure anything ({frame})")
    blocks = _blocks(
        rows.kind,
        unit_of[np.asarray(rows.item_candidate)],
        len(size),
        make_error_model(error_model, nominal),
        weighting,
    )
    info = np.einsum("mrb,mrc->mbc", blocks, blocks)  # (U, B, B) per-unit information
    B = info.shape[-1]
    ridge = 1e-9 * np.trace(info.sum(axis=0)) / (B * len(size)) * np.eye(B)
    chosen: list[int] = []
    A = ridge.copy()
    available = useful.copy()
    remaining = k
    while remaining > 0 and np.any(fits := available & (size <= remaining)):
        full_rank = len(chosen) * blocks.shape[1] >= B and np.linalg.matrix_rank(A - ridge) == B
        if index == "O1" or not full_rank:
            A_inv = np.linalg.inv(A)
            gain = np.linalg.slogdet(np.eye(blocks.shape[1]) + blocks @ A_inv @ np.swapaxes(blocks, 1, 2))[1]
        else:
            gain = _objective(A + info, index)
        best = int(np.argmax(np.where(fits, gain, -np.inf)))
        chosen.append(best)
        available[best] = False
        remaining -= int(size[best])
        A = A + info[best]
    if remaining:
        raise InputError(
            f"k = {k}: the candidates' ball-bar pairs take two configurations each; choose {k - remaining}"
        )
    eye = np.eye(blocks.shape[1])
    for _ in range(exchange_sweeps):
        improved = False
        for slot in range(len(chosen)):
            base = A - info[chosen[slot]]
            swap = available & (size == size[chosen[slot]])  # a unit of the same size keeps k
            if not swap.any():
                continue
            if index == "O1":  # log det(base + J^T J) = log det(base) + log det(I + J base^-1 J^T)
                pool = blocks[swap]
                logdet_base = np.linalg.slogdet(base)[1]
                values = logdet_base + np.linalg.slogdet(eye + pool @ np.linalg.inv(base) @ np.swapaxes(pool, 1, 2))[1]
            else:
                values = _objective(base + info[swap], index)
            current = float(_objective(A, index))
            j = int(np.argmax(values))
            if values[j] > current * (1 + 1e-9) + 1e-12:
                new = int(np.flatnonzero(swap)[j])
                available[chosen[slot]], available[new] = True, False
                chosen[slot] = new
                A = base + info[new]
                improved = True
        if not improved:
            break
    indices = np.concatenate([np.flatnonzero(unit_of == u) for u in chosen])

    def indices_of(sel: list[int]) -> ObservabilityIndices:
        J = blocks[sel].reshape(-1, B)
        return indices_from_singular_values(np.linalg.svd(J, compute_uv=False), int(size[sel].sum()), "unit")

    random = np.unique(unit_of[random_candidates(rows, M, k, np.random.default_rng(seed))]).tolist()
    return PoseSelection(
        indices=indices,
        configurations=Q[indices],
        index=index,
        observability=indices_of(chosen),
        random_observability=indices_of(random),
        n_candidates=M,
        n_measurable=int(measurable.sum()),
        wall_time_s=time.perf_counter() - start,
    )

r"""Grey wolf optimizer (Mirjalili, Mirjalili and Lewis 2014), vectorised over the pack.

Each iteration k of M, with :math:`a = 2(1 - k/M)` falling from 2 to 0, every wolf i moves
toward the three best positions found so far (alpha, beta, delta), per dimension:

.. math:: A = 2 a r_1 - a,\quad C = 2 r_2,\quad D^l = |C\, P^l - P_i|,\quad X_l = P^l - A\, D^l,
          \qquad P_i \leftarrow (X_\alpha + X_\beta + X_\delta) / 3,

(the paper's eqs. 8-9 with w = 1), with :math:`r_1, r_2` uniform in [0, 1]. The paper prints
:math:`C = 2 a\, r_2`; ``c_variant="2ar"`` selects that reading, ``"2r"`` (default) the original
(method.md section 7). Positions are clipped to the search box. The improved variant of the
paper lives in :mod:`pincal.identification.igwo`.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

from pincal.exceptions import InputError
from pincal.kinematics.lie import Array

#: ``fitness(X)`` of ``(P, B)`` positions -> ``(P,)`` values to minimise.
Fitness = Callable[[Array], Array]
#: ``progress(stage, iteration, n_iterations, best_fitness)``, called once per iteration.
Progress = Callable[[str, int, int, float], None]

C_VARIANTS = ("2r", "2ar")
INERTIA_VARIANTS = ("eberhart-shi", "paper")


@dataclass(frozen=True)
class PackSettings:
    """Size, budget and stopping rule of a grey-wolf pack.

    Attributes:
        n_wolves: pack size.
        n_iterations: iteration budget M (it sets the schedule of ``a``).
        c_variant: ``"2r"`` (C = 2 r, Mirjalili) or ``"2ar"`` (C = 2 a r, as the paper prints).
        patience: stop early after this many iterations without a relative improvement of
            the best fitness above ``tolerance`` (None: always run the whole budget).
        tolerance: relative improvement that counts for ``patience``.
        inertia: IGWO only: ``"eberhart-shi"`` draws w = 0.5 + rand()/2 (the random inertia
            of Eberhart and Shi 2001, in [0.5, 1]); ``"paper"`` draws w = 0.5 + rand() as the
            paper prints it (in [0.5, 1.5]: an undamped velocity on average, see igwo.py).
    """

    n_wolves: int = 30
    n_iterations: int = 100
    c_variant: str = "2r"
    patience: int | None = None
    tolerance: float = 1e-4
    inertia: str = "eberhart-shi"

    def __post_init__(self) -> None:
        if self.n_wolves < 3:
            raise InputError(f"a grey-wolf pack needs at least 3 wolves, got {self.n_wolves}")
        if self.n_iterations < 1:
            raise InputError(f"n_iterations must be >= 1, got {self.n_iterations}")
        if self.c_variant not in C_VARIANTS:
            raise InputError(f"c_variant must be one of {', '.join(C_VARIANTS)}, got {self.c_variant!r}")
        if self.inertia not in INERTIA_VARIANTS:
            raise InputError(f"inertia must be one of {', '.join(INERTIA_VARIANTS)}, got {self.inertia!r}")
        if self.patience is not None and self.patience < 1:
            raise InputError(f"patience must be >= 1 or None, got {self.patience}")


@dataclass(frozen=True, eq=False)
class OptimizerResult:
    """Outcome of a population optimizer.

    Attributes:
        x: ``(B,)`` best position found.
        fitness: its fitness.
        history: ``(iterations + 1,)`` best fitness after initialisation and after each iteration.
        n_evaluations: fitness evaluations (one per wolf per iteration, plus the initial pack).
        n_iterations: iterations run.
        stopped_early: True when the patience rule ended the run before the budget.
        wall_time_s: elapsed time [s].
    """

    x: Array
    fitness: float
    history: Array
    n_evaluations: int
    n_iterations: int
    stopped_early: bool
    wall_time_s: float
    extra: dict[str, object] = field(default_factory=dict)


class GreyWolfOptimizer:
    """The standard grey wolf optimizer on a box; subclasses change how a wolf moves.

    Args:
        settings: pack size, budget, C variant, stopping rule.
        seed: seed of the optimizer's random generator.
    """

    name = "gwo"

    def __init__(self, settings: PackSettings | None = None, seed: int | None = 0) -> None:
        self.settings = settings or PackSettings()
        self.seed = seed
        self._span = np.zeros(0)

    # The part subclasses replace --------------------------------------------------------
    def _move(self, X: Array, V: Array, leaders: Array, a: float, rng: np.random.Generator) -> tuple[Array, Array]:
        """New positions (and velocities) of the pack ``X (P, B)`` given ``leaders (3, B)``."""
        targets = self._leader_targets(X, leaders, a, rng, inertia=1.0)
        return targets.mean(axis=0), V

    def _leader_targets(
        self, X: Array, leaders: Array, a: float, rng: np.random.Generator, inertia: Array | float
    ) -> Array:
        """``X_1, X_2, X_3`` of eqs. 8-10, shape ``(3, P, B)``; ``inertia`` is w (1 for plain GWO)."""
        P, B = X.shape
        r1 = rng.random((3, P, B))
        r2 = rng.random((3, P, B))
        A = 2.0 * a * r1 - a
        C = 2.0 * r2 if self.settings.c_variant == "2r" else 2.0 * a * r2
        D = np.abs(C * leaders[:, None, :] - inertia * X[None])
        return leaders[:, None, :] - A * D

    # The loop ----------------------------------------------------------------------------
    def minimize(
        self,
        fitness: Fitness,
        lower: ArrayLike,
        upper: ArrayLike,
        initial: ArrayLike | None = None,
        progress: Progress | None = None,
    ) -> OptimizerResult:
        """Minimise ``fitness`` over the box ``[lower, upper]``.

        Args:
            fitness: ``(P, B) -> (P,)``, evaluated on the whole pack at once.
            lower: ``(B,)`` lower corner of the search box.
            upper: ``(B,)`` upper corner.
            initial: ``(k, B)`` positions that replace the first k random wolves (e.g. the
                nominal model, or a local solution); clipped to the box.
            progress: called after every iteration.
        """
        start = time.perf_counter()
        lower, upper = np.asarray(lower, dtype=float), np.asarray(upper, dtype=float)
        if lower.shape != upper.shape or lower.ndim != 1 or np.any(upper <= lower):
            raise InputError("the search box needs (B,) corners with upper > lower")
        s = self.settings
        self._span = upper - lower  # the box width, which IGWO's velocities are clamped to
        rng = np.random.default_rng(self.seed)
        X = rng.uniform(lower, upper, size=(s.n_wolves, len(lower)))
        if initial is not None:
            init = np.atleast_2d(np.asarray(initial, dtype=float))[: s.n_wolves]
            X[: len(init)] = np.clip(init, lower, upper)
        V = np.zeros_like(X)
        f = fitness(X)
        order = np.argsort(f)[:3]
        leaders, leader_f = X[order].copy(), f[order].copy()
        history = [leader_f[0]]
        n_eval, stall, stopped = len(X), 0, False
        k = 0
        for k in range(s.n_iterations):
            a = 2.0 * (1.0 - k / s.n_iterations)
            X, V = self._move(X, V, leaders, a, rng)
            X = np.clip(X, lower, upper)
            f = fitness(X)
            n_eval += len(X)
            previous = leader_f[0]
            leaders, leader_f = _merge_leaders(leaders, leader_f, X, f)
            history.append(leader_f[0])
            if progress is not None:
                progress(self.name, k + 1, s.n_iterations, float(leader_f[0]))
            improved = previous - leader_f[0] > s.tolerance * abs(previous)
            stall = 0 if improved else stall + 1
            if s.patience is not None and stall >= s.patience and k + 1 < s.n_iterations:
                stopped = True
                break
        return OptimizerResult(
            x=leaders[0].copy(),
            fitness=float(leader_f[0]),
            history=np.array(history),
            n_evaluations=n_eval,
            n_iterations=k + 1,
            stopped_early=stopped,
            wall_time_s=time.perf_counter() - start,
        )


def _merge_leaders(leaders: Array, leader_f: Array, X: Array, f: Array) -> tuple[Array, Array]:
    """The three best distinct positions among the current leaders and the new pack."""
    pool = np.vstack([leaders, X])
    pool_f = np.concatenate([leader_f, f])
    order = np.argsort(pool_f, kind="stable")
    chosen: list[int] = []
    for i in order:
        if all(np.any(pool[i] != pool[j]) for j in chosen):
            chosen.append(int(i))
        if len(chosen) == 3:
            break
    while len(chosen) < 3:  # a pack collapsed onto one point
        chosen.append(chosen[-1])
    return pool[chosen].copy(), pool_f[chosen].copy()

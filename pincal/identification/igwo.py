r"""The paper's improved grey wolf optimizer (IGWO, eqs. 10-12).

Two changes to :class:`~pincal.identification.gwo.GreyWolfOptimizer`:

1. an inertia weight w (per wolf and iteration) in the encircling distance,
   :math:`D^l = |C\, P^l - w P_i|` (eq. 10);
2. a PSO-style velocity step instead of the mean of the three leader targets (eq. 12):

.. math:: v_i \leftarrow w\big(v_i + c_1 r_1 (X_1 - P_i) + c_2 r_2 (X_2 - P_i) + c_3 r_3 (X_3 - P_i)\big),
          \qquad P_i \leftarrow P_i + v_i,

with :math:`c_1 = c_2 = c_3 = 0.5` and :math:`r` uniform in [0, 1] per dimension. The paper
typesets :math:`P^\alpha(k)` where the PSO-GWO hybrid it follows (Singh and Singh 2017) uses the
leader targets :math:`X_1..X_3`; pincal uses :math:`X_1..X_3` (method.md section 7). Unstated
by the paper and chosen here: velocities start at zero and are clamped to the box width;
positions are clipped to the box.

The inertia. The paper prints :math:`w = 0.5 + \mathrm{rand}()`, uniform in [0.5, 1.5]: its
mean is 1, so the velocity is undamped on average and the pack hardly contracts. Measured on
the embedded data (``scripts/benchmark_global.py``, 30 wolves x 100 iterations, 20 seeds) that
pack ends at a mean eq. 13 fitness of 66.2 from the nominal model's 66.6, where the damped
inertia below reaches 20.9. ``inertia="eberhart-shi"`` (the default) uses the random
inertia of Eberhart and Shi (2001), :math:`w = 0.5 + \mathrm{rand}()/2` in [0.5, 1], which the
paper's formula most likely lost a "/2" of; ``inertia="paper"`` keeps the printed formula.
"""

from __future__ import annotations

import numpy as np

from pincal.identification.gwo import GreyWolfOptimizer, PackSettings
from pincal.kinematics.lie import Array


class ImprovedGreyWolfOptimizer(GreyWolfOptimizer):
    """IGWO: inertia-weighted encircling and a velocity update (eqs. 10-12).

    Args:
        settings: pack size, budget, C variant, stopping rule.
        seed: seed of the random generator.
        c: the acceleration coefficients ``(c1, c2, c3)``, 0.5 each in the paper.
    """

    name = "igwo"

    def __init__(
        self,
        settings: PackSettings | None = None,
        seed: int | None = 0,
        c: tuple[float, float, float] = (0.5, 0.5, 0.5),
    ) -> None:
        super().__init__(settings, seed)
        self.c = np.asarray(c, dtype=float)

    def _move(self, X: Array, V: Array, leaders: Array, a: float, rng: np.random.Generator) -> tuple[Array, Array]:
        P, B = X.shape
        spread = 0.5 if self.settings.inertia == "eberhart-shi" else 1.0
        w = 0.5 + spread * rng.random((P, 1))
        targets = self._leader_targets(X, leaders, a, rng, inertia=w)  # (3, P, B)
        r = rng.random((3, P, B))
        V = w * (V + np.einsum("l,lpb->pb", self.c, r * (targets - X[None])))
        V = np.clip(V, -self._span, self._span)
        return X + V, V


__all__ = ["ImprovedGreyWolfOptimizer", "PackSettings"]

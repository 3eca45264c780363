r"""The rows the global stage's fitness runs on: all of them, or a seeded sample of configurations.

The grey-wolf stage evaluates the fitness (eq. 13) some 500 times, each over every row; its
cost grows with the poses (and faster than linearly once the pack's arrays leave the cache),
while its job, finding the basin that Levenberg-Marquardt then refines, needs only enough
configurations to tell basins apart. Above :data:`DEFAULT_GLOBAL_CONFIGURATIONS`
configurations the fitness therefore runs on a seeded random sample of that many
configurations (every row of a chosen configuration, so that every reflector of it stays, and
both configurations of a ball-bar pair), scaled to the whole set,

.. math:: \tilde f(q) = \frac{N}{N_s} \sum_{j \in \text{sample}} |r_j(q)| \;(+\ \text{the prior rows}),

an unbiased estimate of eq. 13 on all :math:`N` rows (:math:`N_s` rows sampled); a prior's
rows (:mod:`pincal.identification.prior`) are added in full. Levenberg-Marquardt, before and
after, and the choice between the candidates (least-squares cost) use every row. The paper's
experiment (110 identification poses) is below the cap and runs unchanged.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import ArrayLike

from pincal.identification.identifiability import FreeParameters
from pincal.kinematics.lie import Array

#: Configurations the global stage's fitness uses at most (``None`` in the settings: all).
DEFAULT_GLOBAL_CONFIGURATIONS = 440


def sample_configurations(free: FreeParameters, max_configurations: int, seed: int) -> FreeParameters:
    """The same free parameters (mask, fixed values, weighting, points, tracker start) on sampled configurations.

    Args:
        free: the problem on every identification row.
        max_configurations: configurations to draw without replacement (at most all of them).
        seed: seed of the draw (``np.random.default_rng``).

    Returns:
        A plain :class:`FreeParameters` (no prior rows) on the rows of the drawn
        configurations, in file order.
    """
    if max_configurations < 1:
        raise ValueError(f"max_configurations = {max_configurations}: expected a positive number or None")
    measurements = free.problem.measurements
    n_configurations = measurements.n_split_units  # a ball-bar pair's two configurations count as one
    size = min(max_configurations, n_configurations)
    chosen = np.random.default_rng(seed).choice(n_configurations, size=size, replace=False)
    rows = np.isin(measurements.split_units, chosen)
    return FreeParameters(free.problem.with_measurements(measurements.subset(rows)), free.free, free.base)


def global_stage_fitness(
    free: FreeParameters, max_configurations: int | None, seed: int
) -> tuple[Callable[[ArrayLike], Array], int | None]:
    """The fitness the global stage minimises, and the configurations it samples (None: every row).

    Args:
        free: the free parameters on every identification row (a prior's, too).
        max_configurations: sample size in configurations, or None for every row.
        seed: seed of the sample.

    Returns:
        ``free.fitness`` when there are at most ``max_configurations`` configurations;
        otherwise the scaled fitness of a sample (module docstring) and its size.
    """
    n_configurations = free.problem.measurements.n_split_units
    if max_configurations is None or n_configurations <= max_configurations:
        return free.fitness, None
    sampled = sample_configurations(free, max_configurations, seed)
    scale = len(free.problem.measurements) / len(sampled.problem.measurements)
    prior_rows: Callable[[ArrayLike], Array] | None = getattr(free, "prior_residuals", None)

    def fitness(q: ArrayLike) -> Array:
        value = scale * sampled.fitness(q)
        if prior_rows is not None:
            value = value + np.sum(np.abs(prior_rows(q)), axis=-1)
        return value

    return fitness, max_configurations

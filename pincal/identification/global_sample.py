"""The rows the global stage's fitness runs on: all of them, or a seeded sample of configurations.

The grey-wolf stage evaluates the fitness (eq. 13) some 500 times, each over every row; its
cost grows with the poses (and faster than linearly once the pack's arrays leave the cache),
while its job, finding the basin that Levenberg-Marquardt then refines, needs only enough
configurations to tell basins apart. Above :data:`DEFAULT_GLOBAL_CONFIGURATIONS`
configurations the fitness therefore runs on a seeded random sample of that many
configurations (every row of a chosen configuration, so that every reflector of it stays);
Levenberg-Marquardt, before and after, and the choice between the candidates (least-squares
cost) use every row. The paper's experiment (110 identification poses) is below the cap and
runs unchanged.
"""

from __future__ import annotations

import numpy as np

from ..identifiability import FreeParameters

#: Configurations the global stage's fitness uses at most (``None`` in the settings: all).
DEFAULT_GLOBAL_CONFIGURATIONS = 440


def global_stage_parameters(free: FreeParameters, max_configurations: int | None, seed: int) -> FreeParameters:
    """The free-parameter problem of the global stage: ``free`` itself, or on a sample of its configurations.

    Args:
        free: the problem on every identification row.
        max_configurations: sample size in configurations, or None for every row.
        seed: seed of the sample (``np.random.default_rng``).

    Returns:
        ``free`` when it has at most ``max_configurations`` configurations; otherwise the same
        free parameters (mask, fixed values, weighting, points, tracker start) on the rows of
        ``max_configurations`` configurations drawn without replacement, rows in file order.
    """
    measurements = free.problem.measurements
    n_configurations = measurements.n_configurations
    if max_configurations is None or n_configurations <= max_configurations:
        return free
    if max_configurations < 1:
        raise ValueError(f"max_configurations = {max_configurations}: expected a positive number or None")
    chosen = np.random.default_rng(seed).choice(n_configurations, size=max_configurations, replace=False)
    rows = np.isin(measurements.configuration_ids, chosen)
    return FreeParameters(free.problem.with_measurements(measurements.subset(rows)), free.free, free.base)

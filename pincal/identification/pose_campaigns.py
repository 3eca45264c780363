"""Chosen against random poses for a sensor on the hand: SIMULATED readings, calibration, the held-out error.

:func:`held_out_hand_error_mm` measures a set of views with a truth robot and a true mounting (the
target read in the true sensor frame, Gaussian noise per axis), calibrates from them
(:func:`pincal.calibrate`, ``frame="hand"``, started from the nominal mounting) and returns the
figure the user cares about: where the calibrated model puts the sensor's origin against where it
truly is, on held-out configurations, after the best rigid fit
(:func:`~pincal.identification.hand_campaigns.aligned_rms_mm`: the data do not fix the base
frame), RMS over noise draws. ``tests/test_pose_selection.py`` and
``scripts/benchmark_hand_poses.py`` compare the views ``select-poses`` chooses with random ones by it.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from pincal.identification.hand_campaigns import aligned_rms_mm
from pincal.identification.pipeline import calibrate
from pincal.kinematics import lie
from pincal.kinematics.lie import Array
from pincal.kinematics.poe import PoeModel
from pincal.measurements.sets import MeasurementSet


def held_out_hand_error_mm(
    nominal: PoeModel,
    truth: PoeModel,
    sensor_pose: Array,
    true_sensor_pose: Array,
    target: ArrayLike,
    Q: Array,
    held_out: Array,
    noise_m: float = 1e-5,
    draws: int = 2,
    seed: int = 0,
    **settings: Any,
) -> float:
    """RMS over ``draws`` noise draws of the calibrated sensor origin's held-out error [mm] (module docstring).

    Args:
        nominal: the model calibration starts from.
        truth: the robot that is "measured".
        sensor_pose: ``(4, 4)`` nominal tool-from-sensor transform (the start) [m].
        true_sensor_pose: ``(4, 4)`` the true one [m].
        target: ``(3,)`` the fixed target in the base frame [m].
        Q: ``(k, n)`` the configurations measured.
        held_out: ``(h, n)`` the configurations the error is computed on.
        noise_m: reading noise per axis of the sensor frame [m].
        draws: noise draws (seeds ``seed``, ``seed + 1``, ...).
        seed: the first draw's seed.
        **settings: :func:`pincal.calibrate` arguments (method, error model, ...).
    """
    P = np.broadcast_to(np.asarray(target, dtype=float), (len(Q), 3))
    exact = lie.act(lie.inverse(truth.forward(Q) @ true_sensor_pose), P)
    true_points = (truth.forward(held_out) @ true_sensor_pose)[:, :3, 3]
    errors = []
    for draw in range(draws):
        noise = np.random.default_rng(seed + draw).normal(scale=noise_m, size=exact.shape)
        rows = MeasurementSet(Q, exact + noise, source=f"simulated: views of one target, noise {noise_m * 1e3:g} mm")
        result = calibrate(nominal, rows, frame="hand", sensor_pose=sensor_pose, **settings)
        placed = (result.model.forward(held_out) @ result.kind_state["sensor_pose"])[:, :3, 3]
        errors.append(aligned_rms_mm(placed, true_points))
    return float(np.sqrt(np.mean(np.square(errors))))

"""Chosen against random poses for a sensor on the hand or a probe: SIMULATED rows, calibration, the held-out error.

:func:`held_out_hand_error_mm` measures a set of views with a truth robot and a true mounting (the
target read in the true sensor frame, Gaussian noise per axis), calibrates from them
(:func:`pincal.calibrate`, ``frame="hand"``, started from the nominal mounting) and returns the
figure the user cares about: where the calibrated model puts the sensor's origin against where it
truly is, on held-out configurations, after the best rigid fit
(:func:`~pincal.identification.hand_campaigns.aligned_rms_mm`: the data do not fix the base
frame), RMS over noise draws. ``tests/test_pose_selection.py`` and
``scripts/benchmark_hand_poses.py`` compare the views ``select-poses`` chooses with random ones by it.

:func:`held_out_probe_error_mm` does the same for a touch probe or a ball bar: the contacts planned
on the nominal model (:meth:`TouchProbe.candidate_rows
<pincal.identification.kinds.probe.TouchProbe.candidate_rows>`) are made by the truth with its
own tool point, as an operator jogs the robot from the planned configuration until it touches
(:func:`touched_on_truth`), calibrated (``frame="probe"``, the features' planned positions
unknown to it) and judged by the calibrated tool point against the truth's on held-out
configurations, after the best rigid fit.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from pincal.exceptions import InputError
from pincal.identification.hand_campaigns import aligned_rms_mm
from pincal.identification.kinds import KINDS
from pincal.identification.kinds.probe import TouchProbe
from pincal.identification.kinds.probe_start import pair_rows
from pincal.identification.pipeline import calibrate
from pincal.kinematics import lie
from pincal.kinematics.lie import Array
from pincal.kinematics.poe import PoeModel
from pincal.measurements.contact_simulation import reach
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


def touched_on_truth(
    plan: TouchProbe, truth: PoeModel, true_tool_point: ArrayLike, noise_m: float, rng: np.random.Generator
) -> MeasurementSet:
    r"""The planned contacts made by a truth robot: each planned configuration jogged onto its feature (SIMULATED).

    Where the truth's tool point :math:`x` lands at a row's planned joints, the place it touches
    is the nearest point of the feature (the pivot; :math:`c + \rho\,(x - c)/|x - c|`; the foot
    on the plane), a ball-bar pair's second end the point :math:`L` from the first end's tool
    point towards where the second one lands; that place, moved by Gaussian noise (sigma
    ``noise_m`` per axis), is reached by damped least squares from the planned joints
    (:func:`~pincal.measurements.contact_simulation.reach`). A contact the truth cannot reach
    there within its joint limits is skipped, as an operator would (a bar placement whole); the
    set's source says how many.

    Args:
        plan: the kind on the planned rows (:meth:`TouchProbe.candidate_rows`), its zero
            nuisance the planned tool point and features.
        truth: the robot that touches.
        true_tool_point: ``(3,)`` its tool point in the tool frame [m].
        noise_m: standard deviation per axis of where the tool point touches [m].
        rng: the random generator.

    Raises:
        InputError: no contact the truth can reach.
    """
    m = plan.measurements
    t = np.asarray(true_tool_point, dtype=float)
    _, geometry = plan.solution(np.zeros(plan.n_params))
    x = lie.act(truth.forward(m.joints), np.broadcast_to(t, (len(m), 3)))
    targets = np.asarray(m.targets)
    goal = x.copy()
    for j, k in enumerate(targets.tolist()):
        g, feature = geometry[m.target_labels[k]], m.features[k]
        if feature.kind == "point":
            goal[j] = g.centre
        elif feature.kind == "sphere":
            goal[j] = g.centre + feature.radius_m * (x[j] - g.centre) / np.linalg.norm(x[j] - g.centre)
        elif feature.kind == "plane":
            goal[j] = x[j] + (g.offset - x[j] @ g.normal) * g.normal
    pairs, lengths = pair_rows(m)
    for (a, b), length in zip(pairs, lengths, strict=True):
        goal[b] = x[a] + length * (x[b] - x[a]) / np.linalg.norm(x[b] - x[a])
    goal += rng.normal(scale=noise_m, size=goal.shape)
    Q, ok = reach(truth, t, goal, m.joints)
    for a, b in pairs:  # a placement one of whose ends is out of reach is skipped whole
        ok[[a, b]] &= ok[a] & ok[b]
    if not ok.any():
        raise InputError(f"touched_on_truth: none of the {len(Q)} planned contacts within the truth's reach")
    return MeasurementSet.from_contacts(
        Q[ok],
        [m.target_labels[k] for k in targets[ok].tolist()],
        {label: f for k, (label, f) in enumerate(zip(m.target_labels, m.features, strict=True)) if k in targets[ok]},
        joint_names=m.joint_names,
        source=f"simulated: planned contacts made by a truth robot, noise {noise_m * 1e3:g} mm per axis"
        + (f", {int((~ok).sum())} of {len(Q)} out of its reach skipped" if not ok.all() else ""),
    )


def held_out_probe_error_mm(
    nominal: PoeModel,
    truth: PoeModel,
    true_tool_point: ArrayLike,
    Q: Array,
    held_out: Array,
    noise_m: float = 1e-5,
    draws: int = 2,
    seed: int = 0,
    frame: str = "probe",
    options: dict[str, Any] | None = None,
    **settings: Any,
) -> float:
    """RMS over ``draws`` noise draws of the calibrated tool point's held-out error [mm], after a rigid fit.

    Args:
        nominal: the model the contacts are planned on and calibration starts from.
        truth: the robot that touches.
        true_tool_point: ``(3,)`` its tool point [m].
        Q: ``(k, n)`` the planned configurations (their contacts: :meth:`TouchProbe.candidate_rows`).
        held_out: ``(h, n)`` the configurations the error is computed on.
        noise_m: where the tool point touches, per axis [m].
        draws: noise draws (seeds ``seed``, ``seed + 1``, ...).
        seed: the first draw's seed.
        frame: ``"probe"`` or ``"ball-bar"``.
        options: the planning options (``features``, ``tool_points``, ``length_m``).
        **settings: :func:`pincal.calibrate` arguments (method, error model, ...).
    """
    plan = KINDS[frame].candidate_rows(nominal, Q, **(options or {})).kind
    assert isinstance(plan, TouchProbe)
    t = np.asarray(true_tool_point, dtype=float)
    true_points = lie.act(truth.forward(held_out), np.broadcast_to(t, (len(held_out), 3)))
    errors = []
    for draw in range(draws):
        rows = touched_on_truth(plan, truth, t, noise_m, np.random.default_rng(seed + draw))
        result = calibrate(nominal, rows, frame=frame, tool_points=plan.tool_point0, **settings)
        assert result.tool_points is not None
        placed = lie.act(result.model.forward(held_out), np.broadcast_to(result.tool_points[0], (len(held_out), 3)))
        errors.append(aligned_rms_mm(placed, true_points))
    return float(np.sqrt(np.mean(np.square(errors))))


#: The columns of :func:`selection_row`.
SELECTION_HEADERS = ("truth", "k", "chosen", "random median", "best", "worst", "beaten", "O1 chosen", "O1 random")


def selection_row(seed: int, k: int, errors: list[float], selection: Any) -> list[str]:
    """A table row comparing chosen poses with random sets: ``errors`` [mm] are the chosen set's, then the random ones'.

    ``beaten``: the share of random sets whose error is above the chosen set's; the O1 columns
    are the selection's observability index and the random comparison set's.
    """
    chosen, random = errors[0], np.array(errors[1:])
    return [
        str(seed),
        str(k),
        f"{chosen:.4f}",
        f"{np.median(random):.4f}",
        f"{random.min():.4f}",
        f"{random.max():.4f}",
        f"{np.mean(random > chosen):.0%}",
        f"{selection.observability.O1:.4f}",
        f"{selection.random_observability.O1:.4f}",
    ]

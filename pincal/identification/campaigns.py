"""Realistic SIMULATED campaigns: what real calibration data look like, for judging defaults.

Clean simulated campaigns (160 well-spread poses, 0.01 mm noise, a purely geometric truth)
flatter any method. Real campaigns have what :data:`STRESS_CASES` puts in: few configurations
(30-40), one or three reflectors, motion-capture-level noise (0.3-1 mm), unmodelled joint
compliance under gravity of the size of the geometric errors, identification poses in a part of
the workspace, and a validation measured on another day (the tracker re-registered). Every set
made here is labelled simulated in its ``source``.

:func:`validation_rms_mm` scores a calibration on such a validation set the way a user would:
the reflector points come from the calibration; the tracker frame is the calibration's (same
day) or re-registered on the validation rows with the kinematics held (another day).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from pincal.exceptions import FitRanOff
from pincal.identification.identifiability import FreeParameters
from pincal.identification.kinds import TrackerFrame
from pincal.identification.lm import LmSettings, levenberg_marquardt
from pincal.identification.residuals import CalibrationProblem
from pincal.identification.result import IdentificationResult
from pincal.identification.tracker import kabsch
from pincal.kinematics import lie
from pincal.kinematics.lie import Array
from pincal.kinematics.poe import PoeModel
from pincal.kinematics.robots import default_frames, load_robot
from pincal.measurements.sets import MeasurementSet
from pincal.measurements.simulation import (
    TrackerNoise,
    perturb_joint_placements,
    random_truth,
    simulate_campaign,
    table2_truth,
)


@dataclass(frozen=True)
class StressCase:
    """A recipe for a realistic simulated campaign.

    Attributes:
        name: short description.
        robot: a known robot name (``"tx60"``, ``"ur10"``, ``"panda"``).
        n_configurations: identification configurations.
        n_reflectors: reflectors per configuration (position-only rows); 0 for full-pose rows.
        noise_mm: measurement noise per axis [mm].
        truth: ``"table2"`` (the paper's errors, 6 joints), ``"random"`` (poe42 errors up to
            1 mm / 1 mrad), ``"small"`` (up to 0.2 mm / 0.2 mrad), ``"urdf"`` (joint placements
            off by up to 0.5 mm / 0.05 deg per axis) or ``"urdf-1mm"`` (up to 1 mm / 1 mrad).
        compliance_rad_per_nm: unmodelled joint compliance under gravity, or 0.
        region: share of each joint's range the identification poses are drawn from (1: all).
        other_day: the validation rows are measured with the tracker placed elsewhere.
        frame: ``"tracker"`` or ``"base"``.
    """

    name: str
    robot: str
    n_configurations: int
    n_reflectors: int
    noise_mm: float
    truth: str = "table2"
    compliance_rad_per_nm: float = 0.0
    region: float = 1.0
    other_day: bool = False
    frame: str = "tracker"


#: The stress cases of the default's design (docs/method.md, "Stress cases").
STRESS_CASES = (
    StressCase("sparse, 1 reflector, 0.3 mm", "tx60", 35, 1, 0.3),
    StressCase("sparse, 3 reflectors, 0.3 mm", "tx60", 35, 3, 0.3),
    StressCase("UR10 sparse, 1 reflector, 0.3 mm", "ur10", 40, 1, 0.3, truth="random"),
    StressCase("Panda sparse, 1 reflector, 0.3 mm", "panda", 37, 1, 0.3, truth="random"),
    StressCase("full pose, compliance", "tx60", 40, 0, 0.05, compliance_rad_per_nm=2e-5, frame="base"),
    StressCase("3 reflectors, 30 % region", "tx60", 35, 3, 0.05, region=0.3),
    StressCase("3 reflectors, other day", "tx60", 35, 3, 0.1, other_day=True),
    StressCase("UR10, 3 reflectors, compliance", "ur10", 30, 3, 0.1, truth="random", compliance_rad_per_nm=1e-5),
    StressCase("1 reflector, 1 mm noise", "tx60", 30, 1, 1.0),
    StressCase("Panda, 1 mm noise, small errors, 40 % region", "panda", 37, 1, 1.0, truth="small", region=0.4),
    StressCase("3 reflectors, compliance as large as geometry", "tx60", 35, 3, 0.1, compliance_rad_per_nm=1e-4),
    StressCase("UR10 URDF-like errors, 1 reflector", "ur10", 35, 1, 0.3, truth="urdf"),
    StressCase("Panda URDF-like errors, 50 % region", "panda", 37, 1, 0.5, truth="urdf", region=0.5),
    StressCase("URDF-like errors, 1 reflector, 30 % region", "tx60", 30, 1, 0.3, truth="urdf", region=0.3),
    # Like a real motion-capture campaign of a mobile manipulator (issue 18): torso + 7 joints, one
    # marker, unknown mocap frame, 37 poses in a narrow region, 0.3 mm noise, a small sag.
    StressCase(
        "TIAGo-like mocap, 1 marker, 37 poses, 35 % region",
        "tiago",
        37,
        1,
        0.3,
        truth="urdf-1mm",
        compliance_rad_per_nm=2e-5,
        region=0.35,
    ),
)


@dataclass(frozen=True)
class StressCampaign:
    """A simulated campaign of a :class:`StressCase`.

    Attributes:
        case: the recipe.
        nominal: the nominal model.
        truth: the simulated robot.
        identification: identification rows (labelled simulated).
        validation: 200 validation configurations over the whole joint ranges.
    """

    case: StressCase
    nominal: PoeModel
    truth: PoeModel
    identification: MeasurementSet
    validation: MeasurementSet


def _nominal(robot: str) -> PoeModel:
    frames = default_frames(robot)
    if frames is None:
        raise ValueError(f"no default frames for {robot!r}")
    return PoeModel.from_pinocchio(load_robot(robot), frames.tool, frames.base)


def _truth(case: StressCase, nominal: PoeModel, seed: int) -> PoeModel:
    if case.truth == "table2":
        return table2_truth(nominal)
    if case.truth in ("random", "small"):
        size = 1e-3 if case.truth == "random" else 0.2e-3
        return random_truth(nominal, seed, angle_rad=size, length_m=size)[0]
    size_m, size_rad = (1e-3, 1e-3) if case.truth == "urdf-1mm" else (0.5e-3, float(np.radians(0.05)))
    model = perturb_joint_placements(nominal.model, seed, size_m, size_rad, joints=list(nominal.joint_names))
    return PoeModel.from_pinocchio(model, nominal.tool_frame, nominal.base_frame)


def _in_tracker(mset: MeasurementSet, X: Array) -> MeasurementSet:
    return MeasurementSet(
        mset.joints,
        lie.act(X, mset.readings),
        None if mset.rotations is None else X[:3, :3] @ mset.rotations,
        targets=mset.targets,
        target_labels=mset.target_labels,
        joint_names=mset.joint_names,
        source=mset.source + "; in a tracker frame",
    )


def make_campaign(case: StressCase, seed: int = 0) -> StressCampaign:
    """Simulate a stress case (the same seed gives the same campaign)."""
    nominal = _nominal(case.robot)
    truth = _truth(case, nominal, seed)
    rng = np.random.default_rng(seed)
    points = None
    if case.n_reflectors:
        points = rng.uniform(-0.05, 0.05, (case.n_reflectors, 3)) + np.array([0.0, 0.0, 0.05])
    noise = TrackerNoise(case.noise_mm * 1e-3, float(np.radians(0.01)))
    bounds = None
    if case.region < 1.0:
        lower, upper = nominal.lower.copy(), nominal.upper.copy()
        span = np.minimum(upper - lower, 2 * np.pi)
        middle = np.clip(0.5 * (lower + upper), -np.pi, np.pi)
        bounds = (middle - case.region * span / 2, middle + case.region * span / 2)
    orientation, compliance = not case.n_reflectors, case.compliance_rad_per_nm or None
    ident = simulate_campaign(
        nominal,
        truth,
        case.n_configurations,
        seed=seed,
        noise=noise,
        joint_bounds=bounds,
        orientation=orientation,
        tool_points=points,
        compliance_rad_per_nm=compliance,
        label=case.name,
    ).measurements
    validation = simulate_campaign(
        nominal,
        truth,
        200,
        seed=seed + 1000,
        noise=noise,
        orientation=orientation,
        tool_points=points,
        compliance_rad_per_nm=compliance,
        label=case.name + ", validation",
    ).measurements
    if case.frame == "tracker":
        day1 = _random_placement(rng)
        day2 = _random_placement(rng) if case.other_day else day1
        ident, validation = _in_tracker(ident, day1), _in_tracker(validation, day2)
    return StressCampaign(case, nominal, truth, ident, validation)


def _random_placement(rng: np.random.Generator) -> Array:
    X = np.eye(4)
    X[:3, :3] = lie.exp3(rng.normal(size=3))
    X[:3, 3] = rng.uniform(-2.0, 2.0, 3)
    return X


def validation_rms_mm(
    result: IdentificationResult, validation: MeasurementSet, re_register: bool = False, nominal: bool = False
) -> float:
    """RMS position error [mm] of a calibration on validation rows (reflector points from the calibration).

    Args:
        result: the calibration.
        validation: rows in the calibration's frame, or in another tracker placement.
        re_register: fit the tracker frame to the validation rows with the kinematics and
            points held (a validation measured on another day); else use the calibration's.
        nominal: score the result's "before" model instead (nominal kinematics, frame and
            points fitted to the identification rows).
    """
    problem = result.problem
    p = result.nominal_parameters if nominal else result.full_parameters
    assert p is not None
    if not re_register or not isinstance(problem.kind, TrackerFrame):
        dp, _ = problem.held_out(validation).errors(p)
    else:
        kinematic = problem.kinematic(p)
        points = problem.kind.points(problem.nuisance(p))
        index = validation.target_index(result.target_labels)
        x = lie.act(problem.poe(p).forward(validation.joints), points[index])
        kind = TrackerFrame(validation, points, False, result.target_labels, kabsch(x, validation.readings))
        again = CalibrationProblem(result.error_model, kind, problem.weighting)
        q = np.zeros(again.n_params)
        q[again.kinematic_block] = kinematic
        mask = np.zeros(again.n_params, dtype=bool)
        mask[again.nuisance_block] = True  # the tracker's six (the points are held)
        free = FreeParameters(again, mask, q)
        fit = levenberg_marquardt(free.jacobian, free.residuals, free.zero(), LmSettings())
        dp, _ = again.errors(free.expand(fit.x))
    return float(np.sqrt(np.mean(np.sum(dp**2, axis=1)))) * 1e3


def fixed_choice_errors(campaign: StressCampaign) -> dict[str, float]:
    """Validation RMS [mm] of every fixed rigid choice {poe42, revolute} x {plain, each default prior}.

    The best of them is the "best in hindsight" the default is judged against: no user could
    pick it without the validation data. Keys: ``"poe42"``, ``"poe42 1 mm"``, ``"revolute 0.3 mm"``, ...
    A choice whose fit runs off (the calibration refuses it) counts as ``inf``.
    """
    from pincal.identification.pipeline import calibrate
    from pincal.identification.settings import DEFAULT_PRIORS

    case = campaign.case
    out = {}
    for em in ("poe42", "revolute"):
        for prior in (None, *DEFAULT_PRIORS):
            name = em if prior is None else f"{em} {prior.length_m * 1e3:g} mm"
            try:
                r = calibrate(
                    campaign.nominal,
                    campaign.identification,
                    method="lm",
                    frame=case.frame,
                    error_model=em,
                    prior=prior,
                    compliance=None,
                )
            except FitRanOff:  # a plain fit that runs off is refused, as a user asking for it is told
                out[name] = math.inf
                continue
            out[name] = validation_rms_mm(r, campaign.validation, case.other_day)
    return out

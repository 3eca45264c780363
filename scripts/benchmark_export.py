"""The calibrated robot out, measured: how close each exported form comes to the calibrated model, and compensation.

All on the embedded SIMULATED TX60 campaign (the paper's Table 2 errors, which include joint
gains and pitches), calibrated by LM on all its 160 poses (``method="lm"``, rigid), poe42 and
revolute:

1. Export: tool pose deviation from the calibrated poe42 model (and from the simulation's
   truth) over 1000 random configurations inside the joint limits, of the nominal URDF, the
   poe42 estimate's nearest URDF (gains and pitches dropped), the URDF ``export_urdf`` writes
   (reloaded by Pinocchio, alone), the URDF with its sidecar (``load_calibrated``), and the
   revolute result's URDF reloaded by Pinocchio and by yourdfpy (one configuration at a time);
   the wall time of ``export_urdf`` (first call, and again).
2. Compensation of the poe42 result (``compensate``): 1000 joint targets of a program inside the
   campaign's workspace (the embedded data's joint ranges and box): the calibrated model's residual
   at the compensated joints, its iterations, the truth robot's miss driven by the program's
   joints and by the compensated ones, the calibrated model's prediction of the uncompensated miss;
   then 1000 programs over the full joint ranges (the statuses of their targets), and 1000 pose
   targets without start joints (the default multi-start).

Usage: python scripts/benchmark_export.py [--part export|compensation]   (default: both)
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np
import pinocchio as pin

import pincal
from pincal import lie
from pincal.kinematics.tables import format_table
from pincal.measurements.datasets import default_campaign, load_default
from pincal.measurements.simulation import TX60_CAMPAIGN_BOX, TX60_CAMPAIGN_JOINT_RANGE_DEG, configurations_in_box
from pincal.output.compensation import STATUSES, CompensationSettings, compensate
from pincal.output.export import export_urdf, load_calibrated, nearest_urdf_model

N = 1000


def gaps(A: np.ndarray, B: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per pose: position [mm] and orientation [deg] distance of two pose stacks."""
    dp = np.linalg.norm(A[:, :3, 3] - B[:, :3, 3], axis=1) * 1e3
    dphi = np.degrees(np.linalg.norm(lie.log3(A[:, :3, :3] @ np.swapaxes(B[:, :3, :3], 1, 2)), axis=1))
    return dp, dphi


def yourdfpy_poses(urdf: Path, poe: pincal.PoeModel, Q: np.ndarray) -> np.ndarray:
    """Tool poses in the base frame by yourdfpy's own forward kinematics, one configuration at a time."""
    import yourdfpy

    robot = yourdfpy.URDF.load(str(urdf), build_scene_graph=True, load_meshes=False, load_collision_meshes=False)
    base = poe.base_frame if poe.base_frame != "universe" else robot.base_link
    out = np.empty((len(Q), 4, 4))
    for k, q in enumerate(Q):
        robot.update_cfg(dict(zip(poe.joint_names, q, strict=True)))
        out[k] = robot.get_transform(poe.tool_frame, base)
    return out


def reloaded(urdf: Path, like: pincal.PoeModel) -> pincal.PoeModel:
    """The written URDF alone, as Pinocchio loads it (the same chain and frames)."""
    return pincal.PoeModel.from_pinocchio(pin.buildModelFromUrdf(str(urdf)), like.tool_frame, like.base_frame)


def export_table(poe42: pincal.IdentificationResult, revolute: pincal.IdentificationResult, truth) -> None:
    """Part 1: each exported form's tool poses against the calibrated poe42 model's and the truth's."""
    model = poe42.model
    Q = model.random_configurations(N, rng=0)
    T_model, T_truth = model.forward(Q), truth.forward(Q)
    urdf_in = pincal.robot_urdf_path("tx60")
    with tempfile.TemporaryDirectory() as folder:
        t = time.perf_counter()
        report = export_urdf(poe42, urdf_in, Path(folder) / "poe42.urdf")
        first = time.perf_counter() - t
        t = time.perf_counter()
        export_urdf(poe42, urdf_in, Path(folder) / "poe42.urdf", overwrite=True)
        again = time.perf_counter() - t
        rev = export_urdf(revolute, urdf_in, Path(folder) / "revolute.urdf")
        forms = {
            "nominal URDF": poe42.nominal.forward(Q),
            "nearest URDF of the poe42 estimate (gains, pitches dropped)": nearest_urdf_model(model)[0].forward(Q),
            f"the written URDF alone ({report.urdf_fit or 'nearest URDF'}), Pinocchio": reloaded(
                report.urdf, model
            ).forward(Q),
            "the written URDF + sidecar (load_calibrated), Pinocchio": load_calibrated(report.urdf).forward(Q),
            "revolute result's URDF, Pinocchio": reloaded(rev.urdf, model).forward(Q),
            "revolute result's URDF, yourdfpy": yourdfpy_poses(rev.urdf, model, Q),
        }
        rev_model = revolute.model.forward(Q)
        rows = []
        for name, T in forms.items():
            dp, dphi = gaps(T, T_model)
            rows.append(
                [name, f"{dp.mean():.3g}", f"{dp.max():.3g}", f"{dphi.max():.3g}", f"{gaps(T, T_truth)[0].mean():.4f}"]
            )
        round_trip = {name: gaps(forms[name], rev_model)[0].max() for name in forms if name.startswith("revolute")}
    for name, T in (("the calibrated poe42 model", T_model), ("the calibrated revolute model", rev_model)):
        dp, dphi = gaps(T, T_model)
        rows.append(
            [name, f"{dp.mean():.3g}", f"{dp.max():.3g}", f"{dphi.max():.3g}", f"{gaps(T, T_truth)[0].mean():.4f}"]
        )
    print(
        format_table(
            ["model", "from poe42: mean [mm]", "max [mm]", "max [deg]", "from the truth: mean [mm]"],
            rows,
            title=f"1. Export, embedded SIMULATED TX60 data, LM on all 160 poses; {N} random configurations",
        )
    )
    shown = ", ".join(f"{name.split(', ')[1]} {gap:.1e} mm" for name, gap in round_trip.items())
    print(f"revolute result's URDF reloaded, largest distance from the revolute model: {shown}")
    print(f"export_urdf of the poe42 result: {first:.3f} s (first call), {again:.3f} s (again)")


def compensation(result: pincal.IdentificationResult, truth) -> None:
    """Part 2: joint targets in the campaign's workspace and over the full ranges, then pose targets."""
    nominal = result.nominal
    limits = np.radians(TX60_CAMPAIGN_JOINT_RANGE_DEG)
    Q = configurations_in_box(nominal, N, np.random.default_rng(2), TX60_CAMPAIGN_BOX, (-limits, limits))
    compensate(result, Q[:10])  # warm up
    t = time.perf_counter()
    comp = compensate(result, Q)
    elapsed = time.perf_counter() - t
    ok, status = comp.ok, comp.status
    Q_ok, joints, targets = Q[ok], comp.joints[ok], nominal.forward(Q[ok])
    rows = [
        ["calibrated model at the compensated joints", *_stats(*gaps(result.model.forward(joints), targets), ".1e")],
        ["truth robot at the program's joints (uncompensated)", *_stats(*gaps(truth.forward(Q_ok), targets))],
        ["calibrated model's prediction of that miss", *_stats(*gaps(result.model.forward(Q_ok), targets))],
        ["truth robot at the compensated joints", *_stats(*gaps(truth.forward(joints), targets))],
    ]
    counts = ", ".join(f"{status.count(name)} {name}" for name in reversed(STATUSES) if name in status)
    print(
        format_table(
            ["tool pose against the target (ok targets)", "mean [mm]", "max [mm]", "max [deg]"],
            rows,
            title=f"2. Compensation of the poe42 result, {N} joint targets in the campaign's workspace: {counts}",
        )
    )
    print(
        f"iterations of the ok targets {comp.iterations[ok].min()}-{comp.iterations[ok].max()}; "
        f"{elapsed:.3f} s for the {N}"
    )
    full = nominal.random_configurations(N, rng=5)
    status = compensate(result, full).status
    counts = ", ".join(f"{status.count(name)} {name}" for name in reversed(STATUSES) if name in status)
    print(f"{N} joint targets over the full joint ranges: {counts}")
    poses = nominal.forward(Q)
    t = time.perf_counter()
    free = compensate(result, poses)
    elapsed = time.perf_counter() - t
    print(
        f"{N} pose targets without start joints ({CompensationSettings().n_seeds} "
        f"starts): {free.ok.sum()} ok, {elapsed:.2f} s"
    )


def _stats(dp: np.ndarray, dphi: np.ndarray, fmt: str = ".4f") -> list[str]:
    return [format(dp.mean(), fmt), format(dp.max(), fmt), format(dphi.max(), fmt)]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--part", choices=("export", "compensation"), help="only this part (default: both)")
    args = parser.parse_args()
    nominal, data = load_default()
    truth = default_campaign(nominal).truth
    poe42 = pincal.calibrate(nominal, data, method="lm", error_model="poe42", compliance=None)
    if args.part != "compensation":
        revolute = pincal.calibrate(nominal, data, method="lm", error_model="revolute", compliance=None)
        export_table(poe42, revolute, truth)
    if args.part is None:
        print()
    if args.part != "export":
        compensation(poe42, truth)


if __name__ == "__main__":
    main()

"""``pincal simulate``: write a SIMULATED measurement campaign as CSV (its header comment says so).

``--frame base`` (default): tool poses or points in the base frame, as a tracker would give them
after registration; ``--frame hand``: a sensor on the tool reading fixed targets
(:mod:`pincal.measurements.hand_simulation`). With ``--probe point|sphere|plane`` and/or
``--ball-bar L`` the rows have no reading: a touch probe's or a ball bar's
(:mod:`pincal.measurements.contact_simulation`), on a truth whose joint placements are moved
(``--truth random``, their default).
"""

from __future__ import annotations

import argparse
from typing import Any

from pincal.cli.common import (
    add_robot_arguments,
    add_sensor_pose_argument,
    add_workspace_arguments,
    bounded_value,
    describe_workspace,
    info,
    note_ignored_columns,
    poe_from_arguments,
    positive_value,
    random_workspace,
    seed_value,
    sensor_pose_from_arguments,
    workspace_from_arguments,
)
from pincal.exceptions import InputError

#: ``--frame hand`` without ``--sensor-pose``: the sensor 100 mm along the tool's z axis.
DEFAULT_SENSOR_OFFSET_M = 0.1


def cmd_simulate(args: argparse.Namespace) -> int:
    """Write a simulated measurement campaign as CSV (its header comment says it is simulated)."""
    import numpy as np

    from pincal.files import check_output_file
    from pincal.limits import ROWS
    from pincal.measurements.configurations import read_configurations
    from pincal.measurements.simulation import (
        TX60_CAMPAIGN_BOX,
        TX60_CAMPAIGN_JOINT_RANGE_DEG,
        TrackerNoise,
        simulate_campaign,
        tool_in_box,
    )

    out = check_output_file(args.out, args.force, (args.configurations, args.urdf))
    if args.poses is not None and args.poses < 2:
        raise InputError(f"--poses {args.poses}: need at least 2 configurations")
    ROWS.check(args.poses or 0, "--poses")  # no more rows than a calibration takes
    if args.outliers < 0:
        raise InputError(f"--outliers {args.outliers}: must be zero or positive")
    poe, label = poe_from_arguments(args)
    if args.probe or args.ball_bar is not None:
        if args.frame == "hand":
            raise InputError("--probe and --ball-bar write rows without a reading: drop --frame hand")
        truth, truth_text = _truth(args, poe, args.truth or "random")
        return _write_contacts(args, poe, label, truth, truth_text, out)
    if args.frame == "hand":
        return _simulate_hand(args, poe, label, out)
    if args.sensor_pose is not None:
        raise InputError("--sensor-pose describes a sensor on the hand: add --frame hand")
    given = None
    if args.configurations:
        configurations = read_configurations(args.configurations, poe)
        note_ignored_columns(args.configurations, configurations.ignored, args.quiet)
        given = configurations.joints
    n_poses = len(given) if given is not None else (args.poses or 160)
    if args.outliers > n_poses:
        raise InputError(f"--outliers {args.outliers}: more than the {n_poses} rows")
    box = workspace_from_arguments(args)
    is_tx60 = not args.urdf and label == "tx60"
    truth, truth_text = _truth(args, poe, args.truth or ("table2" if is_tx60 else "random"))
    limits = np.radians(TX60_CAMPAIGN_JOINT_RANGE_DEG)
    workspace = box
    if given is None and is_tx60 and args.box is None and args.z_min is None:
        workspace = TX60_CAMPAIGN_BOX  # the embedded data's: `pincal simulate --out x.csv` reproduces it
    elif given is None:
        workspace, where = random_workspace(args, poe)
        info(args, f"random poses: {where}" if where else "random poses anywhere inside the joint limits")
    if given is not None and box is not None:
        outside = ~tool_in_box(poe, given, box)
        if outside.any():
            raise InputError(
                f"{args.configurations}: {int(outside.sum())} of the {len(given)} configurations put the tool "
                f"outside the workspace ({describe_workspace(box)}), the first at data row {int(outside.argmax()) + 1}"
            )
    campaign = simulate_campaign(
        poe,
        truth,
        n_poses=n_poses,
        seed=args.seed,
        noise=TrackerNoise(args.noise_mm * 1e-3, float(np.radians(args.noise_deg))),
        workspace=workspace,
        joint_bounds=(-limits, limits) if is_tx60 else None,
        orientation=not args.position_only,
        n_outliers=args.outliers,
        label=f"written by pincal simulate for {label}"
        + (f" at the configurations of {args.configurations}" if given is not None else ""),
        configurations=given,
    )
    lines = [
        f"robot: {label}, chain {poe.base_frame} -> {poe.tool_frame}; rows in the base frame {poe.base_frame}",
        f"truth: {truth_text}",
        "columns: joints [deg], tool position [mm]" + ("" if args.position_only else ", orientation quaternion"),
    ]
    return _write_simulated(args, out, poe, campaign, lines)


#: ``--truth``: the paper's errors, a physical random truth (joint placements), random twist errors.
TRUTHS = ("table2", "random", "twists")


def _truth(args: argparse.Namespace, poe: Any, name: str) -> tuple[Any, str]:
    """The simulated robot ``--truth`` names, and a line saying what it is."""
    from pincal.kinematics.poe import PoeModel
    from pincal.measurements.simulation import perturb_joint_placements, random_truth, table2_truth

    if name == "table2":
        if poe.n_joints != 6:
            raise InputError(f"--truth table2: the paper's Table 2 is for 6 joints, the chain has {poe.n_joints}")
        text = (
            "nominal plus the errors of Qiao et al. (2024) Table 2: dw [rad] and dv [mm] added to the twists, "
            "tool error g_SH exp(dxi_SH) (docs/benchmarks.md#the-embedded-simulated-data)"
        )
        return table2_truth(poe), text
    if name == "random":
        bounds = (args.error_mm * 1e-3, args.error_mrad * 1e-3)
        model = perturb_joint_placements(poe.model, args.seed, *bounds, joints=list(poe.joint_names))
        truth = PoeModel.from_pinocchio(model, poe.tool_frame, poe.base_frame, poe.locked_q)
        text = (
            f"each joint placement (its zero offset included) moved by up to {args.error_mm:g} mm and "
            f"{args.error_mrad:g} mrad per axis"
        )
        return truth, f"nominal with {text} (uniform; a URDF holds it)"
    truth, _ = random_truth(poe, args.seed, angle_rad=args.error_mrad * 1e-3, length_m=args.error_mm * 1e-3)
    text = f"nominal plus uniform random errors up to {args.error_mrad:g} mrad and {args.error_mm:g} mm"
    return truth, text + " on every twist coordinate (joint gains and pitches included: no URDF holds them)"


def _simulate_hand(args: argparse.Namespace, poe: Any, label: str, out: Any) -> int:
    """``--frame hand``: a sensor on the tool reading fixed targets, written as a measurement file."""
    import numpy as np
    import pinocchio as pin

    from pincal.measurements.hand_simulation import simulate_hand_campaign
    from pincal.measurements.simulation import TrackerNoise

    if args.configurations or args.outliers:
        raise InputError("--frame hand plans its own poses around the targets: drop --configurations and --outliers")
    truth, truth_text = _truth(args, poe, args.truth or "random")
    mount = sensor_pose_from_arguments(args)
    if mount is None:
        mount = np.eye(4)
        mount[2, 3] = DEFAULT_SENSOR_OFFSET_M
    campaign = simulate_hand_campaign(
        poe,
        truth,
        mount,
        n_poses=args.poses or 60,
        n_targets=args.targets,
        seed=args.seed,
        noise=TrackerNoise(args.noise_mm * 1e-3, float(np.radians(args.noise_deg))),
        orientation=not args.position_only,
        field_of_view_m=args.field_of_view * 1e-3,
        tilt_rad=float(np.radians(args.tilt)),
        workspace=workspace_from_arguments(args),
        label=f"written by pincal simulate for {label}",
    )
    mm = ", ".join(f"{v * 1e3:.6g}" for v in mount[:3, 3])
    rpy = ", ".join(f"{v:.6g}" for v in np.degrees(pin.rpy.matrixToRpy(mount[:3, :3])))
    targets = "; ".join(
        f"{name} at ({', '.join(f'{v * 1e3:.6g}' for v in t[:3, 3])}) mm"
        for name, t in zip(campaign.measurements.target_labels, campaign.targets, strict=True)
    )
    lines = [
        f"robot: {label}, chain {poe.base_frame} -> {poe.tool_frame}; rows: each target in the sensor frame",
        f"truth: {truth_text}",
        f"sensor in the tool frame (true, used to plan the poses): ({mm}) mm, rpy ({rpy}) deg",
        f"targets in the base frame {poe.base_frame} (true): {targets}",
        "columns: joints [deg], the target's position in the sensor frame [mm]"
        + ("" if args.position_only else ", its orientation quaternion in the sensor frame")
        + ", target label; calibrate with --frame hand",
    ]
    return _write_simulated(args, out, poe, campaign, lines)


def _write_contacts(args: argparse.Namespace, poe: Any, label: str, truth: Any, truth_text: str, out: Any) -> int:
    """``--probe`` / ``--ball-bar``: rows without a reading (module docstring)."""
    import numpy as np

    from pincal.measurements.contact_simulation import DEFAULT_TOOL_POINT, simulate_contacts
    from pincal.measurements.simulation import TX60_CAMPAIGN_BOX

    for option, given in (("configurations", args.configurations), ("position-only", args.position_only)):
        if given:
            raise InputError(f"--probe and --ball-bar take no --{option} (the configurations follow from the features)")
    if args.outliers:
        raise InputError("--probe and --ball-bar take no --outliers")
    if args.sensor_pose is not None:
        raise InputError("--sensor-pose describes a sensor on the hand: --probe and --ball-bar take a --tool-point")
    layouts = list(dict.fromkeys(args.probe or [])) + (["pair"] if args.ball_bar is not None else [])
    box = workspace_from_arguments(args)
    is_tx60 = not args.urdf and label == "tx60"
    tool = np.array(args.tool_point, dtype=float) * 1e-3 if args.tool_point else np.array(DEFAULT_TOOL_POINT)
    campaign = simulate_contacts(
        poe,
        truth,
        layouts,
        n_rows=args.poses or 160,
        seed=args.seed,
        noise_m=args.noise_mm * 1e-3,
        tool_point=tool,
        radius_m=args.radius * 1e-3,
        length_m=(args.ball_bar or 300.0) * 1e-3,
        workspace=box if box is not None else (TX60_CAMPAIGN_BOX if is_tx60 else None),
        label=f"written by pincal simulate for {label}",
    )
    lines = [
        f"robot: {label}, chain {poe.base_frame} -> {poe.tool_frame}; features in the base frame {poe.base_frame}",
        f"truth: {truth_text}",
        "columns: joints [deg], the feature touched (target, feature), radius and length [mm]; no readings; "
        "calibrate with --frame probe (or ball-bar)",
    ]
    return _write_simulated(args, out, poe, campaign, lines)


def _write_simulated(args: argparse.Namespace, out: Any, poe: Any, campaign: Any, lines: list[str]) -> int:
    """Write a simulated campaign's rows (deg, mm, quaternions where it has orientations) under its comment lines."""
    from pincal.measurements.measurement_files import write_measurements

    mset, description = campaign.measurements, campaign.description
    header = f"simulated data, not real measurements: {description.removeprefix('simulated: ')}"
    write_measurements(
        out,
        mset,
        joint_unit="deg",
        length_unit="mm",
        orientation="quaternion" if mset.has_orientation else None,
        comment="\n".join([header, *lines]),
        joint_kinds=poe.joint_kinds,
    )
    what = "simulated rows" if mset.has_readings else "simulated rows without readings"
    info(args, f"wrote {out}: {len(mset)} {what} ({description})")
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``simulate``."""
    sim = sub.add_parser("simulate", help="write a SIMULATED measurement campaign as CSV")
    add_robot_arguments(sim)
    sim.add_argument("--out", required=True, metavar="D.csv", help="CSV file to write")
    given = sim.add_mutually_exclusive_group()
    given.add_argument("--poses", type=int, help="random configurations (default: 160; 60 with --frame hand)")
    given.add_argument(
        "--configurations",
        metavar="C.csv",
        help="measure at these configurations (a configurations file, e.g. from select-poses) instead",
    )
    add_workspace_arguments(sim)
    sim.add_argument("--seed", type=seed_value, default=0, help="seed of poses, noise and random errors (default: 0)")
    sim.add_argument(
        "--frame",
        choices=("base", "hand"),
        default="base",
        help="base: tool poses or points in the base frame; hand: a sensor on the tool reads fixed targets "
        "(docs/guide/tracker-free.md) (default: base)",
    )
    add_sensor_pose_argument(sim, "with --frame hand, the true mounting (default: 0 0 100 mm, no rotation)")
    sim.add_argument("--targets", type=int, default=1, help="with --frame hand, fixed targets (default: 1)")
    sim.add_argument(
        "--field-of-view",
        type=positive_value,
        default=20.0,
        metavar="MM",
        help="with --frame hand, half-width of the cube about the sensor origin the targets land in [mm] (default: 20)",
    )
    sim.add_argument(
        "--tilt",
        type=positive_value,
        default=40.0,
        metavar="DEG",
        help="with --frame hand, largest turn of the sensor from each target's reference view [deg] (default: 40)",
    )
    sim.add_argument(
        "--truth",
        choices=TRUTHS,
        help="errors of the simulated robot: the paper's Table 2 (the TX60's own errors; its default), random "
        "(the default for any other robot, with --frame hand, --probe and --ball-bar: every joint placement, "
        "its zero offset included, moved by up to --error-mm and --error-mrad per axis, as a real arm is off; a URDF "
        "holds it), or twists (random errors of every twist coordinate, joint gains and pitches included, which no "
        "URDF holds)",
    )
    mm, mrad, deg = bounded_value(0, 1e3, "mm"), bounded_value(0, 1e3, "mrad"), bounded_value(0, 180, "deg")
    sim.add_argument("--error-mm", type=mm, default=1.0, help="bound of random length errors [mm] (default: 1)")
    sim.add_argument("--error-mrad", type=mrad, default=1.0, help="bound of random angle errors [mrad] (default: 1)")
    sim.add_argument(
        "--noise-mm", type=mm, default=0.01, help="tracker (or sensor) noise per axis [mm] (default: 0.01)"
    )
    sim.add_argument("--noise-deg", type=deg, default=0.003, help="orientation noise per axis [deg] (default: 0.003)")
    sim.add_argument(
        "--probe",
        nargs="+",
        choices=("point", "sphere", "plane"),
        help="rows without a reading: a touch probe on fixed points, spheres or a datum cube's planes (one or more; "
        "docs/guide/tracker-free.md)",
    )
    sim.add_argument(
        "--ball-bar",
        type=bounded_value(1, 1e4, "mm"),
        metavar="L",
        help="rows without a reading: ball-bar pairs of length L [mm]",
    )
    sim.add_argument(
        "--radius",
        type=bounded_value(1, 1e3, "mm"),
        default=25.0,
        help="the spheres' radius for --probe sphere [mm] (default: 25)",
    )
    sim.add_argument(
        "--tool-point",
        nargs=3,
        type=bounded_value(-1e4, 1e4, "mm"),
        metavar=("X", "Y", "Z"),
        help="with --probe or --ball-bar, the tool point in the tool frame [mm] (default: 4 -6 120, a 120 mm stylus)",
    )
    sim.add_argument("--position-only", action="store_true", help="positions only (no orientation columns)")
    sim.add_argument("--outliers", type=int, default=0, help="rows given a gross 5 mm error (default: 0)")
    sim.add_argument("--force", action="store_true", help="replace an existing file")
    sim.add_argument("--quiet", action="store_true", help="no message on stderr")
    sim.set_defaults(func=cmd_simulate)

"""``pincal simulate``: write a SIMULATED measurement campaign as CSV (its header comment says so).

With ``--probe point|sphere|plane`` and/or ``--ball-bar L`` the rows have no reading: a touch
probe's or a ball bar's (:mod:`pincal.measurements.contact_simulation`), on a truth whose joint
placements are moved (``--truth placements``, their default).
"""

from __future__ import annotations

import argparse
from typing import TYPE_CHECKING

from pincal.cli.calibrate import _info
from pincal.cli.common import (
    add_robot_arguments,
    add_workspace_arguments,
    describe_workspace,
    poe_from_arguments,
    seed_value,
    workspace_from_arguments,
)
from pincal.exceptions import InputError

if TYPE_CHECKING:
    from typing import Any


def cmd_simulate(args: argparse.Namespace) -> int:
    """Write a simulated measurement campaign as CSV (its header comment says it is simulated)."""
    import numpy as np

    from pincal.kinematics.poe import PoeModel
    from pincal.measurements.configurations import read_configurations
    from pincal.measurements.measurement_files import write_measurements
    from pincal.measurements.simulation import (
        TX60_CAMPAIGN_BOX,
        TX60_CAMPAIGN_JOINT_RANGE_DEG,
        TrackerNoise,
        perturb_joint_placements,
        random_truth,
        simulate_campaign,
        table2_truth,
        tool_in_box,
    )
    from pincal.output.folders import check_output_file

    out = check_output_file(args.out, args.force)
    if args.poses is not None and args.poses < 2:
        raise InputError(f"--poses {args.poses}: need at least 2 configurations")
    for option in ("noise_mm", "noise_deg", "error_mm", "error_mrad", "outliers"):
        if not getattr(args, option) >= 0:
            raise InputError(f"--{option.replace('_', '-')} {getattr(args, option)}: must be zero or positive")
    poe, label = poe_from_arguments(args)
    given = read_configurations(args.configurations, poe).joints if args.configurations else None
    n_poses = len(given) if given is not None else (args.poses or 160)
    if args.outliers > n_poses:
        raise InputError(f"--outliers {args.outliers}: more than the {n_poses} rows")
    box = workspace_from_arguments(args)
    contacts = bool(args.probe or args.ball_bar is not None)
    truth_name = args.truth or ("placements" if contacts else "table2" if poe.n_joints == 6 else "random")
    if truth_name == "placements":
        model = perturb_joint_placements(poe.model, args.seed, args.error_mm * 1e-3, args.error_mrad * 1e-3)
        truth = PoeModel.from_pinocchio(model, poe.tool_frame, poe.base_frame, poe.locked_q)
        truth_text = (
            f"nominal with every joint placement moved by uniform errors up to {args.error_mm:g} mm and "
            f"{args.error_mrad:g} mrad per axis"
        )
    elif truth_name == "table2":
        truth = table2_truth(poe)
        truth_text = "nominal plus the errors of Qiao et al. (2024) Table 2 (method.md section 12)"
    else:
        truth, _ = random_truth(poe, args.seed, angle_rad=args.error_mrad * 1e-3, length_m=args.error_mm * 1e-3)
        truth_text = (
            f"nominal plus uniform random errors up to {args.error_mrad:g} mrad and {args.error_mm:g} mm (poe42)"
        )
    if contacts:
        return _write_contacts(args, poe, label, truth, truth_text, out)
    is_tx60 = not args.urdf and label == "tx60"
    limits = np.radians(TX60_CAMPAIGN_JOINT_RANGE_DEG)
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
        workspace=box if box is not None else (TX60_CAMPAIGN_BOX if is_tx60 else None),
        joint_bounds=(-limits, limits) if is_tx60 else None,
        orientation=not args.position_only,
        n_outliers=args.outliers,
        label=f"written by pincal simulate for {label}"
        + (f" at the configurations of {args.configurations}" if given is not None else ""),
        configurations=given,
    )
    comment = "\n".join(
        [
            f"simulated data, not real measurements: {campaign.description.removeprefix('simulated: ')}",
            f"robot: {label}, chain {poe.base_frame} -> {poe.tool_frame}; rows in the base frame {poe.base_frame}",
            f"truth: {truth_text}",
            "columns: joints [deg], tool position [mm]" + ("" if args.position_only else ", orientation quaternion"),
        ]
    )
    write_measurements(
        out,
        campaign.measurements,
        joint_unit="deg",
        length_unit="mm",
        orientation=None if args.position_only else "quaternion",
        comment=comment,
        joint_kinds=poe.joint_kinds,
    )
    _info(args, f"wrote {out}: {len(campaign.measurements)} simulated rows ({campaign.description})")
    return 0


def _write_contacts(args: argparse.Namespace, poe: Any, label: str, truth: Any, truth_text: str, out: Any) -> int:
    """``--probe`` / ``--ball-bar``: rows without a reading (module docstring)."""
    import numpy as np

    from pincal.measurements.contact_simulation import DEFAULT_TOOL_POINT, simulate_contacts
    from pincal.measurements.measurement_files import write_measurements
    from pincal.measurements.simulation import TX60_CAMPAIGN_BOX

    for option, given in (("configurations", args.configurations), ("position-only", args.position_only)):
        if given:
            raise InputError(f"--probe and --ball-bar take no --{option} (the configurations follow from the features)")
    if args.outliers:
        raise InputError("--probe and --ball-bar take no --outliers")
    if args.ball_bar is not None and not args.ball_bar > 0:
        raise InputError(f"--ball-bar {args.ball_bar}: the bar's length must be positive [mm]")
    if not args.radius > 0:
        raise InputError(f"--radius {args.radius}: the spheres' radius must be positive [mm]")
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
    comment = "\n".join(
        [
            f"simulated data, not real measurements: {campaign.description.removeprefix('simulated: ')}",
            f"robot: {label}, chain {poe.base_frame} -> {poe.tool_frame}; features in the base frame {poe.base_frame}",
            f"truth: {truth_text}",
            "columns: joints [deg], the feature touched (target, feature), radius and length [mm]; no readings",
        ]
    )
    write_measurements(
        out, campaign.measurements, joint_unit="deg", length_unit="mm", comment=comment, joint_kinds=poe.joint_kinds
    )
    _info(args, f"wrote {out}: {len(campaign.measurements)} simulated rows without readings ({campaign.description})")
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``simulate``."""
    sim = sub.add_parser("simulate", help="write a SIMULATED measurement campaign as CSV")
    add_robot_arguments(sim)
    sim.add_argument("--out", required=True, metavar="D.csv", help="CSV file to write")
    given = sim.add_mutually_exclusive_group()
    given.add_argument("--poses", type=int, help="random configurations (default: 160)")
    given.add_argument(
        "--configurations",
        metavar="C.csv",
        help="measure at these configurations (a configurations file, e.g. from select-poses) instead",
    )
    add_workspace_arguments(sim)
    sim.add_argument("--seed", type=seed_value, default=0, help="seed of poses, noise and random errors (default: 0)")
    sim.add_argument(
        "--truth",
        choices=("table2", "random", "placements"),
        help="errors of the simulated robot: the paper's Table 2 (6 joints; the default for 6 joints), random poe42 "
        "errors, or every joint placement moved (the default with --probe or --ball-bar)",
    )
    sim.add_argument(
        "--error-mm", type=float, default=1.0, help="bound of random length errors [mm], per axis (default: 1)"
    )
    sim.add_argument(
        "--error-mrad", type=float, default=1.0, help="bound of random angle errors [mrad], per axis (default: 1)"
    )
    sim.add_argument(
        "--probe",
        nargs="+",
        choices=("point", "sphere", "plane"),
        help="rows without a reading: a touch probe on fixed points, spheres or a datum cube's planes (one or more)",
    )
    sim.add_argument(
        "--ball-bar", type=float, metavar="L", help="rows without a reading: ball-bar pairs of length L [mm]"
    )
    sim.add_argument(
        "--radius", type=float, default=25.0, help="the spheres' radius for --probe sphere [mm] (default: 25)"
    )
    sim.add_argument(
        "--tool-point",
        nargs=3,
        type=float,
        metavar=("X", "Y", "Z"),
        help="the probe's tool point in the tool frame [mm] (default: 4 -6 120, a 120 mm stylus)",
    )
    sim.add_argument("--noise-mm", type=float, default=0.01, help="tracker noise per axis [mm] (default: 0.01)")
    sim.add_argument("--noise-deg", type=float, default=0.003, help="orientation noise per axis [deg] (default: 0.003)")
    sim.add_argument("--position-only", action="store_true", help="positions only (no orientation columns)")
    sim.add_argument("--outliers", type=int, default=0, help="rows given a gross 5 mm error (default: 0)")
    sim.add_argument("--force", action="store_true", help="replace an existing file")
    sim.add_argument("--quiet", action="store_true", help="no message on stderr")
    sim.set_defaults(func=cmd_simulate)

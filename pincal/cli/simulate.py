"""``pincal simulate``: write a SIMULATED measurement campaign as CSV (its header comment says so)."""

from __future__ import annotations

import argparse

from pincal.cli.calibrate import _info
from pincal.cli.common import (
    add_robot_arguments,
    add_workspace_arguments,
    describe_workspace,
    note_ignored_columns,
    poe_from_arguments,
    random_workspace,
    seed_value,
    workspace_from_arguments,
)
from pincal.exceptions import InputError


def cmd_simulate(args: argparse.Namespace) -> int:
    """Write a simulated measurement campaign as CSV (its header comment says it is simulated)."""
    import numpy as np

    from pincal.measurements.configurations import read_configurations
    from pincal.measurements.measurement_files import write_measurements
    from pincal.measurements.simulation import (
        TX60_CAMPAIGN_BOX,
        TX60_CAMPAIGN_JOINT_RANGE_DEG,
        TrackerNoise,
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
    given = None
    if args.configurations:
        configurations = read_configurations(args.configurations, poe)
        note_ignored_columns(args.configurations, configurations.ignored, args.quiet)
        given = configurations.joints
    n_poses = len(given) if given is not None else (args.poses or 160)
    if args.outliers > n_poses:
        raise InputError(f"--outliers {args.outliers}: more than the {n_poses} rows")
    box = workspace_from_arguments(args)
    truth_name = args.truth or ("table2" if poe.n_joints == 6 else "random")
    if truth_name == "table2":
        truth = table2_truth(poe)
        truth_text = (
            "nominal plus the errors of Qiao et al. (2024) Table 2: dw [rad] and dv [mm] added to the twists, "
            "tool error g_SH exp(dxi_SH) (docs/benchmarks.md#the-embedded-simulated-data)"
        )
    else:
        truth, _ = random_truth(poe, args.seed, angle_rad=args.error_mrad * 1e-3, length_m=args.error_mm * 1e-3)
        truth_text = (
            f"nominal plus uniform random errors up to {args.error_mrad:g} mrad and {args.error_mm:g} mm (poe42)"
        )
    is_tx60 = not args.urdf and label == "tx60"
    limits = np.radians(TX60_CAMPAIGN_JOINT_RANGE_DEG)
    workspace = box
    if given is None and is_tx60 and args.box is None and args.z_min is None:
        workspace = TX60_CAMPAIGN_BOX  # the embedded data's: `pincal simulate --out x.csv` reproduces it
    elif given is None:
        workspace, where = random_workspace(args, poe)
        _info(args, f"random poses: {where}" if where else "random poses anywhere inside the joint limits")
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
        choices=("table2", "random"),
        help="errors of the simulated robot: the paper's Table 2 (6 joints; the default for 6 joints) or random",
    )
    sim.add_argument("--error-mm", type=float, default=1.0, help="bound of random length errors [mm] (default: 1)")
    sim.add_argument("--error-mrad", type=float, default=1.0, help="bound of random angle errors [mrad] (default: 1)")
    sim.add_argument("--noise-mm", type=float, default=0.01, help="tracker noise per axis [mm] (default: 0.01)")
    sim.add_argument("--noise-deg", type=float, default=0.003, help="orientation noise per axis [deg] (default: 0.003)")
    sim.add_argument("--position-only", action="store_true", help="positions only (no orientation columns)")
    sim.add_argument("--outliers", type=int, default=0, help="rows given a gross 5 mm error (default: 0)")
    sim.add_argument("--force", action="store_true", help="replace an existing file")
    sim.add_argument("--quiet", action="store_true", help="no message on stderr")
    sim.set_defaults(func=cmd_simulate)

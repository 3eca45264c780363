"""``pincal export`` (calibrated URDF and sidecar) and ``pincal compensate`` (corrected joint targets)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from pincal.cli.common import joints_value, note_ignored_columns
from pincal.exceptions import InputError


def cmd_export(args: argparse.Namespace) -> int:
    """Write the calibrated URDF of a result folder (and its sidecar), the UR calibration file or a DH table."""
    from pincal.files import check_output_file
    from pincal.output.export import default_sidecar_path, export_urdf
    from pincal.output.result_files import load_calibration

    if args.format != "urdf":
        return _export_table(args)
    if args.table_format:
        raise InputError("--table-format is for --format dh or mdh")
    loaded = load_calibration(args.result_dir)
    print_notes(loaded)
    urdf_in = Path(args.urdf_in) if args.urdf_in else loaded.urdf
    inputs = (loaded.path, urdf_in)
    check_output_file(args.out, args.force, inputs)
    sidecar = args.sidecar if args.sidecar else default_sidecar_path(args.out)
    check_output_file(sidecar, args.force, (*inputs, args.out), option="--sidecar")
    report = export_urdf(loaded, urdf_in, args.out, sidecar=sidecar, overwrite=args.force)
    print(report.summary())
    return 0


def _export_table(args: argparse.Namespace) -> int:
    """``--format ur-kinematics | dh | mdh``: one file from the result folder's calibrated model."""
    from pincal.output.folders import check_output_file
    from pincal.output.result_files import load_calibration

    for option, value in (("--urdf-in", args.urdf_in), ("--sidecar", args.sidecar)):
        if value:
            raise InputError(f"{option} is for --format urdf; --format {args.format} writes one file")
    if args.format == "ur-kinematics" and args.table_format:
        raise InputError("--table-format is for --format dh or mdh (the UR file is YAML)")
    if args.format != "ur-kinematics":
        from pincal.output.dh_files import dh_format

        dh_format(args.out, args.table_format)  # refuse an unknown suffix before any work
    loaded = load_calibration(args.result_dir)
    print_notes(loaded)
    out = check_output_file(args.out, args.force, (loaded.path, loaded.urdf))
    source = str(loaded.path)
    if args.format == "ur-kinematics":
        from pincal.output.ros_kinematics import write_ur_kinematics

        ur = write_ur_kinematics(loaded, out, overwrite=args.force, source=source)
        print(ur.summary(out))
        return 0
    from pincal.output.dh_files import write_dh_table

    table = write_dh_table(loaded, out, args.format, file_format=args.table_format, overwrite=args.force, source=source)
    print(f"wrote {out}")
    print(table.summary())
    return 0


def cmd_compensate(args: argparse.Namespace) -> int:
    """Compensate a program's targets with the calibrated model of a result folder; exit 1 if some fail."""
    import numpy as np

    from pincal.files import check_output_file
    from pincal.measurements.configurations import read_targets
    from pincal.output.compensation import STATUSES, CompensationSettings, compensate
    from pincal.output.result_files import load_calibration

    out, targets_path = Path(args.out), Path(args.targets)
    check_output_file(out, args.force, (targets_path,))
    if not args.max_joint_change > 0:
        raise InputError(f"--max-joint-change {args.max_joint_change}: expected a positive angle [deg]")
    loaded = load_calibration(args.result_dir)
    print_notes(loaded)
    check_output_file(out, args.force, (targets_path, loaded.path, loaded.urdf))  # the nominal URDF too
    targets = read_targets(targets_path, loaded.nominal)
    note_ignored_columns(targets_path, targets.ignored)
    start, kind = targets.start, "nominal-model joint values" if targets.joints is not None else "tool poses"
    if args.start is not None:
        if targets.joints is not None:
            raise InputError("--start is for pose targets; joint targets are their own start")
        if start is not None:
            raise InputError(f"--start: {targets_path} has start joints of its own (its joint columns); give one")
        start = joints_value(args.start, loaded.nominal, "--start")
        kind += ", inverse kinematics from --start"
    elif start is not None:
        kind += ", inverse kinematics from the file's joints"
    settings = CompensationSettings(max_joint_change_rad=float(np.radians(args.max_joint_change)))
    result = compensate(loaded, targets.values, initial=start, settings=settings)
    comment = (
        f"pincal compensate: joint commands for which the calibrated model of {loaded.path} reaches the targets\n"
        f"targets: {targets_path} ({len(result)} {kind}), one row per target row, in order\n"
        f"error model: {loaded.error_model.name}; "
        "uncompensated_* = the calibrated model's error at the program's joints"
    )
    result.write_csv(out, joint_unit=args.joint_unit, comment=comment, overwrite=args.force)
    print(result.summary())
    print(f"wrote {out}")
    status = np.array(result.status)
    for reason in STATUSES[:-1]:
        lines = targets.rows[status == reason]
        if lines.size:
            shown = ", ".join(str(int(r)) for r in lines[:20]) + (", ..." if lines.size > 20 else "")
            word = "target" if lines.size == 1 else "targets"
            where = "line" if lines.size == 1 else "lines"
            print(f"{lines.size} {word} {reason} ({where} {shown} of {targets_path})")
    return 0 if result.ok.all() else 1


def print_notes(loaded: object) -> None:
    """Print a loaded calibration's notes (e.g. its original URDF changed) on stderr."""
    for note in getattr(loaded, "notes", ()):
        print(note, file=sys.stderr)


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``export`` and ``compensate``."""
    export = sub.add_parser(
        "export",
        help="write the calibrated robot: a URDF (only the chain's joint origins change) plus a sidecar JSON, "
        "ur_description's kinematics YAML, or a DH table (docs/guide/ros.md)",
    )
    export.add_argument("result_dir", help="result folder (holding report.json) or the report file")
    export.add_argument(
        "--format",
        choices=("urdf", "ur-kinematics", "dh", "mdh"),
        default="urdf",
        help="urdf: the calibrated URDF and sidecar; ur-kinematics: the kinematics_params YAML of ur_description; "
        "dh / mdh: a standard / modified (Craig, Hayati's beta) DH table with base and tool transforms "
        "(default: urdf)",
    )
    export.add_argument(
        "--table-format",
        choices=("csv", "yaml"),
        help="file format of a DH table (default: from the --out suffix, .csv or .yaml/.yml)",
    )
    export.add_argument("--urdf-in", help="nominal URDF to start from (default: the one the calibration used)")
    export.add_argument("--out", required=True, help="file to write (the URDF, the YAML or the table)")
    export.add_argument("--sidecar", help="sidecar JSON to write (default: OUT with suffix .calibration.json)")
    export.add_argument("--force", action="store_true", help="overwrite existing output files")
    export.set_defaults(func=cmd_export)

    comp = sub.add_parser(
        "compensate",
        help="joint commands for which the calibrated robot reaches a program's targets (CSV in, CSV out)",
    )
    comp.add_argument("result_dir", help="result folder (holding report.json) or the report file")
    comp.add_argument(
        "--targets",
        required=True,
        help="CSV of targets: a configurations file (joint columns q1..qn of the nominal program, e.g. "
        "q1[deg]; select-poses writes one) or pose columns x,y,z,qx,qy,qz,qw (e.g. x[mm]); a file with both, such "
        "as a measurement file, has pose targets whose inverse kinematics starts at its joints",
    )
    comp.add_argument("--out", required=True, help="CSV of compensated joint values to write")
    comp.add_argument(
        "--start",
        metavar="Q1,...,QN",
        help="for pose targets: the joints [deg; mm for prismatic joints] where the inverse kinematics starts, "
        "e.g. near where the robot stood (it picks the branch: elbow up or down); where it fails, the default "
        "starts are tried (default: a targets file's own joint columns when it has them beside a pose, else the "
        "middle of the joint ranges, then random starts)",
    )
    comp.add_argument(
        "--joint-unit", choices=("deg", "rad"), default="deg", help="unit of the output joints (default: deg)"
    )
    comp.add_argument(
        "--max-joint-change",
        type=float,
        default=5.0,
        metavar="DEG",
        help="a revolute joint correction above this is not ok: near a singularity [deg] (default: 5)",
    )
    comp.add_argument("--force", action="store_true", help="overwrite an existing output file")
    comp.set_defaults(func=cmd_compensate)

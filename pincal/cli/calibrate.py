"""``pincal demo`` and ``pincal calibrate``: calibrate, write a result folder (``pincal simulate``: :mod:`.simulate`).

A result folder (``--out DIR``) is written whole or not at all (:mod:`pincal.output.folders`) and holds:

- ``report.json``: :meth:`IdentificationResult.report` plus the robot's source and the files
  (schema: docs/reference/report-json.md);
- ``calibrated.urdf`` and its sidecar (the joint gains, pitches and compliance a URDF cannot
  hold), from :func:`pincal.output.export.export_urdf`;
- ``identification.csv`` and ``validation.csv``: the rows used (``pincal view DIR`` reads them);
- plots (:func:`pincal.view.plots.write_result_plots`).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any, TextIO

from pincal.cli.common import (
    add_robot_arguments,
    add_sensor_pose_argument,
    bounded_value,
    info,
    poe_from_arguments,
    port_value,
    seed_value,
    sensor_pose_from_arguments,
    xacro_arguments,
)
from pincal.exceptions import InputError
from pincal.kinematics.compliance import MAX_PAYLOAD_COM_M, MAX_PAYLOAD_KG
from pincal.output.result_files import CALIBRATED_URDF, IDENTIFICATION_CSV, VALIDATION_CSV

DEFAULT_DEMO_FOLDER = "pincal-demo"
#: A reflector farther than this from the tool frame [mm] is a unit or frame mistake (``--tool-point``).
MAX_TOOL_POINT_MM = 1e4
GLOBAL_STAGES = ("igwo", "gwo")


class ProgressBar:
    """A progress bar of the global stage (IGWO/GWO) on a text stream (stderr by default).

    Pass it as ``calibrate(..., progress=bar)``; the Levenberg-Marquardt stages take
    milliseconds and are not shown. On a terminal the bar redraws in place; elsewhere (a log
    file, CI) one line is written when the stage ends.

    Args:
        stream: where to write; default ``sys.stderr``.
        width: characters of the bar.
    """

    def __init__(self, stream: TextIO | None = None, width: int = 30) -> None:
        self.stream = stream if stream is not None else sys.stderr
        self.width = width
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self._last: tuple[str, int, int, float] | None = None
        self._drawn = 0.0

    def __call__(self, stage: str, iteration: int, n_iterations: int, best: float) -> None:
        """Record one iteration (the ``progress`` callback of :func:`pincal.calibrate`)."""
        if stage not in GLOBAL_STAGES:
            return
        if self._last is not None and self._last[0] != stage:
            self.close()
        self._last = (stage, iteration, n_iterations, best)
        now = time.monotonic()
        if self.tty and (now - self._drawn > 0.05 or iteration == n_iterations):
            self._drawn = now
            self.stream.write("\r" + self._line())
            self.stream.flush()

    def close(self) -> None:
        """End the bar's line (called when the stage is over)."""
        if self._last is None:
            return
        self.stream.write(("\r" + self._line() + "\n") if self.tty else self._line() + "\n")
        self.stream.flush()
        self._last = None

    def _line(self) -> str:
        assert self._last is not None
        stage, it, n, best = self._last
        filled = round(self.width * it / n) if n else self.width
        bar = "#" * filled + "." * (self.width - filled)
        return f"{stage:5s} [{bar}] {it:4d}/{n} iterations, best fitness (eq. 13) {best:.4g}"


def add_output_arguments(parser: argparse.ArgumentParser, default: str | None = None) -> None:
    """``--out``, ``--force``, ``--quiet``."""
    if default is None:
        parser.add_argument("--out", required=True, metavar="DIR", help="result folder to write")
    else:
        parser.add_argument(
            "--out", default=default, metavar="DIR", help=f"result folder to write (default: {default})"
        )
    parser.add_argument("--force", action="store_true", help="replace an existing result folder")
    parser.add_argument("--quiet", action="store_true", help="no progress bar and no messages on stderr")


def run_and_write(
    args: argparse.Namespace,
    poe: Any,
    identification: Any,
    validation: Any,
    *,
    robot_name: str | None,
    urdf: str | Path | None,
    inputs: tuple[str | Path, ...] = (),
    xacro_args: dict[str, str] | None = None,
) -> tuple[Any, Path]:
    """Calibrate with the arguments' method, print the table, write the result folder.

    Returns:
        The :class:`~pincal.IdentificationResult` and the folder written.
    """
    import numpy as np

    from pincal.identification import calibrate
    from pincal.output.folders import check_output_folder

    out = check_output_folder(args.out, args.force, inputs)  # fail before the work, not after
    bar = None if args.quiet else ProgressBar()
    points = getattr(args, "tool_point", None)
    try:
        result = calibrate(
            poe,
            identification,
            method=args.method,
            error_model=args.error_model,
            seed=args.seed,
            validation=validation,
            frame=getattr(args, "frame", "base"),
            tool_points=None if not points else np.array(points, dtype=float) * 1e-3,
            sensor_pose=sensor_pose_from_arguments(args),
            outliers=getattr(args, "outliers", None),
            prior=getattr(args, "prior", "auto"),
            compliance=compliance_of(args),
            progress=bar,
        )
    finally:
        if bar is not None:
            bar.close()
    print(result.table())
    n_split = getattr(args, "split", None)
    split = None if n_split is None else {"identification_configurations": n_split, "seed": args.seed}
    files = write_result_folder(
        result, out, args.force, robot_name=robot_name, urdf=urdf, inputs=inputs, split=split, xacro_args=xacro_args
    )
    info(args, f"wrote {out}/: {', '.join(files)}")
    return result, out


def write_result_folder(
    result: Any,
    out: str | Path,
    force: bool = False,
    *,
    robot_name: str | None = None,
    urdf: str | Path | None = None,
    inputs: tuple[str | Path, ...] = (),
    split: dict[str, int] | None = None,
    xacro_args: dict[str, str] | None = None,
) -> list[str]:
    """Write a calibration's result folder whole or not at all; returns the file names written.

    Args:
        result: the :class:`~pincal.IdentificationResult`.
        out: the folder.
        force: replace an existing result folder.
        robot_name: the robot's name (``"tx60"``, an example-robot-data name), or None with ``urdf``.
        urdf: the nominal robot's URDF or xacro file, or None with ``robot_name``.
        inputs: files the command read (never inside ``out``).
        split: ``{"identification_configurations": N, "seed": s}`` when the rows were split
            (``--split N``), recorded as the report's ``split``; None otherwise.
        xacro_args: the arguments of a xacro ``urdf`` (its expansion is the copy and the export's input).
    """
    from pincal.files import write_json_atomic
    from pincal.kinematics.robots import robot_urdf_path
    from pincal.measurements.measurement_files import write_measurements
    from pincal.output.folders import output_folder
    from pincal.output.result_files import REPORT_FILE, copy_nominal_urdf, report_with_source
    from pincal.view.plots import write_result_plots

    urdf_in = Path(urdf) if urdf is not None else robot_urdf_path(str(robot_name))
    with output_folder(out, force, inputs) as tmp:
        report = report_with_source(result, robot_name, urdf)
        report["split"] = split
        report["inputs"] = [str(Path(item).resolve()) for item in inputs]  # never replaced by --force
        files: dict[str, Any] = {}
        if urdf is not None:  # self-contained: later commands use the copy, and warn if the original changed
            report["robot"].update(copy_nominal_urdf(urdf, tmp, xacro_args))
            files["nominal_urdf"] = report["robot"]["urdf_copy"]
            if "xacro" in report["robot"]:
                urdf_in = tmp / report["robot"]["urdf_copy"]
        sets = {IDENTIFICATION_CSV: result.identification, VALIDATION_CSV: result.validation}
        for name, mset in sets.items():
            if mset is None:
                continue
            comment = f"{mset.source}\n{name.removesuffix('.csv')} rows of this calibration, written by pincal"
            write_measurements(
                tmp / name,
                mset,
                joint_unit="deg",
                length_unit="mm",
                orientation="quaternion" if mset.has_orientation else None,
                comment=comment,
                joint_kinds=result.nominal.joint_kinds,
            )
            files[name.removesuffix(".csv")] = name
        files.update(_export(result, urdf_in, tmp))
        files["plots"] = [p.name for p in write_result_plots(result, tmp)]
        report["files"] = files
        write_json_atomic(report, tmp / REPORT_FILE)
        names = sorted(p.name for p in tmp.iterdir())
    return names


def _export(result: Any, urdf_in: Path, folder: Path) -> dict[str, Any]:
    """Write ``calibrated.urdf`` (and its sidecar); returns the report's ``files`` entries."""
    from pincal.output.export import export_urdf

    exported = export_urdf(result, urdf_in, folder / CALIBRATED_URDF)
    return {"calibrated_urdf": CALIBRATED_URDF, "sidecar": exported.sidecar.name}


# ---------------------------------------------------------------------- demo
def cmd_demo(args: argparse.Namespace) -> int:
    """Calibrate the embedded simulated TX60 campaign (the README's first command)."""
    from pincal.measurements.datasets import DEFAULT_DATA_FILE, DEFAULT_NOISE, load_default
    from pincal.output.folders import check_output_folder
    from pincal.output.result_files import demo_result_problem

    previous = not args.force and Path(args.out).is_dir()
    if previous:  # a second run of the README's install line: replace only a result the demo wrote, untouched
        why = demo_result_problem(Path(args.out))
        if why:
            raise InputError(f"{args.out}: exists, not an untouched pincal demo result ({why}); use another --out")
        args.force = True
    check_output_folder(args.out, args.force)  # refuse before printing anything
    if previous:
        info(args, f"replacing {args.out}/, the result of a previous pincal demo (it holds only what that run wrote)")
    poe, data = load_default()
    identification, validation = data.split(args.split, seed=args.seed)
    print(f"pincal demo: SIMULATED data, not real measurements ({DEFAULT_DATA_FILE}, embedded in pincal):")
    print(
        f"  {data.n_configurations} poses of a TX60 with the paper's Table 2 errors plus tracker noise "
        f"({DEFAULT_NOISE.describe()}); {len(identification)} identify, {len(validation)} validate (seed 0)"
    )
    result, out = run_and_write(args, poe, identification, validation, robot_name="tx60", urdf=None)
    print("paper (real TX60 data, IGWO+LM): validation ACPE 0.237 mm, ACAE 0.063 deg")
    print(f"results in {out}/ (report.json, calibrated.urdf, plots); view them with: pincal view {out}")
    if args.view:
        from pincal.cli.view import serve_folder

        return serve_folder(out, port=args.port)
    return 0


# ---------------------------------------------------------------------- calibrate
def compliance_of(args: argparse.Namespace) -> Any:
    """What ``--compliance`` / ``--payload*`` ask for: ``"auto"``, None (rigid) or ``ComplianceSettings``."""
    from pincal.kinematics.compliance import ComplianceSettings

    value = getattr(args, "compliance", "auto")
    payload, com = getattr(args, "payload_kg", None), getattr(args, "payload_com", None)
    if value in ("auto", "none") or value is None:
        if payload is not None or com is not None:
            raise InputError("--payload-kg and --payload-com describe the compliance block: add --compliance")
        return "auto" if value == "auto" else None
    joints = None if value == "on" else tuple(j.strip() for j in value.split(",") if j.strip())
    if joints == ():
        raise InputError(f"--compliance {value!r}: no joint named; give joint names (J2,J3), auto, none or no value")
    com_m = (0.0, 0.0, 0.0) if com is None else (float(com[0]) * 1e-3, float(com[1]) * 1e-3, float(com[2]) * 1e-3)
    return ComplianceSettings(joints=joints, payload_kg=payload or 0.0, payload_com_m=com_m)


def cmd_calibrate(args: argparse.Namespace) -> int:
    """Calibrate a robot from a measurement file and write the result folder."""
    from pincal.kinematics.robots import check_tool_frame
    from pincal.limits import CHAIN_JOINTS, ROWS
    from pincal.measurements.measurement_files import read_measurements

    if args.validation and args.split is not None:
        raise InputError("give --validation or --split, not both")
    poe, label = poe_from_arguments(args)
    check_tool_frame(poe.model, poe.tool_frame)  # before any work: the result folder holds a calibrated URDF
    CHAIN_JOINTS.check(poe.n_joints, f"the chain {poe.base_frame} -> {poe.tool_frame}")
    check = not args.no_limit_check
    data = read_measurements(args.data, poe, check_limits=check)
    inputs: list[str | Path] = [args.data]
    ROWS.check(len(data), args.data)
    if args.validation:
        identification, validation = data, read_measurements(args.validation, poe, check_limits=check)
        ROWS.check(len(data) + len(validation), f"{args.data} and {args.validation}")
        inputs.append(args.validation)
    elif args.split is not None:
        identification, validation = data.split(args.split, seed=args.seed)
    else:
        identification, validation = data, None
    if args.urdf:
        inputs.append(args.urdf)
    robot_name, urdf = (None, args.urdf) if args.urdf else (label, None)
    run_and_write(
        args,
        poe,
        identification,
        validation,
        robot_name=robot_name,
        urdf=urdf,
        inputs=tuple(inputs),
        xacro_args=xacro_arguments(args),
    )
    return 0


# ---------------------------------------------------------------------- method arguments
def _add_method_arguments(parser: argparse.ArgumentParser) -> None:
    from pincal.identification import METHODS
    from pincal.kinematics.error_model import ERROR_MODELS

    parser.add_argument("--method", default="igwo+lm", choices=METHODS, help="identification method (default: igwo+lm)")
    parser.add_argument(
        "--error-model",
        default="auto",
        choices=["auto", *sorted(ERROR_MODELS)],
        help="auto: whichever of poe42 and revolute predicts held-out configurations better (k-fold "
        "cross-validation); poe42: the paper's 6n+6 twist coordinates; revolute: every estimate exactly a URDF "
        "(default: auto)",
    )
    parser.add_argument(
        "--prior",
        default="auto",
        type=_prior_argument,
        metavar="auto|none|MM,MRAD",
        help="prior toward the nominal model: auto (chosen by cross-validation among none, 10, 1 and 0.3 mm/mrad), "
        "none (plain least squares, the paper's), or standard deviations 'MM,MRAD' of every length and angle "
        "error (default: auto)",
    )
    parser.add_argument(
        "--seed", type=seed_value, default=0, help="seed of the global stage and of --split (default: 0)"
    )


def _prior_argument(text: str) -> Any:
    """``--prior``: ``auto``, ``none``, or ``MM,MRAD``."""
    from pincal.identification.prior import ANGLE_RANGE_RAD, LENGTH_RANGE_M, Prior

    if text in ("auto", "none"):
        return None if text == "none" else "auto"
    try:
        length_mm, angle_mrad = (float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"{text!r}: expected auto, none, or two positive numbers 'MM,MRAD' (e.g. 1,1)"
        ) from None
    try:
        return Prior(angle_rad=angle_mrad * 1e-3, length_m=length_mm * 1e-3)
    except InputError:
        (a, b), (c, d) = LENGTH_RANGE_M, ANGLE_RANGE_RAD
        raise argparse.ArgumentTypeError(
            f"{text!r}: the scales must lie from {a * 1e3:g} to {b * 1e3:g} mm and from {c * 1e3:g} to {d * 1e3:g} mrad"
        ) from None


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``demo`` and ``calibrate``."""
    from pincal.identification.settings import FRAMES

    demo = sub.add_parser(
        "demo",
        help="calibrate the embedded SIMULATED TX60 campaign (IGWO+LM, 110/50 split) and write the results",
    )
    add_output_arguments(demo, DEFAULT_DEMO_FOLDER)
    demo.add_argument("--view", action="store_true", help="then open the Meshcat view (until Ctrl-C)")
    demo.add_argument("--port", type=port_value, default=None, help="web port of the view (default: a free one)")
    demo.set_defaults(func=cmd_demo, method="igwo+lm", error_model="auto", prior="auto", seed=0, split=110)

    cal = sub.add_parser("calibrate", help="calibrate a robot from a measurement CSV and write a result folder")
    add_robot_arguments(cal)
    cal.add_argument(
        "--data", required=True, metavar="D.csv", help="measurements (format: docs/reference/csv-formats.md)"
    )
    cal.add_argument("--validation", metavar="V.csv", help="validation measurements (not used for fitting)")
    cal.add_argument(
        "--split",
        type=int,
        metavar="N",
        help="identify on N configurations of --data drawn with --seed, validate on the rest (default: no split)",
    )
    _add_method_arguments(cal)
    cal.add_argument(
        "--frame",
        default="base",
        choices=FRAMES,
        help="base frame; tracker's own (registration estimated); hand: a sensor on the tool reads fixed targets; "
        "probe: rows without a reading (a tool point on points, spheres, planes, ball-bar pairs); ball-bar: pairs "
        "only; docs/guide/tracker-free.md (default: base)",
    )
    add_sensor_pose_argument(cal, "with --frame hand, start value of the mounting (default: estimated from the rows)")
    cal.add_argument(
        "--tool-point",
        nargs=3,
        type=bounded_value(-MAX_TOOL_POINT_MM, MAX_TOOL_POINT_MM, "mm"),
        action="append",
        metavar=("X", "Y", "Z"),
        help="start value of a reflector's point in the tool frame [mm], once per reflector in the order of their "
        "labels (1, 2, 3 or SMR1, SMR2, ...), or of the probe's tool point (once, --frame probe); default: a "
        "least-squares estimate on the nominal model",
    )
    cal.add_argument(
        "--no-limit-check",
        action="store_true",
        help="accept joint values outside the URDF limits (by default values beyond a limit by up to 2%% of the "
        "joint's range are accepted with a warning, further beyond are an error)",
    )
    cal.add_argument(
        "--outliers",
        choices=("reject",),
        help="reject rows whose residual is far above the median (default: keep every row)",
    )
    cal.add_argument(
        "--compliance",
        nargs="?",
        const="on",
        default="auto",
        metavar="auto|none|J2,J3",
        help="joint compliance under gravity: auto (added only where cross-validation shows it predicts held-out "
        "poses better), none (a rigid robot), the listed joints, or (no value) every joint whose torque varies "
        "(docs/guide/compliance.md; default: auto)",
    )
    cal.add_argument(
        "--payload-kg",
        type=bounded_value(0.0, MAX_PAYLOAD_KG, "kg"),
        help="payload mass [kg] for --compliance (default: none)",
    )
    cal.add_argument(
        "--payload-com",
        nargs=3,
        type=bounded_value(-MAX_PAYLOAD_COM_M * 1e3, MAX_PAYLOAD_COM_M * 1e3, "mm"),
        metavar=("X", "Y", "Z"),
        help="the payload's centre of mass in the tool frame [mm] (default: the tool origin)",
    )
    add_output_arguments(cal)
    cal.set_defaults(func=cmd_calibrate)

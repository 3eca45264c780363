"""``pincal view``: the Meshcat view of a result folder, or of a data set against a robot."""

from __future__ import annotations

import argparse
import signal
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from pincal.cli.common import (
    add_sensor_pose_argument,
    add_xacro_argument,
    poe_from_arguments,
    port_value,
    positive_value,
    seconds_value,
)
from pincal.exceptions import InputError


def _stop_on_sigterm() -> None:
    """Turn SIGTERM into KeyboardInterrupt, so that ``kill PID`` closes the server cleanly."""

    def handler(signum: int, frame: Any) -> None:
        raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, handler)


def scene_of_folder(
    folder: str | Path,
    data: str | Path | None = None,
    factor: float | None = None,
    calibrated_factor: float | None = None,
) -> tuple[Any, Path]:
    """The scene of a result folder (its ``report.json`` and the rows it used); returns it and the URDF.

    Args:
        folder: a folder written by ``pincal calibrate`` or ``pincal demo`` (or its report.json).
        data: a measurement CSV to show instead of the folder's rows, or None.
        factor: magnification of the nominal model's errors, or None for automatic.
        calibrated_factor: magnification of the calibrated model's errors, or None for automatic.
    """
    from pincal.identification.kinds import KINDS
    from pincal.measurements.measurement_files import read_measurements
    from pincal.output.result_files import IDENTIFICATION_CSV, VALIDATION_CSV, load_calibration
    from pincal.view.scene import kind_scene

    loaded = load_calibration(folder)
    for note in loaded.notes:
        print(note, file=sys.stderr)
    frame = loaded.report.get("frame", "base")
    if frame not in KINDS:
        raise InputError(f"{loaded.path}: frame {frame!r} is not one of {', '.join(KINDS)}")
    root = loaded.path.parent
    if data is not None:
        identification, validation = read_measurements(data, loaded.nominal), None
    else:
        if not (root / IDENTIFICATION_CSV).is_file():
            raise InputError(f"{root}: no {IDENTIFICATION_CSV}; give the measurements with --data")
        identification = read_measurements(root / IDENTIFICATION_CSV, loaded.nominal)
        valid_path = root / VALIDATION_CSV
        validation = read_measurements(valid_path, loaded.nominal) if valid_path.is_file() else None
    kinds = {}
    for model, state in kind_states(loaded.report).items():
        try:  # every kind in KINDS rebuilds itself and draws (tests/test_drawing.py holds them to it)
            kinds[model] = KINDS[frame].from_state(identification, state)
        except InputError as exc:
            key = "kind_state" if model == "calibrated" else "kind_state_nominal"
            raise InputError(f"{loaded.path}: {str(exc).replace('kind_state', key, 1)}") from exc
    scene = kind_scene(loaded.nominal, loaded.model, kinds, validation, factor, calibrated_factor)
    return scene, loaded.urdf


def kind_states(report: dict[str, Any]) -> dict[str, dict[str, Any]]:
    """The fitted quantities of the measurement kind per model (``"calibrated"``, ``"nominal"``) from a report.

    ``kind_state`` (the calibrated fit) and ``kind_state_nominal`` (the fit with the nominal
    kinematics, the report's "before"); a report written before the latter existed draws both
    models with the calibrated fit, one written before ``kind_state`` existed with its
    ``target_points_m``, ``target_labels`` and ``tracker_from_base``.
    """
    state = report.get("kind_state")
    if not state:
        state = {
            "tool_points": report.get("target_points_m"),
            "target_labels": report.get("target_labels") or None,
            "tracker": report.get("tracker_from_base"),
        }
    return {"calibrated": state, "nominal": report.get("kind_state_nominal") or state}


def serve(
    scene: Any,
    urdf: str | Path,
    port: int | None = None,
    pose: int = 1,
    duration: float | None = None,
    package_dirs: list[str] | None = None,
) -> int:
    """Serve a scene until Ctrl-C (or ``duration`` seconds); step through poses on a terminal.

    ``package_dirs`` are searched first for ``package://`` meshes, then the URDF's ancestors.
    """
    from pincal.view.robot_geometry import package_dirs_for
    from pincal.view.visualization import open_view

    _stop_on_sigterm()
    server, view = open_view(scene, urdf, port=port, pose=pose, package_dirs=package_dirs_for(urdf, package_dirs or ()))
    try:
        if view.notice:
            print(view.notice, file=sys.stderr, flush=True)
        print(f"pincal view: {scene.title}")
        print(f"open {server.url} in a browser (listening on 127.0.0.1 only; Ctrl-C stops)", flush=True)
        if duration is not None:
            time.sleep(duration)
        elif sys.stdin.isatty() and scene.n_configurations:
            _step(view)
        else:
            while True:
                time.sleep(3600)
    except KeyboardInterrupt:
        pass
    finally:
        server.close()
    return 0


def _step(view: Any) -> None:
    """Step through the measured configurations from the terminal."""
    n = view.scene.n_configurations
    while True:
        k = (view.pose_index or 0) + 1  # pose numbers from 1, as printed; the page may have stepped
        print(view.pose_label(k))
        try:
            answer = input(f"[Enter] next, p previous, 1..{n} go to, q quit: ").strip().lower()
        except EOFError:
            return
        if answer == "q":
            return
        if answer == "p":
            k = (k - 2) % n + 1
        elif answer.isdigit() and 1 <= int(answer) <= n:
            k = int(answer)
        elif answer == "":
            k = k % n + 1
        else:
            print(f"not understood: {answer!r}")
            continue
        view.show_pose(k)


def serve_folder(folder: str | Path, port: int | None = None) -> int:
    """Serve the view of a result folder (``pincal demo --view``)."""
    scene, urdf = scene_of_folder(folder)
    return serve(scene, urdf, port=port)


def cmd_view(args: argparse.Namespace) -> int:
    """Open the Meshcat view of a result folder or of a data set."""
    from pincal.cli.common import sensor_pose_from_arguments, xacro_arguments
    from pincal.identification.kinds import make_kind
    from pincal.kinematics.robots import robot_urdf_path
    from pincal.kinematics.xacro_files import description_text, is_xacro
    from pincal.measurements.measurement_files import read_measurements
    from pincal.view.scene import kind_scene

    target = args.target
    is_result = target is not None and (Path(target).is_dir() or target.endswith(".json"))
    if args.pose is not None and args.pose < 1:
        raise InputError(f"--pose {args.pose}: poses are numbered from 1")
    for folder in args.package_dir:
        if not Path(folder).is_dir():
            raise InputError(f"--package-dir {folder}: not a folder")
    if is_result:
        if args.urdf or args.tool_frame or args.base_frame or args.xacro_arg:
            raise InputError("a result folder names its robot; drop --urdf, --xacro-arg, --tool-frame and --base-frame")
        if args.frame or args.sensor_pose:
            raise InputError("a result folder names its frame and holds its fit; drop --frame and --sensor-pose")
        scene, urdf = scene_of_folder(target, args.data, args.factor, args.calibrated_factor)
        package_dirs = [*args.package_dir, *_xacro_folders(target)]
    else:
        if args.data is None:
            raise InputError(
                f"{target!r} is not a result folder; give one, or a robot and --data D.csv"
                if target
                else "give a result folder, or a robot and --data D.csv"
            )
        args.robot = target
        poe, label = poe_from_arguments(args)
        data = read_measurements(args.data, poe)
        # the kind's start values on the nominal model: a tracker registered, a sensor's mounting and targets fitted
        kind = make_kind(args.frame or "base", data, sensor_pose=sensor_pose_from_arguments(args)).started(poe)
        scene = kind_scene(poe, None, {"nominal": kind}, factor=args.factor)
        urdf = Path(args.urdf) if args.urdf else robot_urdf_path(label)
        package_dirs = [*args.package_dir, *(urdf.resolve().parents if is_xacro(urdf) else ())]
    pose = 1 if args.pose is None else args.pose
    if scene.n_configurations and pose > scene.n_configurations:
        raise InputError(f"--pose {args.pose}: the data hold {scene.n_configurations} configurations")
    with tempfile.TemporaryDirectory(prefix="pincal-view-") as folder:
        if is_xacro(urdf):  # the view draws the expansion; meshes are looked up beside the xacro file
            expanded = Path(folder) / (urdf.name.removesuffix(".xacro").removesuffix(".urdf") + ".urdf")
            expanded.write_text(description_text(urdf, xacro_arguments(args)), encoding="utf-8")
            urdf = expanded
        return serve(scene, urdf, port=args.port, pose=pose, duration=args.duration, package_dirs=package_dirs)


def _xacro_folders(folder: str | Path) -> list[Path]:
    """For a result folder calibrated from a xacro file: that file's folder and those above it (mesh paths)."""
    from pincal.files import read_json_file
    from pincal.output.result_files import REPORT_FILE

    path = Path(folder)
    report = read_json_file(path / REPORT_FILE if path.is_dir() else path, "report")
    robot = report.get("robot") if isinstance(report, dict) else None
    source = robot.get("urdf") if isinstance(robot, dict) and robot.get("xacro") else None
    return list(Path(source).parents) if isinstance(source, str) else []


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``view``."""
    from pincal.identification.settings import FRAMES

    view = sub.add_parser(
        "view",
        help="Meshcat view (localhost) of nominal vs calibrated robot, measured points and magnified errors",
    )
    view.add_argument(
        "target",
        nargs="?",
        default=None,
        help="a result folder (pincal calibrate/demo), or a robot name with --data",
    )
    view.add_argument("--urdf", help="URDF or .xacro file of the robot (with --data, instead of a robot name)")
    add_xacro_argument(view)
    view.add_argument("--tool-frame", help="tool frame {H} (with --data)")
    view.add_argument("--base-frame", help="base frame {S} (with --data)")
    view.add_argument("--data", metavar="D.csv", help="measurements to show (default: the result folder's rows)")
    view.add_argument(
        "--frame",
        choices=FRAMES,
        help="with a robot and --data: the frame of the rows, as for pincal calibrate (default: base)",
    )
    add_sensor_pose_argument(view, "with a robot, --data and --frame hand, the sensor's mounting (default: estimated)")
    view.add_argument("--pose", type=int, help="measured configuration shown first, from 1 (default: 1)")
    view.add_argument(
        "--factor",
        type=positive_value,
        help="magnification of the nominal model's errors and of the ghost robot (default: automatic, e.g. 200)",
    )
    view.add_argument(
        "--calibrated-factor",
        type=positive_value,
        help="magnification of the calibrated model's errors (default: automatic, e.g. 5000)",
    )
    view.add_argument(
        "--package-dir",
        action="append",
        default=[],
        metavar="DIR",
        help="folder holding the packages of package:// mesh paths (repeatable, like ROS's package path); "
        "meshes that still cannot be read are drawn as capsules (default: none, the URDF's own folders only)",
    )
    view.add_argument("--port", type=port_value, help="web port (default: a free one); the server listens on 127.0.0.1")
    view.add_argument(
        "--duration", type=seconds_value, help="serve this many seconds, then exit (default: until Ctrl-C)"
    )
    view.set_defaults(func=cmd_view, default_robot="tx60", robot=None)

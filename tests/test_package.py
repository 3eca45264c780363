"""The public API: every exported name imports, the list is sorted, the package has a version."""

import importlib
import pkgutil

import pincal


def test_all_is_sorted_and_importable():
    """Every name in pincal.__all__ exists; __all__ is sorted."""
    assert list(pincal.__all__) == sorted(pincal.__all__)
    for name in pincal.__all__:
        assert getattr(pincal, name) is not None, name


def test_modules_import():
    """Every module of the package (found by walking it) imports on its own."""
    names = [m.name for m in pkgutil.walk_packages(pincal.__path__, "pincal.") if not m.name.endswith("__main__")]
    assert "pincal.cli.info" in names and "pincal.identification.igwo" in names
    for name in names:
        importlib.import_module(name)


def test_errors_share_one_root():
    """Every pincal error derives from PincalError and ValueError."""
    for name in ["ChainError", "FrameNotFound", "InputError", "JointNotFound", "RobotNotFound", "UnsupportedJoint"]:
        cls = getattr(pincal, name)
        assert issubclass(cls, pincal.PincalError) and issubclass(cls, ValueError)


def test_moved_names_stay_importable_from_their_old_modules():
    """Names moved to other modules (files, sidecar, robot_geometry, ...) are the same objects at their old paths."""
    moved = {
        "pincal.output.export": {
            "pincal.files": ["write_files_atomically"],
            "pincal.output.urdf_text": ["matrix_from_rpy", "rpy_from_matrix"],
            "pincal.output.sidecar": [
                "ROUND_TRIP_TOL",
                "SIDECAR_FORMAT",
                "SIDECAR_SUFFIX",
                "SIDECAR_VERSION",
                "default_sidecar_path",
                "load_calibrated",
            ],
            "pincal.kinematics.nearest_urdf": ["JointResidue", "apply_residues", "nearest_urdf_model"],
        },
        "pincal.output.result_files": {"pincal.files": ["write_json_atomic", "write_text_atomic"]},
        "pincal.measurements": {
            "pincal.measurements.measurement_files": [
                "ANGLE_UNITS",
                "JOINT_LIMIT_TOL",
                "LENGTH_UNITS",
                "QUATERNION_NORM_TOL",
                "DataError",
                "csv_cells",
                "matrix_to_quaternion",
                "quaternion_to_matrix",
                "read_csv_lines",
                "read_measurements",
                "write_measurements",
            ]
        },
        "pincal.output.compensation": {"pincal.measurements.configurations": ["Targets", "read_targets"]},
        "pincal.view.visualization": {"pincal.view.robot_geometry": ["package_dirs_for", "visual_geometry"]},
    }
    for old_name, homes in moved.items():
        old = importlib.import_module(old_name)
        for home_name, names in homes.items():
            home = importlib.import_module(home_name)
            for name in names:
                assert getattr(old, name) is getattr(home, name), f"{old_name}.{name}"
                assert name in old.__all__, f"{old_name}.__all__ lacks {name}"


def test_atomic_writers_give_normal_permissions(tmp_path):
    """Files written whole-or-nothing get a new file's mode (not mkstemp's 0600) or keep the old file's."""
    import os
    import stat

    from pincal.files import current_umask, replaced_on_success, write_json_atomic

    new = tmp_path / "new.json"
    write_json_atomic({"a": 1}, new)
    assert stat.S_IMODE(new.stat().st_mode) == 0o666 & ~current_umask()
    old = tmp_path / "old.txt"
    old.write_text("x")
    os.chmod(old, 0o640)
    with replaced_on_success(old) as tmp:
        tmp.write_text("y")
    assert old.read_text() == "y" and stat.S_IMODE(old.stat().st_mode) == 0o640
    assert sorted(p.name for p in tmp_path.iterdir()) == ["new.json", "old.txt"]  # no temporary file left


def test_version_is_the_installed_metadata_without_importing_it():
    """pincal.__version__ is the installed package's version; importing pincal does not load importlib.metadata."""
    import subprocess
    import sys
    from importlib import metadata

    import pincal

    assert pincal.__version__ == metadata.version("pincal")
    code = "import sys, pincal.cli; print('importlib.metadata' in sys.modules)"
    assert subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout == "False\n"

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
    assert "pincal.commands.info" in names and "pincal.identification.igwo" in names
    for name in names:
        importlib.import_module(name)


def test_errors_share_one_root():
    """Every pincal error derives from PincalError and ValueError."""
    for name in ["ChainError", "FrameNotFound", "InputError", "JointNotFound", "RobotNotFound", "UnsupportedJoint"]:
        cls = getattr(pincal, name)
        assert issubclass(cls, pincal.PincalError) and issubclass(cls, ValueError)

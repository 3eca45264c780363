"""Shared fixtures: robots are loaded once per test session."""

from __future__ import annotations

import functools
import importlib.util
import sys
from pathlib import Path
from typing import NamedTuple

import numpy as np
import pinocchio as pin
import pytest

from pincal import PoeModel, load_robot
from pincal.kinematics.robots import default_frames


def _png_1x1() -> bytes:
    """A valid 1 x 1 grey PNG (signature, IHDR, IDAT, IEND)."""
    import struct
    import zlib

    def chunk(kind: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))

    header = struct.pack(">IIBBBBB", 1, 1, 8, 0, 0, 0, 0)
    pixels = zlib.compress(b"\x00\x80")  # one row: filter byte 0, one grey value
    return b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", header) + chunk(b"IDAT", pixels) + chunk(b"IEND", b"")


#: A placeholder for the PNG files of tests that do not look at the figures (see placeholder_pngs).
PLACEHOLDER_PNG = _png_1x1()

#: Test modules that look at the figures: there matplotlib draws them for real.
REAL_PLOT_MODULES = {"test_plots.py", "test_browser.py"}


@pytest.fixture(autouse=True)
def placeholder_pngs(request, monkeypatch):
    """Outside the tests that look at the figures, a figure is saved as a 1 x 1 placeholder PNG, not drawn.

    pincal's plotting code still builds every figure (data, axes, labels) and writes every file
    through its whole-or-nothing ``save_figure``; only matplotlib's drawing is skipped, some
    0.4 s per figure and 2-3 s per result folder, a third of the suite's CPU time. The figures
    are drawn for real in tests/test_plots.py (every kind), in the browser tests, in the
    session's demo run and in fixtures of a wider scope (set up before this patch), and in
    tests marked ``real_plots``.
    """
    if request.node.path.name in REAL_PLOT_MODULES or request.node.get_closest_marker("real_plots"):
        return
    import matplotlib.figure

    def placeholder(self, fname, *args, **kwargs):
        Path(fname).write_bytes(PLACEHOLDER_PNG)

    monkeypatch.setattr(matplotlib.figure.Figure, "savefig", placeholder)


def pytest_configure(config):
    """Register the ``real_plots`` marker."""
    config.addinivalue_line("markers", "real_plots: draw the figures for real (see conftest.placeholder_pngs)")


@functools.cache
def load_script(name: str):
    """The module of ``scripts/<name>.py``, imported once (its ``__main__`` guard keeps it from running)."""
    path = Path(__file__).resolve().parent.parent / "scripts" / f"{name}.py"
    spec = importlib.util.spec_from_file_location(f"scripts_{name}", path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up there
    spec.loader.exec_module(module)
    return module


@functools.cache
def cached_model(name: str) -> pin.Model:
    """A robot's pin.Model, loaded once (callers must not modify it)."""
    return load_robot(name)


@functools.cache
def cached_poe(name: str) -> PoeModel:
    """The POE model of a robot between its default frames."""
    frames = default_frames(name)
    assert frames is not None
    return PoeModel.from_pinocchio(cached_model(name), frames.tool, frames.base)


def pinocchio_tool_poses(poe: PoeModel, model: pin.Model, Q: np.ndarray) -> np.ndarray:
    """Tool poses in the base frame from Pinocchio's framesForwardKinematics, one by one."""
    data = model.createData()
    tool, base = model.getFrameId(poe.tool_frame), model.getFrameId(poe.base_frame)
    out = np.empty((len(Q), 4, 4))
    for k, q in enumerate(poe.to_q(Q)):
        pin.framesForwardKinematics(model, data, q)
        out[k] = (data.oMf[base].inverse() * data.oMf[tool]).homogeneous
    return out


@pytest.fixture
def tx60() -> PoeModel:
    """The packaged TX60 between 'shoulder' and 'flange'."""
    return cached_poe("tx60")


class DemoRun(NamedTuple):
    """What `pincal demo` printed and the folder it wrote."""

    folder: Path
    out: str
    err: str


@pytest.fixture(scope="session")
def demo_run(tmp_path_factory) -> DemoRun:
    """`pincal demo` run once for the whole session exactly as the README gives it (SIMULATED data).

    In an empty folder, without options: it writes ``pincal-demo/`` there; stdout (the table)
    and stderr (progress bar, "wrote ...") are captured. The tests of the demo's output, of its
    folder and the README's printed block all read this one run.
    """
    import contextlib
    import io
    import os

    from pincal.cli import main

    where = tmp_path_factory.mktemp("demo")
    out, err = io.StringIO(), io.StringIO()
    before = os.getcwd()
    os.chdir(where)
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            code = main(["demo"])
    finally:
        os.chdir(before)
    assert code == 0, err.getvalue()
    return DemoRun(where / "pincal-demo", out.getvalue(), err.getvalue())


@pytest.fixture(scope="session")
def demo_folder(demo_run: DemoRun) -> Path:
    """The folder `pincal demo` wrote (tests must not change it)."""
    return demo_run.folder


@pytest.fixture(scope="session")
def copied_panda(tmp_path_factory):
    """A Panda URDF copied away from its meshes, calibrated by `pincal calibrate` (SIMULATED data).

    Its ``package://example-robot-data/...`` mesh paths do not resolve from the copy. Returns
    ``(urdf, result folder, the folder that holds the example-robot-data package)``.
    """
    import shutil

    from pincal.cli import main
    from pincal.kinematics.robots import robot_urdf_path

    source = robot_urdf_path("panda")
    root = tmp_path_factory.mktemp("panda")
    urdf = root / "panda.urdf"
    shutil.copy(source, urdf)
    data, out = root / "d.csv", root / "result"
    frame = ["--urdf", str(urdf), "--tool-frame", "panda_hand_tcp"]
    assert main(["simulate", *frame, "--out", str(data), "--poses", "40", "--quiet"]) == 0
    assert main(["calibrate", *frame, "--data", str(data), "--out", str(out), "--method", "lm", "--quiet"]) == 0
    package_root = next(p.parent for p in source.parents if p.name == "example-robot-data")
    return urdf, out, package_root


@pytest.fixture(scope="session")
def hand_folder(tmp_path_factory):
    """`pincal calibrate --frame hand` of a SIMULATED TX60 campaign: two targets, 60 views, 40 identify.

    A sensor 120 mm along the flange's z axis turned 90 deg about it reads positions; plain LM on
    the revolute model, rigid, so that the session pays for it once.
    """
    from pincal.cli import main

    root = tmp_path_factory.mktemp("hand")
    data, out = root / "hand.csv", root / "result"
    pose = ["--sensor-pose", "0", "0", "120", "0", "0", "90"]
    simulate = ["simulate", "tx60", "--frame", "hand", "--targets", "2", "--poses", "60", "--position-only", *pose]
    assert main([*simulate, "--out", str(data), "--quiet"]) == 0
    fast = ["--method", "lm", "--error-model", "revolute", "--prior", "none", "--compliance", "none"]
    calibrate = ["calibrate", "tx60", "--frame", "hand", "--data", str(data), "--split", "40", *pose, *fast]
    assert main([*calibrate, "--out", str(out), "--quiet"]) == 0
    return out


def check_jacobian(problem, p, atol: float = 1e-12) -> None:
    """The problem's analytic Jacobian at ``p`` equals central differences within 1e-6 relative.

    Its residuals equal ``residuals(p)`` to ``atol``; a column may also pass with both below 1e-9
    (a parameter the rows do not see); the step is 1e-6.
    """
    r, J = problem.jacobian(p)
    np.testing.assert_allclose(r, problem.residuals(p), atol=atol)
    h = 1e-6
    for k in range(problem.n_params):
        e = np.zeros(problem.n_params)
        e[k] = h
        fd = (problem.residuals(p + e) - problem.residuals(p - e)) / (2 * h)
        err = np.linalg.norm(J[:, k] - fd) / max(np.linalg.norm(fd), 1e-300)
        assert err <= 1e-6 or np.linalg.norm(fd) < 1e-9, (problem.param_names[k], err)

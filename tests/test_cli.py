"""The pincal command line: info, errors as one line and exit code 2."""

import subprocess
import sys

import numpy as np
import pytest

from pincal.cli import main


def test_info_prints_the_tx60_poe_table(capsys):
    """`pincal info` prints the TX60 chain, the SI twists and the paper layout in mm."""
    assert main(["info"]) == 0
    out = capsys.readouterr().out
    assert "'shoulder' -> 'flange', 6 joints" in out
    assert "Paper layout" in out and "vx [mm]" in out
    assert "-600.00" in out  # v_5 = -w_5 x q_5 = (-600, 0, 0) mm
    assert "p = (0.000, 20.000, 670.000) mm" in out


def test_info_other_robot_and_frames(capsys):
    """`pincal info ur10` uses tool0 and the root; --tool-frame overrides."""
    assert main(["info", "ur10"]) == 0
    assert "'universe' -> 'tool0'" in capsys.readouterr().out
    assert main(["info", "ur10", "--tool-frame", "wrist_3_link"]) == 0
    assert "-> 'wrist_3_link'" in capsys.readouterr().out


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["info", "tx60", "--tool-frame", "tcp"], "tool frame 'tcp' is not a frame of the model; valid frames:"),
        (["info", "tx61"], "unknown robot 'tx61'"),
        (["info", "--urdf", "/nonexistent/robot.urdf"], "/nonexistent/robot.urdf: no such URDF file"),
        (["info", "panda", "--tool-frame", "panda_hand", "--base-frame", "panda_leftfinger"], "is not on the path"),
        (["info", "kinova", "--base-frame", "j2s6s200_link_finger_1"], "no joint between"),
    ],
)
def test_errors_are_one_line_and_exit_2(argv, message, capsys):
    """Bad input exits 2 with one stderr line that names the problem, no traceback."""
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert message in err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err


def test_console_entry_point_runs():
    """`python -m pincal info` runs in a fresh process and exits 0."""
    done = subprocess.run([sys.executable, "-m", "pincal", "info", "--list"], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert "tx60" in done.stdout.split()


def test_info_numbers_match_the_model(capsys):
    """The printed joint-3 row carries the model's own twist (v_x = -0.29 m)."""
    from conftest import cached_poe

    main(["info"])
    out = capsys.readouterr().out
    row = next(line for line in out.splitlines() if line.strip().startswith("joint_3"))
    values = [float(x) for x in row.split()[2:8]]
    np.testing.assert_allclose(values, cached_poe("tx60").twists[2], atol=5e-7)

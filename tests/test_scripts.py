"""The reproduction and benchmark scripts run (smallest settings): they follow the library's API."""

import subprocess
import sys
from pathlib import Path

import pytest

SCRIPTS = Path(__file__).resolve().parent.parent / "scripts"


@pytest.mark.parametrize(
    ("script", "args", "expect"),
    [
        ("benchmark.py", ["--repeats", "1", "--sizes", "55"], "FD / pincal"),
        # tests never time: the smoke run prints the busy-machine figures without asserting them
        ("benchmark.py", ["--busy", "--no-check", "--repeats", "1", "--sizes", "55"], "busy / quiet"),
        ("benchmark_global.py", ["--quick"], "Part 3"),
        ("benchmark_peer.py", ["--seeds", "1"], "pincal lm, revolute"),
        ("benchmark_pose_selection.py", ["--ks", "10", "--draws", "1"], "O1-sel"),
        ("reproduce_paper.py", ["--out", "{tmp}"], "IGWO+LM validation ACPE / noise floor"),
        ("make_default_data.py", ["{tmp}/again.csv"], "simulated"),
        ("benchmark_compliance.py", ["--seeds", "1"], "SIMULATED: mean validation ACPE"),
        ("benchmark_hand.py", ["--quick"], "SIMULATED TX60: a sensor on the hand against a tracker"),
        ("benchmark_hand_poses.py", ["--quick"], "SIMULATED TX60, a sensor on the hand: chosen against random"),
        ("ros_round_trip.py", ["--xacro", "../tests/data/ur_like/urdf/ur_like.urdf.xacro", "--poses", "30"], "tool0"),
    ],
)
def test_script_runs(script, args, expect, tmp_path):
    """Each script exits 0 and prints its headline (smallest settings; SIMULATED data)."""
    argv = [a.replace("{tmp}", str(tmp_path)) for a in args]
    done = subprocess.run([sys.executable, str(SCRIPTS / script), *argv], capture_output=True, text=True, cwd=SCRIPTS)
    assert done.returncode == 0, done.stderr[-2000:]
    assert expect in done.stdout

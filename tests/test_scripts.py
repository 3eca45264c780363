"""The reproduction and benchmark scripts run (smallest settings), and the paper's figures in the docs are theirs."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import load_script
from test_docs import output_differences

ROOT = Path(__file__).resolve().parent.parent
SCRIPTS = ROOT / "scripts"


def run_script(script: str, *args: str) -> str:
    """The stdout of a script run from its folder (exit 0 asserted)."""
    done = subprocess.run([sys.executable, str(SCRIPTS / script), *args], capture_output=True, text=True, cwd=SCRIPTS)
    assert done.returncode == 0, done.stderr[-2000:]
    return done.stdout


@pytest.mark.parametrize(
    ("script", "args", "expect"),
    [
        ("benchmark.py", ["--repeats", "1", "--sizes", "55"], "FD / pincal"),
        # tests never time: the smoke run prints the busy-machine figures without asserting them
        ("benchmark.py", ["--busy", "--no-check", "--repeats", "1", "--sizes", "55"], "busy / quiet"),
        ("benchmark_global.py", ["--quick", "--seeds", "1"], "Part 3"),
        ("benchmark_peer.py", ["--seeds", "1"], "pincal lm, revolute"),
        ("benchmark_pose_selection.py", ["--ks", "10", "--draws", "1", "--candidates", "300"], "O1-sel"),
        ("make_default_data.py", ["{tmp}/again.csv"], "simulated"),
        ("benchmark_compliance.py", ["--seeds", "1"], "SIMULATED: mean validation ACPE"),
        ("benchmark_hand.py", ["--quick"], "SIMULATED TX60: a sensor on the hand against a tracker"),
        ("benchmark_probes.py", ["--quick", "--layouts", "point"], "touch probe / ball bar vs tracker"),
        ("benchmark_hand_poses.py", ["--quick"], "SIMULATED TX60, a sensor on the hand: chosen against random"),
        ("benchmark_probe_poses.py", ["--quick"], "SIMULATED TX60, a touch probe on two pivots and a 300 mm ball bar"),
        ("ros_round_trip.py", ["--xacro", "../tests/data/ur_like/urdf/ur_like.urdf.xacro", "--poses", "30"], "tool0"),
        ("benchmark_demo.py", ["--runs", "1"], "pincal demo wall time"),
        ("make_doc_images.py", ["--out", "{tmp}/p.png"], "SIMULATED data"),
        ("benchmark_embedded.py", [], "the truth (the noise floor)"),
    ],
)
def test_script_runs(script, args, expect, tmp_path):
    """Each script exits 0 and prints its headline (smallest settings; SIMULATED data)."""
    assert expect in run_script(script, *(a.replace("{tmp}", str(tmp_path)) for a in args))


@pytest.fixture(scope="module")
def paper_run(tmp_path_factory) -> str:
    """What `scripts/reproduce_paper.py` prints on the current code (its full run: the docs show all of it).

    Its plots go to a temporary folder, named in the output as the default ``out/reproduce_paper``
    the docs' run writes to.
    """
    out = tmp_path_factory.mktemp("paper")
    return run_script("reproduce_paper.py", "--out", str(out)).replace(str(out), "out/reproduce_paper")


def generated_output(page: Path, command: str) -> str:
    """The output shown by the page's generated block of ``command`` (scripts/update_benchmarks.py)."""
    tool = load_script("update_benchmarks")
    lines = tool.read_page(page)[1]
    (block,) = [b for b in tool.parse_blocks(page, lines) if [c.text for c in b.commands] == [command]]
    shown = re.search(r"^```text\n(.*?)^```$", "".join(lines[block.start : block.end]), flags=re.S | re.M)
    assert shown, f"{block.where(ROOT)}: no output yet: python scripts/update_benchmarks.py --only '{command}'"
    return shown.group(1)


def test_reproduce_paper_runs(paper_run):
    """reproduce_paper.py exits 0 and prints the methods table, the five splits, Table 2 and the convergence."""
    assert "IGWO+LM validation ACPE / noise floor" in paper_run
    assert (
        "(b) observability of five random splits" in paper_run
        and "identified errors (paper Table 2 layout)" in paper_run
    )
    assert "(d) GWO: fitness" in paper_run


def test_docs_paper_block_is_what_reproduce_paper_prints(paper_run):
    """docs/benchmarks.md's block of reproduce_paper.py and the README's summary line are the script's on this code.

    Every figure but the times (test_docs' tolerances: one unit of the last digit shown); the
    README's line is the full run's last line, which ``--summary`` prints alone.
    """
    shown = generated_output(ROOT / "docs" / "benchmarks.md", "python scripts/reproduce_paper.py")
    assert output_differences(paper_run, shown) == []
    summary = generated_output(ROOT / "README.md", "python scripts/reproduce_paper.py --summary")
    assert output_differences(paper_run.rstrip("\n").splitlines()[-1], summary) == []

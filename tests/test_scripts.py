"""The reproduction and benchmark scripts run (smallest settings), and the paper's figures in the docs are theirs."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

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
    ],
)
def test_script_runs(script, args, expect, tmp_path):
    """Each script exits 0 and prints its headline (smallest settings; SIMULATED data)."""
    assert expect in run_script(script, *(a.replace("{tmp}", str(tmp_path)) for a in args))


@pytest.fixture(scope="module")
def paper_run(tmp_path_factory) -> str:
    """What `scripts/reproduce_paper.py` prints on the current code (its full run: the docs quote all of it)."""
    return run_script("reproduce_paper.py", "--out", str(tmp_path_factory.mktemp("paper")))


def _table(text: str, title: str) -> dict[str, list[str]]:
    """The rows of the printed table under ``title``: first cell -> the other cells."""
    lines = text[text.index(title) :].splitlines()
    rule = next(k for k, line in enumerate(lines) if re.fullmatch(r"[- ]+", line))
    rows = {}
    for line in lines[rule + 1 :]:
        cells = re.split(r"\s{2,}", line.strip())
        if len(cells) < 2:  # a blank line, or the text under the table
            break
        rows[cells[0]] = cells[1:]
    return rows


def _benchmarks_section(heading: str) -> str:
    text = (ROOT / "docs" / "benchmarks.md").read_text()
    start = text.index(f"## {heading}\n")
    return text[start : text.index("\n## ", start + 1)]


def test_reproduce_paper_runs(paper_run):
    """reproduce_paper.py exits 0 and prints the methods table, the five splits, Table 2 and the convergence."""
    assert "IGWO+LM validation ACPE / noise floor" in paper_run
    assert (
        "(b) observability of five random splits" in paper_run
        and "identified errors (paper Table 2 layout)" in paper_run
    )
    assert "(d) GWO: fitness" in paper_run


def test_docs_paper_table_is_what_reproduce_paper_prints(paper_run):
    """docs/benchmarks.md's paper table and the figures under it, and the README's row, are the script's on this code.

    Every ACPE / ACAE of the table (nominal, GWO, IGWO, LM, IGWO + LM, the truth) and the paper's
    column equal the printed values; the ratio to the noise floor, the five splits' ranges
    (validation before and after, O1-O5) and the Table 2 differences match to the digits shown.
    The time column is not compared (times vary with the machine's load).
    """
    printed = _table(paper_run, "(a) methods")
    rows = {
        "nominal model": "nominal",
        "GWO (30 wolves x 100 iterations)": "gwo",
        "IGWO (same budget)": "igwo",
        "LM alone": "lm",
        "IGWO + LM (default)": "igwo+lm",
        "the truth (noise floor)": "truth (noise floor)",
    }
    section = _benchmarks_section("The paper's experiment")
    shown = {}
    for line in section.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if cells[0] in rows:
            shown[cells[0]] = cells
    assert set(shown) == set(rows), "the paper table's rows changed"
    for label, method in rows.items():
        values, cells = printed[method], shown[label]  # id ACPE, ACAE, va ACPE, ACAE, paper id, paper va, time
        assert cells[1] == f"{values[0]} / {values[1]}", label
        assert cells[2] == f"{values[2]} / {values[3]}", label
        if method != "truth (noise floor)":
            assert [float(x) for x in cells[3].split(" / ")] == [float(values[6]), float(values[7])], label

    section = " ".join(section.split())  # the sentences, whatever their line breaks
    ratio = re.search(r"noise floor = (\d\.\d+)", paper_run).group(1)
    assert f"IGWO+LM's validation ACPE is {ratio}x the noise floor" in section

    splits = _table(paper_run, "before/after per split")
    before = sorted(float(cells[4]) for cells in splits.values())
    after = sorted(float(cells[6]) for cells in splits.values())
    assert f"validation ACPE after calibration is {after[0]:.4f}-{after[-1]:.4f} mm" in section
    assert f"(before: {before[0]:.2f}-{before[-1]:.2f} mm)" in section
    observability = _table(paper_run, "(b) observability")
    columns = {
        name: sorted(float(cells[k]) for split, cells in observability.items() if split != "paper")
        for k, name in enumerate(("O1", "O2", "O3", "O4", "O5"))
    }
    for name, fmt in (("O1", ".4f"), ("O2", ".1e"), ("O3", ".4f"), ("O4", ".1e")):
        low, high = (format(v, fmt).replace("e-0", "e-") for v in (columns[name][0], columns[name][-1]))
        assert f"{name} {low}-{high}" in section, name
    assert f"O5 {columns['O5'][0]:.4f}" in section and f"{columns['O5'][-1]:.4f}" == f"{columns['O5'][0]:.4f}"
    w, v = re.search(r"largest difference to the truth: (\S+) rad \(w rows\), (\S+) mm", paper_run).groups()
    assert f"within {float(w):.1e} rad (w rows) and {v} mm (v rows)".replace("e-0", "e-") in section

    readme = (ROOT / "README.md").read_text()
    nominal_va, result_va = printed["nominal"][2], printed["igwo+lm"][2]
    row = f"| {nominal_va} | {result_va} ({float(ratio):.2f}x the noise floor) | paper, real TX60: 0.646 -> 0.237 |"
    assert row in readme

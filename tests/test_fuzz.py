"""Fuzzing the command line with seeded mutations of valid files (SIMULATED data).

Each case mutates a valid file (a measurement CSV for ``calibrate``, a ``report.json`` for
``export``) and runs the command in-process. Whatever the mutation, the command must exit 0 or
2, print no traceback, finish within a few seconds (SIGALRM) and leave its input byte for byte
unchanged. The plots are replaced by a stub to keep the run to seconds (they are tested in
``test_plots.py``); everything else (reading, fitting, checks, report, URDF export) runs.
"""

from __future__ import annotations

import hashlib
import json
import signal
from pathlib import Path

import numpy as np
import pytest

from pincal.cli import main

N_CSV_CASES = 250
N_REPORT_CASES = 60
SECONDS_PER_CASE = 20

#: Cells a careless or hostile user might type.
TOKENS = [
    "", " ", "nan", "NaN", "inf", "-inf", "1e300", "-1e300", "1e-300", "0", "-0", "1e6", "abc", "0x10", "1_0",
    "١٢٣", "１２", "1,5", '"', '"1"', "1e", "--1", "+", "\x00", "\ufeff", "9" * 400, "-1", "3.5", "1e308",
]  # fmt: skip
HEADER_TOKENS = ["x[m]", "q1[rad]", "q1[mm]", "x[in]", "weight", "target", "qw", "rx", "q7[deg]", "x", "", "x[mm]"]


class Hang(Exception):
    """A case ran longer than SECONDS_PER_CASE."""


def _alarm(signum, frame):
    raise Hang


def digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def mutate_csv(text: str, rng: np.random.Generator) -> bytes:
    """One to three random mutations of a CSV text: cells, header, lines, bytes."""
    lines = text.split("\n")
    start = next(i for i, line in enumerate(lines) if line and not line.startswith("#"))
    for _ in range(rng.integers(1, 4)):
        if len(lines) < start + 3:
            break
        kind = rng.integers(0, 10)
        row = int(rng.integers(start + 1, len(lines) - 1))
        cells = lines[row].split(",")
        if kind == 0:  # a cell replaced
            cells[rng.integers(len(cells))] = TOKENS[rng.integers(len(TOKENS))]
            lines[row] = ",".join(cells)
        elif kind == 1:  # a cell removed or added
            if rng.random() < 0.5:
                cells.pop(int(rng.integers(len(cells))))
            else:
                cells.insert(int(rng.integers(len(cells) + 1)), TOKENS[rng.integers(len(TOKENS))])
            lines[row] = ",".join(cells)
        elif kind == 2:  # a header cell renamed
            header = lines[start].split(",")
            header[rng.integers(len(header))] = HEADER_TOKENS[rng.integers(len(HEADER_TOKENS))]
            lines[start] = ",".join(header)
        elif kind == 3:  # a line deleted or duplicated
            if rng.random() < 0.5:
                lines.pop(row)
            else:
                lines.insert(row, lines[row])
        elif kind == 4:  # a numeric cell scaled
            k = int(rng.integers(len(cells)))
            try:
                cells[k] = repr(float(cells[k]) * float(rng.choice([1e-3, 1e3, -1.0, 57.3, 0.0])))
            except ValueError:
                pass
            lines[row] = ",".join(cells)
        elif kind == 5:  # every row after some line removed (few rows)
            lines = lines[: max(start + 1, row - int(rng.integers(0, len(lines))))]
        elif kind == 6:  # the header or a comment line removed
            lines.pop(int(rng.integers(0, start + 1)))
            start = next((i for i, line in enumerate(lines) if line and not line.startswith("#")), 0)
        elif kind == 7:  # every line ending changed
            joined = "\n".join(lines).replace("\n", str(rng.choice(["\r", "\r\n", "\n\n", ";"])))
            return joined.encode("utf-8")
        else:  # raw bytes: a flip, a truncation or an insertion
            data = bytearray("\n".join(lines).encode("utf-8"))
            at = int(rng.integers(len(data)))
            choice = rng.integers(3)
            if choice == 0:
                data[at] = int(rng.integers(256))
            elif choice == 1:
                del data[at:]
            else:
                data[at:at] = bytes(rng.integers(0, 256, size=int(rng.integers(1, 8))).astype(np.uint8))
            return bytes(data)
    return "\n".join(lines).encode("utf-8")


def mutate_json(value, rng: np.random.Generator, depth: int = 0):
    """A copy of a JSON value with one random leaf or branch changed."""
    replacements = [None, True, 0, -1, 1e308, "x", [], {}, [1.0, "a"], float("nan"), [[0.0] * 3] * 2, "NaN"]
    if isinstance(value, dict) and value and depth < 6:
        key = list(value)[rng.integers(len(value))]
        out = dict(value)
        if rng.random() < 0.15:
            del out[key]
        else:
            out[key] = mutate_json(value[key], rng, depth + 1)
        return out
    if isinstance(value, list) and value and depth < 6:
        out = list(value)
        k = int(rng.integers(len(out)))
        out[k] = mutate_json(out[k], rng, depth + 1)
        return out
    return replacements[rng.integers(len(replacements))]


@pytest.fixture(scope="module")
def valid(tmp_path_factory):
    """A valid simulated campaign (20 poses) and a result folder calibrated from it."""
    folder = tmp_path_factory.mktemp("fuzz")
    data = folder / "valid.csv"
    assert main(["simulate", "--out", str(data), "--poses", "20", "--seed", "7", "--quiet"]) == 0
    assert main(["calibrate", "--data", str(data), "--out", str(folder / "R"), "--method", "lm", "--quiet"]) == 0
    return data, folder / "R"


def run_case(argv: list[str], inputs: list[Path], capfd) -> None:
    """Run one command: exit 0 or 2, no traceback, within the time limit, inputs unchanged."""
    before = [digest(p) for p in inputs]
    previous = signal.signal(signal.SIGALRM, _alarm)
    signal.alarm(SECONDS_PER_CASE)
    try:
        code = main(argv)
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)
    err = capfd.readouterr().err
    assert code in (0, 2), (argv, code, err)
    assert "Traceback" not in err, err
    if code == 2:
        assert len(err.strip().splitlines()) == 1, err
    assert [digest(p) for p in inputs] == before


@pytest.fixture
def no_plots(monkeypatch):
    import pincal.view.plots

    monkeypatch.setattr(pincal.view.plots, "write_result_plots", lambda result, folder: [])


def test_mutated_measurement_files(valid, tmp_path, capfd, no_plots):
    """N_CSV_CASES seeded mutations of a CSV through `pincal calibrate`: exit 0 or 2, nothing else."""
    data, _ = valid
    text = data.read_text()
    rng = np.random.default_rng(2024)
    codes = []
    for case in range(N_CSV_CASES):
        path = tmp_path / f"m{case}.csv"
        path.write_bytes(mutate_csv(text, rng))
        out = tmp_path / f"out{case}"
        run_case(["calibrate", "--data", str(path), "--out", str(out), "--method", "lm", "--quiet"], [path], capfd)
        codes.append(out.exists())
    assert 0 < sum(codes) < len(codes)  # the mutations both pass and fail the checks


def test_mutated_reports(valid, tmp_path, capfd):
    """N_REPORT_CASES seeded mutations of report.json through `pincal export`: exit 0 or 2, nothing else."""
    _, folder = valid
    report = json.loads((folder / "report.json").read_text())
    rng = np.random.default_rng(7)
    for case in range(N_REPORT_CASES):
        path = tmp_path / f"report{case}.json"
        path.write_text(json.dumps(mutate_json(report, rng)))
        run_case(["export", str(path), "--out", str(tmp_path / f"e{case}.urdf")], [path], capfd)

"""Fuzzing the command line with seeded mutations of valid files and options (SIMULATED data).

Each case mutates a valid input (a measurement CSV for ``calibrate``; a ``report.json`` for
``export``, ``compensate`` and ``view``; the options of every command; a URDF for ``simulate``
and ``calibrate``) and runs the command in-process. Whatever the mutation, the command must exit
0 or 2 (2: one line), print no traceback and no Python warning, finish within a few seconds
(SIGALRM) and leave its inputs byte for byte unchanged. The plots are replaced by a stub to keep
the run to seconds (they are tested in ``test_plots.py``), and so is the view's server (the
scene is built, nothing is served); everything else (reading, fitting, checks, report, URDF
export, compensation) runs.
"""

from __future__ import annotations

import hashlib
import json
import re
import signal
from pathlib import Path

import numpy as np
import pytest

from pincal.cli import main

N_CSV_CASES = 250
N_REPORT_CASES = 60  # through export
N_REPORT_OTHER_CASES = 30  # through compensate and view, alternately
N_OPTION_CASES = 120
N_URDF_CASES = 80  # through simulate and calibrate, alternately
SECONDS_PER_CASE = 20
URDF = Path(__file__).parents[1] / "urdf" / "tx60.urdf"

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
    """A valid simulated campaign (20 poses), a result folder calibrated from it and targets `c.csv` beside."""
    folder = tmp_path_factory.mktemp("fuzz")
    data = folder / "valid.csv"
    assert main(["simulate", "--out", str(data), "--poses", "20", "--seed", "7", "--quiet"]) == 0
    assert main(["calibrate", "--data", str(data), "--out", str(folder / "R"), "--method", "lm", "--quiet"]) == 0
    assert main(["select-poses", "--k", "5", "--n-candidates", "20", "--out", str(folder / "c.csv")]) == 0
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
    assert "Traceback" not in err and "Warning:" not in err, (argv, err)  # no traceback, no Python warning
    if code == 2:
        assert len(err.strip().splitlines()) == 1, (argv, err)
    assert [digest(p) for p in inputs] == before, argv
    return code


@pytest.fixture
def no_plots(monkeypatch):
    import pincal.cli.view
    import pincal.view.plots

    monkeypatch.setattr(pincal.view.plots, "write_result_plots", lambda result, folder: [])
    monkeypatch.setattr(pincal.cli.view, "serve", lambda scene, urdf, **kwargs: 0)  # the scene is built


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


def test_mutated_reports(valid, tmp_path, capfd, no_plots):
    """Seeded mutations of report.json through `pincal export`, `compensate` and `view`: exit 0 or 2, nothing else."""
    data, folder = valid
    report = json.loads((folder / "report.json").read_text())
    targets = folder.parent / "c.csv"
    rng = np.random.default_rng(7)
    for case in range(N_REPORT_CASES + N_REPORT_OTHER_CASES):
        path = tmp_path / f"report{case}.json"
        path.write_text(json.dumps(mutate_json(report, rng)))
        if case < N_REPORT_CASES:
            argv = ["export", str(path), "--out", str(tmp_path / f"e{case}.urdf")]
        elif case % 2:
            argv = ["compensate", str(path), "--targets", str(targets), "--out", str(tmp_path / f"c{case}.csv")]
        else:  # view: the rows are the folder's; give them, as a report alone has none beside it
            argv = ["view", str(path), "--data", str(data), "--duration", "0"]
        run_case(argv, [path, targets, data], capfd)


# ---------------------------------------------------------------------- options
#: Option values a careless or hostile user might type.
OPTION_TOKENS = [
    "", "nan", "inf", "-inf", "-1", "0", "1", "3.5", "1e300", "-1e300", "1e-300", "abc", "99999999999", "9" * 30,
    ",", ",,,", "1,1", "1e-300,1e-300", "0,0", "auto", "none", "on", "joint_2", "J9", "-", "--", "1_0", "０",
    "/dev/null", "/nonexistent", ".", "..", "O", "O2", "D", "C", "R", "U",
]  # fmt: skip

#: Per command: a valid (fast) command line, and per option its number of values and valid values.
OPTIONS = {
    "calibrate": (
        ["calibrate", "--data", "D", "--out", "O", "--method", "lm", "--quiet"],
        {"--prior": (1, ["auto", "none", "1,1", "0.3,0.3"]), "--tool-point": (3, ["0", "10", "-5"]),
         "--compliance": (1, ["none", "auto", "joint_2,joint_3", "on"]), "--payload-kg": (1, ["0", "2.5"]),
         "--payload-com": (3, ["0", "10"]), "--split": (1, ["12", "15"]), "--seed": (1, ["0", "5"]),
         "--frame": (1, ["base", "tracker"]), "--outliers": (1, ["reject"]),
         "--error-model": (1, ["auto", "poe42", "revolute"]), "--validation": (1, ["D"]),
         "--tool-frame": (1, ["flange"]), "--base-frame": (1, ["shoulder"]), "--data": (1, ["D"]),
         "--out": (1, ["O"]), "--urdf": (1, ["U"]), "--method": (1, ["lm"])},
    ),
    "simulate": (
        ["simulate", "--out", "O", "--poses", "20", "--quiet"],
        {"--poses": (1, ["5", "30"]), "--seed": (1, ["0", "5"]), "--truth": (1, ["table2", "random"]),
         "--error-mm": (1, ["0", "2"]), "--error-mrad": (1, ["0", "2"]), "--noise-mm": (1, ["0", "0.05"]),
         "--noise-deg": (1, ["0", "0.01"]), "--outliers": (1, ["0", "2"]), "--z-min": (1, ["-300", "100"]),
         "--box": (6, ["-1000", "1000"]), "--tool-frame": (1, ["flange"]), "--configurations": (1, ["C"]),
         "--position-only": (0, []), "--out": (1, ["O"])},
    ),
    "select-poses": (
        ["select-poses", "--k", "3", "--n-candidates", "30", "--out", "O"],
        {"--k": (1, ["2", "4"]), "--n-candidates": (1, ["20", "40"]), "--seed": (1, ["0", "5"]),
         "--index": (1, ["O1", "O4"]), "--error-model": (1, ["poe42", "revolute"]), "--z-min": (1, ["-300", "100"]),
         "--box": (6, ["-1000", "1000"]), "--candidates": (1, ["C"]), "--position-only": (0, []),
         "--out": (1, ["O"])},
    ),
    "export": (
        ["export", "R", "--out", "O"],
        {"--urdf-in": (1, ["U"]), "--sidecar": (1, ["O2"]), "--out": (1, ["O"]), "--force": (0, [])},
    ),
    "compensate": (
        ["compensate", "R", "--targets", "C", "--out", "O"],
        {"--joint-unit": (1, ["deg", "rad"]), "--max-joint-change": (1, ["5", "0.1"]), "--targets": (1, ["C"]),
         "--out": (1, ["O"]), "--force": (0, [])},
    ),
    "view": (
        ["view", "R", "--duration", "0"],
        {"--pose": (1, ["1", "3"]), "--factor": (1, ["10"]), "--calibrated-factor": (1, ["100"]),
         "--port": (1, ["8000"]), "--data": (1, ["D"]), "--package-dir": (1, ["R"])},
    ),
}  # fmt: skip


def mutate_options(rng: np.random.Generator) -> list[str]:
    """A valid command line with one to three options added or replaced, each value valid or hostile."""
    command = list(OPTIONS)[rng.integers(len(OPTIONS))]
    argv, options = OPTIONS[command]
    argv = list(argv)
    for _ in range(rng.integers(1, 4)):
        option = list(options)[rng.integers(len(options))]
        n, good = options[option]
        values = [str(rng.choice(good if good and rng.random() < 0.6 else OPTION_TOKENS)) for _ in range(n)]
        if option in argv:  # replace the valid value(s)
            at = argv.index(option)
            argv[at + 1 : at + 1 + n] = values
        else:
            argv += [option, *values]
    if rng.random() < 0.1:  # a stray positional argument or an unknown option
        argv.insert(int(rng.integers(1, len(argv) + 1)), str(rng.choice(["extra", "--unknown", "-x"])))
    return argv


def test_mutated_options(valid, tmp_path, capfd, no_plots, monkeypatch):
    """N_OPTION_CASES seeded hostile option values of every command: exit 0 or 2 in one line, inputs unchanged."""
    monkeypatch.chdir(tmp_path)  # a token taken as a file name (`--out abc`) is written here
    data, folder = valid
    inputs = {"D": data, "C": folder.parent / "c.csv", "R": folder, "U": URDF}
    rng = np.random.default_rng(11)
    codes = []
    for case in range(N_OPTION_CASES):
        out = tmp_path / f"o{case}"
        subst = {**{k: str(v) for k, v in inputs.items()}, "O": str(out), "O2": f"{out}.json"}
        argv = [subst.get(a, a) for a in mutate_options(rng)]
        codes.append(run_case(argv, [data, inputs["C"], folder / "report.json", URDF], capfd))
    assert 0 < codes.count(0) < len(codes)  # the mutations both pass and fail the checks


# ---------------------------------------------------------------------- URDFs
#: Replacements for a number in a URDF attribute.
URDF_NUMBERS = ["nan", "inf", "-inf", "1e308", "-1e308", "1e-308", "", "abc", "0", "-0", "1e6", "1e7", "3 4", "1,5"]
URDF_TYPES = ["continuous", "prismatic", "fixed", "floating", "planar", "revolute", "spherical", "x", ""]
URDF_AXES = ["0 0 0", "1 1 1", "nan 0 1", "1e308 0 0", "0 0", "1e-300 0 0"]
URDF_ELEMENTS = ["limit", "axis", "origin", "parent", "child", "inertial", "mass", "inertia", "visual", "geometry"]
URDF_ATTRIBUTES = r'\b(xyz|rpy|lower|upper|value|effort|velocity|ixx|iyy|izz|radius|length|size)="([^"]*)"'


def mutate_urdf(text: str, rng: np.random.Generator) -> bytes:
    """One or two random mutations of a URDF: numbers, joint types, elements, names, a DTD, axes, bytes."""
    for _ in range(rng.integers(1, 3)):
        kind = rng.integers(0, 9)
        if kind <= 1:  # a number of an attribute replaced
            spans = [m.span(2) for m in re.finditer(URDF_ATTRIBUTES, text)]
            a, b = spans[rng.integers(len(spans))]
            values = text[a:b].split() or [""]
            values[rng.integers(len(values))] = str(rng.choice(URDF_NUMBERS))
            text = text[:a] + " ".join(values) + text[b:]
        elif kind == 2:  # a joint's type changed
            spans = [m.span(1) for m in re.finditer(r'<joint[^>]*type="([^"]*)"', text)]
            a, b = spans[rng.integers(len(spans))]
            text = text[:a] + str(rng.choice(URDF_TYPES)) + text[b:]
        elif kind == 3:  # an element removed
            tag = str(rng.choice(URDF_ELEMENTS))
            found = list(re.finditer(rf"<{tag}\b[^>]*/>|<{tag}\b.*?</{tag}>", text, re.S))
            if found:
                m = found[rng.integers(len(found))]
                text = text[: m.start()] + text[m.end() :]
        elif kind == 4:  # a joint removed or duplicated
            found = list(re.finditer(r"<joint\b.*?</joint>", text, re.S))
            m = found[rng.integers(len(found))]
            text = text[: m.start()] + (m.group() * 2 if rng.random() < 0.5 else "") + text[m.end() :]
        elif kind == 5:  # a name: another's (duplicates, cycles), empty, an entity, a space, non-ASCII
            spans = [m.span(2) for m in re.finditer(r'<(joint|link|parent|child)\b[^>]*?(?:name|link)="([^"]*)"', text)]
            names = [text[a:b] for a, b in spans]
            a, b = spans[rng.integers(len(spans))]
            text = text[:a] + str(rng.choice([*names, "", "&e;", "a b", "ü"])) + text[b:]
        elif kind == 6:  # a DTD declaring an entity
            text = text.replace("<robot", '<!DOCTYPE robot [<!ENTITY e "0.1">]>\n<robot', 1)
        elif kind == 7:  # an axis
            spans = [m.span(1) for m in re.finditer(r'<axis xyz="([^"]*)"', text)]
            a, b = spans[rng.integers(len(spans))]
            text = text[:a] + str(rng.choice(URDF_AXES)) + text[b:]
        else:  # raw bytes: a flip, a truncation or an insertion
            data = bytearray(text.encode("utf-8"))
            at = int(rng.integers(len(data)))
            choice = rng.integers(3)
            if choice == 0:
                data[at] = int(rng.integers(256))
            elif choice == 1:
                del data[at:]
            else:
                data[at:at] = bytes(rng.integers(0, 256, size=int(rng.integers(1, 8))).astype(np.uint8))
            return bytes(data)
    return text.encode("utf-8")


def test_mutated_urdfs(valid, tmp_path, capfd, no_plots):
    """N_URDF_CASES seeded mutations of the TX60 URDF through `simulate` and `calibrate`: exit 0 or 2, nothing else."""
    data, _ = valid
    text = URDF.read_text()
    rng = np.random.default_rng(5)
    codes = []
    for case in range(N_URDF_CASES):
        path = tmp_path / f"u{case}.urdf"
        path.write_bytes(mutate_urdf(text, rng))
        robot = ["--urdf", str(path), "--tool-frame", "flange", "--base-frame", "shoulder"]
        if case % 2:
            argv = ["simulate", *robot, "--poses", "20", "--out", str(tmp_path / f"s{case}.csv"), "--quiet"]
        else:
            argv = ["calibrate", *robot, "--data", str(data), "--out", str(tmp_path / f"k{case}"), "--method", "lm"]
            argv.append("--quiet")
        codes.append(run_case(argv, [path, data], capfd))
    assert 0 < codes.count(0) < len(codes)

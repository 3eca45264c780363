"""What --force may replace (one guard for every command), and several files written as one unit (SIMULATED data)."""

from __future__ import annotations

import json
import os
import shutil
import socket
import stat
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from pincal.cli import main
from pincal.exceptions import InputError
from pincal.files import check_output_file, complete_interrupted_writes, write_files_atomically, write_json_atomic
from pincal.measurements.measurement_files import read_measurements, write_measurements

URDF = Path(__file__).parents[1] / "urdf" / "tx60.urdf"


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    """A folder with a simulated campaign `d.csv`, a result folder `R` of it, targets `c.csv` and `r.urdf`."""
    root = tmp_path_factory.mktemp("guard")
    data = root / "d.csv"
    assert main(["simulate", "--out", str(data), "--poses", "20", "--seed", "3", "--quiet"]) == 0
    assert main(["calibrate", "--data", str(data), "--out", str(root / "R"), "--method", "lm", "--quiet"]) == 0
    argv = ["select-poses", "--k", "8", "--n-candidates", "40", "--out", str(root / "c.csv")]
    assert main(argv) == 0
    shutil.copyfile(URDF, root / "r.urdf")
    return root


def exits_2_in_one_line(argv: list[str], capfd, *expected: str) -> None:
    assert main(argv) == 2
    err = capfd.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err, err
    for text in expected:
        assert text in err, err


def commands(root: Path, out: Path) -> dict[str, list[str]]:
    """Every command that writes a single file (and its --force), writing ``out``."""
    R, c, o = str(root / "R"), str(root / "c.csv"), str(out)
    return {
        "export": ["export", R, "--out", o, "--force"],
        "compensate": ["compensate", R, "--targets", c, "--out", o, "--force"],
        "simulate": ["simulate", "--poses", "5", "--out", o, "--force", "--quiet"],
        "select-poses": ["select-poses", "--k", "3", "--n-candidates", "20", "--out", o, "--force"],
    }


def special_files(tmp_path: Path) -> dict[str, Path]:
    """A FIFO, a Unix socket and a symlink to the device /dev/null (no root needed)."""
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    sock = tmp_path / "sock"
    server = socket.socket(socket.AF_UNIX)
    server.bind(str(sock))
    server.close()  # the socket file stays
    device = tmp_path / "null"
    device.symlink_to("/dev/null")
    return {"FIFO": fifo, "socket": sock, "character device": device}


@pytest.mark.parametrize("command", ["export", "compensate", "simulate", "select-poses", "calibrate"])
def test_force_never_turns_a_fifo_socket_or_device_into_a_file(command, folder, tmp_path, capfd):
    """--force on a FIFO, a socket or a (symlinked) device: exit 2 naming what it is, the node unchanged."""
    for kind, path in special_files(tmp_path).items():
        if command == "calibrate":
            argv = ["calibrate", "--data", str(folder / "d.csv"), "--out", str(path), "--force", "--quiet"]
            exits_2_in_one_line(argv, capfd, "exists and is not a folder")
        else:
            exits_2_in_one_line(commands(folder, path)[command], capfd, f"is a {kind}, not a regular file")
        assert not stat.S_ISREG(os.stat(path).st_mode)
    assert stat.S_ISCHR(os.stat("/dev/null").st_mode)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["fifo", "null", "sock"]  # no sidecar, no temporary file


def test_every_writer_refuses_a_fifo_at_its_rename(campaign_set, tmp_path):
    """The library writers (measurements, JSON, several files) check the destination again before the rename."""
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    with pytest.raises(InputError, match="is a FIFO"):
        write_measurements(fifo, campaign_set)
    with pytest.raises(InputError, match="is a FIFO"):
        write_json_atomic({"a": 1}, fifo)
    with pytest.raises(InputError, match="is a FIFO"):
        write_files_atomically({tmp_path / "x": b"x", fifo: b"y"})
    assert stat.S_ISFIFO(os.stat(fifo).st_mode) and sorted(p.name for p in tmp_path.iterdir()) == ["fifo"]


@pytest.fixture(scope="module")
def campaign_set(folder):
    """The module's campaign as a MeasurementSet."""
    from pincal.kinematics.poe import PoeModel
    from pincal.kinematics.robots import load_robot

    return read_measurements(folder / "d.csv", PoeModel.from_pinocchio(load_robot("tx60"), "flange", "shoulder"))


def test_a_symlink_to_a_regular_file_is_written_through(folder, tmp_path):
    """--out on a symlink replaces the file it names and keeps the link; a symlink loop is one line."""
    target = tmp_path / "target.csv"
    target.write_text("old\n")
    link = tmp_path / "link.csv"
    link.symlink_to(target)
    assert main(commands(folder, link)["simulate"]) == 0
    assert link.is_symlink() and target.read_text().startswith("# simulated data")
    (tmp_path / "a").symlink_to(tmp_path / "b")
    (tmp_path / "b").symlink_to(tmp_path / "a")
    with pytest.raises(InputError, match="a symlink loop"):
        check_output_file(tmp_path / "a", force=True)


@pytest.mark.parametrize(
    "argv",
    [
        ["simulate", "--configurations", "T/c.csv", "--out", "T/c.csv", "--force", "--quiet"],
        ["simulate", "--urdf", "T/r.urdf", "--tool-frame", "flange", "--out", "T/r.urdf", "--force", "--quiet"],
        ["simulate", "--configurations", "T/c.csv", "--out", "T/hard.csv", "--force", "--quiet"],
        ["simulate", "--configurations", "T/c.csv", "--out", "T/soft.csv", "--force", "--quiet"],
        ["select-poses", "--urdf", "T/r.urdf", "--tool-frame", "flange", "--k", "3", "--out", "T/r.urdf", "--force"],
    ],
    ids=["configurations", "urdf", "hard-link-to-configurations", "symlink-to-configurations", "select-poses-urdf"],
)
def test_simulate_and_select_poses_never_replace_their_inputs(argv, folder, tmp_path, capfd):
    """The configurations or URDF a command reads, or another name of it (hard link, symlink): exit 2, unchanged."""
    for name in ("c.csv", "r.urdf"):
        shutil.copyfile(folder / name, tmp_path / name)
    os.link(tmp_path / "c.csv", tmp_path / "hard.csv")
    (tmp_path / "soft.csv").symlink_to(tmp_path / "c.csv")
    before = {p.name: p.read_bytes() for p in tmp_path.iterdir()}
    exits_2_in_one_line([a.replace("T/", f"{tmp_path}/") for a in argv], capfd, "would replace the input")
    assert {p.name: p.read_bytes() for p in tmp_path.iterdir()} == before


@pytest.mark.parametrize("recorded", ["inputs", "identification_source only"])
@pytest.mark.parametrize("command", ["export", "compensate"])
def test_export_and_compensate_never_replace_the_data_a_report_names(command, recorded, folder, tmp_path, capfd):
    """--out on the measurement file report.json records (or a hard link to it): exit 2, the data unchanged."""
    result = tmp_path / "R"
    shutil.copytree(folder / "R", result)
    report = json.loads((result / "report.json").read_text())
    assert report["inputs"] == [str(folder / "d.csv")]
    if recorded != "inputs":  # a report written before the inputs were recorded
        del report["inputs"]
        (result / "report.json").write_text(json.dumps(report))
    os.link(folder / "d.csv", tmp_path / "hard.csv")
    before = (folder / "d.csv").read_bytes()
    for out in (folder / "d.csv", tmp_path / "hard.csv"):
        argv = commands(folder, out)[command]
        argv[1] = str(result)
        exits_2_in_one_line(argv, capfd, "would replace the input", "named by")
    assert (folder / "d.csv").read_bytes() == before


def test_force_replaces_a_regular_file(folder, tmp_path):
    """The guard still lets --force replace an ordinary file that is no input (and refuses it without --force)."""
    out = tmp_path / "x.csv"
    out.write_text("old\n")
    with pytest.raises(InputError, match="exists; use --force"):
        check_output_file(out, inputs=(folder / "R",))
    assert check_output_file(out, force=True, inputs=(folder / "R",)) == out


# ---------------------------------------------------------------------- several files as one unit
KILLER = textwrap.dedent(
    """
    import importlib, os, sys
    module, attr, nth, when, code = sys.argv[1], sys.argv[2], int(sys.argv[3]), sys.argv[4], sys.argv[5]
    owner = importlib.import_module(module)
    real, calls = getattr(owner, attr), [0]

    def dying(*args, **kwargs):  # the process dies (as under SIGKILL: no cleanup) at the nth call
        calls[0] += 1
        if calls[0] == nth and when == "before":
            os._exit(9)
        value = real(*args, **kwargs)
        if calls[0] == nth:
            os._exit(9)
        return value

    setattr(owner, attr, dying)
    exec(code)
    """
)


def killed(module: str, attr: str, nth: int, when: str, code: str) -> int:
    """Run ``code`` in a new process that dies at the ``nth`` call of ``module.attr`` (before or after it)."""
    return subprocess.run([sys.executable, "-c", KILLER, module, attr, str(nth), when, code], timeout=120).returncode


PAIR = "from pathlib import Path; from pincal.files import write_files_atomically as w; w({{Path({a!r}): b'new a', Path({b!r}): b'new b'}})"  # noqa: E501


@pytest.mark.parametrize("when", ["before", "after"])
@pytest.mark.parametrize("nth", [1, 2, 3, 4])
def test_a_pair_killed_at_any_rename_is_the_old_or_the_new_pair(nth, when, tmp_path):
    """A kill before or after each of the 4 renames (2 journals, 2 files): the next run finds one whole pair."""
    a, b = tmp_path / "a.urdf", tmp_path / "sub" / "a.calibration.json"
    b.parent.mkdir()
    a.write_bytes(b"old a")
    b.write_bytes(b"old b")
    assert killed("os", "replace", nth, when, PAIR.format(a=str(a), b=str(b))) == 9
    complete_interrupted_writes(a)
    complete_interrupted_writes(b)
    pair = (a.read_bytes(), b.read_bytes())
    assert pair in ((b"old a", b"old b"), (b"new a", b"new b")), pair
    if nth >= 3 and (nth, when) != (3, "before"):  # the journals were whole: the renames were completed
        assert pair == (b"new a", b"new b")
    assert sorted(p.name for p in tmp_path.rglob("*")) == sorted(["a.urdf", "sub", "a.calibration.json"])


def test_an_export_killed_between_urdf_and_sidecar_loads_as_the_new_pair(folder, tmp_path):
    """`pincal export` killed after the URDF's rename, before the sidecar's: load_calibrated finishes the pair."""
    import pincal

    out = tmp_path / "pair.urdf"
    assert main(["export", str(folder / "R"), "--out", str(out)]) == 0
    old = out.read_bytes()
    other = tmp_path / "other"
    assert main(["calibrate", "--data", str(folder / "d.csv"), "--out", str(other), "--method", "lm", "--quiet",
                 "--error-model", "revolute"]) == 0  # fmt: skip
    code = f"from pincal.cli import main; main(['export', {str(other)!r}, '--out', {str(out)!r}, '--force'])"
    assert killed("os", "replace", 3, "after", code) == 9  # journals (2), the URDF (3): the sidecar is still old
    assert out.read_bytes() != old
    model = pincal.load_calibrated(out)  # the sidecar of the new URDF, not a refusal
    assert model.n_joints == 6 and not list(tmp_path.glob(".*"))


def test_compensate_never_replaces_the_nominal_urdf_of_a_named_robot(folder, tmp_path, capfd, monkeypatch):
    """A report naming a robot ('tx60') protects that robot's URDF file from compensate's --out --force."""
    import pincal.kinematics.robots

    urdf = tmp_path / "tx60.urdf"  # stands for the packaged file, which a failing test must not touch
    shutil.copyfile(URDF, urdf)
    monkeypatch.setattr(pincal.kinematics.robots, "robot_urdf_path", lambda name: urdf)
    before = urdf.read_bytes()
    exits_2_in_one_line(commands(folder, urdf)["compensate"], capfd, "would replace the input")
    assert urdf.read_bytes() == before

"""No file lost: output folders reserved, never replacing what was not there, inputs safe from --force, Ctrl-C."""

from __future__ import annotations

import hashlib
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from pincal.cli import main
from pincal.exceptions import InputError
from pincal.files import INTERRUPTED
from pincal.output import folders as output


def tree_digest(folder: Path) -> dict[str, str]:
    """Name -> sha256 of every file under ``folder``."""
    return {
        str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(folder.rglob("*"))
        if p.is_file()
    }


def leftovers(parent: Path) -> list[str]:
    """Temporary folders and lock files pincal left in ``parent``."""
    return sorted(p.name for p in parent.iterdir() if p.name.endswith((".tmp", ".old", ".lock")))


@pytest.fixture(scope="module")
def campaign(tmp_path_factory):
    """A small simulated TX60 campaign written by `pincal simulate`."""
    path = tmp_path_factory.mktemp("sim") / "campaign.csv"
    assert main(["simulate", "tx60", "--out", str(path), "--poses", "30", "--seed", "4", "--quiet"]) == 0
    return path


def calibrate_argv(data: Path, out: Path, *extra: str) -> list[str]:
    return ["calibrate", "--data", str(data), "--out", str(out), "--method", "lm", "--quiet", *extra]


def test_a_folder_created_at_out_during_the_run_is_not_replaced(tmp_path):
    """An (empty) folder that appears at the destination while the run works is kept; the run fails."""
    out = tmp_path / "out"
    with pytest.raises(InputError, match="changed during the run"):
        with output.output_folder(out) as tmp:
            (tmp / "report.json").write_text("{}")
            out.mkdir()  # another program, or the user, creates it meanwhile
    assert out.is_dir() and list(out.iterdir()) == []
    assert leftovers(tmp_path) == []


def test_a_result_folder_changed_during_the_run_is_not_replaced(tmp_path):
    """With --force, a result folder that gains a file during the run is left as it is."""
    out = tmp_path / "out"
    out.mkdir()
    (out / "report.json").write_text("{}")
    with pytest.raises(InputError, match="changed during the run"):
        with output.output_folder(out, force=True) as tmp:
            (tmp / "report.json").write_text('{"new": 1}')
            (out / "notes.txt").write_text("mine")
    assert (out / "notes.txt").read_text() == "mine" and (out / "report.json").read_text() == "{}"
    assert leftovers(tmp_path) == []


def test_an_unchanged_result_folder_is_replaced_with_force(tmp_path):
    """The ordinary --force case still works, and leaves no lock or temporary folder."""
    out = tmp_path / "out"
    out.mkdir()
    (out / "report.json").write_text("{}")
    with output.output_folder(out, force=True) as tmp:
        (tmp / "report.json").write_text('{"new": 1}')
    assert (out / "report.json").read_text() == '{"new": 1}' and leftovers(tmp_path) == []


HOLDER = textwrap.dedent(
    """
    import sys, time
    from pincal.output.folders import check_output_folder
    check_output_folder(sys.argv[1])
    print("held", flush=True)
    time.sleep(60)
    """
)


def test_a_second_run_on_the_same_out_is_refused(campaign, tmp_path, capsys):
    """While another process holds --out, a run on it exits 2 naming that process; afterwards it works."""
    out = tmp_path / "out"
    holder = subprocess.Popen([sys.executable, "-c", HOLDER, str(out)], stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout is not None and holder.stdout.readline().strip() == "held"
        assert main(calibrate_argv(campaign, out)) == 2
        err = capsys.readouterr().err
        assert f"another pincal run (pid {holder.pid})" in err and len(err.strip().splitlines()) == 1
        assert not out.exists()
    finally:
        holder.kill()
        holder.wait()
    assert main(calibrate_argv(campaign, out)) == 0  # the lock died with its process
    assert (out / "report.json").is_file() and leftovers(tmp_path) == []


def dead_pid() -> int:
    """The pid of a process that has exited."""
    child = subprocess.Popen([sys.executable, "-c", "pass"])
    child.wait()
    return child.pid


def test_temporary_folders_of_dead_runs_are_cleaned(campaign, tmp_path):
    """A killed run's .tmp folder is removed; its .old folder's previous result is put back first."""
    out = tmp_path / "out"
    pid = dead_pid()
    stale = tmp_path / f".out.{pid}.abc123.tmp"
    stale.mkdir()
    (stale / "report.json").write_text("{}")
    moved = tmp_path / f".out.{pid}.def456.old"
    (moved / "out").mkdir(parents=True)
    (moved / "out" / "report.json").write_text('{"previous": 1}')
    assert main(calibrate_argv(campaign, out, "--force")) == 0
    assert not stale.exists() and not moved.exists() and leftovers(tmp_path) == []
    assert "previous" not in (out / "report.json").read_text()  # put back, then replaced with --force


def test_out_holding_the_current_folder_is_refused(campaign, tmp_path, monkeypatch, capsys):
    """`--out .` (or a parent) inside a result folder exits 2 and leaves no .old folder."""
    result = tmp_path / "result"
    assert main(calibrate_argv(campaign, result)) == 0
    before = tree_digest(result)
    monkeypatch.chdir(result)
    for out in (".", ".."):
        assert main(calibrate_argv(campaign, Path(out), "--force")) == 2
        assert "is the current folder or holds it" in capsys.readouterr().err
    assert tree_digest(result) == before and leftovers(tmp_path) == []


@pytest.fixture(scope="module")
def result_folder(campaign, tmp_path_factory):
    """A result folder of the small campaign."""
    out = tmp_path_factory.mktemp("result") / "R"
    assert main(calibrate_argv(campaign, out)) == 0
    return out


@pytest.mark.parametrize(
    "argv",
    [
        ["export", "R", "--out", "T/x.urdf", "--sidecar", "R/report.json", "--force"],
        ["export", "R", "--out", "R/calibrated.urdf", "--force"],
        ["export", "R", "--out", "T/x.urdf", "--urdf-in", "T/in.urdf", "--sidecar", "T/in.urdf", "--force"],
        ["compensate", "R", "--targets", "T/c.csv", "--out", "R/report.json", "--force"],
        ["compensate", "R", "--targets", "T/c.csv", "--out", "T/c.csv", "--force"],
        ["select-poses", "--candidates", "T/c.csv", "--k", "3", "--out", "T/c.csv", "--force"],
        ["simulate", "--out", "R/identification.csv", "--force", "--quiet"],
    ],
    ids=["sidecar-over-report", "urdf-over-result", "sidecar-over-urdf-in", "compensate-over-report",
         "compensate-over-targets", "select-over-candidates", "simulate-over-result"],
)  # fmt: skip
def test_force_never_overwrites_an_input(argv, result_folder, campaign, tmp_path, capsys):
    """--force never replaces the command's inputs or the files of a result folder: exit 2, one line."""
    shutil.copyfile(campaign, tmp_path / "joints.csv")
    lines = [line for line in campaign.read_text().splitlines() if not line.startswith("#")]
    header = lines[0].split(",")[:6]
    (tmp_path / "c.csv").write_text("\n".join(",".join(row.split(",")[:6]) for row in [",".join(header), *lines[1:]]))
    shutil.copyfile(Path(__file__).parents[1] / "urdf" / "tx60.urdf", tmp_path / "in.urdf")
    before = tree_digest(result_folder), tree_digest(tmp_path)
    subst = {"R": str(result_folder), "T": str(tmp_path)}
    argv = [subst.get(a, a) for a in argv]
    argv = [a.replace("R/", f"{result_folder}/").replace("T/", f"{tmp_path}/") for a in argv]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err, err
    assert (tree_digest(result_folder), tree_digest(tmp_path)) == before


def test_an_interrupt_swallowed_by_a_dependency_still_leaves_the_result(campaign, tmp_path, monkeypatch, capsys):
    """Ctrl-C that a dependency caught (flag set, no exception): exit 130, the --force'd folder unchanged."""
    out = tmp_path / "out"
    assert main(calibrate_argv(campaign, out)) == 0
    before = tree_digest(out)
    import pincal.view.plots

    original = pincal.view.plots.write_result_plots

    def swallowing(*args, **kwargs):
        INTERRUPTED.set()  # what the SIGINT handler does before a dependency swallows KeyboardInterrupt
        return original(*args, **kwargs)

    monkeypatch.setattr(pincal.view.plots, "write_result_plots", swallowing)
    assert main(calibrate_argv(campaign, out, "--force")) == 130
    assert capsys.readouterr().err.strip().endswith("interrupted")
    assert tree_digest(out) == before and leftovers(tmp_path) == []


def test_ctrl_c_early_is_one_line_and_exit_130(monkeypatch, capsys):
    """A KeyboardInterrupt while the parser loads the commands: exit 130 and one line, no traceback."""
    import pincal.cli

    def interrupted():
        raise KeyboardInterrupt

    monkeypatch.setattr(pincal.cli, "build_parser", interrupted)
    assert main(["demo"]) == 130
    assert capsys.readouterr().err.strip().splitlines() == ["pincal COMMAND: interrupted"]


@pytest.mark.parametrize("renameat2", [True, False], ids=["renameat2", "fallback"])
def test_rename_no_replace_never_replaces_an_empty_folder(tmp_path, monkeypatch, renameat2):
    """rename_no_replace onto an existing empty folder raises FileExistsError and moves nothing (os.rename would)."""
    import pincal.output.folders as folders

    if not renameat2:  # where the C library lacks renameat2: the check-then-rename fallback
        monkeypatch.setattr(folders, "_renameat2", lambda: None)
    elif folders._renameat2() is None:
        pytest.skip("no renameat2 in this C library")
    (tmp_path / "a").mkdir()
    (tmp_path / "a" / "result.txt").write_text("new")
    (tmp_path / "b").mkdir()
    with pytest.raises(FileExistsError):
        output.rename_no_replace(tmp_path / "a", tmp_path / "b")
    assert (tmp_path / "a" / "result.txt").read_text() == "new" and list((tmp_path / "b").iterdir()) == []
    output.rename_no_replace(tmp_path / "a", tmp_path / "c")  # a free name: moved
    assert (tmp_path / "c" / "result.txt").read_text() == "new" and not (tmp_path / "a").exists()


# ---------------------------------------------------------------------- killed at any rename
SWAP = textwrap.dedent(
    """
    import importlib, os, sys
    from pathlib import Path
    import pincal.output.folders as folders

    out, attr, nth, when, atomic = Path(sys.argv[1]), sys.argv[2], int(sys.argv[3]), sys.argv[4], sys.argv[5]
    if atomic == "no":
        folders.exchange = lambda a, b: False  # a system without renameat2(RENAME_EXCHANGE)
    owner = os if attr == "rename" else folders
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
    with folders.output_folder(out, force=True) as tmp:
        (tmp / "report.json").write_text("new")
    """
)


@pytest.mark.parametrize(
    ("atomic", "attr", "when"),
    [
        ("yes", "exchange", "before"),
        ("yes", "exchange", "after"),
        ("no", "rename", "before"),
        ("no", "rename", "after"),  # the old folder moved aside, the new one not yet in place
        ("no", "rename_no_replace", "after"),
    ],
)
def test_a_swap_killed_at_any_rename_leaves_the_old_or_the_new_result(atomic, attr, when, tmp_path):
    """A kill at each rename of the swap: the next run finds the old or new result (never none) and needs --force."""
    out = tmp_path / "out"
    out.mkdir()
    (out / "report.json").write_text("old")
    run = [sys.executable, "-c", SWAP, str(out), attr, "1", when, atomic]
    assert subprocess.run(run, timeout=60).returncode == 9
    with pytest.raises(InputError, match="the output folder exists; use --force"):
        output.check_output_folder(out)  # puts back a previous result moved aside, then refuses it
    assert (out / "report.json").read_text() == ("new" if (attr, when) in ATOMIC_DONE else "old")
    assert leftovers(tmp_path) == []
    with output.output_folder(out, force=True) as tmp:
        (tmp / "report.json").write_text("next")
    assert (out / "report.json").read_text() == "next" and leftovers(tmp_path) == []


#: Kills after which the new result was in place.
ATOMIC_DONE = {("exchange", "after"), ("rename_no_replace", "after")}


def test_a_reader_puts_back_a_result_a_killed_run_moved_aside(result_folder, tmp_path):
    """load_calibration (export, compensate, view) finds the previous result, not "no such report file"."""
    from pincal.output.result_files import load_calibration

    out = tmp_path / "R"
    shutil.copytree(result_folder, out)
    run = [sys.executable, "-c", SWAP, str(out), "rename", "1", "after", "no"]
    assert subprocess.run(run, timeout=60).returncode == 9
    assert not out.exists()
    assert load_calibration(out).report["files"] and (out / "report.json").is_file()

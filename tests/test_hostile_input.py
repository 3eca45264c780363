"""Hostile options, reports and URDFs, runaway sizes, noise on stderr: one line and exit 2 (SIMULATED data)."""

from __future__ import annotations

import json
import shutil
import warnings
from pathlib import Path

import pytest

import pincal
from pincal.cli import main
from pincal.exceptions import InputError
from pincal.identification.prior import Prior
from pincal.kinematics.compliance import ComplianceSettings
from pincal.limits import LIMITS, ROWS

URDF = Path(__file__).parents[1] / "urdf" / "tx60.urdf"


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    """A simulated campaign `d.csv`, its result folder `R`, a configurations file `c.csv` and a 6-joint `chain.urdf`."""
    root = tmp_path_factory.mktemp("hostile")
    assert main(["simulate", "--out", str(root / "d.csv"), "--poses", "20", "--seed", "3", "--quiet"]) == 0
    argv = ["calibrate", "--data", str(root / "d.csv"), "--out", str(root / "R"), "--method", "lm", "--quiet"]
    assert main(argv) == 0
    assert main(["select-poses", "--k", "6", "--n-candidates", "30", "--out", str(root / "c.csv")]) == 0
    (root / "chain.urdf").write_text(chain_urdf(6))
    return root


def chain_urdf(n: int, joint: str = "j1", lower: str = "-2", origin: str = "0 0 0.1", mass: str = "1") -> str:
    """A URDF of n revolute joints (alternating z and y axes), a tool link on a fixed joint; the first joint edited."""
    lines = ['<?xml version="1.0"?>', '<robot name="chain">', '<link name="base"/>']
    for k in range(1, n + 1):
        first = k == 1
        inertia = 'ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"'
        lines.append(
            f'<link name="l{k}"><inertial><mass value="{mass if first else 1}"/><inertia {inertia}/></inertial></link>'
        )  # noqa: E501
        lines.append(
            f'<joint name="{joint if first else f"j{k}"}" type="revolute"><parent link="{"base" if first else f"l{k - 1}"}"/>'  # noqa: E501
            f'<child link="l{k}"/><origin xyz="{origin if first else "0 0 0.1"}"/><axis xyz="{"0 0 1" if k % 2 else "0 1 0"}"/>'  # noqa: E501
            f'<limit lower="{lower if first else -2}" upper="2" effort="1" velocity="1"/></joint>'
        )
    lines += ['<link name="tool"/>', f'<joint name="tool_joint" type="fixed"><parent link="l{n}"/><child link="tool"/>']
    lines += ['<origin xyz="0 0 0.1"/></joint>', "</robot>"]
    return "\n".join(lines)


def exits_2_in_one_line(argv: list[str], capfd, *expected: str) -> str:
    """`pincal ARGV` exits 2 with one line on stderr holding every expected text; returns the line."""
    code = main(argv)
    err = capfd.readouterr().err
    assert code == 2 and len(err.strip().splitlines()) == 1 and "Traceback" not in err, (code, err)
    for text in expected:
        assert text in err, err
    return err


# ---------------------------------------------------------------------- item 6: options
@pytest.mark.parametrize(
    ("extra", "expected"),
    [
        (["--prior", "1e-300,1e-300"], "the scales must lie from 1e-06 to 1e+06 mm"),
        (["--tool-point", "nan", "0", "0"], "argument --tool-point: nan: expected a number from -10000 to 10000 mm"),
        (["--tool-point", "1e300", "0", "0"], "argument --tool-point: 1e300"),
        (["--compliance", ",,,"], "--compliance ',,,': no joint named"),
        (["--compliance", ""], "--compliance '': no joint named"),
        (["--compliance", "--payload-kg", "1e300"], "argument --payload-kg: 1e300: expected a number from 0 to 10000"),
        (["--compliance", "--payload-com", "1e300", "0", "0"], "argument --payload-com: 1e300"),
    ],
    ids=["prior", "tool-point-nan", "tool-point-huge", "compliance-commas", "compliance-empty", "payload", "com"],
)
def test_calibrate_options_out_of_range_are_one_line(extra, expected, folder, tmp_path, capfd):
    """--prior 1e-300,1e-300, --tool-point nan/1e300, --compliance ',,,'/'', absurd payloads: exit 2, one line."""
    argv = ["calibrate", "--data", str(folder / "d.csv"), "--out", str(tmp_path / "X"), "--method", "lm", "--quiet"]
    exits_2_in_one_line([*argv, *extra], capfd, expected)
    assert not (tmp_path / "X").exists()


@pytest.mark.parametrize(
    ("argv", "expected"),
    [
        (["simulate", "--truth", "random", "--error-mm", "inf", "--out", "O"], "argument --error-mm: inf"),
        (["simulate", "--noise-deg", "nan", "--out", "O"], "argument --noise-deg: nan"),
        (["select-poses", "--k", "10", "--n-candidates", "5000000", "--out", "O"], "PINCAL_MAX_CANDIDATES"),
    ],
)
def test_simulate_and_select_poses_options_out_of_range_are_one_line(argv, expected, tmp_path, capfd):
    """--error-mm inf, --noise-deg nan, --n-candidates 5000000 (memory full before): exit 2 at once, one line."""
    exits_2_in_one_line([str(tmp_path / "o.csv") if a == "O" else a for a in argv], capfd, expected)
    assert not (tmp_path / "o.csv").exists()


def test_settings_refuse_values_outside_their_documented_range():
    """Prior, ComplianceSettings and calibrate(compliance=True) refuse at the boundary: InputError, not a crash."""
    for scales in ((1e-300, 1e-3), (1e-3, 1e-300), (11.0, 1e-3), (1e-3, 1e4), (float("nan"), 1e-3)):
        with pytest.raises(InputError, match="prior"):
            Prior(*scales)
    Prior(1e-9, 1e-9), Prior(10.0, 1e3)  # the ends of the range
    for bad in (
        {"joints": ()},
        {"joints": ("",)},
        {"payload_kg": 1e300},
        {"payload_kg": True},
        {"payload_com_m": (1e3, 0, 0)},
    ):  # noqa: E501
        with pytest.raises(InputError):
            ComplianceSettings(**bad)
    poe = pincal.PoeModel.from_pinocchio(pincal.load_robot("tx60"), "flange", "shoulder")
    data = pincal.measurements.simulation.simulate_campaign(poe, poe, n_poses=20, seed=1).measurements
    with pytest.raises(
        InputError, match="compliance: expected 'auto', None \\(rigid\\) or a ComplianceSettings, got bool"
    ):
        pincal.calibrate(poe, data, method="lm", compliance=True)


# ---------------------------------------------------------------------- item 6: files
def test_a_candidate_index_beyond_an_integer_is_one_line(folder, tmp_path, capfd):
    """A `candidate` of 99999999999999999999999999 in compensate's or select-poses' file: exit 2 naming the cell."""
    lines = (folder / "c.csv").read_text().splitlines()
    row = next(i for i, line in enumerate(lines) if not line.startswith("#")) + 1
    lines[row] = ",".join([*lines[row].split(",")[:-1], "9" * 26])
    bad = tmp_path / "c.csv"
    bad.write_text("\n".join(lines) + "\n")
    expected = (f"{bad}, line {row + 1}, column 'candidate'", "expected an integer index from 0 to 2**53 - 1")
    exits_2_in_one_line(
        ["compensate", str(folder / "R"), "--targets", str(bad), "--out", str(tmp_path / "o")], capfd, *expected
    )  # noqa: E501
    exits_2_in_one_line(
        ["select-poses", "--candidates", str(bad), "--k", "2", "--out", str(tmp_path / "o")], capfd, *expected
    )  # noqa: E501


@pytest.mark.parametrize("command", ["export", "view", "compensate"])
def test_a_report_parameter_of_1e308_is_one_line(command, folder, tmp_path, capfd):
    """parameters.values[0] = 1e308 given to export, view or compensate: exit 2 naming it (no NaN rows)."""
    result = tmp_path / "R"
    shutil.copytree(folder / "R", result)
    report = json.loads((result / "report.json").read_text())
    report["parameters"]["values"][0] = 1e308
    (result / "report.json").write_text(json.dumps(report))
    argv = {
        "export": ["export", str(result), "--out", str(tmp_path / "x.urdf")],
        "view": ["view", str(result), "--duration", "0"],
        "compensate": ["compensate", str(result), "--targets", str(folder / "c.csv"), "--out", str(tmp_path / "x.csv")],
    }[command]
    exits_2_in_one_line(argv, capfd, "parameters.values[0] = 1e+308", "beyond the 1000 m any calibration gives")
    assert not (tmp_path / "x.urdf").exists() and not (tmp_path / "x.csv").exists()


@pytest.mark.parametrize(
    ("edit", "expected"),
    [
        ({"joint": "&j;"}, "line 6: the XML entity &j; is not expanded by Pinocchio's parser"),
        ({"lower": "3"}, "joint 'j1': lower limit 3 above the upper limit 2"),
        ({"origin": "0 0 1e308"}, "joint 'j1': origin (0, 0, 1e+308) m is not finite or beyond 1e+06 m"),
        ({"mass": "1e308"}, "the link of joint 'j1': mass 1e+308 kg"),
    ],
    ids=["entity-joint-name", "lower-above-upper", "origin-1e308", "mass-1e308"],
)
@pytest.mark.parametrize("command", ["simulate", "calibrate"])
def test_hostile_urdfs_are_one_line_before_any_work(command, edit, expected, folder, tmp_path, capfd):
    """A joint named by an entity, lower > upper limits, an origin or mass of 1e308: exit 2, nothing written."""
    urdf = tmp_path / "r.urdf"
    urdf.write_text(chain_urdf(6, **edit).replace("<robot", '<!DOCTYPE robot [<!ENTITY j "j1">]>\n<robot'))
    robot = ["--urdf", str(urdf), "--tool-frame", "tool"]
    argv = {
        "simulate": ["simulate", *robot, "--out", str(tmp_path / "s.csv"), "--quiet"],
        "calibrate": ["calibrate", *robot, "--data", str(folder / "d.csv"), "--out", str(tmp_path / "X"), "--quiet",
                      "--no-limit-check"],
    }[command]  # fmt: skip
    exits_2_in_one_line(argv, capfd, f"{urdf}: ", expected)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.urdf"]


@pytest.mark.parametrize(
    ("old", "new", "expected"),
    [
        ('<mass value="1"/>', '<mass value="abc"/>', "not a URDF Pinocchio can read in full (urdfdom skipped: "),
        ('lower="-2"', 'lower="-1e308"', "joint 'j1': limits [-1e+308, 2] not within +-10000"),
        ('name="tool_joint"', 'name="tool"', "tool frame 'tool' names 2 frames (FIXED_JOINT, BODY)"),
        ('name="l3"', 'name="l\xff"', "not a URDF Pinocchio can read (not UTF-8 at byte"),
    ],
    ids=["half-parsed", "limit-1e308", "shared-frame-name", "not-utf8"],
)
def test_urdfs_the_fuzz_found_are_one_line(old, new, expected, tmp_path, capfd):
    """What the URDF fuzz found: half-parsed elements, limits of 1e308, a joint and a link of one name, bad UTF-8."""
    urdf = tmp_path / "r.urdf"
    text = chain_urdf(6).encode("latin-1")
    assert old.encode("latin-1") in text
    urdf.write_bytes(text.replace(old.encode("latin-1"), new.encode("latin-1"), 1))
    argv = ["simulate", "--urdf", str(urdf), "--tool-frame", "tool", "--out", str(tmp_path / "s.csv"), "--quiet"]
    exits_2_in_one_line(argv, capfd, expected)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.urdf"]


# ---------------------------------------------------------------------- item 7: sizes
def test_a_urdf_of_4001_joints_is_refused_before_pinocchio_crashes(tmp_path, capfd):
    """Pinocchio's URDF parser segfaults near 4000 joints: exit 2 naming the limit and its variable, not exit 139."""
    urdf = tmp_path / "long.urdf"
    urdf.write_text(chain_urdf(4000))
    exits_2_in_one_line(["info", "--urdf", str(urdf)], capfd, "4001 joint elements, more than the limit of 1000",
                        "PINCAL_MAX_URDF_JOINTS")  # fmt: skip


@pytest.mark.parametrize(
    ("variable", "argv", "expected"),
    [
        ("PINCAL_MAX_CHAIN_JOINTS", ["calibrate", "--data", "D", "--out", "X"], "6 joints on the chain"),
        ("PINCAL_MAX_ROWS", ["calibrate", "--data", "D", "--out", "X"], "20 rows, more than the limit of 5"),
        ("PINCAL_MAX_CSV_BYTES", ["calibrate", "--data", "D", "--out", "X"], "bytes, more than the limit of 5"),
        ("PINCAL_MAX_CANDIDATES", ["select-poses", "--candidates", "C", "--k", "2", "--out", "O"], "6 candidates"),
        ("PINCAL_MAX_CHAIN_JOINTS", ["select-poses", "--k", "2", "--n-candidates", "30", "--out", "O"], "6 joints"),
        ("PINCAL_MAX_URDF_BYTES", ["simulate", "--urdf", "U", "--tool-frame", "tool", "--out", "O"], "bytes"),
    ],
)
def test_every_size_is_checked_before_the_work_and_names_its_variable(variable, argv, expected, folder, tmp_path,
                                                                      capfd, monkeypatch):  # fmt: skip
    """With a limit lowered to 5 by its variable, the size is refused at once naming the variable; raised, it passes."""
    subst = {"D": str(folder / "d.csv"), "C": str(folder / "c.csv"), "U": str(folder / "chain.urdf"),
             "X": str(tmp_path / "X"), "O": str(tmp_path / "o.csv")}  # fmt: skip
    argv = [subst.get(a, a) for a in argv]
    monkeypatch.setenv(variable, "5")
    exits_2_in_one_line(argv, capfd, expected, f"set the environment variable {variable}")
    assert sorted(tmp_path.iterdir()) == []
    monkeypatch.setenv(variable, "100000000")
    fast = ["--method", "lm", "--error-model", "poe42", "--prior", "none", "--compliance", "none", "--quiet"]
    assert main([*argv, *fast] if argv[0] == "calibrate" else argv) == 0


def test_limits_document_themselves_and_refuse_bad_variables(monkeypatch):
    """Each limit is in the docs with its variable and default; a variable that is not a positive integer is refused."""
    promises = (Path(__file__).parents[1] / "docs" / "guide" / "promises.md").read_text()
    for limit in LIMITS:
        assert f"`{limit.name}`" in promises and f"{limit.default:,}".replace(",", " ") in promises.replace(",", " ")
    monkeypatch.setenv("PINCAL_MAX_ROWS", "lots")
    with pytest.raises(InputError, match="PINCAL_MAX_ROWS='lots': expected a positive integer"):
        ROWS.check(1, "x")


# ---------------------------------------------------------------------- item 8: stderr
def test_a_urdf_with_a_dtd_exports_without_a_log_line(tmp_path, capfd):
    """A URDF with a DTD (an entity declared, none used) reads and exports with nothing on stderr."""
    urdf = tmp_path / "r.urdf"
    text = chain_urdf(3).replace(
        '<robot name="chain">', '<!DOCTYPE robot [<!ENTITY unused "1">]>\n<robot name="chain">'
    )
    urdf.write_text(text)
    assert main(["info", "--urdf", str(urdf), "--tool-frame", "tool"]) == 0
    poe = pincal.PoeModel.from_pinocchio(pincal.load_urdf(urdf), "tool")
    pincal.export_urdf(poe, urdf, tmp_path / "out.urdf")
    assert capfd.readouterr().err == ""


def test_a_payload_at_its_limits_gives_no_runtime_warning(folder, tmp_path):
    """The heaviest, farthest payload accepted (1e4 kg, 10 m) calibrates without a RuntimeWarning (overflows before)."""
    argv = ["calibrate", "--data", str(folder / "d.csv"), "--out", str(tmp_path / "X"), "--method", "lm", "--quiet",
            "--error-model", "poe42", "--prior", "none", "--compliance", "--payload-kg", "10000",
            "--payload-com", "10000", "-10000", "10000"]  # fmt: skip
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        assert main(argv) == 0

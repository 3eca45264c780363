"""Compensated joint targets: the calibrated model reaches the targets, the truth robot lands on them."""

from __future__ import annotations

import dataclasses
import functools

import numpy as np
import pinocchio as pin
import pytest
from conftest import cached_poe

import pincal
from pincal import lie
from pincal.cli import main
from pincal.exceptions import InputError
from pincal.measurements import DataError, matrix_to_quaternion
from pincal.measurements.datasets import default_campaign, load_default
from pincal.measurements.simulation import (
    TX60_CAMPAIGN_BOX,
    TX60_CAMPAIGN_JOINT_RANGE_DEG,
    configurations_in_box,
    random_truth,
)
from pincal.output.compensation import CompensationSettings, compensate, read_targets
from pincal.output.inverse_kinematics import tool_jacobian
from pincal.output.result_files import save_report

MICRO = 1e-6


@functools.cache
def tx60_result() -> pincal.IdentificationResult:
    """The 42-parameter LM calibration of the embedded (simulated) TX60 data."""
    nominal, mset = load_default()
    return pincal.calibrate(nominal, mset, method="lm")


def program(n: int, seed: int, min_singular_value: float = 0.02) -> np.ndarray:
    """Joint values of a TX60 program inside the embedded campaign's workspace, away from singularities.

    Near a singularity (a stretched elbow, the wrist centre over joint 1) a nominal pose can lie
    just outside the calibrated arm's workspace; those targets are tested on their own.
    """
    nominal = tx60_result().nominal
    limits = np.radians(TX60_CAMPAIGN_JOINT_RANGE_DEG)
    Q = configurations_in_box(nominal, 2 * n, np.random.default_rng(seed), TX60_CAMPAIGN_BOX, (-limits, limits))
    regular = np.linalg.svd(tool_jacobian(nominal, Q), compute_uv=False)[:, -1] > min_singular_value
    assert regular.sum() >= n
    return Q[regular][:n]


def pose_gaps(T: np.ndarray, targets: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per pose: position [m] and orientation [rad] distance to the targets."""
    dp = np.linalg.norm(T[:, :3, 3] - targets[:, :3, 3], axis=1)
    dphi = np.linalg.norm(lie.log3(targets[:, :3, :3] @ np.swapaxes(T[:, :3, :3], 1, 2)), axis=1)
    return dp, dphi


def test_tool_jacobian_matches_finite_differences():
    """tool_jacobian equals central differences of position and orientation, gains and pitches included."""
    model = tx60_result().model
    assert np.abs(model.gains - 1).max() > 1e-5
    rng = np.random.default_rng(1)
    Q = model.random_configurations(50, rng)
    J = tool_jacobian(model, Q)
    h = 1e-6
    for i in range(model.n_joints):
        step = np.zeros(model.n_joints)
        step[i] = h
        Tp, Tm = model.forward(Q + step), model.forward(Q - step)
        dp = (Tp[:, :3, 3] - Tm[:, :3, 3]) / (2 * h)
        dphi = lie.log3(Tp[:, :3, :3] @ np.swapaxes(Tm[:, :3, :3], 1, 2)) / (2 * h)
        np.testing.assert_allclose(J[:, :3, i], dp, atol=1e-8)
        np.testing.assert_allclose(J[:, 3:, i], dphi, atol=1e-8)


def test_compensated_joints_land_the_truth_robot_on_the_targets():
    """The truth robot driven by compensated joints lands within the calibrated model's accuracy of the targets."""
    result = tx60_result()
    truth = default_campaign(result.nominal).truth
    Q = program(500, seed=2)
    comp = compensate(result, Q)
    targets = result.nominal.forward(Q)
    assert comp.ok.all()
    # The calibrated model reaches every target to 1 um and 1 urad.
    dp, dphi = pose_gaps(result.model.forward(comp.joints), targets)
    assert dp.max() <= MICRO and dphi.max() <= MICRO
    np.testing.assert_allclose(comp.position_error_m, dp, atol=1e-12)
    # The nominal program misses by the nominal error; compensated, the truth robot lands within
    # the calibrated model's own error at those joints.
    miss_nominal, _ = pose_gaps(truth.forward(Q), targets)
    miss_compensated, angle_compensated = pose_gaps(truth.forward(comp.joints), targets)
    model_error, model_angle = pose_gaps(truth.forward(comp.joints), result.model.forward(comp.joints))
    assert np.all(miss_compensated <= model_error + MICRO) and np.all(angle_compensated <= model_angle + MICRO)
    assert miss_nominal.mean() > 0.4e-3  # the paper's "before": ~0.6 mm
    # What is left is the calibrated model's own error at the program's joints, computed without
    # compensating (0.0049 mm here, against 0.63 mm uncompensated).
    own_error, _ = pose_gaps(truth.forward(Q), result.model.forward(Q))
    assert miss_compensated.mean() <= 1.01 * own_error.mean()
    # The predicted error of the uncompensated program is the calibrated model's view of that miss.
    predicted, _ = pose_gaps(result.model.forward(Q), targets)
    np.testing.assert_allclose(comp.predicted_position_error_m, predicted, atol=1e-15)
    assert abs(predicted.mean() - miss_nominal.mean()) < 0.1 * miss_nominal.mean()


def test_pose_targets_with_and_without_initial_joints():
    """Pose targets from the program's joints give the joint-target answer; multi-start also converges."""
    result = tx60_result()
    Q = program(100, seed=3)
    T = result.nominal.forward(Q)
    from_joints = compensate(result, Q)
    from_poses = compensate(result, [pin.SE3(t) for t in T], initial=Q)
    np.testing.assert_allclose(from_poses.program, Q, atol=1e-9)
    np.testing.assert_allclose(from_poses.joints, from_joints.joints, atol=1e-8)
    free = compensate(result, T[:30])
    assert free.ok.all() and free.program_converged.all()
    dp, dphi = pose_gaps(result.model.forward(free.joints), T[:30])
    assert dp.max() <= MICRO and dphi.max() <= MICRO
    dp, dphi = pose_gaps(result.nominal.forward(free.program), T[:30])
    assert dp.max() <= MICRO and dphi.max() <= MICRO


def test_poses_the_robot_reached_are_reached_from_its_joints():
    """Poses the truth robot reached, started at its joints, are all ok at those joints; default starts flip some."""
    result = tx60_result()
    truth = default_campaign(result.nominal).truth
    Q = result.nominal.random_configurations(40, rng=31)
    Q = Q[np.linalg.svd(tool_jacobian(truth, Q), compute_uv=False)[:, -1] > 0.02][:30]  # away from singularities
    reached = truth.forward(Q)
    started = compensate(result, reached, initial=Q)
    assert started.ok.all()
    assert np.degrees(np.abs(started.joints - Q)).max() < 0.05  # the calibrated model is ~0.02 mm from the truth
    free = compensate(result, reached)
    assert np.degrees(np.abs(free.joints - Q)).max(axis=1).max() > 10  # another branch: elbow or wrist flipped


def test_a_start_that_fails_falls_back_to_the_default_starts():
    """A start whose solution lies outside the limits (joint 6 one turn away) is replaced by a default start's."""
    result = tx60_result()
    Q = program(6, seed=32)
    Q[:, 5] = np.radians([120, -130, 140, -150, 160, -170])  # the flange's turn: any value is reachable
    T = result.nominal.forward(Q)
    turned = Q.copy()
    turned[:, 5] += np.where(Q[:, 5] > 0, 2 * np.pi, -2 * np.pi)  # same pose, outside the +-270 deg limit
    assert np.all(np.abs(turned[:, 5]) > np.radians(270))
    comp = compensate(result, T, initial=turned)
    assert comp.ok.all() and comp.program_converged.all()
    assert np.all(np.abs(comp.program[:, 5]) <= np.radians(270))
    dp, dphi = pose_gaps(result.model.forward(comp.joints), T)
    assert dp.max() <= MICRO and dphi.max() <= MICRO


def test_solves_from_several_starts_keep_the_first_inside_the_limits():
    """Of several starts the first that converges inside the limits wins, else the first converged, else the closest."""
    from pincal.output.inverse_kinematics import solve_ik_from_starts

    result = tx60_result()
    Q = program(3, seed=33)
    Q[:, 5] = np.radians([150, -160, 170])
    T = result.nominal.forward(Q)
    turned = Q.copy()
    turned[:, 5] += np.where(Q[:, 5] > 0, 2 * np.pi, -2 * np.pi)  # converges one turn away: outside the limits
    far = np.full_like(Q, 0.0)
    far[:, 2] = np.pi - 1e-3  # folded elbow: the target is not reached from there in one iteration
    settings = CompensationSettings(max_iterations=1)
    for starts, expected_rank in (((turned, Q), 0), ((Q, turned), 0), ((turned, turned), 1)):
        sol, rank = solve_ik_from_starts(result.nominal, T, np.stack(starts, axis=1), CompensationSettings())
        assert list(rank) == [expected_rank] * 3
        np.testing.assert_allclose(sol.joints, Q if expected_rank == 0 else turned, atol=1e-7)
    sol, rank = solve_ik_from_starts(result.nominal, T, np.stack((far, Q + 1e-3), axis=1), settings)
    assert list(rank) == [2] * 3 and np.all(np.abs(sol.joints - Q) < 0.01)  # the closer of two unconverged


def test_calibrated_solve_falls_back_to_the_start_where_the_nominal_one_strays(monkeypatch):
    """A nominal solution that strays (one turn of joint 6 outside its limits) is not where the compensation ends."""
    import pincal.output.compensation as compensation

    result = tx60_result()
    Q = program(4, seed=34)
    Q[:, 5] = np.radians([150, -160, 170, -140])
    T = result.nominal.forward(Q)
    strayed = Q + np.where(np.arange(6) == 5, np.sign(Q[:, 5:6]) * 2 * np.pi, 0.0)
    monkeypatch.setattr(compensation, "nominal_ik", lambda *args: (strayed, np.ones(4, dtype=bool)))
    comp = compensate(result, T, initial=Q)
    assert comp.converged.all() and comp.within_limits.all()
    assert np.degrees(np.abs(comp.joints - Q)).max() < 1  # from the start, not a turn away
    monkeypatch.undo()
    assert compensate(result, T, initial=Q).ok.all()


def test_redundant_panda_is_compensated():
    """A 7-DoF Panda calibrated on a simulated truth: compensated joints reach the targets, the truth follows."""
    nominal = cached_poe("panda")
    truth, _ = random_truth(nominal, 21, angle_rad=5e-4, length_m=5e-4)
    campaign = pincal.simulate_campaign(nominal, truth, n_poses=80, seed=22)
    result = pincal.calibrate(nominal, campaign.measurements, method="lm")
    lower, upper = nominal.lower * 0.8, nominal.upper * 0.8
    Q = np.random.default_rng(23).uniform(lower, upper, size=(300, 7))
    comp = compensate(result, Q)
    T = nominal.forward(Q)
    reached = comp.converged
    assert reached.mean() > 0.95
    dp, dphi = pose_gaps(result.model.forward(comp.joints[reached]), T[reached])
    assert dp.max() <= MICRO and dphi.max() <= MICRO
    miss_nominal, _ = pose_gaps(truth.forward(Q), T)
    miss_compensated, _ = pose_gaps(truth.forward(comp.joints[reached]), T[reached])
    assert miss_compensated.mean() < 0.1 * miss_nominal.mean()


def test_unreachable_and_out_of_limit_targets_are_reported_not_clipped():
    """A target beyond reach is not converged; a solution outside the limits keeps its value and is flagged."""
    result = tx60_result()
    Q = program(3, seed=4)
    T = result.nominal.forward(Q)
    T[0, :3, 3] = [0.0, 0.0, 3.0]  # 3 m above the shoulder: out of reach
    narrow = dataclasses.replace(result.model, lower=np.full(6, -0.05), upper=np.full(6, 0.05))
    comp = compensate(narrow, T, initial=Q)
    assert not comp.converged[0] and comp.position_error_m[0] > 1.0
    assert comp.converged[1:].all()
    outside = np.abs(comp.joints) > 0.05 + 1e-9
    np.testing.assert_allclose(comp.limit_excess, np.where(outside, np.abs(comp.joints) - 0.05, 0.0), atol=1e-12)
    assert not comp.within_limits[1:].any() and not comp.ok.any()
    assert comp.summary().startswith("3 targets: 0 ok, 2 outside the joint limits, 1 not reached\n")
    assert comp.status == ["not reached", "outside the joint limits", "outside the joint limits"]


def test_bad_targets_are_refused():
    """Wrong shapes, non-rigid poses and initial joints with joint targets raise one-line pincal errors."""
    result = tx60_result()
    with pytest.raises(pincal.ShapeError, match=r"\(N, 6\)"):
        compensate(result, np.zeros((3, 5)))
    T = result.nominal.forward(program(2, seed=5))
    T[1, :3, :3] *= 1.1
    with pytest.raises(InputError, match="target 1 is not a rigid transform"):
        compensate(result, T)
    with pytest.raises(InputError, match="initial joints are for pose targets"):
        compensate(result, program(2, seed=5), initial=np.zeros(6))


# ---------------------------------------------------------------------- CSV files and CLI
def write_targets(path, header, rows):
    path.write_text("# test targets\n" + ",".join(header) + "\n" + "".join(",".join(map(str, r)) + "\n" for r in rows))
    return path


def test_targets_csv_joints_and_poses(tmp_path):
    """Joint columns in deg and pose columns in mm with quaternions read back to the SI values."""
    nominal = tx60_result().nominal
    Q = program(5, seed=6)
    joints = read_targets(
        write_targets(tmp_path / "q.csv", [f"q{i}[deg]" for i in range(1, 7)], np.degrees(Q)), nominal
    )
    np.testing.assert_allclose(joints.joints, Q, atol=1e-15)
    assert joints.poses is None and list(joints.rows) == [3, 4, 5, 6, 7]
    T = nominal.forward(Q)
    cells = np.hstack([T[:, :3, 3] * 1e3, matrix_to_quaternion(T[:, :3, :3])])
    header = ["x[mm]", "y[mm]", "z[mm]", "qx", "qy", "qz", "qw"]
    poses = read_targets(
        write_targets(tmp_path / "p.csv", header, [[repr(float(x)) for x in r] for r in cells]), nominal
    )
    np.testing.assert_allclose(poses.poses, T, atol=1e-14)
    rotvec = np.hstack([T[:, :3, 3] * 1e3, np.degrees(lie.log3(T[:, :3, :3]))])
    header = ["x[mm]", "y[mm]", "z[mm]", "rx[deg]", "ry[deg]", "rz[deg]", "weight"]
    rows = [[repr(float(x)) for x in r] + ["1"] for r in rotvec]
    by_vector = read_targets(write_targets(tmp_path / "r.csv", header, rows), nominal)
    np.testing.assert_allclose(by_vector.poses, T, atol=1e-13)
    assert by_vector.ignored == ("weight",) and by_vector.start is None


@pytest.mark.parametrize(
    ("header", "row", "message"),
    [
        (["q1", "q2", "q3", "q4", "q5", "speed"], [0] * 6, "line 2, column 'speed': unknown column"),
        (["q1", "q2", "q3", "q4", "q5", "q6", "x", "qx"], [0] * 8, "give all of qx, qy, qz, qw or none"),
        (["q1", "q2", "q3", "q4", "q5"], [0] * 5, "q5: expected all 6 joint columns"),
        (["x", "y", "z"], [0] * 3, "columns x, y, z: expected joint columns q1"),
        (["x", "y", "z", "qw", "rx", "ry", "rz"], [0] * 7, "both a quaternion and a rotation vector"),
        (
            ["q1[deg]", "q2", "q3", "q4", "q5", "q6"],
            ["abc", 0, 0, 0, 0, 0],
            "line 3, column 'q1[deg]': 'abc' is not a number",
        ),
        (
            ["q1[deg]", "q2", "q3", "q4", "q5", "q6"],
            [200, 0, 0, 0, 0, 0],
            "column 'q1[deg]': 200 is outside the limits",
        ),
        (["q1[mm]", "q2", "q3", "q4", "q5", "q6"], [0] * 6, "column 'q1[mm]': unit 'mm'; expected rad, deg"),
        (["x", "y", "z", "qx", "qy", "qz", "qw"], [0, 0, 0, 0, 0, 0, 2], "line 3, columns 'qx', 'qy', 'qz', 'qw'"),
        (["q1", "q2", "q3", "q4", "q5", "q6"], [0] * 5, "line 3: 5 cells, expected 6"),
    ],
)
def test_targets_csv_errors_name_file_line_and_column(tmp_path, header, row, message):
    """Every bad targets file gives one DataError line naming the file, the line and the column."""
    path = write_targets(tmp_path / "t.csv", header, [row])
    with pytest.raises(DataError) as info:
        read_targets(path, tx60_result().nominal)
    text = str(info.value)
    assert text.startswith(str(path)) and message in text and "\n" not in text


def test_compensation_csv_is_written_whole_with_units(tmp_path):
    """write_csv labels units, flags limits and refuses to overwrite without overwrite=True."""
    result = tx60_result()
    Q = program(4, seed=7)
    comp = compensate(result, Q)
    path = comp.write_csv(tmp_path / "out.csv", comment="test")
    lines = path.read_text().splitlines()
    header = lines[1].split(",")
    assert lines[0] == "# test" and header[:2] == ["q1[deg]", "q2[deg]"] and "residual_position[mm]" in header
    values = np.array([[float(c) for c in line.split(",")[:6]] for line in lines[2:]])
    np.testing.assert_allclose(np.radians(values), comp.joints, atol=1e-15)
    with pytest.raises(InputError, match="exists"):
        comp.write_csv(path)
    narrow = dataclasses.replace(result.model, upper=np.full(6, 0.01))
    flagged = compensate(narrow, Q)
    flagged.write_csv(path, overwrite=True, joint_unit="rad")
    rows = [line.split(",") for line in path.read_text().splitlines()]
    column = rows[0].index("outside_limits")
    assert rows[0][0] == "q1[rad]"
    for k, row in enumerate(rows[1:]):
        assert row[column] == " ".join(f"q{i + 1}" for i in np.flatnonzero(flagged.limit_excess[k] > 0))
    assert all(row[column] for row in rows[1:])


def test_cli_compensate_joints_and_poses(tmp_path, capsys):
    """`pincal compensate DIR --targets F --out G` writes the commands; bad input exits 2 in one line."""
    save_report(tx60_result(), tmp_path / "report.json", robot_name="tx60")
    nominal = tx60_result().nominal
    Q = program(10, seed=8)
    q_csv = write_targets(tmp_path / "program.csv", [f"q{i}[deg]" for i in range(1, 7)], np.degrees(Q))
    out = tmp_path / "compensated.csv"
    assert main(["compensate", str(tmp_path), "--targets", str(q_csv), "--out", str(out)]) == 0
    assert "10 targets: 10 ok\n" in capsys.readouterr().out
    values = np.radians([[float(c) for c in line.split(",")[:6]] for line in out.read_text().splitlines()[4:]])
    dp, dphi = pose_gaps(tx60_result().model.forward(values), nominal.forward(Q))
    assert dp.max() <= MICRO and dphi.max() <= MICRO
    assert main(["compensate", str(tmp_path), "--targets", str(q_csv), "--out", str(out)]) == 2
    assert "exists" in capsys.readouterr().err
    T = nominal.forward(Q)
    T[0, :3, 3] = [0, 0, 3.0]
    cells = np.hstack([T[:, :3, 3], matrix_to_quaternion(T[:, :3, :3])])
    p_csv = write_targets(
        tmp_path / "poses.csv", ["x", "y", "z", "qx", "qy", "qz", "qw"], [[repr(float(x)) for x in r] for r in cells]
    )
    assert main(["compensate", str(tmp_path), "--targets", str(p_csv), "--out", str(out), "--force"]) == 1
    printed = capsys.readouterr().out
    assert "1 target not reached (line 3 of" in printed and "10 targets: 9 ok, 1 not reached\n" in printed
    assert out.read_text().splitlines()[4].split(",")[6] == "0"
    bad = write_targets(tmp_path / "bad.csv", ["q1", "q2"], [[0, 0]])
    assert main(["compensate", str(tmp_path), "--targets", str(bad), "--out", str(tmp_path / "x.csv")]) == 2
    err = capsys.readouterr().err
    assert "bad.csv, line 2" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "x.csv").exists()


def test_cli_compensate_starts_pose_targets_at_the_files_joints_or_start(tmp_path, capsys):
    """A pose file's joint columns or --start start the IK; both at once or --start with joint targets exit 2."""
    result = tx60_result()
    save_report(result, tmp_path / "report.json", robot_name="tx60")
    truth = default_campaign(result.nominal).truth
    Q = result.nominal.random_configurations(40, rng=31)
    Q = Q[np.linalg.svd(tool_jacobian(truth, Q), compute_uv=False)[:, -1] > 0.02][:8]
    T = truth.forward(Q)
    header = [f"q{i}[deg]" for i in range(1, 7)] + ["x[mm]", "y[mm]", "z[mm]", "qx", "qy", "qz", "qw"]
    cells = np.hstack([np.degrees(Q), T[:, :3, 3] * 1e3, matrix_to_quaternion(T[:, :3, :3])])
    measured = write_targets(tmp_path / "measured.csv", header, [[repr(float(x)) for x in r] for r in cells])
    out = tmp_path / "c.csv"
    assert main(["compensate", str(tmp_path), "--targets", str(measured), "--out", str(out)]) == 0
    assert "8 targets: 8 ok\n" in capsys.readouterr().out
    assert "inverse kinematics from the file's joints" in out.read_text()
    commands = np.radians([[float(c) for c in line.split(",")[:6]] for line in out.read_text().splitlines()[4:]])
    assert np.degrees(np.abs(commands - Q)).max() < 0.05
    one = write_targets(tmp_path / "one.csv", header[6:], [[repr(float(x)) for x in cells[0, 6:]]])
    start = ",".join(repr(float(x)) for x in np.degrees(Q[0]))
    assert (
        main(["compensate", str(tmp_path), "--targets", str(one), "--out", str(out), "--force", "--start", start]) == 0
    )
    first = np.radians([float(c) for c in out.read_text().splitlines()[4].split(",")[:6]])
    np.testing.assert_allclose(first, commands[0], atol=1e-9)
    for targets, value, message in (
        (measured, start, "has start joints of its own"),
        (write_targets(tmp_path / "q.csv", header[:6], np.degrees(Q)), start, "--start is for pose targets"),
        (one, "1,2,3", "expected 6 comma-separated values"),
    ):
        argv = ["compensate", str(tmp_path), "--targets", str(targets), "--out", str(out), "--force", "--start", value]
        assert main(argv) == 2
        assert message in capsys.readouterr().err


def test_targets_near_singularities_are_reported():
    """Over the full joint ranges the few targets not reached sit at singularities, outside the calibrated workspace."""
    result = tx60_result()
    Q = result.nominal.random_configurations(1000, rng=9)
    comp = compensate(result, Q)
    assert comp.converged.mean() > 0.97
    dp, dphi = pose_gaps(result.model.forward(comp.joints[comp.converged]), comp.targets[comp.converged])
    assert dp.max() <= MICRO and dphi.max() <= MICRO
    singular = np.linalg.svd(tool_jacobian(result.model, comp.program[~comp.converged]), compute_uv=False)[:, -1]
    assert np.all(singular < 0.01)
    assert np.all(comp.position_error_m[~comp.converged] > comp.position_error_m[comp.converged].max())


def test_large_joint_changes_near_a_wrist_singularity_are_not_ok(tmp_path, capsys):
    """At q5 ~ 0 (wrist singular) the correction of q4/q6 exceeds 5 deg: status "near a singularity", exit 1."""
    result = tx60_result()
    Q = program(4, seed=11)
    Q[1, 4] = 1e-3  # 0.06 deg from the wrist singularity (axes 4 and 6 aligned at q5 = 0)
    comp = compensate(result, Q)
    assert comp.converged.all() and comp.within_limits.all()
    large = np.degrees(np.abs(comp.corrections)).max(axis=1) > 5
    assert large[1] and not large[[0, 2, 3]].any()
    assert comp.status == ["ok", "near a singularity", "ok", "ok"]
    assert list(comp.ok) == [True, False, True, True]
    text = comp.summary()
    assert text.startswith("4 targets: 3 ok, 1 near a singularity (a joint change above 5 deg)\n")
    assert " um" not in text and "urad" not in text  # one unit per quantity: mm and deg
    loose = compensate(result, Q, settings=CompensationSettings(max_joint_change_rad=np.pi))
    assert loose.ok.all()
    save_report(result, tmp_path / "report.json", robot_name="tx60")
    q_csv = write_targets(tmp_path / "program.csv", [f"q{i}[deg]" for i in range(1, 7)], np.degrees(Q))
    out = tmp_path / "c.csv"
    assert main(["compensate", str(tmp_path), "--targets", str(q_csv), "--out", str(out)]) == 1
    printed = capsys.readouterr().out
    assert "1 target near a singularity (line 4 of" in printed
    rows = [line.split(",") for line in out.read_text().splitlines() if not line.startswith("#")]
    assert rows[0][-1] == "status" and [r[-1] for r in rows[1:]] == comp.status
    assert (
        main(
            [
                "compensate",
                str(tmp_path),
                "--targets",
                str(q_csv),
                "--out",
                str(out),
                "--force",
                "--max-joint-change",
                "180",
            ]
        )
        == 0
    )


def test_summary_explains_the_singularity_count_not_the_last_one():
    """The "(a joint change above 5 deg)" note follows the "near a singularity" count, whatever follows it."""
    result = tx60_result()
    Q = program(4, seed=11)
    Q[1, 4] = 1e-3  # near the wrist singularity, as above
    T = result.nominal.forward(Q)
    T[3, :3, 3] = [0.0, 0.0, 3.0]  # out of reach
    comp = compensate(result, T, initial=Q)
    assert comp.status == ["ok", "near a singularity", "ok", "not reached"]
    first = comp.summary().splitlines()[0]
    assert first == "4 targets: 2 ok, 1 near a singularity (a joint change above 5 deg), 1 not reached"


def test_summary_counts_add_up_and_plurals_agree():
    """Every target has one status; the summary's counts sum to the targets, '1 target' singular."""
    result = tx60_result()
    Q = program(1, seed=12)
    assert compensate(result, Q).summary().startswith("1 target: 1 ok\n")
    T = result.nominal.forward(program(5, seed=13))
    T[0, :3, 3] = [0.0, 0.0, 3.0]
    narrow = dataclasses.replace(result.model, lower=np.full(6, -0.05), upper=np.full(6, 0.05))
    comp = compensate(narrow, T, initial=program(5, seed=13))
    first = comp.summary().splitlines()[0]
    counts = [int(part.split()[0]) for part in first.split(": ", 1)[1].split(", ")]
    assert sum(counts) == len(comp) == 5

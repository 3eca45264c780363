"""Pose selection: selected poses observe better than random ones; the command writes a joint CSV."""

import numpy as np
import pytest

from pincal.cli import main
from pincal.exceptions import InputError
from pincal.identification.pose_selection import select_poses
from pincal.measurements.simulation import TX60_CAMPAIGN_BOX, TX60_CAMPAIGN_JOINT_RANGE_DEG, configurations_in_box


@pytest.fixture(scope="module")
def candidates(tx60_module):
    limits = np.radians(TX60_CAMPAIGN_JOINT_RANGE_DEG)
    return configurations_in_box(tx60_module, 600, np.random.default_rng(0), TX60_CAMPAIGN_BOX, (-limits, limits))


@pytest.fixture(scope="module")
def tx60_module():
    from conftest import cached_poe

    return cached_poe("tx60")


@pytest.mark.parametrize("index", ["O1", "O4"])
def test_selected_poses_beat_random_ones(index, tx60_module, candidates):
    """Twelve selected poses have a larger O1 (D-optimal) or O4 than a random set of 12."""
    sel = select_poses(tx60_module, candidates, 12, index=index)
    assert len(set(sel.indices.tolist())) == 12
    np.testing.assert_array_equal(sel.configurations, candidates[sel.indices])
    chosen = getattr(sel.observability, index)
    assert chosen > getattr(sel.random_observability, index)
    assert sel.observability.rank == 42


def test_position_only_selection_and_bad_arguments(tx60_module, candidates, monkeypatch):
    """Position-only selection with a reflector works; bad index or k, or too many candidates, are InputErrors."""
    sel = select_poses(
        tx60_module, candidates, 20, orientation=False, tool_points=[[0.03, 0.0, 0.05]], error_model="revolute"
    )
    assert sel.observability.O1 > sel.random_observability.O1
    with pytest.raises(InputError, match="O1, O4"):
        select_poses(tx60_module, candidates, 5, index="O2")
    with pytest.raises(InputError, match="between 1 and"):
        select_poses(tx60_module, candidates, 0)
    monkeypatch.setenv("PINCAL_MAX_CANDIDATES", str(len(candidates) - 1))
    with pytest.raises(InputError, match=f"candidates: {len(candidates)} candidates, more than the limit"):
        select_poses(tx60_module, candidates, 5)


def test_select_poses_command(tmp_path, capsys):
    """`pincal select-poses` writes k configurations in degrees that read back as joint targets."""
    out = tmp_path / "poses.csv"
    assert main(["select-poses", "tx60", "--n-candidates", "300", "--k", "10", "--out", str(out)]) == 0
    text = out.read_text()
    assert text.startswith("# 10 poses selected by pincal select-poses")
    assert "q1[deg]" in text and len([line for line in text.splitlines() if not line.startswith("#")]) == 11
    assert "O1" in capsys.readouterr().out
    assert main(["select-poses", "tx60", "--n-candidates", "300", "--k", "10", "--out", str(out)]) == 2
    assert "exists" in capsys.readouterr().err


# ---------------------------------------------------------------------- a sensor on the hand
HAND_MOUNT = np.eye(4)
HAND_MOUNT[2, 3] = 0.12  # the sensor 120 mm along the flange's z axis
HAND_TARGET = np.array([[0.35, 0.2, 0.1]])  # base frame [m]
HAND_OPTIONS = dict(frame="hand", targets=HAND_TARGET, sensor_pose=HAND_MOUNT, range_m=0.02, orientation=False)


@pytest.fixture(scope="module")
def hand_candidates(tx60_module):
    """150 views of one target planned for a TX60 (uniform orientations, readings within 20 mm)."""
    from pincal.identification.kinds import HandSensor

    rng = np.random.default_rng(1)
    return HandSensor.candidate_configurations(
        tx60_module, 150, rng, **{k: v for k, v in HAND_OPTIONS.items() if k != "frame"}
    )


def test_selected_hand_poses_calibrate_better_than_random_ones(tx60_module, hand_candidates):
    """SIMULATED TX60, a sensor on the hand, 20 of 150 views: the O1 choice calibrates better than random sets do."""
    from conftest import cached_model

    from pincal import PoeModel, lie
    from pincal.identification.pose_campaigns import held_out_hand_error_mm
    from pincal.measurements.simulation import perturb_joint_placements

    poe, Q = tx60_module, hand_candidates
    truth = PoeModel.from_pinocchio(perturb_joint_placements(cached_model("tx60"), 1), poe.tool_frame, poe.base_frame)
    true_mount = HAND_MOUNT @ lie.exp6(np.array([1e-3, -1e-3, 2e-3, 0.01, -0.01, 0.02]))
    sel = select_poses(poe, Q, 20, error_model="revolute", **HAND_OPTIONS)
    assert sel.n_measurable == len(Q) and sel.observability.O1 > sel.random_observability.O1
    held = Q[np.setdiff1d(np.arange(len(Q)), sel.indices)[::3]]
    fit = dict(noise_m=1e-5, draws=2, seed=50, method="lm", error_model="revolute", prior=None)

    def error_mm(chosen):  # two noise draws (seeds 50, 51) of 0.01 mm per axis
        return held_out_hand_error_mm(poe, truth, HAND_MOUNT, true_mount, HAND_TARGET[0], Q[chosen], held, **fit)

    chosen = error_mm(sel.indices)
    random = [error_mm(np.random.default_rng(10 + j).choice(len(Q), 20, replace=False)) for j in range(4)]
    assert chosen < min(random), (chosen, random)  # 0.0094 mm against 0.0123..0.0168 mm


def test_hand_selection_skips_candidates_that_see_nothing(tx60_module, hand_candidates):
    """Candidates whose sensor sees no target within range are never chosen, and counted apart."""
    from pincal.measurements.simulation import configurations_in_box

    blind = configurations_in_box(tx60_module, 40, np.random.default_rng(2))
    Q = np.vstack([blind, hand_candidates[:40]])
    sel = select_poses(tx60_module, Q, 25, error_model="revolute", **HAND_OPTIONS)
    assert sel.n_measurable == 40 and np.all(sel.indices >= 40)
    with pytest.raises(InputError, match="only 40 of the 80 candidates measure anything"):
        select_poses(tx60_module, Q, 41, **HAND_OPTIONS)
    with pytest.raises(InputError, match="frame 'base' plans with no targets"):
        select_poses(tx60_module, Q, 5, targets=HAND_TARGET)


def test_select_poses_command_plans_views_for_a_sensor_on_the_hand(tmp_path, capsys):
    """`select-poses --frame hand --target ... --range` writes views in which the nominal sensor sees the target."""
    from conftest import cached_poe

    from pincal import lie
    from pincal.measurements.configurations import read_configurations

    out = tmp_path / "views.csv"
    hand = ["--frame", "hand", "--target", "350", "200", "100", "--sensor-pose", "0", "0", "120", "0", "0", "0"]
    args = ["select-poses", "tx60", *hand, "--range", "20", "--position-only", "--n-candidates", "60", "--k", "20"]
    assert main([*args, "--error-model", "revolute", "--out", str(out)]) == 0
    text = out.read_text()
    assert "frame hand, --target 350 200 100 --sensor-pose 0 0 120 0 0 0 --range 20" in text
    poe = cached_poe("tx60")
    Q = read_configurations(out, poe).joints
    assert Q is not None and len(Q) == 20
    readings = lie.act(lie.inverse(poe.forward(Q) @ HAND_MOUNT), HAND_TARGET[[0] * 20])
    assert np.linalg.norm(readings, axis=1).max() <= 0.02 + 1e-9
    capsys.readouterr()
    assert main(["select-poses", "tx60", "--frame", "hand", "--k", "5", "--out", str(tmp_path / "x.csv")]) == 2
    assert "give each one's position in the base frame (select-poses --target X Y Z [mm]" in capsys.readouterr().err
    assert main(["select-poses", "tx60", "--target", "1", "2", "3", "--k", "5", "--out", str(tmp_path / "y.csv")]) == 2
    assert "frame 'base' plans with no targets" in capsys.readouterr().err


# ---------------------------------------------------------------------- a touch probe and a ball bar
STYLUS = np.array([0.004, -0.006, 0.12])  # the probe's tool point in the flange frame [m]


@pytest.fixture(scope="module")
def probe_plan(tx60_module):
    """150 contacts planned for a TX60: two pivots in turn, then placements of a 300 mm ball bar (as the benchmark)."""
    from pincal.identification.kinds import Feature, TouchProbe

    features = (Feature("P1", "point", np.array([0.4, 0.1, 0.2])), Feature("P2", "point", np.array([0.3, -0.3, 0.1])))
    options = dict(features=features, tool_points=STYLUS, length_m=0.3)
    Q = TouchProbe.candidate_configurations(tx60_module, 150, np.random.default_rng(0), TX60_CAMPAIGN_BOX, **options)
    return Q, options


def test_selected_probe_contacts_calibrate_better_than_random_ones(tx60_module, probe_plan):
    """SIMULATED TX60, pivots and a ball bar, 30 of 150 contacts: the O1 choice beats the median random set."""
    from conftest import cached_model

    from pincal import PoeModel
    from pincal.identification.kinds import TouchProbe
    from pincal.identification.pose_campaigns import held_out_probe_error_mm
    from pincal.identification.pose_selection import random_candidates
    from pincal.measurements.simulation import perturb_joint_placements

    poe, (Q, options) = tx60_module, probe_plan
    truth = PoeModel.from_pinocchio(perturb_joint_placements(cached_model("tx60"), 1), poe.tool_frame, poe.base_frame)
    sel = select_poses(poe, Q, 30, error_model="revolute", frame="probe", **options)
    assert len(sel.indices) == 30 and sel.observability.O1 > sel.random_observability.O1
    rows = TouchProbe.candidate_rows(poe, Q, **options)
    units = rows.candidate_units
    chosen_units = units[sel.indices]
    assert all(np.sum(chosen_units == u) == np.sum(units == u) for u in chosen_units)  # a pair's two ends together
    held = configurations_in_box(truth, 60, np.random.default_rng(1000), TX60_CAMPAIGN_BOX)
    fit = dict(noise_m=1e-5, draws=2, seed=2000, method="lm", error_model="revolute", prior=None, compliance=None)

    def error_mm(chosen):  # two noise draws of 0.01 mm per axis, the true tip 1.2 mm off the nominal one
        true_tip = STYLUS + np.array([0.5e-3, -0.3e-3, 1e-3])
        return held_out_probe_error_mm(poe, truth, true_tip, Q[chosen], held, options=options, **fit)

    chosen = error_mm(sel.indices)
    random = [error_mm(random_candidates(rows, len(Q), 30, np.random.default_rng(100 + j))) for j in range(4)]
    assert chosen < np.median(random), (chosen, random)  # benchmark_probe_poses.py: so for 8 truths of 8 at k = 30


def test_select_poses_command_plans_contacts_with_features(tmp_path, capsys):
    """`select-poses --frame probe --feature ... --ball-bar` writes contacts grouped by feature, bar ends paired."""
    from conftest import cached_poe

    from pincal import lie
    from pincal.measurements.configurations import read_configurations

    out = tmp_path / "contacts.csv"
    probe = ["--frame", "probe", "--feature", "S1", "sphere", "350", "-200", "150", "25", "--feature", "F1", "plane"]
    probe += ["300", "300", "100", "0", "0", "2", "120", "--ball-bar", "300", "--tool-point", "4", "-6", "120"]
    args = ["select-poses", "tx60", *probe, "--n-candidates", "60", "--k", "20", "--error-model", "revolute"]
    assert main([*args, "--out", str(out)]) == 0
    text = out.read_text()
    assert "frame probe, --feature S1 sphere 350 -200 150 25 --feature F1 plane 300 300 100 0 0 2 120" in text
    poe = cached_poe("tx60")
    Q = read_configurations(out, poe).joints
    assert Q is not None and len(Q) == 20
    x = lie.act(poe.forward(Q), np.broadcast_to(STYLUS, (20, 3)))
    lines = {line.split(":")[0]: line.split("rows ")[1] for line in text.splitlines() if "rows " in line}
    spheres = [int(r) - 1 for r in lines["# feature S1 (sphere of radius 25 mm)"].split(", ")]
    np.testing.assert_allclose(np.linalg.norm(x[spheres] - [0.35, -0.2, 0.15], axis=1), 0.025, atol=1e-9)
    planes = [int(r) - 1 for r in lines["# feature F1 (plane)"].split(", ")]
    np.testing.assert_allclose(x[planes, 2], 0.1, atol=1e-9)
    bars = [
        [int(r) - 1 for r in pair.split("-")]
        for pair in lines["# ball bar 300 mm, the two ends of one placement each"].split(", ")
    ]
    assert len(spheres) + len(planes) + 2 * len(bars) == 20
    np.testing.assert_allclose([np.linalg.norm(x[a] - x[b]) for a, b in bars], 0.3, atol=1e-9)
    capsys.readouterr()
    bad = ["select-poses", "tx60", "--frame", "probe", "--feature", "S1", "sphere", "1", "2", "--k", "5"]
    assert main([*bad, "--out", str(tmp_path / "x.csv")]) == 2
    assert "--feature S1 sphere 1 2: a sphere takes X Y Z R [mm]" in capsys.readouterr().err
    assert (
        main(["select-poses", "tx60", "--frame", "ball-bar", *probe[2:9], "--k", "5", "--out", str(tmp_path / "y.csv")])
        == 2
    )
    assert "frame 'ball-bar' plans with no features" in capsys.readouterr().err
    assert main(["select-poses", "tx60", "--frame", "probe", "--k", "5", "--out", str(tmp_path / "z.csv")]) == 2
    assert "plans its poses around the features it touches" in capsys.readouterr().err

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


def test_position_only_selection_and_bad_arguments(tx60_module, candidates):
    """Position-only selection with a reflector works; bad index or k are InputErrors."""
    sel = select_poses(
        tx60_module, candidates, 20, orientation=False, tool_points=[[0.03, 0.0, 0.05]], error_model="revolute"
    )
    assert sel.observability.O1 > sel.random_observability.O1
    with pytest.raises(InputError, match="O1, O4"):
        select_poses(tx60_module, candidates, 5, index="O2")
    with pytest.raises(InputError, match="between 1 and"):
        select_poses(tx60_module, candidates, 0)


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

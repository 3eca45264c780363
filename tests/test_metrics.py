"""ACPE/ACAE (eqs. 14-15) with max and RMS."""

import numpy as np
import pytest

from pincal import lie
from pincal.identification.metrics import error_stats, evaluate, per_pose_errors
from pincal.measurements import MeasurementSet


def test_error_stats_known_values():
    """Errors of (3, 4, 0) mm and (0, 0, 0) mm give ACPE 2.5 mm, max 5, RMS sqrt(12.5); angles in deg."""
    dp = np.array([[3e-3, 4e-3, 0.0], [0.0, 0.0, 0.0]])
    dphi = np.array([[np.radians(1.0), 0, 0], [0, np.radians(3.0), 0]])
    s = error_stats(dp, dphi)
    assert s.n == 2
    assert s.acpe_mm == pytest.approx(2.5) and s.max_mm == pytest.approx(5.0)
    assert s.rms_mm == pytest.approx(np.sqrt(12.5))
    assert s.acae_deg == pytest.approx(2.0) and s.max_deg == pytest.approx(3.0)
    assert s.rms_deg == pytest.approx(np.sqrt(5.0))
    assert set(s.to_dict()) == {"n", "acpe_mm", "max_mm", "rms_mm", "acae_deg", "max_deg", "rms_deg"}
    assert "ACPE 2.5000 mm" in str(s) and "ACAE 2.0000 deg" in str(s)


def test_position_only_stats_have_no_angles():
    """Without orientations ACAE and its max/RMS are None."""
    s = error_stats(np.array([[1e-3, 0, 0]]))
    assert s.acae_deg is None and s.max_deg is None and "ACAE" not in str(s)


def test_evaluate_exact_and_offset_models(tx60):
    """A model evaluated on its own noise-free poses has zero error; a known offset is found."""
    rng = np.random.default_rng(0)
    Q = tx60.random_configurations(30, rng)
    T = tx60.forward(Q)
    exact = MeasurementSet(Q, T[:, :3, 3], T[:, :3, :3])
    assert evaluate(tx60, exact).acpe_mm < 1e-12
    moved = MeasurementSet(Q, T[:, :3, 3] + [0, 0, 1e-4], lie.exp3(np.tile([0, 0, 1e-3], (30, 1))) @ T[:, :3, :3])
    s = evaluate(tx60, moved)
    assert s.acpe_mm == pytest.approx(0.1) and s.acae_deg == pytest.approx(np.degrees(1e-3))
    mm, deg = per_pose_errors(np.tile([0, 0, 1e-4], (30, 1)), np.tile([0, 0, 1e-3], (30, 1)))
    np.testing.assert_allclose(mm, 0.1)
    np.testing.assert_allclose(deg, np.degrees(1e-3))

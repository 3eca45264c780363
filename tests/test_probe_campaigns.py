"""SIMULATED probe campaigns against a tracker at the same poses (scripts/benchmark_probes.py in small)."""

from __future__ import annotations

import numpy as np

from pincal import calibrate
from pincal.identification.probe_campaigns import held_out_error_mm, make_probe_campaign

FIXED = {"method": "lm", "error_model": "revolute", "prior": None, "compliance": None}


def test_pivot_campaign_comes_within_1_5_of_the_tracker_and_warns_about_the_scale():
    """Pivots: after a similarity alignment within 1.5x of the tracker at the same poses; the scale is warned about."""
    c = make_probe_campaign(("point",), 120, seed=0)
    probe = calibrate(c.nominal, c.contacts, frame="probe", **FIXED)
    tracker = calibrate(c.nominal, c.tracker, frame="tracker", **FIXED)
    assert held_out_error_mm(probe, c, similarity=True) <= 1.5 * held_out_error_mm(tracker, c, similarity=True)
    assert "scale-unobservable" in [w.code for w in probe.warnings]
    assert "scale-unobservable" not in [w.code for w in tracker.warnings]
    # the rigid figure holds the nominal model's scale error: the warning is not idle
    assert held_out_error_mm(probe, c) > 10 * held_out_error_mm(probe, c, similarity=True)
    # the tool point is estimated in the nominal flange frame: the truth's flange errors (millimetres) move it
    np.testing.assert_allclose(probe.tool_points[0], c.tool_point, atol=5e-3)


def test_ball_bar_fixes_the_scale():
    """Pairs of a 300 mm bar: no scale warning, the scale observed, the held-out error a few noise sigmas."""
    c = make_probe_campaign(("pair",), 240, seed=0)
    probe = calibrate(c.nominal, c.contacts, frame="ball-bar", **FIXED)
    assert probe.frame == "ball-bar" and not probe.gauge.scale_free
    assert "scale-unobservable" not in [w.code for w in probe.warnings]
    assert held_out_error_mm(probe, c) < 0.015  # the nominal model is off by millimetres; the noise is 0.01 mm

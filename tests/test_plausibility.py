"""Plausibility checks: each bad-data case of the issue gives its warning; clean data give none (SIMULATED data)."""

from __future__ import annotations

import dataclasses
import functools

import numpy as np
import pytest
from conftest import cached_poe

from pincal.exceptions import FitRanOff, InputError
from pincal.identification import calibrate
from pincal.identification.plausibility import check_enough_configurations, minimum_rows, plausibility_diagnostics
from pincal.measurements.simulation import (
    TX60_CAMPAIGN_BOX,
    TX60_CAMPAIGN_JOINT_RANGE_DEG,
    simulate_campaign,
    table2_truth,
)

LIMITS = np.radians(TX60_CAMPAIGN_JOINT_RANGE_DEG)


@functools.cache
def campaign(joint_1_fixed: bool = False):
    """A simulated TX60 campaign (Table 2 errors, default noise), split 110 / 50."""
    poe = cached_poe("tx60")
    lower, upper = -LIMITS.copy(), LIMITS.copy()
    if joint_1_fixed:
        lower[0] = upper[0] = 0.3
    data = simulate_campaign(
        poe,
        table2_truth(poe),
        160,
        seed=0,
        workspace=None if joint_1_fixed else TX60_CAMPAIGN_BOX,
        joint_bounds=(lower, upper),
        label="plausibility test",
    ).measurements
    return data.split(110, seed=0)


def codes(identification, validation=None, **kwargs) -> list[str]:
    """The codes of the plausibility warnings of an LM calibration."""
    result = calibrate(cached_poe("tx60"), identification, method="lm", validation=validation, **kwargs)
    found = plausibility_diagnostics(result)
    for d in found:
        assert d.message and d.evidence and d.fix
    return [d.code for d in found]


def test_clean_data_give_no_warning():
    """A clean simulated campaign (110 rows, every joint moving) gives no plausibility warning."""
    assert codes(*campaign()) == []


def test_metres_under_millimetre_headers_are_flagged():
    """Positions 1000 times too small: large errors and a scale mismatch naming metres under [mm]."""
    ident, valid = campaign()
    found = calibrate(cached_poe("tx60"), dataclasses.replace(ident, positions=ident.positions * 1e-3), method="lm")
    warnings = {d.code: d for d in plausibility_diagnostics(found)}
    assert {"large-errors", "scale-mismatch"} <= set(warnings)
    assert "metres under a [mm] header" in warnings["scale-mismatch"].message


def test_radians_under_degree_headers_are_flagged():
    """Joint values 57 times too small: plain poe42 runs off and is refused naming radians; a prior's fit warns."""
    ident, _ = campaign()
    small = dataclasses.replace(ident, joints=np.radians(ident.joints))
    with pytest.raises(FitRanOff, match=r"the fit ran off .*radians under a \[deg\] header"):
        calibrate(cached_poe("tx60"), small, method="lm", error_model="poe42", prior=None)
    result = calibrate(cached_poe("tx60"), small, method="lm")  # the default holds it with a prior
    warnings = plausibility_diagnostics(result)
    barely = [d for d in warnings if d.code == "joint-barely-moves"]
    assert len(barely) == 6 and all("radians" in d.fix for d in barely)


def test_tracker_frame_data_without_frame_tracker_are_flagged():
    """Rows turned 90 deg and moved 1.5 m, calibrated as base-frame data: the fix names --frame tracker."""
    ident, _ = campaign()
    R = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    moved = dataclasses.replace(
        ident, positions=ident.positions @ R.T + [1.5, 0.3, -0.2], rotations=R @ ident.rotations
    )
    found = codes(moved)
    assert "other-frame" in found and "large-errors" in found
    assert "other-frame" not in codes(moved, frame="tracker")


def test_gross_errors_suggest_outlier_rejection():
    """11 of 110 rows off by ~50 mm: heavy tails, with --outliers reject as the fix; after rejection none."""
    ident, valid = campaign()
    rng = np.random.default_rng(1)
    positions = ident.positions.copy()
    rows = rng.choice(len(ident), 11, replace=False)
    positions[rows] += 0.05 * rng.normal(size=(11, 3)) / np.sqrt(3)
    bad = dataclasses.replace(ident, positions=positions)
    result = calibrate(cached_poe("tx60"), bad, method="lm")
    tails = [d for d in plausibility_diagnostics(result) if d.code == "heavy-tails"]
    assert len(tails) == 1 and "--outliers reject" in tails[0].fix
    assert "heavy-tails" not in codes(bad, outliers="reject")


def test_seven_configurations_are_refused_and_twelve_flagged():
    """7 full poses (42 residuals, 30 parameters at least): refused under every prior; 12 poses: few-configurations."""
    ident, valid = campaign()
    seven = ident.subset(np.arange(len(ident)) < 7)
    with pytest.raises(InputError, match=r"7 distinct configurations give 42 distinct residuals for 30 free param"):
        calibrate(cached_poe("tx60"), seven, validation=valid)
    twelve = ident.subset(np.arange(len(ident)) < 12)
    assert "few-configurations" in codes(twelve, valid)
    with pytest.raises(InputError, match=r"7 distinct configurations give 42 distinct residuals for 42 free"):
        check_enough_configurations(7, 42, 6, source=None)
    check_enough_configurations(14, 42, 6)  # the stated minimum passes
    assert minimum_rows(42, 3) == 28


def test_repeats_of_few_configurations_are_refused_as_few():
    """7 configurations measured 20 times each: still 42 distinct residuals, refused (rows are not geometry)."""
    ident, _ = campaign()
    seven = ident.subset(np.tile(np.arange(7), 20))
    with pytest.raises(InputError, match=r"7 distinct configurations give 42 distinct residuals"):
        calibrate(cached_poe("tx60"), seven, method="lm")


def test_a_joint_that_never_moves_is_flagged():
    """Joint 1 fixed over the identification rows: its parameters are named; validation contradicts the prediction."""
    ident, _ = campaign(joint_1_fixed=True)
    _, valid = campaign()
    result = calibrate(cached_poe("tx60"), ident, method="lm", validation=valid)
    warnings = plausibility_diagnostics(result)
    barely = [d for d in warnings if d.code == "joint-barely-moves"]
    assert len(barely) == 1 and "joint_1" in barely[0].message and "joint_1.dwx" in barely[0].evidence
    assert "prediction-unsupported" in [d.code for d in warnings]

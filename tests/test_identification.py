"""Optimizers (GWO, IGWO, LM) and the two-stage calibration."""

import json

import numpy as np
import pytest

from pincal.exceptions import InputError
from pincal.identification import (
    METHODS,
    CalibrationSettings,
    GreyWolfOptimizer,
    IdentificationResult,
    ImprovedGreyWolfOptimizer,
    LmSettings,
    PackSettings,
    calibrate,
    levenberg_marquardt,
)
from pincal.identification.metrics import evaluate
from pincal.kinematics.poe import PoeModel
from pincal.measurements.datasets import default_campaign, load_default
from pincal.measurements.simulation import hard_truth, simulate_campaign


def sphere(X: np.ndarray) -> np.ndarray:
    """Shifted sphere: minimum 0 at x = 0.3."""
    return np.sum((X - 0.3) ** 2, axis=-1)


@pytest.mark.parametrize("cls", [GreyWolfOptimizer, ImprovedGreyWolfOptimizer])
@pytest.mark.parametrize("c_variant", ["2r", "2ar"])
def test_packs_find_the_minimum_of_a_sphere(cls, c_variant):
    """Both packs, both C variants, bring a 10-D sphere from ~O(1) below 1e-3."""
    opt = cls(PackSettings(n_wolves=20, n_iterations=200, c_variant=c_variant), seed=1)
    res = opt.minimize(sphere, -np.ones(10), np.ones(10))
    assert res.fitness < 1e-3
    assert np.all(np.diff(res.history) <= 0)  # leaders are elitist
    assert res.n_evaluations == 20 * 201 and res.n_iterations == 200 and not res.stopped_early


def test_paper_inertia_variant_runs_and_is_reproducible():
    """IGWO with the printed inertia w = 0.5 + rand() runs; the same seed gives the same result."""
    settings = PackSettings(n_wolves=10, n_iterations=30, inertia="paper")
    a = ImprovedGreyWolfOptimizer(settings, seed=3).minimize(sphere, -np.ones(5), np.ones(5))
    b = ImprovedGreyWolfOptimizer(settings, seed=3).minimize(sphere, -np.ones(5), np.ones(5))
    np.testing.assert_array_equal(a.x, b.x)
    c = ImprovedGreyWolfOptimizer(settings, seed=4).minimize(sphere, -np.ones(5), np.ones(5))
    assert not np.array_equal(a.x, c.x)


def test_initial_wolves_and_early_stop():
    """A wolf placed at the optimum is kept as alpha, and the patience rule stops the run."""
    settings = PackSettings(n_wolves=10, n_iterations=500, patience=5)
    res = ImprovedGreyWolfOptimizer(settings, seed=0).minimize(sphere, -np.ones(4), np.ones(4), initial=[[0.3] * 4])
    assert res.fitness == 0.0 and res.stopped_early and res.n_iterations == 5


def test_pack_settings_are_checked():
    """Bad pack settings raise InputError naming the setting."""
    for kwargs, word in [
        ({"n_wolves": 2}, "3 wolves"),
        ({"c_variant": "3r"}, "c_variant"),
        ({"inertia": "x"}, "inertia"),
    ]:
        with pytest.raises(InputError, match=word):
            PackSettings(**kwargs)
    with pytest.raises(InputError, match="upper > lower"):
        GreyWolfOptimizer().minimize(sphere, np.ones(3), -np.ones(3))


def test_lm_solves_linear_least_squares_in_few_steps():
    """On a linear problem LM lands on the least-squares solution."""
    rng = np.random.default_rng(0)
    A, b = rng.normal(size=(30, 5)), rng.normal(size=30)

    def jac(x):
        return A @ x - b, A

    res = levenberg_marquardt(jac, lambda x: A @ x - b, np.zeros(5))
    np.testing.assert_allclose(res.x, np.linalg.lstsq(A, b, rcond=None)[0], atol=1e-10)
    assert res.converged and res.n_jacobians <= 5


def test_lm_rosenbrock_and_rank_deficiency():
    """LM minimises Rosenbrock's residuals from (-1.2, 1) and copes with an unused parameter."""

    def jac(x):
        r = np.array([10 * (x[1] - x[0] ** 2), 1 - x[0]])
        J = np.array([[-20 * x[0], 10, 0.0], [-1, 0, 0.0]])  # x[2] does not appear
        return r, J

    res = levenberg_marquardt(jac, lambda x: jac(x)[0], np.array([-1.2, 1.0, 0.5]), LmSettings(max_iterations=200))
    np.testing.assert_allclose(res.x[:2], [1, 1], atol=1e-6)
    assert res.x[2] == 0.5 and res.cost < 1e-12


@pytest.fixture(scope="module")
def default_split():
    """The embedded simulated data, split 110/50 with seed 0, and the truth model."""
    nominal, mset = load_default()
    ident, valid = mset.split(110, seed=0)
    return nominal, ident, valid, default_campaign(nominal).truth


def test_two_stage_reaches_the_noise_floor_on_the_default_data(default_split):
    """IGWO+LM validation ACPE and ACAE <= 1.05x the truth model's on the same rows (the noise floor)."""
    nominal, ident, valid, truth = default_split
    result = calibrate(nominal, ident, validation=valid)
    floor = evaluate(truth, valid)
    assert result.validation_after.acpe_mm <= 1.05 * floor.acpe_mm
    assert result.validation_after.acae_deg <= 1.05 * floor.acae_deg
    assert isinstance(result, IdentificationResult) and isinstance(result.model, PoeModel)
    assert [s.name for s in result.stages] == ["lm-probe", "igwo", "lm"]


@pytest.mark.parametrize("method", METHODS)
def test_every_method_improves_on_the_nominal_model(method, default_split):
    """Methods with LM reach 1.05x the noise floor on validation; GWO/IGWO alone at least halve the nominal error."""
    nominal, ident, valid, truth = default_split
    result = calibrate(nominal, ident, method=method, validation=valid)
    assert result.method == method
    if "lm" in method:
        assert result.validation_after.acpe_mm <= 1.05 * evaluate(truth, valid).acpe_mm
    else:  # the paper's global stage alone, unseeded, 30 wolves x 100 iterations (0.43-0.46 here)
        (stage,) = result.stages
        assert stage.fitness < 0.5 * stage.history[0]  # the pack's eq. 13 fitness, from the nominal model's
        assert result.validation_after.acpe_mm < 0.5 * result.validation_before.acpe_mm
        assert result.identification_after.acpe_mm < 0.5 * result.identification_before.acpe_mm


def test_report_is_json_ready_with_the_documented_keys(default_split):
    """report() survives json.dumps and holds the README's schema keys."""
    nominal, ident, valid, _ = default_split
    report = calibrate(nominal, ident, validation=valid).report()
    text = json.dumps(report)
    assert "NaN" not in text
    for section in ("identification", "validation"):
        for when in ("before", "after"):
            assert set(report[section][when]) >= {"acpe_mm", "acae_deg", "max_mm", "rms_mm", "n"}
    for key in ("method", "error_model", "n_parameters", "observability", "parameters", "timing_s"):
        assert key in report
    assert report["data"]["simulated"] is True
    assert report["n_parameters"] == 42 and len(report["parameters"]["values"]) == 42
    assert {"O1", "O2", "O3", "O4", "O5"} <= set(report["observability"])
    assert report["timing_s"]["total"] > 0
    assert np.asarray(report["parameters"]["paper_table"]["values"]).shape == (6, 7)


def test_table_and_progress(default_split):
    """table() prints the nominal row and each stage; the progress callback sees every stage."""
    nominal, ident, valid, _ = default_split
    seen = set()
    result = calibrate(nominal, ident, validation=valid, progress=lambda stage, k, n, best: seen.add(stage))
    text = result.table()
    assert "nominal model" in text and "SIMULATED" in text and "igwo" in text
    assert seen == {"cross-validation", "igwo"}  # the probe is the cross-validation's fit; igwo kept it
    assert "xi_SH" in result.paper_table_text()


def test_revolute_model_calibrates(default_split):
    """The revolute error model calibrates too (worse here: the Table 2 truth has gains and pitches)."""
    nominal, ident, valid, _ = default_split
    result = calibrate(nominal, ident, error_model="revolute", validation=valid)
    assert result.error_model.n_params == 30
    assert result.validation_after.acpe_mm < 0.5 * result.validation_before.acpe_mm
    w = result.model.twists[:, 3:]
    np.testing.assert_allclose(np.linalg.norm(w, axis=1), 1.0, atol=1e-14)


def test_the_global_stage_recovers_a_start_lm_alone_cannot():
    """Joint offsets up to 2.8 rad (SIMULATED): LM alone stays >100x the noise floor; plain IGWO+LM reaches it.

    One case found by a search over hard truths (``hard_truth`` seeds 0-7 at 2.5 and 2.8 rad, 60
    poses: LM alone failed on 8 of 16; the paper's plain sequence, a random pack then LM, reached
    the floor on 3 of those 8 for at least one pack seed, on this one for all 3 tried): the pack's
    best wolf starts LM in the truth's basin. pincal's default seeds the pack with the failed LM
    probe and keeps it here (the pack finds nothing below it).
    """
    nominal = load_default()[0]
    truth = hard_truth(nominal, 3, offset_rad=2.8)
    data = simulate_campaign(nominal, truth, 60, seed=3).measurements
    floor = evaluate(truth, data).acpe_mm
    fixed = {"error_model": "poe42", "prior": None, "compliance": None}
    lm = calibrate(nominal, data, method="lm", **fixed)
    assert lm.identification_after.acpe_mm > 100 * floor
    for seed in (0, 1):
        plain = calibrate(nominal, data, settings=CalibrationSettings(seed_with_lm=False), seed=seed, **fixed)
        assert [s.name for s in plain.stages] == ["igwo", "lm"] and plain.chosen == "lm"
        assert plain.identification_after.acpe_mm <= 1.05 * floor
        assert plain.stage("lm").cost < 1e-4 * lm.stage("lm").cost


def test_bad_method_and_validation_rows(default_split):
    """An unknown method or validation rows of the wrong width raise InputError."""
    nominal, ident, _, _ = default_split
    with pytest.raises(InputError, match="igwo\\+lm, lm"):
        calibrate(nominal, ident, method="pso")
    from pincal.measurements import MeasurementSet

    with pytest.raises(InputError, match="joint values per row"):
        calibrate(nominal, ident, method="lm", validation=MeasurementSet(np.zeros((2, 5)), np.zeros((2, 3))))

"""BLAS threads of pincal's numerics (pincal.threads) and the global stage's sample of configurations."""

import dataclasses

import numpy as np
import pytest
from threadpoolctl import threadpool_info

from pincal.identification import CalibrationSettings, calibrate
from pincal.identification.global_sample import global_stage_fitness, sample_configurations
from pincal.identification.identifiability import FreeParameters
from pincal.identification.residuals import CalibrationProblem
from pincal.kinematics.error_model import Poe42
from pincal.measurements.datasets import load_default
from pincal.threads import blas_threads


def blas_thread_counts() -> list[int]:
    return [pool["num_threads"] for pool in threadpool_info() if pool["user_api"] == "blas"]


def test_calibrate_runs_on_one_blas_thread_and_restores_the_setting():
    """Inside calibrate every BLAS pool has one thread; after it, the pools are as before."""
    poe, data = load_default()
    before = blas_thread_counts()
    seen: list[list[int]] = []
    calibrate(poe, data.subset(np.arange(40)), progress=lambda *a: seen.append(blas_thread_counts()))
    assert seen and all(counts == [1] * len(before) for counts in seen)
    assert blas_thread_counts() == before


def test_blas_threads_none_leaves_the_libraries_setting():
    """``with blas_threads(None)`` keeps the BLAS's own thread count inside calibrate."""
    poe, data = load_default()
    before = blas_thread_counts()
    seen: list[list[int]] = []
    with blas_threads(None):
        calibrate(poe, data.subset(np.arange(40)), method="lm", progress=lambda *a: seen.append(blas_thread_counts()))
    assert seen and all(counts == before for counts in seen)
    with pytest.raises(ValueError, match="positive number"):
        with blas_threads(0):
            pass


def test_global_sample_keeps_whole_configurations_and_the_parameters():
    """The sample holds that many configurations, all rows of each, in file order, seeded; the fitness is scaled."""
    poe, data = load_default()
    doubled = data.subset(np.repeat(np.arange(len(data)), 2))  # two rows (e.g. reflectors) per configuration
    free = FreeParameters(CalibrationProblem(Poe42(poe), doubled), np.ones(42, dtype=bool))
    assert global_stage_fitness(free, None, 0) == (free.fitness, None)
    assert global_stage_fitness(free, 160, 0) == (free.fitness, None)
    sampled = sample_configurations(free, 50, 3)
    m = sampled.problem.measurements
    assert m.n_configurations == 50 and len(m) == 100 and sampled.n_params == free.n_params
    assert np.all(np.bincount(m.configuration_ids) == 2)
    assert np.all(np.diff(m.rows) >= 0)  # file order kept
    assert np.array_equal(sample_configurations(free, 50, 3).problem.measurements.rows, m.rows)  # seeded
    fitness, n = global_stage_fitness(free, 50, 3)
    q = np.random.default_rng(4).normal(scale=1e-4, size=(3, 42))
    assert n == 50
    np.testing.assert_allclose(fitness(q), 320 / 100 * sampled.fitness(q))  # scaled to all 320 rows
    np.testing.assert_allclose(fitness(q), free.fitness(q), rtol=0.3)  # an estimate of the full fitness


def test_sampled_global_stage_reaches_the_full_fit():
    """Plain IGWO+LM (LM starts from the pack's best): sampled to 60 of 160 configurations, it ends where all rows do.

    With ``seed_with_lm=False`` the global stage's result is LM's only start, so the two runs'
    global stages differ (the sampled one sees 60 configurations) while LM on every row brings
    both to the same fit (to 1e-6 mm); the sampled pack's best, scored on all rows, is well
    below the nominal model's fitness (it led the pack downhill on the whole set, not on noise).
    """
    poe, data = load_default()
    fixed = {"error_model": "poe42", "prior": None, "compliance": None}
    plain = CalibrationSettings(seed_with_lm=False, seeded_configurations=None)
    full = calibrate(poe, data, settings=dataclasses.replace(plain, global_configurations=None), **fixed)
    sampled = calibrate(poe, data, settings=dataclasses.replace(plain, global_configurations=60), **fixed)
    assert "60 sampled configurations" in sampled.stage("igwo").note
    assert "sampled" not in full.stage("igwo").note
    assert full.chosen == sampled.chosen == "lm"
    assert not np.allclose(full.stage("igwo").parameters, sampled.stage("igwo").parameters)
    nominal_fitness = float(CalibrationProblem(Poe42(poe), data).fitness(np.zeros(42)))
    assert sampled.stage("igwo").fitness < 0.6 * nominal_fitness  # scored on all 160 configurations
    a, b = full.identification_after, sampled.identification_after
    assert abs(a.acpe_mm - b.acpe_mm) < 1e-6 and abs(a.acae_deg - b.acae_deg) < 1e-6


def test_import_pincal_does_not_import_scipy_linalg():
    """`import pincal` leaves scipy.linalg unloaded (LM's damped solve uses numpy's Cholesky)."""
    import subprocess
    import sys

    code = "import sys, pincal; print('scipy.linalg' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "False"


def test_lm_reuses_a_given_start_jacobian():
    """LM given (r, J) at the start skips that evaluation and reaches the same estimate."""
    from pincal.identification import levenberg_marquardt

    poe, data = load_default()
    problem = CalibrationProblem(Poe42(poe), data.subset(np.arange(30)))
    x0 = problem.zero()
    plain = levenberg_marquardt(problem.jacobian, problem.residuals, x0)
    given = levenberg_marquardt(problem.jacobian, problem.residuals, x0, at_start=problem.jacobian(x0))
    assert given.n_jacobians == plain.n_jacobians - 1
    np.testing.assert_array_equal(given.x, plain.x)

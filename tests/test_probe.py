"""The touch-probe and ball-bar kinds: Jacobians, closed-form starts, gauge maps, validation rows."""

from __future__ import annotations

import functools

import numpy as np
import pytest
from conftest import check_jacobian

from pincal.exceptions import InputError
from pincal.identification.kinds import BallBar, BaseFrame, TouchProbe, make_kind
from pincal.identification.kinds.contact_geometry import fit_plane, fit_sphere, pivot_calibration
from pincal.identification.residuals import CalibrationProblem
from pincal.kinematics import lie
from pincal.kinematics.error_model import Poe42, RevoluteErrors
from pincal.measurements import MeasurementSet
from pincal.measurements.contact_simulation import simulate_contacts
from pincal.measurements.features import Feature
from pincal.measurements.simulation import TX60_CAMPAIGN_BOX

TOOL = np.array([0.004, -0.006, 0.12])


@functools.cache
def noiseless(tx60, layouts: tuple[str, ...], n_rows: int = 48, seed: int = 0):
    """SIMULATED rows of the nominal TX60 itself, without noise (the tool point on its features exactly)."""
    return simulate_contacts(tx60, tx60, layouts, n_rows, seed, 0.0, TOOL, workspace=TX60_CAMPAIGN_BOX)


def mixed_set(tx60, rng):
    """Rows at random configurations on a point, a sphere, two planes and pairs (not consistent: for Jacobians)."""
    Q = tx60.random_configurations(40, rng)
    labels = ["a"] * 8 + ["s"] * 8 + ["p"] * 4 + ["q"] * 4 + [f"b{i}" for i in range(8) for _ in range(2)]
    features = {"a": Feature("point"), "s": Feature("sphere", radius_m=0.05), "p": Feature("plane")}
    features |= {"q": Feature("plane")} | {f"b{i}": Feature("pair", length_m=0.2) for i in range(8)}
    return MeasurementSet.from_contacts(Q, labels, features)


@pytest.mark.parametrize("error_model", [Poe42, RevoluteErrors])
def test_probe_jacobian_matches_central_differences(tx60, error_model):
    """Points, spheres, planes and pairs: the chain, tool-point and feature columns equal central differences."""
    rng = np.random.default_rng(1)
    kind = TouchProbe(mixed_set(tx60, rng), TOOL + 0.01).started(tx60)
    assert kind.spread0 is None  # a sphere and pairs hold lengths: no normalisation
    problem = CalibrationProblem(error_model(tx60), kind)
    check_jacobian(problem, rng.normal(scale=2e-3, size=problem.n_params), atol=1e-10)


def test_scale_free_jacobian_with_the_spread_normalisation(tx60):
    """Without a length the residuals are normalised by the tool points' spread; its rank-one term is right too."""
    rng = np.random.default_rng(2)
    Q = tx60.random_configurations(24, rng)
    features = {"a": Feature("point"), "p": Feature("plane"), "q": Feature("plane")}
    mset = MeasurementSet.from_contacts(Q, ["a"] * 8 + ["p"] * 8 + ["q"] * 8, features)
    kind = TouchProbe(mset, TOOL).started(tx60)
    assert kind.spread0 is not None and not kind.fixes_scale
    problem = CalibrationProblem(Poe42(tx60), kind)
    p = rng.normal(scale=2e-3, size=problem.n_params)
    check_jacobian(problem, p, atol=1e-10)
    raw = TouchProbe(mset, TOOL, start=kind.start)  # the same without the nominal model: unnormalised
    x = lie.act(problem.poses(p), problem.kind.solution(problem.nuisance(p))[0][None])
    spread = np.sqrt(np.mean(np.sum((x - x.mean(axis=0)) ** 2, axis=1)))
    np.testing.assert_allclose(
        kind.residuals(problem.poses(p), problem.nuisance(p)),
        kind.spread0 / spread * raw.residuals(problem.poses(p), problem.nuisance(p)),
        rtol=1e-12,
    )


def test_errors_are_the_residuals_as_vectors(tx60):
    """Each item's error vector is as long as its residual and brings the predicted point onto the feature."""
    rng = np.random.default_rng(3)
    kind = TouchProbe(mixed_set(tx60, rng), TOOL).started(tx60)
    problem = CalibrationProblem(Poe42(tx60), kind)
    p = rng.normal(scale=1e-3, size=problem.n_params)
    T, nu = problem.poses(p), problem.nuisance(p)
    r = kind.residuals(T, nu)
    dp, dphi = kind.errors(T, nu)
    assert dphi is None and dp.shape == (kind.layout.n_items, 3)
    sizes = np.sqrt(np.add.reduceat(r * r, kind.layout.item_offsets[:-1]))
    np.testing.assert_allclose(np.linalg.norm(dp, axis=1), sizes, rtol=1e-12)
    t, geometry = kind.solution(nu)
    plane_rows = np.flatnonzero(np.asarray(kind.measurements.targets) == kind.labels.index("p"))
    x = lie.act(T[plane_rows], t[None])
    items = [m for m, rows in enumerate(kind.layout.item_rows) if rows[0] in plane_rows]
    moved = x + dp[items]
    np.testing.assert_allclose(moved @ geometry["p"].normal, geometry["p"].offset, atol=1e-12)


def test_closed_form_fits_recover_exact_geometry():
    """Pivot calibration, the sphere fit with a known radius and the plane fit are exact on exact points."""
    rng = np.random.default_rng(4)
    T = lie.exp6(rng.normal(scale=[0.2, 0.2, 0.2, 1, 1, 1], size=(20, 6)))
    t, c = np.array([0.01, 0.02, 0.15]), np.array([[0.4, 0.1, 0.2], [0.3, -0.2, 0.1]])
    which = np.arange(20) % 2
    T[:, :3, 3] = c[which] - T[:, :3, :3] @ t  # every tool point on its pivot
    t_fit, c_fit = pivot_calibration(T, which, 2)
    np.testing.assert_allclose(t_fit, t, atol=1e-12)
    np.testing.assert_allclose(c_fit, c, atol=1e-12)
    u = rng.normal(size=(30, 3))
    u[:, 2] = np.abs(u[:, 2])
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    np.testing.assert_allclose(fit_sphere(c[0] + 0.025 * u, 0.025), c[0], atol=1e-12)
    n = np.array([0.1, -0.2, 1.0]) / np.linalg.norm([0.1, -0.2, 1.0])
    points = rng.normal(size=(30, 3))
    points -= np.outer(points @ n - 0.3, n)
    n_fit, d_fit = fit_plane(points)
    assert abs(abs(n_fit @ n) - 1) < 1e-12 and abs(d_fit * np.sign(n_fit @ n) - 0.3) < 1e-12
    with pytest.raises(InputError, match="vary enough"):
        pivot_calibration(np.broadcast_to(T[0], (5, 4, 4)), np.zeros(5, dtype=int), 1)


@pytest.mark.parametrize("layouts", [("point",), ("plane",), ("sphere", "pair")])
def test_started_kind_has_zero_residuals_on_the_true_robot(tx60, layouts):
    """On noise-free rows of the nominal robot the closed-form starts (no tool point given) fit exactly."""
    sim = noiseless(tx60, layouts)
    kind = TouchProbe(sim.measurements).started(tx60)
    problem = CalibrationProblem(Poe42(tx60), kind)
    from pincal.identification.lm import LmSettings
    from pincal.identification.preparation import registered_nominal

    p = registered_nominal(problem, LmSettings())
    assert np.abs(problem.kind.residuals(problem.poses(p), problem.nuisance(p))).max() < 1e-9
    np.testing.assert_allclose(kind.solution(problem.nuisance(p))[0], TOOL, atol=1e-7)


def test_rebase_and_rescale_keep_the_residuals(tx60):
    """rebase(X) with the kinematics moved keeps every item's residual length (a pivot's turns); rescale too."""
    from pincal.identification.gauge import rescaled
    from pincal.identification.tracker import rebase

    rng = np.random.default_rng(5)
    for layouts in (("point", "plane"), ("sphere", "pair")):
        kind = TouchProbe(noiseless(tx60, layouts).measurements, TOOL).started(tx60)
        em = Poe42(tx60)
        problem = CalibrationProblem(em, kind)
        p = rng.normal(scale=1e-3, size=problem.n_params)
        X = lie.exp6(rng.normal(scale=0.1, size=6))
        moved = p.copy()
        moved[problem.kinematic_block] = em.parameters_of(rebase(problem.poe(p), X))
        moved[problem.nuisance_block] = kind.rebase(problem.nuisance(p), X)
        np.testing.assert_allclose(problem.item_norms(moved), problem.item_norms(p), atol=1e-9)
        if layouts == ("point", "plane"):  # normalised: invariant under the scale as well
            scaled = p.copy()
            scaled[problem.kinematic_block] = em.parameters_of(rescaled(problem.poe(p), 1.01))
            scaled[problem.nuisance_block] = kind.rescale(problem.nuisance(p), 1.01)
            np.testing.assert_allclose(problem.weighted(scaled), problem.weighted(p), atol=1e-9)
        else:  # a radius and a length: the residuals change
            scaled = p.copy()
            scaled[problem.kinematic_block] = em.parameters_of(rescaled(problem.poe(p), 1.01))
            scaled[problem.nuisance_block] = kind.rescale(problem.nuisance(p), 1.01)
            assert np.abs(problem.weighted(scaled) - problem.weighted(p)).max() > 1.0


def test_validation_rows_fit_a_feature_the_identification_never_touched(tx60):
    """carry() keeps the fitted features and fits, with the model held, a plane only the validation rows touch."""
    sim = noiseless(tx60, ("point", "plane"), 60)
    mset = sim.measurements
    targets = np.asarray(mset.targets)
    plane3 = mset.target_labels.index("plane3")
    kind = TouchProbe(mset.subset(targets != plane3), TOOL).started(tx60)
    problem = CalibrationProblem(Poe42(tx60), kind)
    held = problem.held_out(mset.subset(targets == plane3))
    dp, _ = held.errors(problem.zero())
    assert np.abs(dp).max() < 1e-9
    bad = MeasurementSet.from_contacts(mset.joints[:4], ["plane3"] * 4, {"plane3": Feature("sphere", radius_m=0.1)})
    with pytest.raises(InputError, match="feature 'plane3' is a sphere of radius 100 mm, in the identification rows"):
        problem.held_out(bad)
    few = mset.subset(np.flatnonzero(targets == plane3)[:2])
    with pytest.raises(InputError, match="fitting it needs 3"):
        held = problem.held_out(few)
        held.errors(problem.zero())


def test_kinds_refuse_the_wrong_rows(tx60):
    """The base frame refuses rows without a reading, the probe rows with readings, the ball bar non-pairs."""
    contacts = noiseless(tx60, ("point",), 8).measurements
    with pytest.raises(InputError, match="use frame 'probe'"):
        BaseFrame(contacts)
    with pytest.raises(InputError, match="use frame 'probe'"):
        make_kind("ball-bar", contacts)
    Q = tx60.random_configurations(3, 0)
    with pytest.raises(InputError, match="these rows hold readings"):
        TouchProbe(MeasurementSet(Q, tx60.forward(Q)[:, :3, 3]))
    pairs = noiseless(tx60, ("pair",), 8).measurements
    assert isinstance(make_kind("ball-bar", pairs), BallBar) and make_kind("ball-bar", pairs).fixes_scale
    with pytest.raises(InputError, match="pair 'bar1' has 1 of its 2 rows"):
        TouchProbe(pairs.subset([0, 2, 3]))
    with pytest.raises(InputError, match="one tool point"):
        TouchProbe(contacts, np.zeros((2, 3)))


def test_cross_validation_sample_keeps_ball_bar_pairs_whole(tx60):
    """The model choice's sample of configurations draws split units: each pair with both rows or none."""
    from pincal.identification.selection import sample_configurations

    mset = mixed_set(tx60, np.random.default_rng(8))  # 24 single rows and 8 pairs: 32 units
    assert mset.n_split_units == 32
    targets = np.asarray(mset.targets)
    pairs = [k for k, f in enumerate(mset.features) if f.kind == "pair"]
    for seed in range(5):
        kept = sample_configurations(mset, 12, seed)
        assert len(np.unique(mset.split_units[kept])) == 12
        assert all(np.sum(kept[targets == k]) in (0, 2) for k in pairs)
        assert any(np.sum(kept[targets == k]) == 2 for k in pairs)
    assert sample_configurations(mset, 32, 0).all()

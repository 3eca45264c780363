"""The kinds' hooks for the view and pose selection: drawings, rebuilding from the fitted state, candidate rows."""

from __future__ import annotations

import json

import numpy as np
import pytest

from pincal import lie
from pincal.exceptions import InputError
from pincal.identification.kinds import KINDS, Drawing, Feature, HandSensor
from pincal.identification.kinds.model_drawing import model_drawing
from pincal.identification.result import json_ready
from pincal.identification.sensor_poses import plan_sensor_views
from pincal.measurements.simulation import random_truth

MOUNT = lie.exp6(np.array([0.01, -0.02, 0.12, 0.2, -0.1, 1.5]))
TARGETS = np.array([[0.35, 0.2, 0.1], [0.1, -0.4, 0.3]])
STYLUS = [0.004, -0.006, 0.12]  # a probe's tool point in the flange frame [m]
FEATURES = (
    Feature("P1", "point", np.array([0.4, 0.1, 0.2])),
    Feature("S1", "sphere", np.array([0.35, -0.2, 0.15]), radius=0.025),
    Feature("F1", "plane", np.array([0.3, 0.3, 0.1]), normal=np.array([0.0, 0.2, 1.0]), extent=0.05),
)

#: Planning options of every kind (a kind added to KINDS must add its own here).
OPTIONS = {
    "base": {"tool_points": [[0.0, 0.0, 0.0], [0.03, 0.01, 0.05]]},
    "tracker": {"orientation": False},
    "hand": {"targets": TARGETS, "sensor_pose": MOUNT, "range_m": 0.05, "orientation": False},
    "probe": {"features": FEATURES, "tool_points": STYLUS, "length_m": 0.3},
    "ball-bar": {"tool_points": STYLUS, "length_m": 0.3},
}


@pytest.fixture(scope="module")
def candidates():
    """Views of two targets planned for a TX60 (nominal model), and each probe kind's own planned contacts."""
    from conftest import cached_poe

    poe = cached_poe("tx60")
    Q = HandSensor.candidate_configurations(
        poe, 24, np.random.default_rng(0), targets=TARGETS, sensor_pose=MOUNT, range_m=0.03
    )
    planned = {frame: Q for frame in ("base", "tracker", "hand")}
    for frame in ("probe", "ball-bar"):
        planned[frame] = KINDS[frame].candidate_configurations(poe, 24, np.random.default_rng(1), **OPTIONS[frame])
    return poe, planned


def on_feature_m(feature, points):
    """Distance of points from a drawn feature [m]: a point, a sphere's surface, a plane, a bar's far end."""
    w = points - feature.centre
    if feature.shape == "point":
        return np.linalg.norm(w, axis=1)
    if feature.shape == "sphere":
        return np.abs(np.linalg.norm(w, axis=1) - feature.radius)
    if feature.shape == "plane":
        return np.abs(w @ feature.normal)
    return np.linalg.norm(w - feature.extent * feature.normal, axis=1)


def test_every_kind_has_planning_options_here():
    """The table above names every kind, so that a new kind's hooks are tested too."""
    assert set(OPTIONS) == set(KINDS)


@pytest.mark.parametrize("frame", sorted(KINDS))
def test_candidate_rows_are_the_nominal_models_readings(frame, candidates):
    """Noise-free candidate rows have zero residuals at the kind's zero nuisance (the nominal model's truth)."""
    poe, planned = candidates
    Q = planned[frame]
    rows = KINDS[frame].candidate_rows(poe, Q, **OPTIONS[frame])
    kind = rows.kind
    T = poe.forward(kind.measurements.joints)
    np.testing.assert_allclose(kind.residuals(T, np.zeros(kind.n_params)), 0.0, atol=1e-12)
    assert kind.measurements.is_simulated
    items = kind.layout.item_rows[:, 0]
    np.testing.assert_allclose(kind.measurements.joints[items], Q[rows.item_candidate], atol=0)


@pytest.mark.parametrize("frame", sorted(KINDS))
def test_from_state_rebuilds_the_kind_from_its_fitted_state(frame, candidates):
    """from_state(state(nu)), also through JSON (report.json), predicts at zero nuisance what the kind does at nu."""
    poe, planned = candidates
    kind = KINDS[frame].candidate_rows(poe, planned[frame], **OPTIONS[frame]).kind
    nu = np.random.default_rng(1).normal(scale=1e-3, size=kind.n_params)
    T = random_truth(poe, 2)[0].forward(kind.measurements.joints)
    state = json.loads(json.dumps(json_ready(kind.state(nu))))
    again = KINDS[frame].from_state(kind.measurements, state)
    np.testing.assert_allclose(again.residuals(T, np.zeros(again.n_params)), kind.residuals(T, nu), atol=1e-12)


@pytest.mark.parametrize("frame", sorted(KINDS))
def test_drawing_distances_are_the_position_errors(frame, candidates):
    """Each drawn point's predicted-to-expected distance is its item's position error; features hold their points."""
    poe, planned = candidates
    kind = KINDS[frame].candidate_rows(poe, planned[frame], **OPTIONS[frame]).kind
    nu = np.random.default_rng(3).normal(scale=1e-3, size=kind.n_params)
    T = random_truth(poe, 4)[0].forward(kind.measurements.joints)
    drawing = kind.drawing(T, nu)
    dp, _ = kind.errors(T, nu)
    assert drawing.n_points == len(dp) and np.all(drawing.errors_m() > 0)
    np.testing.assert_allclose(drawing.errors_m(), np.linalg.norm(dp, axis=1), rtol=1e-12)
    np.testing.assert_array_equal(drawing.rows, kind.layout.item_rows[:, 0])
    for f, feature in enumerate(drawing.features):
        mine = drawing.features_of == f
        assert mine.any() and np.all(on_feature_m(feature, drawing.expected[mine]) < 1e-12), feature.label


def test_hand_drawing_places_each_reading_and_draws_the_targets(candidates):
    """Hand sensor: predicted = S_j y_j in the base frame, expected = its target's centre; the targets are points."""
    poe, planned = candidates
    Q = planned["hand"]
    kind = HandSensor.candidate_rows(poe, Q, **OPTIONS["hand"]).kind
    nu = np.random.default_rng(5).normal(scale=1e-3, size=kind.n_params)
    T = random_truth(poe, 6)[0].forward(kind.measurements.joints)
    drawing = kind.drawing(T, nu)
    S = T @ kind.mount(nu)
    y = kind.measurements.positions
    np.testing.assert_allclose(drawing.predicted, np.einsum("nij,nj->ni", S[:, :3, :3], y) + S[:, :3, 3], atol=1e-15)
    centres = kind.target_positions(nu)
    np.testing.assert_allclose(drawing.expected, centres[kind.measurements.targets], atol=0)
    assert [(f.label, f.shape) for f in drawing.features] == [("T1", "point"), ("T2", "point")]
    np.testing.assert_allclose(np.array([f.centre for f in drawing.features]), centres, atol=0)
    np.testing.assert_allclose(drawing.predicted - drawing.expected, kind.errors(T, nu)[0], atol=1e-15)
    assert drawing.expected_label == "target"


def test_hand_candidates_see_their_targets_from_varied_sides(candidates):
    """Planned views put a target within range of the sensor's origin, inside the limits, from many directions."""
    poe, planned = candidates
    Q = planned["hand"]
    assert len(Q) == 24 and np.all((Q >= poe.lower) & (Q <= poe.upper))
    S = poe.forward(Q) @ MOUNT
    which = np.arange(24) % 2  # the targets in turn
    local = lie.act(lie.inverse(S), TARGETS[which])
    assert np.linalg.norm(local, axis=1).max() <= 0.03 + 1e-9
    view = S[:, :3, 2]  # the sensor's z axis in the base frame
    for k in range(2):
        axes = view[which == k]
        assert np.linalg.norm(axes.mean(axis=0)) < 0.8  # not all from one side: unit vectors spread out
    rows = HandSensor.candidate_rows(poe, Q, targets=TARGETS, sensor_pose=MOUNT, range_m=0.03)
    seen = np.linalg.norm(lie.act(lie.inverse(S)[:, None], TARGETS[None]), axis=2) <= 0.03
    assert len(rows.item_candidate) == seen.sum()  # a row per candidate and target in range, no more
    box = (np.array([-1.0, -1.0, 0.15]), np.array([1.0, 1.0, 1.0]))  # about half the views put the tool lower
    high = plan_sensor_views(poe, TARGETS[:1], MOUNT, 6, np.random.default_rng(7), 0.03, workspace=box)
    assert len(high) >= 3 and np.all(poe.forward(high)[:, 2, 3] >= 0.15)


def test_hand_candidate_rows_refuse_what_they_cannot_use(candidates):
    """No targets, a target out of every view, or an option the kind does not take: one clear error each."""
    poe, planned = candidates
    Q = planned["hand"]
    with pytest.raises(InputError, match="give each one's position in the base frame"):
        HandSensor.candidate_rows(poe, Q)
    with pytest.raises(InputError, match="none of the 24 candidates puts a target within 1 mm"):
        HandSensor.candidate_rows(poe, Q, targets=[[3.0, 0.0, 0.0]], range_m=0.001)
    with pytest.raises(InputError, match="frame 'hand' plans with no tool_points"):
        HandSensor.candidate_rows(poe, Q, targets=TARGETS, tool_points=[[0, 0, 0]])
    with pytest.raises(InputError, match="no configuration within the joint limits puts the sensor within 20 mm"):
        plan_sensor_views(poe, [[5.0, 0.0, 0.0]], MOUNT, 3, np.random.default_rng(0))


def test_from_state_names_what_is_missing(candidates):
    """A kind_state without the targets, or with a wrongly shaped mounting, is refused naming the entry."""
    poe, planned = candidates
    Q = planned["hand"]
    kind = HandSensor.candidate_rows(poe, Q, **OPTIONS["hand"]).kind
    state = json_ready(kind.state(np.zeros(kind.n_params)))
    with pytest.raises(InputError, match=r"kind_state.target_positions: missing"):
        HandSensor.from_state(kind.measurements, {**state, "target_positions": None})
    with pytest.raises(InputError, match=r"kind_state.sensor_pose: expected finite numbers of shape \(4, 4\)"):
        HandSensor.from_state(kind.measurements, {**state, "sensor_pose": [[1, 0, 0], [0, 1, 0], [0, 0, 1]]})


def test_validation_rows_of_a_new_target_draw_it_refitted(candidates):
    """model_drawing: validation rows of a target identification never saw add it, at the mean of their placements."""
    poe, planned = candidates
    Q = planned["hand"]
    kind = HandSensor.candidate_rows(poe, Q, **OPTIONS["hand"]).kind
    m = kind.measurements
    first, second = np.flatnonzero(m.targets == 0), np.flatnonzero(m.targets == 1)
    ident = HandSensor(m.subset(first), MOUNT, ("T1",), kind.targets0[:1], False)
    truth = random_truth(poe, 8)[0]
    drawing = model_drawing(ident, np.zeros(ident.n_params), truth, m.subset(second))
    assert [f.label for f in drawing.features] == ["T1", "T2"]
    new = drawing.features_of == 1
    assert new.sum() == len(second) and np.all(drawing.rows[new] >= len(first))
    np.testing.assert_allclose(drawing.features[1].centre, drawing.predicted[new].mean(axis=0), atol=1e-12)
    rms = drawing.feature_rms_m()
    np.testing.assert_allclose(
        rms[1], np.sqrt(np.mean(np.sum((drawing.predicted[new] - drawing.features[1].centre) ** 2, axis=1)))
    )


def test_drawings_join_by_label_and_move_rigidly():
    """Drawing.joined merges features by label and renumbers them; moved carries points, centres and normals."""
    a = Drawing(
        np.zeros((2, 3)), np.ones((2, 3)), np.arange(2), (Feature("A", "point", np.zeros(3)),), np.array([0, -1])
    )
    plane = Feature("P", "plane", np.ones(3), normal=np.array([0.0, 0.0, 1.0]), extent=0.1)
    b = Drawing(
        np.zeros((3, 3)),
        np.ones((3, 3)),
        np.arange(3),
        (plane, Feature("A", "point", np.zeros(3))),
        np.array([1, 0, -1]),
    )
    c = a.joined(b, 2)
    assert [f.label for f in c.features] == ["A", "P"]
    np.testing.assert_array_equal(c.features_of, [0, -1, 0, 1, -1])
    np.testing.assert_array_equal(c.rows, [0, 1, 2, 3, 4])
    X = lie.exp6(np.array([0.1, 0.2, 0.3, 0.0, 0.0, np.pi / 2]))
    moved = c.moved(X)
    np.testing.assert_allclose(moved.features[1].normal, [0, 0, 1], atol=1e-12)
    np.testing.assert_allclose(moved.expected, lie.act(X, c.expected), atol=1e-15)
    np.testing.assert_allclose(moved.features[1].centre, lie.act(X, np.ones(3)), atol=1e-15)
    with pytest.raises(ValueError, match="shape 'cube'"):
        Feature("C", "cube", np.zeros(3))


def test_probe_from_state_keeps_the_normalisation_of_data_without_a_length(candidates):
    """Pivots and a plane only (no length): state holds the spread normalising the residuals; from_state restores it."""
    poe, _ = candidates
    options = {"features": FEATURES[::2], "tool_points": STYLUS}
    Q = KINDS["probe"].candidate_configurations(poe, 16, np.random.default_rng(4), **options)
    kind = KINDS["probe"].candidate_rows(poe, Q, **options).kind
    assert not kind.fixes_scale and kind.spread0 is not None
    nu = np.random.default_rng(5).normal(scale=1e-3, size=kind.n_params)
    T = random_truth(poe, 7)[0].forward(kind.measurements.joints)
    state = json.loads(json.dumps(json_ready(kind.state(nu))))
    assert state["spread_m"] == kind.spread0
    again = KINDS["probe"].from_state(kind.measurements, state)
    np.testing.assert_allclose(again.residuals(T, np.zeros(again.n_params)), kind.residuals(T, nu), atol=1e-12)
    plane = state["features"]["F1"]
    on_plane = int(np.sum(kind.measurements.targets == kind.labels.index("F1")))
    assert set(plane) == {"kind", "n_rows", "normal", "offset_m"} and plane["n_rows"] == on_plane > 0


def test_probe_from_state_names_what_is_wrong(candidates):
    """A kind_state without a touched feature, of another kind, or with a bad plane or centre: refused, entry named."""
    poe, planned = candidates
    kind = KINDS["probe"].candidate_rows(poe, planned["probe"], **OPTIONS["probe"]).kind
    state = json_ready(kind.state(np.zeros(kind.n_params)))
    features = state["features"]
    for broken, message in (
        ({k: v for k, v in features.items() if k != "S1"}, r"kind_state.features.S1: missing"),
        ({**features, "P1": {**features["P1"], "kind": "sphere"}}, r"kind_state.features.P1: a sphere, the rows touch"),
        ({**features, "F1": {**features["F1"], "normal": [0, 0, 0]}}, r"features.F1.normal: expected a non-zero"),
        ({**features, "S1": {**features["S1"], "centre_m": [1, 2]}}, r"features.S1.centre_m: expected finite numbers"),
    ):
        with pytest.raises(InputError, match=message):
            KINDS["probe"].from_state(kind.measurements, {**state, "features": broken})
    with pytest.raises(InputError, match=r"kind_state.tool_points: missing"):
        KINDS["probe"].from_state(kind.measurements, {**state, "tool_points": None})


def test_probe_candidates_touch_within_the_tolerance_and_bars_come_in_pairs(candidates):
    """Contacts 0.2 mm off (taught, say) touch only within a wider tolerance; a bar alone needs an even k."""
    from pincal.identification.pose_selection import select_poses

    poe, planned = candidates
    Q = planned["probe"]
    exact = KINDS["probe"].candidate_rows(poe, Q, **OPTIONS["probe"])
    off = Q + np.random.default_rng(9).normal(scale=4e-4, size=Q.shape)  # 0.4 mrad: some 0.2-0.5 mm at the tool
    with pytest.raises(
        InputError, match=r"none of the 24 candidates puts the nominal tool point on a feature \(within 0.001 mm\)"
    ):
        KINDS["probe"].candidate_rows(poe, off, **OPTIONS["probe"])
    loose = KINDS["probe"].candidate_rows(poe, off, **OPTIONS["probe"], tolerance_m=2e-3)

    def contacts(rows):  # (candidate, feature label) of every item
        m = rows.kind.measurements
        labels = [m.target_labels[m.targets[r]] for r in rows.kind.layout.item_rows[:, 0]]
        return {(int(c), label.rstrip("0123456789") if label.startswith("bar") else label)
                for c, label in zip(rows.item_candidate, labels, strict=True)}  # fmt: skip

    assert contacts(exact) <= contacts(loose)  # every contact found again (2 mm may add a false one)
    bars = planned["ball-bar"]
    with pytest.raises(InputError, match="take two configurations each; choose 4"):
        select_poses(poe, bars, 5, error_model="revolute", frame="ball-bar", **OPTIONS["ball-bar"])
    chosen = select_poses(poe, bars, 6, error_model="revolute", frame="ball-bar", **OPTIONS["ball-bar"]).indices
    assert len(chosen) == 6 and np.all(chosen[::2] % 2 == 0) and np.all(chosen[1::2] == chosen[::2] + 1)
    with pytest.raises(InputError, match="frame 'ball-bar' plans with no features"):
        KINDS["ball-bar"].candidate_rows(poe, bars, **OPTIONS["probe"])

"""The Meshcat view without a browser: scene contents, magnified errors, layers, page, localhost-only server."""

from __future__ import annotations

import contextlib
import json
import socket
import sys
import urllib.error
import urllib.request

import numpy as np
import pinocchio as pin
import pytest
import umsgpack

from pincal import lie
from pincal.identification import calibrate
from pincal.kinematics.robots import load_robot, robot_urdf_path
from pincal.measurements.datasets import load_default
from pincal.measurements.simulation import hard_truth
from pincal.view.scene import build_scene, nice_factor, world_from_base
from pincal.view.server import MeshcatServer
from pincal.view.visualization import (
    CALIBRATED_COLOUR,
    CALIBRATED_ERROR_COLOUR,
    CAMERA_FOV_DEG,
    NOMINAL_COLOUR,
    NOMINAL_ERROR_COLOUR,
    PARTS,
    open_view,
    visual_geometry,
)


@pytest.fixture(scope="module")
def demo():
    """The default data calibrated on the paper's 110/50 split."""
    poe, data = load_default()
    identification, validation = data.split(110, seed=0)
    return calibrate(poe, identification, validation=validation)


@pytest.fixture(scope="module")
def demo_view(demo):
    """A running view of the demo result."""
    scene = build_scene(demo.nominal, demo.model, demo.identification, demo.validation)
    server, view = open_view(scene, robot_urdf_path("tx60"))
    yield server, view
    server.close()


def test_nice_factor_draws_sub_millimetre_errors_visibly():
    """A 0.6 mm error is magnified x200 (drawn ~0.12 m long); the factor follows the 1-2-5 series."""
    assert nice_factor(0.6e-3) == 200
    assert nice_factor(5e-3) == 20
    assert nice_factor(1e-6) == 100000
    assert nice_factor(0.0) == 1 and nice_factor(1.0) == 1


def test_scene_magnifies_each_model_by_its_own_factor(demo):
    """Drawn prediction = measured + factor (predicted - measured): x200 nominal, x5000 calibrated, both ~0.1 m long."""
    scene = build_scene(demo.nominal, demo.model, demo.identification, demo.validation)
    assert (scene.factor, scene.calibrated_factor) == (200, 5000)
    assert "x200 (nominal) and x5000 (calibrated)" in scene.title and "SIMULATED" in scene.title
    W = world_from_base(demo.nominal)
    np.testing.assert_allclose(W[:3, 3], [0, 0, 0.375], atol=1e-12)  # shoulder above base_link
    predicted = lie.act(demo.nominal.forward(demo.identification.joints), np.zeros(3))
    np.testing.assert_allclose(scene.predicted_nominal[:110], predicted @ W[:3, :3].T + W[:3, 3], atol=1e-12)
    np.testing.assert_allclose(scene.measured[:110], demo.identification.positions + W[:3, 3], atol=1e-12)
    drawn = scene.magnified("calibrated")
    np.testing.assert_allclose(drawn - scene.measured, 5000 * (scene.predicted_calibrated - scene.measured))
    assert scene.n_configurations == 160 and scene.validation_rows.sum() == 50
    for which in ("nominal", "calibrated"):
        seg = scene.error_segments(which)
        assert seg.shape == (3, 2 * 160)
        np.testing.assert_allclose(seg[:, 0::2].T, scene.measured, atol=1e-6)  # float32
        lengths = np.linalg.norm(seg[:, 1::2] - seg[:, 0::2], axis=0)
        assert 0.04 < lengths.mean() < 0.2, which  # sub-millimetre and 0.015 mm errors drawn ~0.1 m long
    explicit = build_scene(demo.nominal, demo.model, demo.identification, factor=50, calibrated_factor=1000)
    assert (explicit.factor, explicit.calibrated_factor) == (50, 1000)
    with pytest.raises(ValueError, match="calibrated magnification factor must be positive"):
        build_scene(demo.nominal, demo.model, demo.identification, calibrated_factor=0)


def test_scene_of_tracker_rows_is_expressed_in_the_base_frame(demo):
    """Rows measured in a tracker frame are mapped back with the inverse of T_TB."""
    T_tb = lie.exp6(np.array([0.3, -1.2, 0.1, 0.2, -0.1, 1.0]))
    ident = demo.identification
    moved = type(ident)(ident.joints, lie.act(T_tb, ident.positions), joint_names=ident.joint_names)
    scene = build_scene(demo.nominal, demo.model, moved, tracker_from_base=T_tb)
    W = world_from_base(demo.nominal)
    np.testing.assert_allclose(scene.measured, ident.positions @ W[:3, :3].T + W[:3, 3], atol=1e-9)


def _reachable_addresses() -> list[str]:
    """This machine's addresses other than 127.0.0.1 that a socket bound to every address answers on.

    127.0.0.2 (Linux routes all of 127/8 to the loopback), ::1 and the host name's addresses;
    each is kept only if a listener on 0.0.0.0 (or ::) accepts a connection there, so that
    the refusal below is the server's binding and not an address that leads nowhere.
    """
    names = {"127.0.0.2", "::1"}
    with contextlib.suppress(OSError):
        names |= {a[4][0] for a in socket.getaddrinfo(socket.gethostname(), None)}
    reachable = []
    for address in sorted(names - {"127.0.0.1"}):
        family = socket.AF_INET6 if ":" in address else socket.AF_INET
        with contextlib.suppress(OSError), socket.socket(family) as listener:
            listener.bind(("::" if family == socket.AF_INET6 else "0.0.0.0", 0))
            listener.listen()
            socket.create_connection((address, listener.getsockname()[1]), timeout=2).close()
            reachable.append(address)
    return reachable


def test_server_listens_on_localhost_only():
    """The web socket is bound to 127.0.0.1, this machine's other addresses refused; ZeroMQ is in the process only."""
    others = _reachable_addresses()
    if not others:  # pragma: no cover - Linux always has 127.0.0.2
        pytest.skip("no address other than 127.0.0.1 reaches this machine")
    with MeshcatServer() as server:
        assert server.zmq_url.startswith("inproc://")
        assert server.url.startswith(f"http://127.0.0.1:{server.port}/")
        with socket.create_connection(("127.0.0.1", server.port), timeout=5):
            pass
        for address in others:
            with pytest.raises(ConnectionRefusedError):
                socket.create_connection((address, server.port), timeout=2).close()
    assert "127.0.0.2" in others or sys.platform != "linux"


def test_page_works_offline_and_names_the_factor(demo_view):
    """The page loads only local scripts (three.js inside meshcat's bundle) and titles the factor."""
    server, _ = demo_view
    page = urllib.request.urlopen(server.url, timeout=10).read().decode()
    title = "pincal: nominal vs calibrated, errors magnified x200 (nominal) and x5000 (calibrated) (SIMULATED data)"
    assert f"<title>{title}</title>" in page
    assert 'src="/static/main.min.js"' in page and "http://" not in page and "https://" not in page
    bundle = urllib.request.urlopen(server.meshcat_url + "main.min.js", timeout=10).read().decode()
    assert "WebGLRenderer" in bundle
    assert "SIMULATED data, not real measurements" in page
    assert "its kinematic errors x200" in page and "its error x200" in page and "its error x5000" in page
    assert 'id="pincal-caption"' in page and 'id="pincal-slider"' in page and 'max="160"' in page


def test_scene_holds_each_layer_under_its_name(demo_view):
    """Both robots (calibrated solid, nominal ghost), points per set, vectors per model, the pose, the floor."""
    server, view = demo_view
    objects = {p.removeprefix("meshcat/"): o for p, o in server.scene_objects().items()}
    geometry = visual_geometry(robot_urdf_path("tx60"), load_robot("tx60"))
    for robot in ("nominal", "calibrated"):
        links = [p for p in objects if p.startswith(f"{PARTS[robot]}/visuals/")]
        assert len(links) == len(geometry.geometryObjects) > 5
    nominal = objects[next(p for p in objects if p.startswith(f"{PARTS['nominal']}/visuals/"))]
    calibrated = objects[next(p for p in objects if p.startswith(f"{PARTS['calibrated']}/visuals/"))]
    assert calibrated["materials"][0]["color"] == CALIBRATED_COLOUR and calibrated["materials"][0]["opacity"] == 1
    assert nominal["materials"][0]["color"] == NOMINAL_COLOUR
    assert nominal["materials"][0]["transparent"] and nominal["materials"][0]["opacity"] < 1
    for which, colour in (("nominal", NOMINAL_ERROR_COLOUR), ("calibrated", CALIBRATED_ERROR_COLOUR)):
        vectors = objects[f"{PARTS[f'{which}_errors']}/vectors"]
        assert vectors["object"]["type"] == "LineSegments" and vectors["materials"][0]["color"] == colour
        tips = objects[f"{PARTS[f'{which}_errors']}/tips"]
        assert tips["object"]["type"] == "Points"
        assert objects[f"{PARTS['pose']}/{which}/point_0"]["materials"][0]["color"] == colour
        assert objects[f"{PARTS['pose']}/{which}/vector_0"]["geometries"][0]["type"] == "CylinderGeometry"
    assert objects[f"{PARTS['identification_points']}"]["object"]["type"] == "Points"
    assert objects[f"{PARTS['validation_points']}"]["object"]["type"] == "Points"
    assert objects[f"{PARTS['pose']}/measured/0"]["geometries"][0]["type"] == "SphereGeometry"
    for frame in ("base", "tool"):
        assert f"{PARTS['frames']}/{frame}" in objects
    assert objects[PARTS["floor"]]["object"]["type"] == "LineSegments"


def test_tip_colours_share_one_log_scale(demo_view):
    """Error tips are coloured on one scale for both models: every calibrated tip is darker than every nominal one."""
    server, view = demo_view
    objects = {p.removeprefix("meshcat/"): o for p, o in server.scene_objects().items()}
    low, high = view.error_range_m()
    s = view.scene
    assert low <= s.errors_m("calibrated").max() < s.errors_m("nominal").min() <= high

    def luminance(which):
        geometry = objects[f"{PARTS[f'{which}_errors']}/tips"]["geometries"][0]
        rgb = float32(geometry["data"]["attributes"]["color"]["array"]).reshape(-1, 3)
        return rgb @ np.array([0.2126, 0.7152, 0.0722])

    assert luminance("calibrated").max() < luminance("nominal").min()


def test_floor_lies_under_the_robot_and_the_camera_frames_everything(demo_view):
    """The floor grid lies in z = 0 (the robot mounting) around the points; the camera sees every drawn point."""
    server, view = demo_view
    objects = {p.removeprefix("meshcat/"): o for p, o in server.scene_objects().items()}
    floor = objects[PARTS["floor"]]["geometries"][0]["data"]["attributes"]["position"]["array"]
    vertices = float32(floor).reshape(-1, 3)
    s = view.scene
    assert np.all(vertices[:, 2] == 0)
    assert np.all(vertices[:, :2].min(axis=0) < s.measured[:, :2].min(axis=0))
    assert np.all(vertices[:, :2].max(axis=0) > s.measured[:, :2].max(axis=0))
    assert_in_view(view, np.vstack([s.measured, s.magnified("nominal"), s.magnified("calibrated")]))


def float32(packed):
    """A float32 array packed by meshcat (a msgpack extension or raw bytes)."""
    return np.frombuffer(getattr(packed, "data", packed), dtype=np.float32)


def assert_in_view(view, points):
    """Every point (world frame) lies inside the camera's vertical field of view, in front of it."""
    camera = view.camera()

    def world(p):  # three.js (x, y, z) = world (x, z, -y)
        return np.array([p[0], -p[2], p[1]])

    eye, target = world(camera["position"]), world(camera["target"])
    axis = (target - eye) / np.linalg.norm(target - eye)
    rays = points - eye
    angles = np.degrees(np.arccos(np.clip(rays @ axis / np.linalg.norm(rays, axis=1), -1, 1)))
    assert angles.max() < CAMERA_FOV_DEG / 2, angles.max()
    assert np.linalg.norm(eye - target) < 4 * view.extent  # not lost in the distance either


def test_pose_steps_from_the_page_and_the_caption_follows(demo_view):
    """POST /pincal/pose moves the robots and the pose markers; /pincal/state returns the pose and its errors."""
    server, view = demo_view
    tree = server._bridge.tree
    link = tree["meshcat"]["pincal"]["robots"]["nominal"]["visuals"]
    name = sorted(link)[-1]
    before = link[name].transform

    def request(path, method="GET"):
        req = urllib.request.Request(
            server.url.removesuffix("/pincal/") + path, method=method, data=b"" if method == "POST" else None
        )
        return json.loads(urllib.request.urlopen(req, timeout=10).read())

    state = request("/pincal/pose?index=5", "POST")
    assert state["pose"] == 5 and view.pose_index == 5
    assert (
        state["caption"].startswith("pose 6 of 160 (") and "nominal 0." in state["caption"] and "mm" in state["caption"]
    )
    assert state["summary"].startswith("all 160 poses: mean position error nominal 0.6")
    assert [label["text"] for label in state["labels"]] == ["measured", "nominal x200", "calibrated x5000"]
    assert link[name].transform != before
    marker = umsgpack.unpackb(tree["meshcat"]["pincal"]["pose"]["measured"]["0"].transform)["matrix"]
    marker = np.asarray(marker, dtype=float).reshape(4, 4).T  # column-major
    np.testing.assert_allclose(marker[:3, 3], view.scene.measured[view.scene.rows_of(5)[0]], atol=1e-6)
    assert request("/pincal/state") == state
    assert request("/pincal/pose?index=160", "POST")["pose"] == 0  # wraps around
    with pytest.raises(urllib.error.HTTPError, match="400"):
        request("/pincal/pose?index=next", "POST")
    assert view.show_pose(3).startswith("pose 3 of 160")  # the terminal's stepping, numbered from 1
    assert request("/pincal/state")["pose"] == 2
    with pytest.raises(ValueError, match="pose 161: the data hold 160 configurations"):
        view.show_pose(161)
    with pytest.raises(ValueError, match="pose 0: the data hold 160 configurations"):
        view.show_pose(0)
    assert view.show_pose(160).startswith("pose 160 of 160 (")
    view.show_pose(1)


def test_a_post_from_a_foreign_page_is_refused(demo_view):
    """POST with another site's Origin gets 403 and moves nothing; the view's own origin, or none (curl), is served."""
    server, view = demo_view
    base = server.url.removesuffix("/pincal/")

    def post(index: int, origin: str | None) -> int:
        headers = {} if origin is None else {"Origin": origin}
        req = urllib.request.Request(f"{base}/pincal/pose?index={index}", data=b"", method="POST", headers=headers)
        try:
            return urllib.request.urlopen(req, timeout=10).status
        except urllib.error.HTTPError as error:
            return error.code

    view.show_pose(1)
    for origin in ("http://evil.example", f"http://127.0.0.1:{server.port}.evil.example", "null", "http://127.0.0.1:1"):
        assert post(7, origin) == 403, origin
        assert view.pose_index == 0, origin  # not moved
    assert post(7, f"http://127.0.0.1:{server.port}") == 200 and view.pose_index == 7
    assert post(8, f"http://LOCALHOST:{server.port}") == 200 and view.pose_index == 8
    assert post(9, None) == 200 and view.pose_index == 9
    state = urllib.request.Request(f"{base}/pincal/state", headers={"Origin": "http://evil.example"})
    assert json.loads(urllib.request.urlopen(state, timeout=10).read())["pose"] == 9  # a GET only reads
    view.show_pose(1)


def test_layers_toggle_by_name(demo_view):
    """set_visible records the visibility property of a layer, or of all of them."""
    server, view = demo_view
    view.set_visible("calibrated_errors", False)
    assert server.scene_properties(f"meshcat/{PARTS['calibrated_errors']}") == {"visible": False}
    view.set_visible("all", True)
    assert server.scene_properties(f"meshcat/{PARTS['calibrated_errors']}") == {"visible": True}
    with pytest.raises(ValueError, match="unknown part 'robots'"):
        view.set_visible("robots", True)


def test_calibrated_geometry_follows_the_calibrated_joints(tx60):
    """Far from nominal, each link keeps its place on its joint, and the joints sit where the calibration puts them."""
    truth = hard_truth(tx60, rng=3)
    urdf = robot_urdf_path("tx60")
    W = world_from_base(tx60)
    placements = {}
    for name, poe, model in (("nominal", tx60, load_robot("tx60")), ("calibrated", truth, truth.to_pinocchio())):
        geometry = visual_geometry(urdf, model)
        data, gdata = model.createData(), geometry.createData()
        pin.framesForwardKinematics(model, data, poe.to_q(np.zeros(6)))
        pin.updateGeometryPlacements(model, data, geometry, gdata)
        joints = np.array([data.oMi[j].homogeneous for j in poe.joint_ids])
        np.testing.assert_allclose(joints, W @ poe.calibrated_joint_frames(), atol=1e-9)
        on_joint = [
            (data.oMi[g.parentJoint].inverse() * gdata.oMg[k]).homogeneous
            for k, g in enumerate(geometry.geometryObjects)
        ]
        placements[name] = (np.array(on_joint), np.array([gdata.oMg[k].translation for k in range(len(on_joint))]))
    np.testing.assert_allclose(placements["calibrated"][0], placements["nominal"][0], atol=1e-12)
    moved = np.linalg.norm(placements["calibrated"][1] - placements["nominal"][1], axis=1)
    assert moved.max() > 5e-3  # the far-from-nominal truth moves the outer links by millimetres


def test_example_robot_data_meshes_resolve():
    """A UR5's mesh files are found through the URDF's ancestor folders (package dirs)."""
    urdf = robot_urdf_path("ur5")
    geometry = visual_geometry(urdf, pin.buildModelFromUrdf(str(urdf)))
    paths = [g.meshPath for g in geometry.geometryObjects]
    assert paths and all(p and __import__("os").path.isfile(p) for p in paths)


def test_mesh_robots_take_the_view_colours():
    """A UR5's Collada meshes are sent as triangle meshes in the nominal/calibrated colours."""
    from pincal.kinematics.poe import PoeModel
    from pincal.measurements.simulation import random_truth, simulate_campaign

    nominal = PoeModel.from_pinocchio(load_robot("ur5"), "tool0")
    truth, _ = random_truth(nominal, 0)
    rows = simulate_campaign(nominal, truth, n_poses=5, seed=0).measurements
    server, view = open_view(build_scene(nominal, truth, rows), robot_urdf_path("ur5"))
    try:
        objects = server.scene_objects()
    finally:
        server.close()
    links = {p: o for p, o in objects.items() if "/visuals/" in p}
    assert len(links) >= 12
    for path, obj in links.items():
        assert obj["object"]["type"] == "Mesh", path
        colour = NOMINAL_COLOUR if "/nominal/" in path else CALIBRATED_COLOUR
        assert obj["materials"][0]["color"] == colour, path


def test_unresolvable_meshes_fall_back_to_capsules(copied_panda):
    """A copied Panda URDF is drawn as capsules with a one-line notice; the camera frames the small robot."""
    from pincal.cli.view import scene_of_folder

    urdf, folder, _ = copied_panda
    scene, found = scene_of_folder(folder)
    assert found == urdf
    server, view = open_view(scene, urdf)
    try:
        objects = {p.removeprefix("meshcat/"): o for p, o in server.scene_objects().items()}
    finally:
        server.close()
    assert view.notice is not None and "\n" not in view.notice
    assert "could not be found" in view.notice and "capsules" in view.notice and "--package-dir" in view.notice
    for robot in ("calibrated", "nominal"):
        links = [p for p in objects if p.startswith(f"{PARTS[robot]}/visuals/link_")]
        assert len(links) >= 6, robot
    assert_in_view(view, np.vstack([scene.measured, scene.magnified("nominal")]))


def test_view_command_prints_the_notice_and_takes_package_dirs(copied_panda, capsys):
    """`pincal view` exits 0 with the capsule notice; with --package-dir the meshes load and no notice is printed."""
    from pincal.cli import main

    urdf, folder, package_root = copied_panda
    assert main(["view", str(folder), "--duration", "0.1"]) == 0
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "drawing the chain as capsules" in err
    assert main(["view", str(folder), "--duration", "0.1", "--package-dir", str(package_root)]) == 0
    assert "capsules" not in capsys.readouterr().err
    assert main(["view", str(folder), "--package-dir", str(folder / "missing")]) == 2
    err = capsys.readouterr().err
    assert "--package-dir" in err and "missing: not a folder" in err


def test_terminal_steps_through_the_poses(demo_view, monkeypatch, capsys):
    """Enter steps on, p back, a number jumps, q quits; each step prints the pose's caption."""
    from pincal.cli.view import _step

    server, view = demo_view
    view.show_pose(1)
    answers = iter(["", "", "p", "7", "x", "q"])
    monkeypatch.setattr("builtins.input", lambda prompt: next(answers))
    _step(view)
    out = capsys.readouterr().out.splitlines()
    assert [line.split(" (")[0] for line in out if line.startswith("pose ")] == [
        "pose 1 of 160",
        "pose 2 of 160",
        "pose 3 of 160",
        "pose 2 of 160",
        "pose 7 of 160",
        "pose 7 of 160",
    ]
    assert "not understood: 'x'" in out and view.pose_index == 6
    assert json.loads(urllib.request.urlopen(server.url + "state", timeout=10).read())["pose"] == 6
    view.show_pose(1)


# ---------------------------------------------------------------------- a sensor on the hand
def test_hand_result_draws_each_target_with_the_predictions_around_it(hand_folder):
    """`pincal view DIR` of a hand result: both fits of the targets, errors as the report counts them, the spread."""
    from pincal.cli.view import scene_of_folder
    from pincal.measurements import read_measurements

    scene, _ = scene_of_folder(hand_folder)
    report = json.loads((hand_folder / "report.json").read_text())
    assert "feature_spread.png" in report["files"]["plots"] and (hand_folder / "feature_spread.png").is_file()
    W = world_from_base(scene.nominal)
    for model, key in (("calibrated", "kind_state"), ("nominal", "kind_state_nominal")):
        features = scene.drawing(model).features
        assert [f.label for f in features] == report[key]["target_labels"] == ["T1", "T2"]
        fitted = lie.act(W, np.array(report[key]["target_positions"]))
        np.testing.assert_allclose([f.centre for f in features], fitted, atol=1e-12)
        for rows, which in ((~scene.validation_rows, "identification"), (scene.validation_rows, "validation")):
            rms_mm = np.sqrt(np.mean(scene.errors_m(model)[rows] ** 2)) * 1e3
            stage = "after" if model == "calibrated" else "before"
            np.testing.assert_allclose(rms_mm, report[which][stage]["rms_mm"], rtol=1e-9)
    assert np.linalg.norm(scene.drawing("nominal").features[0].centre - scene.main.features[0].centre) > 1e-5
    # the calibrated spread of T1, from the rows, the calibrated model and the fitted mounting directly
    state = report["kind_state"]
    rows = [read_measurements(hand_folder / f"{name}.csv", scene.nominal) for name in ("identification", "validation")]
    Q = np.vstack([r.joints for r in rows])
    y = np.vstack([r.positions for r in rows])
    T1 = np.concatenate([np.array(r.target_labels)[r.targets] for r in rows]) == "T1"
    placed = lie.act(scene.calibrated.forward(Q[T1]) @ np.array(state["sensor_pose"]), y[T1])
    spread = np.sqrt(np.mean(np.sum((placed - np.array(state["target_positions"][0])) ** 2, axis=1)))
    np.testing.assert_allclose(scene.feature_spread_m("calibrated")[0], spread, rtol=1e-9)
    assert scene.feature_spread_m("calibrated")[0] < scene.feature_spread_m("nominal")[0] / 10
    for model in scene.models:  # the drawn predictions cluster around their model's targets, magnified
        centre = scene.drawing(model).expected
        lengths = np.linalg.norm(scene.magnified(model) - centre, axis=1)
        np.testing.assert_allclose(lengths, scene.factor_of(model) * scene.errors_m(model), rtol=1e-9)


def test_hand_view_draws_the_targets_in_both_models_colours_and_states_the_spread(hand_folder):
    """The targets are spheres, calibrated solid teal and nominal a ghost; the caption and legend give each spread."""
    from pincal.cli.view import scene_of_folder

    scene, urdf = scene_of_folder(hand_folder)
    server, view = open_view(scene, urdf)
    try:
        objects = {p.removeprefix("meshcat/"): o for p, o in server.scene_objects().items()}
        state = view.state()
        legend = view.legend_html()
    finally:
        server.close()
    for label in ("T1", "T2"):
        solid = objects[f"{PARTS['calibrated_features']}/{label}"]
        ghost = objects[f"{PARTS['nominal_features']}/{label}"]
        assert solid["geometries"][0]["type"] == ghost["geometries"][0]["type"] == "SphereGeometry"
        assert solid["materials"][0]["color"] == CALIBRATED_COLOUR and not solid["materials"][0]["transparent"]
        assert ghost["materials"][0]["color"] == NOMINAL_COLOUR and ghost["materials"][0]["opacity"] < 1
    nominal, calibrated = scene.feature_spread_m("nominal") * 1e3, scene.feature_spread_m("calibrated") * 1e3
    for k, label in enumerate(("T1", "T2")):
        line = f"target {label}: RMS distance of the predicted points to it, nominal {nominal[k]:.3f} mm, calibrated"
        assert f"{line} {calibrated[k]:.3f} mm" in state["summary"]
        assert f"{line} {calibrated[k]:.3f} mm (true scale)" in legend
    assert "fixed targets as calibrated (solid), as nominal (ghost)" in legend
    assert state["labels"][0]["text"] == "target" and "this pose: target centre (fitted)" in legend


def test_view_command_draws_hand_rows_against_a_robot(hand_folder, capsys):
    """`pincal view ROBOT --data D --frame hand` draws hand rows (their start fit); a result folder takes no --frame."""
    from pincal.cli import main

    data = hand_folder / "identification.csv"
    pose = ["--sensor-pose", "0", "0", "120", "0", "0", "90"]
    assert main(["view", "tx60", "--data", str(data), "--frame", "hand", *pose, "--duration", "0"]) == 0
    assert "nominal model, errors magnified" in capsys.readouterr().out
    assert main(["view", str(hand_folder), "--frame", "hand", "--duration", "0"]) == 2
    assert "a result folder names its frame" in capsys.readouterr().err


def test_older_reports_draw_both_models_with_what_they_hold():
    """A report without kind_state_nominal draws the nominal model with the calibrated fit; without kind_state too."""
    from pincal.cli.view import kind_states

    state = {"tool_points": [[0.0, 0.0, 0.1]], "target_labels": ["1"]}
    assert kind_states({"kind_state": state}) == {"calibrated": state, "nominal": state}
    old = kind_states({"target_points_m": [[0.0, 0.0, 0.1]], "target_labels": ["1"], "tracker_from_base": None})
    assert old["nominal"] == old["calibrated"] and old["calibrated"]["tool_points"] == [[0.0, 0.0, 0.1]]


def test_result_scene_draws_any_result_as_its_report_counts_it(tx60):
    """result_scene of a hand result: nominal and calibrated errors per set are the result's before and after."""
    from pincal.measurements.hand_simulation import simulate_hand_campaign
    from pincal.measurements.simulation import random_truth
    from pincal.view.scene import result_scene

    truth, _ = random_truth(tx60, 3, angle_rad=3e-4, length_m=3e-4)
    mount = np.eye(4)
    mount[2, 3] = 0.12
    rows = simulate_hand_campaign(tx60, truth, mount, n_poses=45, seed=2).measurements
    ident, valid = rows.subset(np.arange(30)), rows.subset(np.arange(30, 45))
    result = calibrate(
        tx60, ident, validation=valid, frame="hand", sensor_pose=mount, method="lm", prior=None, compliance=None
    )
    scene = result_scene(result)
    assert scene.n_configurations == 45 and scene.validation_rows.sum() == 15
    expected = {
        "nominal": (result.identification_before, result.validation_before),
        "calibrated": (result.identification_after, result.validation_after),
    }
    for model, stats in expected.items():
        for rows_mask, s in zip((~scene.validation_rows, scene.validation_rows), stats, strict=True):
            rms_mm = np.sqrt(np.mean(scene.errors_m(model)[rows_mask] ** 2)) * 1e3
            np.testing.assert_allclose(rms_mm, s.rms_mm, rtol=1e-9)

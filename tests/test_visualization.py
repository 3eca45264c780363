"""The Meshcat view without a browser: scene contents, magnified errors, localhost-only server."""

from __future__ import annotations

import socket
import urllib.request

import numpy as np
import pinocchio as pin
import pytest

from pincal import lie
from pincal.datasets import load_default
from pincal.identification import calibrate
from pincal.meshcat_server import MeshcatServer
from pincal.robots import load_robot, robot_urdf_path
from pincal.simulation import hard_truth
from pincal.visualization import (
    CALIBRATED_COLOUR,
    NOMINAL_COLOUR,
    NOMINAL_ERROR_COLOUR,
    build_scene,
    nice_factor,
    open_view,
    visual_geometry,
    world_from_base,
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


def test_scene_magnifies_each_error_from_its_measured_point(demo):
    """Drawn prediction = measured + factor (predicted - measured), in the world frame."""
    scene = build_scene(demo.nominal, demo.model, demo.identification, demo.validation)
    assert scene.factor == 200 and "x200" in scene.title and "SIMULATED" in scene.title
    W = world_from_base(demo.nominal)
    np.testing.assert_allclose(W[:3, 3], [0, 0, 0.375], atol=1e-12)  # shoulder above base_link
    predicted = lie.act(demo.nominal.forward(demo.identification.joints), np.zeros(3))
    np.testing.assert_allclose(scene.predicted_nominal[:110], predicted @ W[:3, :3].T + W[:3, 3], atol=1e-12)
    np.testing.assert_allclose(scene.measured[:110], demo.identification.positions + W[:3, 3], atol=1e-12)
    drawn = scene.magnified("calibrated")
    np.testing.assert_allclose(drawn - scene.measured, 200 * (scene.predicted_calibrated - scene.measured))
    seg = scene.error_segments("nominal")
    assert seg.shape == (3, 2 * 160)
    np.testing.assert_allclose(seg[:, 1::2].T, scene.measured, atol=1e-6)  # float32
    assert scene.n_configurations == 160 and scene.validation_rows.sum() == 50
    lengths = np.linalg.norm(seg[:, ::2] - seg[:, 1::2], axis=0)
    assert 0.05 < lengths.mean() < 0.2  # sub-millimetre errors drawn about 0.1 m long


def test_scene_of_tracker_rows_is_expressed_in_the_base_frame(demo):
    """Rows measured in a tracker frame are mapped back with the inverse of T_TB."""
    T_tb = lie.exp6(np.array([0.3, -1.2, 0.1, 0.2, -0.1, 1.0]))
    ident = demo.identification
    moved = type(ident)(ident.joints, lie.act(T_tb, ident.positions), joint_names=ident.joint_names)
    scene = build_scene(demo.nominal, demo.model, moved, tracker_from_base=T_tb)
    W = world_from_base(demo.nominal)
    np.testing.assert_allclose(scene.measured, ident.positions @ W[:3, :3].T + W[:3, 3], atol=1e-9)


def test_server_listens_on_localhost_only():
    """Both the web and the ZeroMQ sockets are bound to 127.0.0.1; another address is refused."""
    with MeshcatServer() as server:
        assert server.zmq_url.startswith("tcp://127.0.0.1:")
        assert server.url.startswith(f"http://127.0.0.1:{server.port}/")
        with socket.create_connection(("127.0.0.1", server.port), timeout=5):
            pass
        others = {a[4][0] for a in socket.getaddrinfo(socket.gethostname(), None, socket.AF_INET)} - {"127.0.0.1"}
        for address in others:
            with pytest.raises(OSError):
                socket.create_connection((address, server.port), timeout=2).close()


def test_page_works_offline_and_names_the_factor(demo_view):
    """The page loads only local scripts (three.js inside meshcat's bundle) and titles the factor."""
    server, _ = demo_view
    page = urllib.request.urlopen(server.url, timeout=10).read().decode()
    assert "<title>pincal: nominal vs calibrated, errors magnified x200 (SIMULATED data)</title>" in page
    assert 'src="/static/main.min.js"' in page and "http://" not in page and "https://" not in page
    bundle = urllib.request.urlopen(server.meshcat_url + "main.min.js", timeout=10).read().decode()
    assert "WebGLRenderer" in bundle
    assert "SIMULATED data, not real measurements" in page and "errors x200" in page


def test_scene_holds_both_robots_points_vectors_and_frames(demo_view, demo):
    """Every link of both robots, the points, both vector sets and the triads are in the scene tree."""
    server, view = demo_view
    objects = server.scene_objects()
    geometry = visual_geometry(robot_urdf_path("tx60"), load_robot("tx60"))
    for robot in ("nominal", "calibrated"):
        links = [p for p in objects if p.startswith(f"meshcat/pincal/{robot}/visuals/")]
        assert len(links) == len(geometry.geometryObjects) > 5
    nominal = objects[next(p for p in objects if p.startswith("meshcat/pincal/nominal/visuals/"))]
    calibrated = objects[next(p for p in objects if p.startswith("meshcat/pincal/calibrated/visuals/"))]
    assert nominal["materials"][0]["color"] == NOMINAL_COLOUR and nominal["materials"][0]["opacity"] == 1
    assert calibrated["materials"][0]["color"] == CALIBRATED_COLOUR
    assert calibrated["materials"][0]["transparent"] and calibrated["materials"][0]["opacity"] < 1
    vectors = objects["meshcat/pincal/nominal_errors/vectors"]
    assert vectors["object"]["type"] == "LineSegments"
    assert vectors["materials"][0]["color"] == NOMINAL_ERROR_COLOUR
    assert "meshcat/pincal/calibrated_errors/vectors" in objects
    assert objects["meshcat/pincal/measured"]["object"]["type"] == "Points"
    for frame in ("base", "nominal_tool", "calibrated_tool"):
        assert f"meshcat/pincal/frames/{frame}" in objects
    assert "pincal/current" in {p.removeprefix("meshcat/") for p in objects}


def test_show_pose_moves_both_robots_and_hiding_is_recorded(demo_view):
    """show_pose sets new link transforms; set_visible records the visibility property."""
    server, view = demo_view
    tree = server._bridge.tree
    link = tree["meshcat"]["pincal"]["nominal"]["visuals"]
    name = sorted(link)[-1]
    before = link[name].transform
    label = view.show_pose(5)  # numbered from 1, as the labels and `pincal view --pose 5`
    assert label.startswith("pose 5/160 (") and "mm" in label and view.pose_index == 4
    assert link[name].transform != before
    view.set_visible("calibrated", False)
    assert server.scene_properties("meshcat/pincal/calibrated") == {"visible": False}
    view.set_visible("all", True)
    assert server.scene_properties("meshcat/pincal/calibrated") == {"visible": True}
    assert tree.animation is not None  # the stepping animation
    with pytest.raises(ValueError, match="pose 161: the data hold 160 configurations"):
        view.show_pose(161)
    with pytest.raises(ValueError, match="pose 0: the data hold 160 configurations"):
        view.show_pose(0)
    assert view.show_pose(160).startswith("pose 160/160 (")
    view.show_pose(1)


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
    from pincal.poe import PoeModel
    from pincal.simulation import random_truth, simulate_campaign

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

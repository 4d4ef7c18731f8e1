"""The viewer (`postura.view`, extra `postura[viewer]`): the scene it builds for results,
and the page it serves, loaded in a headless chromium through playwright."""

import json
import os
import socket
import subprocess
import sys
import time
import urllib.request

import numpy as np
import pytest

import postura
from conftest import REPO, _need

CHROMIUM = os.environ.get("POSTURA_CHROMIUM", "/usr/bin/chromium")
CHROMIUM_ARGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]


@pytest.fixture(scope="module")
def viser():
    try:
        import trimesh  # noqa: F401
        import viser
    except ImportError:
        _need("viser and trimesh are not installed (pip install 'postura[viewer]')")
    return viser


@pytest.fixture(scope="module")
def trimesh():
    try:
        import trimesh
    except ImportError:
        _need("trimesh is not installed (pip install 'postura[viewer]')")
    return trimesh


@pytest.fixture(scope="module")
def default_solution():
    sol = postura.solve(postura.Scenario())
    assert sol.converged
    return sol


@pytest.fixture
def default_result_file(default_solution, tmp_path):
    p = tmp_path / "result.json"
    p.write_text(default_solution.to_json())
    return p


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_import_postura_does_not_import_the_viewer_packages():
    code = (
        "import sys, postura; assert callable(postura.view); "
        "print(sorted(m for m in ('viser', 'trimesh') if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def test_scene_graph_of_the_default_result(viser, default_solution):
    """The nodes added for the built-in humanoid against a wall: one mesh per link with
    geometry, one arrow per corner force, a frame per contact, a cone per corner of a
    contact with friction, the CoM, the support polygon, the planes of the environment."""
    import postura.view as pv

    result = json.loads(default_solution.to_json())
    robot = postura.Robot.builtin_humanoid()
    links = {e["link"] for k in ("visual", "collision") for e in robot.geometry(k)}
    links |= {c["link"] for c in robot.collision_capsules()}
    corners = [max(1, len(c.get("point_forces") or [])) for c in result["contacts"]]
    with_friction = [
        n
        for n, c in zip(corners, result["contacts"])
        if c.get("normal_world") and c.get("friction_coefficient", 0) > 0
    ]
    server = viser.ViserServer(host="127.0.0.1", port=free_port(), verbose=False)
    try:
        counts = pv.build_scene(server, default_solution)
        names = set(getattr(server.scene, "_handle_from_node_name", {}))
    finally:
        server.stop()
    assert counts["warnings"] == []
    assert counts["robot_meshes"] == len(links) >= 15
    assert counts["contact_frames"] == len(result["contacts"])
    assert counts["force_arrows"] == sum(corners)
    assert counts["friction_cones"] == sum(with_friction) > 0
    assert counts["com"] == 1 and counts["support_polygon"] == 1
    assert counts["planes"] + counts["objects"] == len(result["environment"])
    if names:  # viser's registry of scene nodes, when it has one
        assert {f"/robot0/{link}" for link in links} <= names
        assert "/forces" in names and "/support_polygon/outline" in names


def test_slider_steps_through_the_iterates(viser):
    """A result solved with `record_iterates` (`postura solve --trace`) carries its path: the
    slider poses the robot, its CoM and the pushed box at each iterate (checked against
    forward kinematics of the trace's postures), and shows the solution's forces at the
    last iterate only. A result without a trace gets no slider."""
    import postura.view as pv

    scenario = postura.Scenario(str(REPO / "examples" / "humanoid_push_box.toml"))
    sol = postura.solve(scenario, settings={"record_iterates": True})
    assert sol.converged
    result = json.loads(sol.to_json())
    trace = result["trace"]
    assert len(trace) > 2 and trace[0]["iteration"] == 0
    robot = postura.Robot.builtin_humanoid()
    server = viser.ViserServer(host="127.0.0.1", port=free_port(), verbose=False)
    try:
        counts = pv.build_scene(server, result)
        handles = server.scene._handle_from_node_name
        slider = counts["iterate_slider"]
        assert counts["iterates"] == len(trace)
        assert slider is not None and slider.value == len(trace) - 1
        for k in (0, len(trace) // 2, len(trace) - 1):
            slider.value = k
            t = trace[k]["robots"][0]
            q = robot.configuration(
                translation=t["base"]["translation"],
                rotation_wxyz=t["base"]["rotation_wxyz"],
                joints=t["joints"],
            )
            poses = robot.forward_kinematics(q)
            for link in ("left_sole", "right_hand", "head"):
                h = handles.get(f"/robot0/{link}")
                if h is not None:
                    np.testing.assert_allclose(h.position, np.asarray(poses[link])[:3, 3], atol=1e-9)
            np.testing.assert_allclose(handles["/com/0"].position, robot.com(q), atol=1e-9)
            box = trace[k]["objects"][0]
            box_handle = [h for n, h in handles.items() if n.endswith("_" + box["name"])][0]
            np.testing.assert_allclose(box_handle.position, box["translation"], atol=1e-12)
            assert handles["/forces"].visible == (k == len(trace) - 1)
        # The box is pushed: it is elsewhere at the start.
        first, final = trace[0]["objects"][0], trace[-1]["objects"][0]
        assert np.linalg.norm(np.subtract(first["translation"], final["translation"])) > 1e-3
        plain = pv.build_scene(server, json.loads(postura.solve(scenario).to_json()))
        assert plain["iterates"] == 0 and plain["iterate_slider"] is None
    finally:
        server.stop()


def test_ball_joints_pose_the_links(viser):
    """A result with ball joints: the viewer poses each link where the result's
    quaternions put it (checked against forward kinematics of the result's `q`)."""
    import postura.view as pv

    sol = postura.solve(postura.Scenario(str(REPO / "examples" / "mjcf_ball_humanoid_reach.toml")))
    assert sol.converged
    result = json.loads(sol.to_json())
    assert set(result["robots"][0]["ball_joints"]) == {"left_hip", "right_hip", "left_shoulder", "right_shoulder"}
    robot = postura.Robot.from_urdf(REPO / "examples" / "robots" / "mjcf_ball_humanoid.xml")
    poses = robot.forward_kinematics(sol.q)
    server = viser.ViserServer(host="127.0.0.1", port=free_port(), verbose=False)
    try:
        counts = pv.build_scene(server, result, robots=REPO / "examples")
        handles = server.scene._handle_from_node_name
        assert counts["warnings"] == []
        for link in ("left_thigh", "left_shin", "left_forearm", "right_forearm"):
            h = handles[f"/robot0/{link}"]
            np.testing.assert_allclose(h.position, np.asarray(poses[link])[:3, 3], atol=1e-9)
    finally:
        server.stop()


def test_results_from_a_path_a_dict_and_capsules(viser, default_solution, default_result_file):
    import postura.view as pv

    d = json.loads(default_solution.to_json())
    cases = [(default_result_file, "visual"), (d, "capsules"), (str(default_result_file), "visual")]
    for result, shapes in cases:
        server = viser.ViserServer(host="127.0.0.1", port=free_port(), verbose=False)
        try:
            counts = pv.build_scene(server, result, shapes=shapes)
        finally:
            server.stop()
        assert counts["robot_meshes"] >= 15
    with pytest.raises(TypeError, match="postura.Solution"):
        pv.load_result(42)
    with pytest.raises(ValueError, match="robots"):
        pv.Scene({"status": "converged"})


def test_command_line_refuses_a_bad_result(viser, tmp_path):
    """A file that is not a result: exit code 2 and the reason, before any server starts."""
    bad = tmp_path / "bad.json"
    bad.write_text('{"status": "converged"}')
    for arg, reason in ((bad, "robots: expected a list"), (tmp_path / "none.json", "No such file")):
        out = subprocess.run(
            [sys.executable, "-m", "postura.view", str(arg), "--port", str(free_port())],
            capture_output=True,
            text=True,
            timeout=60,
        )
        assert out.returncode == 2 and reason in out.stderr, out.stderr
        assert "viser" not in out.stdout, "a server was started"


def test_every_environment_type(viser, default_solution):
    """Each object type of the result's environment (docs/formats.md) becomes one node."""
    import postura.view as pv

    d = json.loads(default_solution.to_json())
    place = {"translation": [1.0, 0.5, 0.3], "rotation_wxyz": [0.9, 0.1, 0.3, 0.0]}
    objects = [
        {"type": "sphere", "radius": 0.1, "center": [0, 0, 0.1]},
        {"type": "capsule", "a": [0, 0, 0], "b": [0, 0.2, 0], "radius": 0.05},
        {"type": "box", "half_extents": [0.1, 0.2, 0.3]},
        {"type": "cylinder", "radius": 0.05, "half_length": 0.3},
        {"type": "segment", "half_length": 0.4},
        {"type": "superellipsoid", "radii": [0.3, 0.2, 0.4], "exponents": [4.0, 2.5]},
        {"type": "mesh", "vertices": [[0, 0, 0], [0.1, 0, 0], [0, 0.1, 0], [0, 0, 0.1]]},
        {"type": "smooth_mesh", "quads": [[[0, 0, 0], [0.1, 0, 0], [0.1, 0.1, 0], [0, 0.1, 0]]]},
    ]
    d["environment"] += [dict(o, name=f"o{k}", **place) for k, o in enumerate(objects)]
    server = viser.ViserServer(host="127.0.0.1", port=free_port(), verbose=False)
    try:
        counts = pv.build_scene(server, d)
    finally:
        server.stop()
    assert counts["objects"] == len(objects)
    assert counts["planes"] == 2
    scene = pv.Scene(d)
    surface = next(o["mesh"] for o in scene.solids if o["name"] == "o5")
    # The superellipsoid's vertices satisfy its implicit equation (eq. 33).
    x, y, z = (surface.vertices / [0.3, 0.2, 0.4]).T
    f = (np.abs(x) ** 4 + np.abs(y) ** 4) ** (2.5 / 4) + np.abs(z) ** 2.5
    np.testing.assert_allclose(f, 1.0, atol=1e-9)
    # A smooth mesh's patches are drawn as two triangles each.
    smooth = next(o["mesh"] for o in scene.solids if o["name"] == "o7")
    assert len(smooth.faces) == 2
    with pytest.raises(ValueError, match="unknown object type"):
        pv.Scene(dict(d, environment=[{"type": "torus"}]))


@pytest.mark.parametrize(
    "urdf, extension",
    [
        ("talos_data/robots/talos_reduced.urdf", ".stl"),
        ("anymal_c_simple_description/urdf/anymal.urdf", ".dae"),
    ],
)
def test_visual_meshes_of_shared_robots(trimesh, shared, urdf, extension):
    """Talos (STL) and ANYmal (COLLADA) at their neutral posture: every link with visual
    meshes is drawn with them, none falls back to a capsule."""
    import postura.view as pv

    robot = postura.Robot.from_urdf(shared / "robots" / urdf)
    visuals = robot.geometry("visual")
    assert any(e["type"] == "mesh" and (e["path"] or "").lower().endswith(extension) for e in visuals)
    result = {"robots": [{"name": robot.name, "urdf": urdf}]}
    scene = pv.Scene(result, robots=shared / "robots")
    assert scene.warnings == []
    links = scene.robots[0]["links"]
    assert {e["link"] for e in visuals} <= set(links)
    assert sum(len(m.faces) for _, m in links.values()) > 10000
    # Placed by forward kinematics: a link's mesh sits at its link's world placement.
    fk = robot.forward_kinematics(robot.neutral())
    for link, (pose, _) in links.items():
        np.testing.assert_allclose(pose, fk[link], atol=1e-12)


def _robot_pixels(img):
    """Pixels of the robot's orange (viewer.ROBOT_COLOR, shaded): red high, blue low,
    green in between."""
    r, g, b = (img[..., k].astype(int) for k in range(3))
    return (r > 110) & (r - b > 80) & (g > 0.2 * r) & (g < 0.75 * r) & (b < 0.4 * r)


def test_browser_shows_the_robot(viser, default_result_file, tmp_path):
    """The viewer's page for the default result in a headless chromium: no console
    errors, a canvas that is not blank, the robot's orange in the middle of it."""
    if not os.access(CHROMIUM, os.X_OK):
        _need(f"chromium not found at {CHROMIUM} (apt-get install chromium)")
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        _need("playwright (the Python package) is not installed")
    from PIL import Image

    port = free_port()
    url = f"http://127.0.0.1:{port}/"
    log = open(tmp_path / "viewer.log", "w+")
    proc = subprocess.Popen(
        [sys.executable, "-m", "postura.view", str(default_result_file)]
        + ["--host", "127.0.0.1", "--port", str(port)],
        stdout=log,
        stderr=subprocess.STDOUT,
    )
    try:
        deadline = time.time() + 60
        while True:
            if proc.poll() is not None:
                log.seek(0)
                pytest.fail(f"the viewer exited with {proc.returncode}:\n{log.read()}")
            try:
                urllib.request.urlopen(url, timeout=2).read()
                break
            except OSError:
                if time.time() > deadline:
                    pytest.fail("the viewer did not answer within 60 s")
                time.sleep(0.3)

        errors = []
        shot = os.environ.get("POSTURA_VIEWER_SCREENSHOT", str(tmp_path / "viewer.png"))
        with sync_playwright() as p:
            ctx = p.chromium.launch_persistent_context(
                str(tmp_path / "chromium-profile"),
                executable_path=CHROMIUM,
                headless=True,
                args=CHROMIUM_ARGS,
                viewport={"width": 1000, "height": 750},
            )
            try:
                page = ctx.new_page()
                page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
                page.on("pageerror", lambda e: errors.append(str(e)))
                page.goto(url)
                page.wait_for_selector("canvas", timeout=60_000)
                # The scene arrives over the websocket after the page: wait for the robot.
                deadline = time.time() + 60
                while True:
                    page.wait_for_timeout(1000)
                    page.screenshot(path=shot, timeout=120_000)
                    img = np.asarray(Image.open(shot).convert("RGB"))
                    h, w = img.shape[:2]
                    middle = img[h // 4 : 3 * h // 4, w // 4 : 3 * w // 4]
                    if _robot_pixels(middle).sum() > 500 or time.time() > deadline:
                        break
            finally:
                ctx.close()
    finally:
        proc.terminate()
        proc.wait(timeout=20)
        log.close()
    assert errors == [], f"console errors: {errors}"
    assert len(np.unique(img.reshape(-1, 3), axis=0)) > 50, "the page looks blank"
    assert img.std() > 10, "the page looks blank"
    n = int(_robot_pixels(middle).sum())
    assert n > 500, f"only {n} robot-coloured pixels in the middle of the view (screenshot {shot})"

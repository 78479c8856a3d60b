"""Motion files, the Meshcat scene, the standalone HTML replay in a real Chromium, live server."""

from __future__ import annotations

import subprocess
import tempfile
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from robust_mpc.exceptions import ProblemDefinitionError
from robust_mpc.kinematics import ExtraBody, Motion, SupportPolygon
from robust_mpc.robots import load
from robust_mpc.robots.coman.demo import demo_motion
from robust_mpc.viz.replay import export_html, html_document
from robust_mpc.viz.scene import SceneOptions, scene_commands, static_robot_commands

W, H = 800, 600


@pytest.fixture(scope="module")
def coman():
    return load("coman")


@pytest.fixture(scope="module")
def demo(coman):
    return demo_motion(robot=coman, steps=3, dt=0.01)[0]


@pytest.fixture(scope="module")
def talos_full():
    return load("talos_full")


def talos_motion(robot) -> Motion:
    """1 s: the base walks 0.3 m forward, the arms swing (mirrored left-arm meshes)."""
    model = robot.model
    times = np.linspace(0.0, 1.0, 11)
    q = np.tile(robot.q_nominal, (len(times), 1))
    q[:, 0] += 0.3 * times
    for side, sign in (("left", 1.0), ("right", -1.0)):
        for j, amp in ((1, 0.6), (2, 0.5), (4, -1.2)):
            idx = model.joints[model.getJointId(f"arm_{side}_{j}_joint")].idx_q
            q[:, idx] += amp * np.sin(np.pi * times) * (sign if j == 2 else 1.0)
    return Motion(robot="talos_full", times=times, q=q)


# ------------------------------------------------------------------ motion files
def test_motion_round_trips_through_npz(demo, tmp_path):
    path = demo.save(tmp_path / "m.npz")
    back = Motion.load(path)
    assert back.robot == "coman"
    np.testing.assert_array_equal(back.q, demo.q)
    np.testing.assert_array_equal(back.zmp, demo.zmp)
    np.testing.assert_array_equal(back.footsteps, demo.footsteps)
    assert len(back.support_polygons) == len(demo.support_polygons) == 7
    for a, b in zip(back.support_polygons, demo.support_polygons, strict=False):
        assert (a.t_start, a.t_end) == (b.t_start, b.t_end)
        np.testing.assert_array_equal(a.vertices, b.vertices)
    np.testing.assert_array_equal(back.bodies[0].positions, demo.bodies[0].positions)
    assert back.foot_size == (0.2, 0.1)


def test_bad_motions_are_refused(tmp_path):
    t = np.arange(4) * 0.1
    with pytest.raises(ProblemDefinitionError, match=r"q must have shape \(4, n\)"):
        Motion("coman", t, np.zeros((3, 30)))
    with pytest.raises(ProblemDefinitionError, match=r"com must have shape \(4, 3\)"):
        Motion("coman", t, np.zeros((4, 30)), com=np.zeros((4, 2)))
    with pytest.raises(ProblemDefinitionError, match="times must be strictly increasing"):
        Motion("coman", t[::-1], np.zeros((4, 30)))
    with pytest.raises(ProblemDefinitionError, match=r"body 'ball' positions must have shape"):
        Motion("coman", t, np.zeros((4, 30)), bodies=(ExtraBody("ball", np.zeros((3, 3))),))
    with pytest.raises(ProblemDefinitionError, match="polygon t_end must be >= t_start"):
        SupportPolygon(1.0, 0.5, np.zeros((3, 2)))
    with pytest.raises(ProblemDefinitionError, match="motion file must exist"):
        Motion.load(tmp_path / "none.npz")
    junk = tmp_path / "junk.npz"
    junk.write_text("not an archive")
    with pytest.raises(ProblemDefinitionError, match="must be a .npz archive"):
        Motion.load(junk)
    part = tmp_path / "part.npz"
    np.savez(part, times=t)
    with pytest.raises(ProblemDefinitionError, match=r"must contain robot, times and q"):
        Motion.load(part)


def test_motion_of_another_robot_is_refused(demo, talos_full):
    with pytest.raises(ProblemDefinitionError, match=r"motion q must have 51 columns"):
        scene_commands(demo, talos_full.model, talos_full.visual_model)


# ------------------------------------------------------------------ scene numbers
def _compose(cmds, t_key: float):
    """World matrix of every robot geometry from the commands, at key-frame time t_key."""
    static = {
        c["path"]: np.array(c["matrix"]).reshape(4, 4).T
        for c in cmds
        if c["type"] == "set_transform"
    }
    anim = next(c for c in cmds if c["type"] == "set_animation")["animations"]
    joint_pose = {}
    for a in anim:
        tracks = {tr["name"]: tr for tr in a["clip"]["tracks"]}
        if ".quaternion" not in tracks:
            continue
        key = next(
            k
            for k in range(len(tracks[".position"]["keys"]))
            if abs(tracks[".position"]["keys"][k]["time"] - t_key) < 1e-9
        )
        p = tracks[".position"]["keys"][key]["value"]
        x, y, z, w = tracks[".quaternion"]["keys"][key]["value"]
        m = np.eye(4)
        m[:3, :3] = pin.Quaternion(w, x, y, z).normalized().toRotationMatrix()
        m[:3, 3] = p
        joint_pose[a["path"]] = m
    out = {}
    for c in cmds:
        if c["type"] == "set_object" and c["path"].startswith("/robot/"):
            path = c["path"]
            parent = path.rsplit("/", 1)[0]
            mine = static.get(path, np.eye(4))
            obj = static.get(path + "/<object>", np.eye(4))
            if path in joint_pose:  # naive: the geometry node itself is animated
                out[path.rsplit("/", 1)[1]] = joint_pose[path] @ obj
            else:
                out[path.rsplit("/", 1)[1]] = joint_pose[parent] @ mine @ obj
    return out


def test_scene_places_mirrored_and_offset_talos_meshes_exactly(talos_full):
    model, vis = talos_full.model, talos_full.visual_model
    motion = talos_motion(talos_full)
    mirrored = [o.name for o in vis.geometryObjects if np.prod(o.meshScale) < 0]
    offset = [o.name for o in vis.geometryObjects if np.linalg.norm(o.placement.translation) > 0.01]
    assert len(mirrored) >= 10 and len(offset) >= 5  # the case the issue is about
    opts = SceneOptions(fps=10)
    k = 5  # key frame 5 = t 0.5 s
    data = model.createData()
    pin.forwardKinematics(model, data, motion.q[k])
    gdata = pin.GeometryData(vis)
    pin.updateGeometryPlacements(model, data, vis, gdata)
    # pinocchio's display matrix oMg @ diag(scale); Three.js cylinders also turn y to z
    y_to_z = np.array([[1, 0, 0, 0], [0, 0, -1, 0], [0, 1, 0, 0], [0, 0, 0, 1.0]])
    truth = {
        o.name: gdata.oMg[i].homogeneous
        @ (y_to_z if type(o.geometry).__name__ == "Cylinder" else np.diag([*o.meshScale, 1.0]))
        for i, o in enumerate(vis.geometryObjects)
    }
    ours = _compose(scene_commands(motion, model, vis, options=opts), t_key=5.0)
    assert set(ours) == set(truth)
    worst = max(np.abs(ours[n] - truth[n]).max() for n in truth)
    assert worst < 1e-9
    # the naive recording (display() inside animation frames) gets the mirrored ones wrong
    naive = _compose(scene_commands(motion, model, vis, options=opts, naive=True), t_key=5.0)
    bad = [n for n in truth if np.abs(naive[n] - truth[n]).max() > 1e-3]
    assert set(bad) == set(mirrored)


def test_html_is_standalone(demo, coman, tmp_path):
    path = export_html(demo, coman.model, coman.visual_model, tmp_path / "r.html")
    text = path.read_text()
    assert (
        "<script src" not in text
        and "<link" not in text
        and "fetch(" not in text.split("var REPLAY_COMMANDS")[1]
    )
    assert text.count("\n") > 10 and path.stat().st_size > 500_000  # viewer inlined
    with pytest.raises(ProblemDefinitionError, match="HTML output folder must exist"):
        export_html(demo, coman.model, coman.visual_model, tmp_path / "no" / "r.html")


# ------------------------------------------------------------------ in Chromium
def screenshot(chromium: str, page: Path, fragment: str, out: Path) -> np.ndarray:
    """Headless Chromium screenshot of page#fragment, DNS disabled (no network)."""
    from PIL import Image

    with tempfile.TemporaryDirectory() as profile:
        cmd = [
            chromium,
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--enable-unsafe-swiftshader",
            "--use-angle=swiftshader",
            "--disable-background-networking",
            "--no-first-run",
            "--disable-component-update",
            "--disable-sync",
            f"--user-data-dir={profile}",
            "--host-resolver-rules=MAP * ~NOTFOUND",
            f"--window-size={W},{H}",
            "--hide-scrollbars",
            "--virtual-time-budget=4000",
            f"--screenshot={out}",
            f"{page.resolve().as_uri()}#{fragment}",
        ]
        subprocess.run(cmd, check=True, capture_output=True, timeout=120)
    return np.asarray(Image.open(out).convert("RGB"), dtype=int)


def changed(a: np.ndarray, b: np.ndarray, threshold: int = 40) -> np.ndarray:
    return np.abs(a - b).sum(axis=2) > threshold


@pytest.mark.browser
def test_html_replay_draws_the_walking_coman_in_chromium(
    chromium_path, artifacts_dir, demo, coman, tmp_path
):
    fixed = SceneOptions(camera_follow=False)
    page = export_html(
        demo, coman.model, coman.visual_model, artifacts_dir / "coman_demo.html", options=fixed
    )
    t1, t2 = 0.3, 2.4
    a = screenshot(chromium_path, page, f"t={t1}&controls=0", artifacts_dir / "coman_t1.png")
    b = screenshot(chromium_path, page, f"t={t2}&controls=0", artifacts_dir / "coman_t2.png")
    bg = screenshot(
        chromium_path, page, f"t={t1}&controls=0&robot=0", artifacts_dir / "coman_background.png"
    )
    assert a.shape == (H, W, 3)
    robot1, robot2 = changed(a, bg), changed(b, bg)
    n1, n2 = int(robot1.sum()), int(robot2.sum())
    print(
        f"\nrobot pixels: {n1} at t={t1} s, {n2} at t={t2} s; moved pixels "
        f"{int(changed(a, b).sum())}"
    )
    assert n1 > 0.02 * W * H and n2 > 0.02 * W * H  # the robot is drawn
    # where the robot is: the middle of the picture (the camera looks at the COM path)
    ys, xs = np.nonzero(robot1)
    assert W * 0.25 < xs.mean() < W * 0.75 and H * 0.1 < ys.mean() < H * 0.8
    # it walked 0.2 m in +x: seen from the side, its pixels moved right
    assert np.nonzero(robot2)[1].mean() - xs.mean() > 15
    assert changed(a, b).sum() > 0.01 * W * H


@pytest.mark.browser
def test_html_replay_places_mirrored_talos_meshes_like_a_static_scene(
    chromium_path, artifacts_dir, talos_full, tmp_path
):
    model, vis = talos_full.model, talos_full.visual_model
    motion = talos_motion(talos_full)
    opts = SceneOptions(
        fps=10, camera_offset=(0.5, -1.9, 0.2), camera_target=(0.15, 0, 0.75), camera_follow=False
    )
    anim = export_html(motion, model, vis, tmp_path / "anim.html", options=opts)
    naive = export_html(motion, model, vis, tmp_path / "naive.html", options=opts, naive=True)
    # reference: the robot at q(0.5 s) with plain static transforms (pinocchio display)
    base = [
        c
        for c in scene_commands(motion, model, vis, options=opts, animate=False)
        if not c["path"].startswith("/robot")
    ]
    ref = tmp_path / "static.html"
    ref.write_text(
        html_document(
            base + static_robot_commands(model, vis, motion.q[5]), camera_target=opts.camera_target
        )
    )
    a = screenshot(chromium_path, anim, "t=0.5&controls=0", artifacts_dir / "talos_anim.png")
    r = screenshot(chromium_path, ref, "controls=0", artifacts_dir / "talos_static.png")
    n = screenshot(chromium_path, naive, "t=0.5&controls=0", artifacts_dir / "talos_naive.png")
    bg = screenshot(
        chromium_path, anim, "t=0.5&controls=0&robot=0", artifacts_dir / "talos_background.png"
    )
    robot = int(changed(r, bg).sum())
    ours, theirs = int(changed(a, r).sum()), int(changed(n, r).sum())
    print(
        f"\ntalos robot pixels {robot}; differing from the static reference: ours {ours}, "
        f"naive {theirs}"
    )
    assert robot > 0.03 * W * H
    assert ours < 0.01 * robot
    assert theirs > 0.03 * robot  # the misplaced mirrored arm shows


@pytest.mark.browser
def test_live_server_serves_the_same_scene_to_chromium(
    chromium_path, artifacts_dir, demo, coman, tmp_path
):
    from robust_mpc.viz.replay import LiveReplay

    opts = SceneOptions(autoplay=False)
    with LiveReplay(demo, coman.model, coman.visual_model, options=opts) as live:
        assert live.url.startswith("http://127.0.0.1:")
        html = live.scene_html()  # the server's page of its scene tree (set over zmq)
        live.show(1.0)  # static poses go through the same server
    assert html.count("fetch(") > len(coman.visual_model.geometryObjects)
    page = tmp_path / "live.html"
    page.write_text(html)
    live_img = screenshot(chromium_path, page, "", artifacts_dir / "coman_live.png")
    # the same commands in a standalone page (the server's page has no camera-target script)
    ours = tmp_path / "ours.html"
    ours.write_text(
        html_document(scene_commands(demo, coman.model, coman.visual_model, options=opts))
    )
    ref = screenshot(chromium_path, ours, "t=0", tmp_path / "ours.png")
    bg = screenshot(chromium_path, ours, "t=0&robot=0", tmp_path / "bg.png")
    robot = int(changed(ref, bg).sum())
    diff = int(changed(live_img, ref).sum())
    print(f"\nlive page: robot pixels {robot}, differing from the HTML export {diff}")
    assert robot > 0.02 * W * H
    assert diff < 0.02 * robot


def _robot_pixels(chromium: str, page: Path, t: float, out: Path) -> np.ndarray:
    a = screenshot(chromium, page, f"t={t}&controls=0", out)
    bg = screenshot(chromium, page, f"t={t}&controls=0&robot=0", out.with_suffix(".bg.png"))
    return changed(a, bg)


@pytest.mark.browser
@pytest.mark.parametrize("name", ["coman", "talos", "g1", "icub"])
def test_the_following_camera_keeps_each_robot_in_frame(chromium_path, artifacts_dir, name):
    """Start and end of a 1.2 m scripted walk: the robot is drawn (not black, not tiny) in
    the middle of the picture; a fixed camera sees it move away."""
    robot = load(name)
    motion = demo_motion(robot=robot, steps=6, step_length=0.2, dt=0.02, push=False)[0]
    page = export_html(motion, robot.model, robot.visual_model, artifacts_dir / f"{name}.html")
    ends = (0.05, float(motion.times[-1]) - 0.05)
    centres = []
    for label, t in zip(("start", "end"), ends, strict=True):
        a = screenshot(
            chromium_path, page, f"t={t}&controls=0", artifacts_dir / f"{name}_{label}.png"
        )
        px = _robot_pixels(chromium_path, page, t, tmp_png(artifacts_dir, name, label))
        ys, xs = np.nonzero(px)
        n = int(px.sum())
        print(f"\n{name} {label}: {n} robot pixels, centre ({xs.mean():.0f}, {ys.mean():.0f})")
        assert n > 0.02 * W * H  # not tiny
        assert W * 0.3 < xs.mean() < W * 0.7 and H * 0.2 < ys.mean() < H * 0.8
        assert ys.min() > 0 and ys.max() < H - 1  # head and feet in the picture
        assert a[px].mean() > 40  # not a black silhouette
        centres.append(xs.mean())
    assert abs(centres[1] - centres[0]) < 0.1 * W
    if name == "coman":  # the same walk with a fixed camera: the robot moves across
        fixed = export_html(
            motion,
            robot.model,
            robot.visual_model,
            artifacts_dir / "coman_fixed.html",
            options=SceneOptions(camera_follow=False),
        )
        xs = [
            np.nonzero(_robot_pixels(chromium_path, fixed, t, tmp_png(artifacts_dir, "fixed", k)))[
                1
            ].mean()
            for k, t in zip(("start", "end"), ends, strict=True)
        ]
        assert xs[1] - xs[0] > 3 * abs(centres[1] - centres[0]) + 20


def tmp_png(folder: Path, name: str, label: str) -> Path:
    return folder / f"{name}_{label}_px.png"


def test_the_live_server_stops_when_its_parent_is_killed(tmp_path):
    """A parent process starts the server, prints its pid and is killed (SIGKILL): the
    server exits by itself."""
    import os
    import signal
    import sys
    import time

    if not Path("/proc").is_dir():
        pytest.skip("needs /proc to see the server's state")
    code = (
        "import sys, time\n"
        "from robust_mpc.viz.meshcat_server import start_server\n"
        "proc, zmq_url, web_url = start_server()\n"
        "print(proc.pid, flush=True)\n"
        "time.sleep(120)\n"
    )
    parent = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    assert parent.stdout is not None
    server = int(parent.stdout.readline())

    def alive(pid: int) -> bool:
        try:
            state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
        except (FileNotFoundError, ProcessLookupError):
            return False
        return state != "Z"

    assert alive(server)
    os.kill(parent.pid, signal.SIGKILL)
    parent.wait(timeout=10)
    deadline = time.monotonic() + 10.0
    while alive(server) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not alive(server), "the Meshcat server outlived its parent"


def test_the_live_following_camera_shifts_the_scene_by_the_smoothed_path():
    from robust_mpc.viz.meshcat_server import live_visualizer
    from robust_mpc.viz.replay import LiveFollow

    vis = live_visualizer()
    try:
        follow = LiveFollow(vis, ("robot", "Grid"), smoothing=0.5)
        assert follow.update(0.0, (0.2, 0.1)) == pytest.approx([0.0, 0.0, 0.0])
        half = follow.update(0.25, (1.2, 0.1))  # half-way after half a time constant
        assert half == pytest.approx([-0.5, 0.0, 0.0])
        assert follow.update(10.0, (1.2, 0.1)) == pytest.approx([-1.0, 0.0, 0.0])
        with pytest.raises(ProblemDefinitionError, match="smoothing must be >= 0 s"):
            LiveFollow(vis, ("robot",), smoothing=-1.0)
    finally:
        vis.window.server_proc.terminate()
        vis.window.server_proc.wait(timeout=10)

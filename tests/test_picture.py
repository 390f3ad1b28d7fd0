"""Pictures of a robot in its task: the PNG is a real, non-blank image; the HTML is one offline file whose embedded
scene puts the arm where the evaluation says it is.

The position check is independent of the picture code: the tip is compared with `Robot.fk` (pinocchio, as the
evaluators use it) and every collision shape with a plain numpy product of the chain's fixed transforms and joint
rotations, written out here.

One file over 400 lines: the PNG, HTML and browser tests share the module-scoped scenes (shelf, workcell) solved once.
"""
from __future__ import annotations

import html
import json
import os
import re
import shutil
import subprocess
import sys
import warnings
import zipfile
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from modsyn import Arrangement, Robot, Target, Task
from modsyn.evaluation import Evaluation, TargetResult
from modsyn.obstacles import Cylinder, Sphere
from modsyn.task import Box
from modsyn.picture import robot_html, robot_png

ROOT = Path(__file__).resolve().parents[1]
SHELF = ROOT / "examples" / "shelf-pick.json"
ARM = ("base-up > X5-9 > bracket-heavy-right-outside > X5-9 > link-0.50 > X5-9 > link-0.50 > X5-9 > "
       "bracket-light-right > X5-9 > tool")
SCENE_RE = re.compile(r'<script type="application/json" id="modsyn-scene">(.*?)</script>', re.S)


@pytest.fixture(scope="module")
def shelf(reg, hebi11):
    from modsyn.evaluation import EvaluatorStack
    task = Task.load(SHELF)
    ev = EvaluatorStack([reg.evaluator("casadi-ik")]).evaluate(Arrangement.parse(hebi11, ARM), task)
    return ev, task


@pytest.fixture(scope="module")
def one_joint(hebi11):
    """A one-joint arm in a task without obstacles, one target reached at its FK pose and one missed: made by
    hand, so the picture is tested on an arm and a result no evaluator had to produce."""
    a = Arrangement.parse(hebi11, "base-up > X5-9 > tool")
    robot = Robot(a)
    q_hit, q_miss = np.array([0.7]), np.array([-2.0])
    T = robot.fk(q_hit)
    task = Task(targets=(Target(T[:3, 3], T[:3, 2]), Target([0.5, 0.2, 0.3], [1.0, 0.0, 0.0])), name="one joint")
    miss = np.linalg.norm(robot.fk(q_miss)[:3, 3] - task.targets[1].position)
    ev = Evaluation(a, [TargetResult(True, q_hit, 0.0, 0.0),
                        TargetResult(False, q_miss, float(miss), 1.0, failure="unreachable")], task.cost(a))
    return ev, task


def Rz(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])


def Rx(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[1.0, 0, 0], [0, c, -s], [0, s, c]])


BASE = np.eye(4)
BASE[:3, :3], BASE[:3, 3] = Rz(0.4), (0.2, -0.1, 0.05)


@pytest.fixture(scope="module")
def workcell(hebi11):
    """A two-joint arm standing at a base pose, one full-pose target made by FK there and one position + axis
    target, among a sphere, a tilted cylinder and a rotated box; the results made by hand."""
    a = Arrangement.parse(hebi11, "base-up > X5-9 > link-0.25 > X5-9 > tool")
    q1, q2 = np.array([0.3, -0.8]), np.array([-1.1, 0.6])
    T1, T2 = BASE @ Robot(a).fk(q1), BASE @ Robot(a).fk(q2)
    task = Task(targets=(Target(T1[:3, 3], orientation=T1[:3, :3]), Target(T2[:3, 3], T2[:3, 2])), name="workcell",
                base=BASE, spheres=(Sphere([0.6, 0.4, 0.3], 0.12),),
                cylinders=(Cylinder([-0.5, 0.3, 0.2], 0.08, 0.5, axis=[1.0, 0.0, 1.0]),),
                boxes=(Box([0.1, -0.6, 0.1], [0.4, 0.1, 0.3], orientation=Rz(0.5) @ Rx(0.3)),))
    ev = Evaluation(a, [TargetResult(True, q1, 0.0, 0.0, orientation_error=0.0),
                        TargetResult(True, q2, 0.0, 0.0)], task.cost(a))
    return ev, task


def scene_of(html_path: Path) -> dict:
    m = SCENE_RE.search(html_path.read_text(encoding="utf-8"))
    assert m, "no embedded scene JSON"
    return json.loads(m.group(1))


def chain_body_frames(chain, q) -> list[np.ndarray]:
    """World pose of each body frame: F[0] Rz(q1) ... by plain numpy."""
    frames, T = [np.eye(4)], np.eye(4)
    for j in range(chain.n_joints):
        c, s = np.cos(q[j]), np.sin(q[j])
        Rz = np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]])
        T = (chain.fixed[0] if j == 0 else T @ chain.fixed[j]) @ Rz
        frames.append(T)
    return frames


def assert_nonblank_png(path: Path, min_colors: int, box=None):
    with open(path, "rb") as f:
        assert f.read(8) == b"\x89PNG\r\n\x1a\n"
    im = Image.open(path).convert("RGB")
    if box:
        im = im.crop(box)
    a = np.asarray(im).reshape(-1, 3)
    _, counts = np.unique(a, axis=0, return_counts=True)
    colors, background = len(counts), counts.max() / len(a)
    assert colors >= min_colors, f"{path.name}: only {colors} distinct colours"
    assert background < 0.97, f"{path.name}: {background:.1%} of the pixels are one colour"
    return im


# -- PNG ---------------------------------------------------------------------------------------------------------------
def test_png_of_shelf_pick(shelf, tmp_path):
    ev, task = shelf
    out = robot_png(ev, task, tmp_path / "robot.png")
    assert out == tmp_path / "robot.png"
    im = assert_nonblank_png(out, min_colors=500)
    assert 1200 <= im.width <= 4000 and 700 <= im.height <= 3000
    assert im.width > im.height  # two views side by side


def test_png_one_joint_no_obstacles(one_joint, tmp_path):
    ev, task = one_joint
    assert task.obstacles == ()
    assert_nonblank_png(robot_png(ev, task, tmp_path / "one.png", title="a one-joint arm"), min_colors=200)


def test_png_does_not_read_uninitialised_memory(shelf, tmp_path, monkeypatch):
    """The README's first command used to print mplot3d's "overflow encountered in dot" now and then: polygons of
    different vertex counts, handed over as a list, are padded by mplot3d with np.empty and the padding is projected
    before it is masked. Here every fresh np.empty is full of the largest float, so whatever reads uninitialised
    memory overflows every time instead of by chance."""
    real_empty = np.empty

    def poisoned(shape, dtype=float, *args, **kwargs):
        out = real_empty(shape, dtype, *args, **kwargs)
        if out.dtype.kind == "f":
            out.fill(np.finfo(out.dtype).max)
        return out

    ev, task = shelf
    monkeypatch.setattr(np, "empty", poisoned)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        out = robot_png(ev, task, tmp_path / "robot.png")
    monkeypatch.undo()
    assert [str(w.message) for w in caught] == []
    assert_nonblank_png(out, min_colors=500)


def test_readme_first_command_prints_no_warning(tmp_path):
    """The README's first command as a user runs it (a shorter time limit), pictures included."""
    modsyn = Path(sys.executable).with_name("modsyn")
    out = tmp_path / "shelf-pick"
    run = subprocess.run([str(modsyn), "search", "examples/shelf-pick.json", "--time-limit", "5", "--out", str(out)],
                         cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, run.stderr
    text = run.stdout + run.stderr
    assert "warning" not in text.lower(), text
    for name in ("result.json", "robot.png", "robot.html"):
        assert (out / name).stat().st_size > 0


# -- HTML --------------------------------------------------------------------------------------------------------------
def assert_self_contained(text: str):
    assert "http://" not in text and "https://" not in text
    assert not re.search(r"<script[^>]*\bsrc\s*=", text, re.I)
    assert not re.search(r"<link\b", text, re.I)
    assert not re.search(r"\b(src|href)\s*=", text, re.I)
    assert "<canvas" in text and "<script>" in text


def test_html_scene_matches_kinematics(shelf, tmp_path):
    ev, task = shelf
    out = robot_html(ev, task, tmp_path / "robot.html")
    text = out.read_text(encoding="utf-8")
    assert_self_contained(text)
    sc = scene_of(out)
    assert sc["arrangement"] == ARM and sc["feasible"] == ev.feasible and sc["n_reached"] == ev.n_reached
    assert len(sc["configs"]) == len(task.targets) == len(sc["targets"])
    assert len(sc["obstacles"]) == len(task.obstacles) == 5
    assert sc["paths"] == []
    robot = Robot(ev.arrangement)
    chain = robot.chain
    for c, res, tg, t in zip(sc["configs"], ev.targets, task.targets, sc["targets"]):
        q = np.asarray(res.joint_angles)
        np.testing.assert_array_equal(c["q"], q)
        np.testing.assert_allclose(np.array(c["tip"])[:3, 3], robot.fk(q)[:3, 3], rtol=0, atol=1e-9)
        np.testing.assert_allclose(np.array(c["tip"]), chain.fk(q), rtol=0, atol=1e-9)
        np.testing.assert_allclose(t["position"], tg.position, atol=1e-12)
        assert t["reached"] == res.reached
        bodies = chain_body_frames(chain, q)
        assert len(c["shapes"]) == len(chain.shapes) == len(sc["shapes"])
        for pose, ps in zip(c["shapes"], chain.shapes):
            np.testing.assert_allclose(np.array(pose).reshape(3, 4), (bodies[ps.body] @ ps.pose)[:3],
                                       rtol=0, atol=1e-9)
        for (x, y, z, ax, ay, az), T in zip(c["joints"], bodies[1:]):
            np.testing.assert_allclose([x, y, z, ax, ay, az], [*T[:3, 3], *T[:3, 2]], rtol=0, atol=1e-9)
        np.testing.assert_allclose(c["skeleton"][-1], robot.fk(q)[:3, 3], rtol=0, atol=1e-9)
        # the reached tip is on its target, as the evaluation claims
        if res.reached:
            assert np.linalg.norm(np.array(c["tip"])[:3, 3] - tg.position) <= task.eps_p


def test_html_with_paths(shelf, tmp_path):
    ev, task = shelf
    qs = [np.asarray(r.joint_angles) for r in ev.targets]
    # a sparse path (two waypoints) is densified, a dense one (500) capped
    paths = [[qs[0], qs[1]], list(np.linspace(qs[1], qs[2], 500)), [qs[2], qs[2] + 0.4, qs[3]], [qs[3], qs[4]]]
    out = robot_html(ev, task, tmp_path / "robot.html", paths=paths)
    assert_self_contained(out.read_text(encoding="utf-8"))
    assert 'id="play"' in out.read_text(encoding="utf-8")
    sc = scene_of(out)
    assert len(sc["paths"]) == 4
    robot = Robot(ev.arrangement)
    for k, p in enumerate(sc["paths"]):
        frames = p["frames"]
        assert 2 <= len(frames) <= 60
        assert p["label"] == f"T{k + 1} \u2192 T{k + 2}"
        np.testing.assert_allclose(frames[0]["q"], paths[k][0], atol=1e-9)
        np.testing.assert_allclose(frames[-1]["q"], paths[k][-1], atol=1e-9)
        for fr in (frames[0], frames[len(frames) // 2], frames[-1]):
            # path frames are rounded to micrometres to keep the file small
            np.testing.assert_allclose(np.array(fr["tip"])[:3, 3], robot.fk(fr["q"])[:3, 3], atol=2e-6)
    assert len(sc["paths"][0]["frames"]) > 2 and len(sc["paths"][1]["frames"]) == 60


def test_html_one_joint_no_obstacles(one_joint, tmp_path):
    ev, task = one_joint
    out = robot_html(ev, task, tmp_path / "one.html", paths=[[ev.targets[0].joint_angles, ev.targets[1].joint_angles]])
    assert_self_contained(out.read_text(encoding="utf-8"))
    sc = scene_of(out)
    assert sc["obstacles"] == [] and sc["n_joints"] == 1 and len(sc["configs"]) == 2
    assert [t["reached"] for t in sc["targets"]] == [True, False]
    robot = Robot(ev.arrangement)
    for c, r in zip(sc["configs"], ev.targets):
        np.testing.assert_allclose(np.array(c["tip"])[:3, 3], robot.fk(r.joint_angles)[:3, 3], rtol=0, atol=1e-9)


def test_html_obstacles_are_the_task_boxes(shelf, tmp_path):
    """Every obstacle mesh, placed by its pose, lies on its box's surface and spans the whole box; faces are tiled
    no coarser than the sort step and the normals point out of the box."""
    ev, task = shelf
    sc = scene_of(robot_html(ev, task, tmp_path / "robot.html"))
    step = sc["sort_step"]
    for o, b in zip(sc["obstacles"], task.obstacles):
        P = np.array(o["pose"]).reshape(3, 4)
        V = np.array(o["vertices"]) @ P[:, :3].T + P[:, 3]
        half = b.size / 2
        rel = np.abs(V - b.center) / half
        assert np.all(rel <= 1 + 1e-6) and np.allclose(rel.max(axis=1), 1.0, atol=1e-6)
        np.testing.assert_allclose(V.min(axis=0), b.center - half, atol=1e-6)
        np.testing.assert_allclose(V.max(axis=0), b.center + half, atol=1e-6)
        for f, n in zip(o["faces"], np.array(o["normals"]) @ P[:, :3].T):
            F = V[f]
            assert np.max(np.ptp(F, axis=0)) <= step + 1e-9
            assert abs(np.linalg.norm(n) - 1) < 1e-5 and n @ (F.mean(axis=0) - b.center) > 0
        E = np.array(o["edges"]) @ P[:, :3].T + P[:, 3]
        assert E.shape == (12, 2, 3) and np.allclose(np.abs(E - b.center), half, atol=1e-6)
        # the faces cover the box: their areas add up to its surface
        area = sum(np.linalg.norm(np.cross(V[f][2] - V[f][0], V[f][3] - V[f][1])) / 2 for f in o["faces"])
        sx, sy, sz = b.size
        assert area == pytest.approx(2 * (sx * sy + sy * sz + sz * sx), rel=1e-6)


def placed(o: dict, key="vertices") -> np.ndarray:
    P = np.array(o["pose"]).reshape(3, 4)
    return np.array(o[key]) @ P[:, :3].T + P[:, 3]


def test_workcell_scene_stands_at_the_base_and_shows_full_poses(workcell, tmp_path):
    ev, task = workcell
    sc = scene_of(robot_html(ev, task, tmp_path / "w.html"))
    at_origin = Robot(ev.arrangement)
    for c, r in zip(sc["configs"], ev.targets):
        # the arm at the base is the arm at the origin moved rigidly by the base pose
        np.testing.assert_allclose(np.array(c["tip"]), BASE @ at_origin.fk(r.joint_angles), rtol=0, atol=1e-9)
    np.testing.assert_allclose(sc["base"]["position"], BASE[:3, 3], atol=1e-12)
    plain = scene_of(robot_html(ev, Task(targets=task.targets), tmp_path / "o.html"))
    np.testing.assert_allclose(np.array(sc["base"]["pose"]).reshape(3, 4),
                               (BASE @ np.vstack([np.array(plain["base"]["pose"]).reshape(3, 4), [0, 0, 0, 1]]))[:3],
                               atol=1e-9)
    full, axis_only = sc["targets"]
    np.testing.assert_allclose(np.array(full["frame"]).T, task.targets[0].orientation, atol=1e-12)
    assert axis_only["frame"] is None
    assert full["angle_error_deg"] == 0.0
    assert [o["type"] for o in sc["obstacles"]] == ["box", "sphere", "cylinder"]


def test_workcell_obstacle_meshes_lie_on_their_shapes(workcell, tmp_path):
    ev, task = workcell
    sc = scene_of(robot_html(ev, task, tmp_path / "w.html"))
    box, sphere, cylinder = sc["obstacles"]
    b = task.boxes[0]
    local = (placed(box) - b.center) @ (Rz(0.5) @ Rx(0.3))      # into the box's own axes, as the task gives them
    assert np.all(np.abs(local) <= b.size / 2 + 1e-6)
    np.testing.assert_allclose(np.abs(local).max(axis=0), b.size / 2, atol=1e-6)
    assert np.allclose((np.abs(local) / (b.size / 2)).max(axis=1), 1.0, atol=1e-6)   # on the surface
    d = np.linalg.norm(placed(sphere) - [0.6, 0.4, 0.3], axis=1)
    np.testing.assert_allclose(d, 0.12, atol=1e-6)
    axis = np.array([1.0, 0.0, 1.0]) / np.sqrt(2)
    for key, on_rims in (("vertices", False), ("edges", True)):
        rel = placed(cylinder, key).reshape(-1, 3) - [-0.5, 0.3, 0.2]
        along = rel @ axis
        radial = np.linalg.norm(rel - np.outer(along, axis), axis=1)
        assert np.all(np.abs(along) <= 0.25 + 1e-6) and np.all(radial <= 0.08 + 1e-6)
        assert along.min() == pytest.approx(-0.25, abs=1e-6) and along.max() == pytest.approx(0.25, abs=1e-6)
        if on_rims:
            np.testing.assert_allclose(np.abs(along), 0.25, atol=1e-6)
            np.testing.assert_allclose(radial, 0.08, atol=1e-6)
    for o, inside in ((box, b.center), (sphere, [0.6, 0.4, 0.3]), (cylinder, [-0.5, 0.3, 0.2])):
        P = np.array(o["pose"]).reshape(3, 4)
        V = placed(o)
        for f, n in zip(o["faces"], np.array(o["normals"]) @ P[:, :3].T):
            assert n @ (V[f].mean(axis=0) - inside) > 0, f"{o['type']}: a normal points inwards"


def test_png_of_the_workcell(workcell, tmp_path):
    ev, task = workcell
    assert_nonblank_png(robot_png(ev, task, tmp_path / "w.png"), min_colors=300)


def test_title_cannot_break_out_of_the_page(one_joint, tmp_path):
    ev, task = one_joint
    title = '</script><script>alert(1)</script> & "x"'
    text = robot_html(ev, task, tmp_path / "t.html", title=title).read_text(encoding="utf-8")
    assert text.count("</script>") == 2 and "alert(1)</script>" not in text
    assert scene_of(tmp_path / "t.html")["title"] == title


def test_title_naming_a_template_slot_stays_text(one_joint, tmp_path):
    ev, task = one_joint
    title = "__SCRIPT__ __SCENE__ __TITLE__"
    text = robot_html(ev, task, tmp_path / "t.html", title=title).read_text(encoding="utf-8")
    assert scene_of(tmp_path / "t.html")["title"] == title
    assert f"<title>{title} - modsyn</title>" in text
    assert text.count('"use strict"') == 1


def test_viewer_ships_as_package_data(one_joint, tmp_path):
    """The wheel carries viewer.js and viewer.html, and a page inlines exactly the shipped viewer."""
    build = tmp_path / "src"      # a copy: building in the checkout would write build/ under everyone's feet
    build.mkdir()
    for name in ("pyproject.toml", "README.md"):
        shutil.copy(ROOT / name, build / name)
    for d in ("modsyn", "plugins", "module_sets"):
        shutil.copytree(ROOT / d, build / d, ignore=shutil.ignore_patterns("__pycache__"))
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q", "-w",
                    str(tmp_path / "dist"), str(build)], check=True, capture_output=True, timeout=600)
    [wheel] = (tmp_path / "dist").glob("modsyn-*.whl")
    with zipfile.ZipFile(wheel) as z:
        js = z.read("modsyn/picture/viewer.js").decode("utf-8")
        assert "__SCRIPT__" in z.read("modsyn/picture/viewer.html").decode("utf-8")
    ev, task = one_joint
    text = robot_html(ev, task, tmp_path / "one.html").read_text(encoding="utf-8")
    assert js.strip() and js in text


def test_bad_inputs_are_refused(shelf, one_joint, tmp_path):
    ev, task = shelf
    with pytest.raises(ValueError, match="paths\\[0\\]"):
        robot_html(ev, task, tmp_path / "x.html", paths=[[[0.0, 1.0]]])
    with pytest.raises(ValueError, match="target results"):
        robot_png(ev, one_joint[1], tmp_path / "x.png")


# -- the HTML as a browser draws it ------------------------------------------------------------------------------------
CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
HEADLESS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
            "--disable-background-networking", "--disable-component-update", "--disable-sync"]
DRAWN_RE = re.compile(r'<canvas[^>]*\bdata-drawn="([^"]*)"')


def in_chromium(page: Path, fragment: str, shot: Path) -> tuple[dict | None, list[str]]:
    """Open the page headless (a fresh profile, no network) until its timers settle; returns what the viewer says it
    drew (the canvas's data-drawn, None when the script never got there) and every console line of the page."""
    profile = shot.parent / f"profile-{shot.stem}"
    profile.mkdir()
    run = subprocess.run([CHROMIUM, *HEADLESS, f"--user-data-dir={profile}", "--enable-logging=stderr", "--v=0",
                          "--virtual-time-budget=5000", f"--screenshot={shot}", "--window-size=1200,800",
                          "--dump-dom", page.resolve().as_uri() + fragment],
                         capture_output=True, text=True, timeout=180, check=False)
    m = DRAWN_RE.search(run.stdout)
    console = [line for line in run.stderr.splitlines() if ":CONSOLE" in line]
    return (json.loads(html.unescape(m.group(1))) if m else None), console


def need_chromium():
    if CHROMIUM is None:
        # .ci/run installs chromium and sets MODSYN_REQUIRE_BROWSER, so CI never skips these tests by accident.
        if os.environ.get("MODSYN_REQUIRE_BROWSER"):
            pytest.fail("MODSYN_REQUIRE_BROWSER is set but there is no chromium on the PATH")
        pytest.skip("chromium is not installed (.ci/run installs it)")


@pytest.mark.parametrize("fragment", ["", "#T2&view=top"])
def test_html_renders_in_headless_chromium(shelf, tmp_path, fragment):
    need_chromium()
    ev, task = shelf
    qs = [r.joint_angles for r in ev.targets]
    page = robot_html(ev, task, tmp_path / "robot.html", paths=[[qs[0], qs[1]]])
    shot = tmp_path / "shot.png"
    drawn, console = in_chromium(page, fragment, shot)
    assert console == [], "the page logged (an uncaught error is logged too):\n" + "\n".join(console)
    assert drawn is not None, "the viewer never finished a frame"
    sc = scene_of(page)
    n, k = sc["n_joints"], len(sc["targets"])
    if fragment:
        # One arm (T2's), its n joint origins and every target marked; looking straight down.
        assert drawn["selected"] == 1 and drawn["view"][0] == pytest.approx(-90) and drawn["view"][1] > 89.9, drawn
        assert drawn["markers"] == n + k, drawn
    else:
        # Every target's arm with its joint origins, every target marked, every tool-axis arrow with its head.
        assert drawn["selected"] == "all" and drawn["view"] == pytest.approx([-58, 24]), drawn
        assert drawn["markers"] == k * n + k and drawn["arrowheads"] == k, drawn
    assert drawn["polygons"] > 100 and drawn["segments"] > 50, drawn
    assert shot.exists(), "chromium wrote no screenshot"
    # Right of the information panel only the canvas draws: there the target markers appear in their own colours.
    im = assert_nonblank_png(shot, min_colors=100, box=(500, 0, 1200, 800))
    seen = {tuple(c) for c in np.asarray(im).reshape(-1, 3)}
    shown = [sc["targets"][1]] if fragment else sc["targets"]
    for t in shown:
        assert tuple(int(t["color"][i:i + 2], 16) for i in (1, 3, 5)) in seen, f"no {t['label']} marker drawn"


def test_workcell_renders_in_headless_chromium(workcell, tmp_path):
    """Spheres, a tilted cylinder, a rotated box, a base pose and a full-pose target's frame: drawn without a
    complaint, every arm, joint and target marked."""
    need_chromium()
    ev, task = workcell
    page = robot_html(ev, task, tmp_path / "w.html")
    drawn, console = in_chromium(page, "", tmp_path / "shot.png")
    assert console == [], "\n".join(console)
    assert drawn is not None and drawn["markers"] == 2 * 2 + 2 and drawn["arrowheads"] == 2
    assert_nonblank_png(tmp_path / "shot.png", min_colors=100, box=(500, 0, 1200, 800))

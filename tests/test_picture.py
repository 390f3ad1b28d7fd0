"""Pictures of a robot in its task: the PNG is a real, non-blank image; the HTML is one offline file whose embedded
scene puts the arm where the evaluation says it is.

The position check is independent of the picture code: the tip is compared with `Robot.fk` (pinocchio, as the
evaluators use it) and every collision shape with a plain numpy product of the chain's fixed transforms and joint
rotations, written out here.
"""
from __future__ import annotations

import json
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from modsyn import Arrangement, Robot, Target, Task
from modsyn.evaluation import Evaluation, TargetResult
from modsyn.picture import robot_html, robot_png

SHELF = Path(__file__).resolve().parents[1] / "examples" / "shelf-pick.json"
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


def test_title_cannot_break_out_of_the_page(one_joint, tmp_path):
    ev, task = one_joint
    title = '</script><script>alert(1)</script> & "x"'
    text = robot_html(ev, task, tmp_path / "t.html", title=title).read_text(encoding="utf-8")
    assert text.count("</script>") == 2 and "alert(1)</script>" not in text
    assert scene_of(tmp_path / "t.html")["title"] == title


def test_bad_inputs_are_refused(shelf, one_joint, tmp_path):
    ev, task = shelf
    with pytest.raises(ValueError, match="paths\\[0\\]"):
        robot_html(ev, task, tmp_path / "x.html", paths=[[[0.0, 1.0]]])
    with pytest.raises(ValueError, match="target results"):
        robot_png(ev, one_joint[1], tmp_path / "x.png")


# -- the HTML as a browser draws it ------------------------------------------------------------------------------------
CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")


@pytest.mark.skipif(CHROMIUM is None, reason="chromium is not installed")
@pytest.mark.parametrize("fragment", ["", "#T2&view=top"])
def test_html_renders_in_headless_chromium(shelf, tmp_path, fragment):
    ev, task = shelf
    qs = [r.joint_angles for r in ev.targets]
    page = robot_html(ev, task, tmp_path / "robot.html", paths=[[qs[0], qs[1]]])
    shot = tmp_path / "shot.png"
    profile = tmp_path / "profile"
    profile.mkdir()
    subprocess.run([CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
                    "--disable-component-update", "--disable-sync", "--no-first-run", f"--user-data-dir={profile}",
                    f"--screenshot={shot}", "--window-size=1200,800", page.resolve().as_uri() + fragment],
                   capture_output=True, timeout=120, check=False)
    assert shot.exists(), "chromium wrote no screenshot"
    # Right of the information panel only the canvas draws: colours there mean the JavaScript ran and drew.
    assert_nonblank_png(shot, min_colors=100, box=(500, 0, 1200, 800))

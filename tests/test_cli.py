"""The command line: `modsyn evaluate` results are complete and true, errors are one clean line with exit status 2,
`modsyn plugins` and `modsyn sets` list what is installed."""
from __future__ import annotations

import json
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from click.testing import CliRunner

from modsyn import Arrangement, Robot, Task
from modsyn.cli import main

from conftest import MASS, UrdfCheck, fk_targets
from test_catalogue import HEBI11_NAMES, HEBI16_EXTRA, KIND, allowed

ARM11 = "base-up > X5-9 > link-0.50 > X5-9 > link-0.50-twist > X5-9 > bracket-light-right > X5-9 > tool"
ARM16 = "base-up > X8-16 > link-0.375 > X5-9 > link-0.50-twist > X5-9 > tool"
RESULT_KEYS = {"arrangement", "module_set", "feasible", "cost", "targets", "evaluations", "seconds"}
TARGET_KEYS = {"reached", "joint_angles", "position_error", "axis_error", "penetration", "torques"}


def run(*args):
    return CliRunner().invoke(main, [str(a) for a in args])


def make_task_file(path: Path, module_set, arrangement: str, rng, n=6, extra=None, module_set_key=True) -> Path:
    """Targets by FK of the arrangement (collision-free with a box placed away from the base), plus one target out of
    reach, so that the file exercises both answers."""
    robot = Robot(Arrangement.parse(module_set, arrangement))
    box = {"center": [0.0, 0.0, -0.4], "size": [2.0, 2.0, 0.1]}  # a floor under the base
    pre = Task.from_dict({"targets": [{"position": [0, 0, 1.0], "axis": [0, 0, 1]}], "obstacles": {"boxes": [box]}})
    targets, _ = fk_targets(robot, rng, n, pre.obstacles)
    data = {"name": "cli-test",
            "targets": [t.to_dict() for t in targets] + [{"position": [0.0, 3.0, 0.0], "axis": [1, 0, 0]}],
            "obstacles": {"grid": {"occupied": [[0, 0, 4]]}, "boxes": [box]}}
    if module_set_key:
        data["module_set"] = module_set.name
    data.update(extra or {})
    if path.suffix == ".yaml":
        import yaml
        path.write_text(yaml.safe_dump(data))
    else:
        path.write_text(json.dumps(data))
    return path


def check_result_dir(out: Path, task_path: Path, arrangement: str, set_name: str):
    task = Task.load(task_path)
    d = json.loads((out / "result.json").read_text())
    assert RESULT_KEYS <= set(d)
    assert d["arrangement"] == [p.strip() for p in arrangement.split(">")]
    assert d["module_set"] == set_name
    assert d["evaluations"] == 1
    assert isinstance(d["seconds"], float) and d["seconds"] > 0
    # cost of eq. (5) by hand, from the reference's masses
    n_j = sum(KIND[n] == "actuator" for n in d["arrangement"])
    mass = sum(MASS[n] for n in d["arrangement"])
    assert d["cost"] == pytest.approx(0.025 * n_j + 0.1 * mass, abs=1e-12)
    assert len(d["targets"]) == len(task.targets)
    assert d["feasible"] == all(t["reached"] for t in d["targets"])

    urdf = out / "robot.urdf"
    model = pin.buildModelFromUrdf(str(urdf))
    assert model.nq == n_j
    check = UrdfCheck(urdf, task.obstacles)
    for target, t in zip(task.targets, d["targets"]):
        assert TARGET_KEYS <= set(t)
        q = np.array(t["joint_angles"])
        assert q.shape == (n_j,)
        ep, ea = check.errors(q, target)
        assert t["position_error"] == pytest.approx(ep, abs=1e-9)
        assert t["axis_error"] == pytest.approx(ea, abs=1e-9)
        if t["reached"]:
            assert ep <= task.eps_p and ea <= task.eps_n
            assert check.within_limits(q)
            assert check.collisions(q) == []
            assert t["penetration"] == 0.0
        if t["torques"] is not None:
            np.testing.assert_allclose(t["torques"], check.gravity(q), atol=1e-9)
    return d


def test_evaluate_writes_a_true_result(tmp_path, hebi11, rng):
    task_path = make_task_file(tmp_path / "task.json", hebi11, ARM11, rng)
    out = tmp_path / "out"
    res = run("evaluate", task_path, "--set", "hebi-11", "--arrangement", ARM11, "--out", out)
    assert res.exit_code == 0, res.output
    d = check_result_dir(out, task_path, ARM11, "hebi-11")
    reached = [t["reached"] for t in d["targets"]]
    assert not reached[-1] and d["targets"][-1]["failure"] == "unreachable"  # 3 m away
    assert sum(reached[:-1]) >= 5 and d["feasible"] is False
    assert all(t["torques"] is None for t in d["targets"])  # hebi-11: no torque evaluator by default
    assert "infeasible" in res.stdout and str(out / "result.json") in res.stdout


def test_evaluate_torque_set_reports_torques(tmp_path, hebi16, rng):
    task_path = make_task_file(tmp_path / "task.yaml", hebi16, ARM16, rng, module_set_key=True)
    out = tmp_path / "out16"
    # no --set: the task file names its module set; hebi-16-torque adds the torque evaluator by default
    res = run("evaluate", task_path, "--arrangement", ARM16, "--out", out, "--option", "restarts=8")
    assert res.exit_code == 0, res.output
    d = check_result_dir(out, task_path, ARM16, "hebi-16-torque")
    assert d["evaluators"] == ["casadi-ik", "torque"]
    for t in d["targets"]:
        assert t["torques"] is not None and len(t["torques"]) == 3
        if t["reached"]:
            assert abs(t["torques"][0]) <= 38.0 and max(abs(x) for x in t["torques"][1:]) <= 13.0


def test_evaluate_with_explicit_evaluator(tmp_path, hebi16, rng):
    task_path = make_task_file(tmp_path / "task.json", hebi16, ARM16, rng, n=3)
    out = tmp_path / "ik-only"
    res = run("evaluate", task_path, "--set", "hebi-16-torque", "--arrangement", ARM16, "--out", out,
              "--evaluator", "casadi-ik")
    assert res.exit_code == 0, res.output
    d = check_result_dir(out, task_path, ARM16, "hebi-16-torque")
    assert d["evaluators"] == ["casadi-ik"]


def _error(res, *fragments):
    assert res.exit_code == 2, (res.exit_code, res.output)
    assert isinstance(res.exception, SystemExit)
    err = res.stderr
    assert err.startswith("modsyn: error:"), err
    assert err.count("\n") == 1 and err.endswith("\n"), err
    assert "Traceback" not in res.output
    assert res.stdout == ""
    for f in fragments:
        assert f in err, err


def test_evaluate_errors_are_one_line(tmp_path, hebi11, rng):
    task_path = make_task_file(tmp_path / "task.json", hebi11, ARM11, rng, n=2)
    out = tmp_path / "out"
    base = ["evaluate", task_path, "--out", out]
    _error(run(*base, "--set", "hebi-11", "--arrangement", "base-up > link-0.50 > tool"),
           "link-0.50 cannot follow base-up")
    _error(run(*base, "--set", "hebi-11", "--arrangement", "base-up > X5-9 > link-0.33 > tool"),
           "'link-0.33' is not in set hebi-11")
    _error(run(*base, "--set", "hebi-11", "--arrangement", "base-up > X5-9 > link-0.50"),
           "must end with an end-effector")
    _error(run(*base, "--set", "hebi-12", "--arrangement", ARM11), "unknown module set 'hebi-12'")
    _error(run(*base, "--set", "hebi-11", "--arrangement", ARM11, "--evaluator", "magic-ik"),
           "unknown evaluator 'magic-ik'")
    _error(run(*base, "--set", "hebi-11", "--arrangement", ARM11, "--option", "colour=red"), "colour")
    _error(run("evaluate", tmp_path / "nope.json", "--set", "hebi-11", "--arrangement", ARM11, "--out", out),
           "nope.json", "cannot read")
    bad = tmp_path / "bad.json"
    bad.write_text('{"targets": [{"position": [0.3, 0, 0.3], "axis": [0, 0, 0]}]}')
    _error(run("evaluate", bad, "--set", "hebi-11", "--arrangement", ARM11, "--out", out),
           "targets[0].axis", "bad.json")
    nan = tmp_path / "nan.json"
    nan.write_text('{"targets": [{"position": [NaN, 0, 0.3], "axis": [0, 0, 1]}]}')
    _error(run("evaluate", nan, "--set", "hebi-11", "--arrangement", ARM11, "--out", out), "targets[0].position")
    syntax = tmp_path / "syntax.json"
    syntax.write_text('{"targets": [')
    _error(run("evaluate", syntax, "--set", "hebi-11", "--arrangement", ARM11, "--out", out), "not valid JSON")
    no_set = make_task_file(tmp_path / "noset.json", hebi11, ARM11, rng, n=1, module_set_key=False)
    _error(run("evaluate", no_set, "--arrangement", ARM11, "--out", out), "no module set")
    assert not (out / "result.json").exists()


def test_console_script_error_has_no_traceback(tmp_path):
    exe = Path(sys.executable).parent / "modsyn"
    exe = str(exe) if exe.exists() else shutil.which("modsyn")
    assert exe, "the modsyn console script is not installed"
    task = tmp_path / "t.json"
    task.write_text('{"targets": [{"position": [0.3, 0, 0.3], "axis": [0, 0, 1]}], "payload": -2}')
    p = subprocess.run([exe, "evaluate", str(task), "--set", "hebi-11", "--arrangement", ARM11, "--out",
                        str(tmp_path / "o")], capture_output=True, text=True, timeout=120)
    assert p.returncode == 2
    assert p.stderr.startswith("modsyn: error: payload:") and "Traceback" not in p.stderr
    assert p.stderr.strip().count("\n") == 0


def test_plugins_lists_evaluators_and_sets():
    res = run("plugins")
    assert res.exit_code == 0, res.output
    lines = res.stdout.splitlines()
    assert lines[0].split()[:2] == ["group", "name"]
    rows = {tuple(line.split()[:3]) for line in lines[1:]}
    for row in [("module", "set", "hebi-11"), ("module", "set", "hebi-16-torque")]:
        assert row in rows, res.stdout
    rows2 = {tuple(line.split()[:2]) for line in lines[1:]}
    assert ("evaluator", "casadi-ik") in rows2 and ("evaluator", "torque") in rows2
    for name in ("casadi-ik", "torque", "hebi-11"):
        line = next(x for x in lines if re.search(rf"\s{re.escape(name)}\s", x))
        assert "[modsyn 0.1.0]" in line   # the source package and its version


def test_sets_lists_both():
    res = run("sets")
    assert res.exit_code == 0, res.output
    rows = {line.split()[0]: line.split()[1] for line in res.stdout.splitlines()}
    assert rows["hebi-11"] == "11" and rows["hebi-16-torque"] == "16"


@pytest.mark.parametrize("set_name,names", [("hebi-11", HEBI11_NAMES), ("hebi-16-torque", HEBI11_NAMES + HEBI16_EXTRA)])
def test_sets_show_lists_modules_with_successors(set_name, names):
    res = run("sets", "show", set_name)
    assert res.exit_code == 0, res.output
    lines = res.stdout.splitlines()
    body = [x for x in lines if re.match(r"\s*\d+\s", x)]
    assert len(body) == len(names)
    for i, (line, name) in enumerate(zip(body, names)):
        fields = line.split()
        assert fields[0] == str(i) and fields[1] == name and fields[2] == KIND[name]
        assert float(fields[3]) == pytest.approx(MASS[name], abs=5e-4)
        successors = ", ".join(b for b in names if allowed(name, b)) or "-"
        assert line.rstrip().endswith(" " + successors), line
        if KIND[name] == "actuator":
            assert ("13 Nm" if name == "X5-9" else "38 Nm") in line


def test_sets_show_unknown_set():
    _error(run("sets", "show", "nope"), "unknown module set 'nope'")

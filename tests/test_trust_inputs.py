"""Issue 14, hostile input: every malformed task file is refused by name (file and field), YAML cannot expand or
re-type values behind the user's back, plugin options are validated, and a search honours its time limit whatever
the task's size."""
from __future__ import annotations

import json
import math
import time
import tracemalloc
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from modsyn import Arrangement, Robot, Task, TaskError
from modsyn.cli import main
from modsyn.evaluation import EvaluatorStack
from modsyn.files import DataFileError, load_data_file
from modsyn.search import Budget, search
from modsyn.taskfile import MAX_TARGETS

from conftest import fk_targets

REPO = Path(__file__).resolve().parent.parent
ONE = {"position": [0.3, 0.0, 0.3], "axis": [0, 0, 1]}


def task_text(tmp_path, name, text) -> Path:
    p = tmp_path / name
    p.write_bytes(text.encode() if isinstance(text, str) else text)
    return p


def refused(path, field) -> TaskError:
    with pytest.raises(TaskError) as e:
        Task.load(path)
    assert e.value.field == field, str(e.value)
    assert str(path) in str(e.value) and "\n" not in str(e.value)
    return e.value


def run(*args):
    return CliRunner().invoke(main, [str(a) for a in args])


def one_line_error(res, *needles):
    assert res.exit_code == 2, res.output
    err = res.stderr
    assert err.startswith("modsyn: error:") and err.count("\n") == 1, err
    for n in needles:
        assert n in err, err
    return err


# -- numbers are JSON numbers ----------------------------------------------------------------------------------------
@pytest.mark.parametrize("position", [[True, False, True], ["0.3", 0, 0.2], [0.3, None, 0.2], [0.3, [0], 0.2]])
def test_booleans_and_strings_are_not_coordinates(tmp_path, position):
    p = task_text(tmp_path, "t.json", json.dumps({"targets": [{"position": position, "axis": [0, 0, 1]}]}))
    refused(p, "targets[0].position")


@pytest.mark.parametrize("word", ["yes", "no", "on", "off", "y", "True"])
def test_yaml_words_never_become_numbers_or_booleans(tmp_path, word):
    p = task_text(tmp_path, "t.yaml", f"targets:\n  - {{position: [{word}, 0, 0.2], axis: [0, 0, 1]}}\n")
    e = refused(p, "targets[0].position")
    if word != "True":  # YAML 1.2: only true/false are booleans; the rest stay the words they are
        assert repr(word) in str(e)
    p = task_text(tmp_path, "w.yaml", f"targets: [{{position: [0.3, 0, 0.2], axis: [0, 0, 1]}}]\npayload: {word}\n")
    refused(p, "payload")


def test_yaml_reads_numbers_as_yaml_1_2_does(tmp_path):
    # 1e-2 is a number (YAML 1.1 would keep the string), 010 is ten (not octal eight)
    p = task_text(tmp_path, "t.yaml", "targets: [{position: [0.3, 0, 0.2], axis: [0, 0, 1]}]\n"
                                      "tolerance: {position: 1e-2}\nrestarts: 010\nname: yes\n")
    t = Task.load(p)
    assert t.eps_p == 0.01 and t.restarts == 10 and t.name == "yes"


def test_huge_json_integer_refused_by_name(tmp_path):
    p = task_text(tmp_path, "t.json", '{"targets": [{"position": [0.3, 0, 0.3], "axis": [0, 0, 1]}], '
                                      '"payload": 1' + "0" * 400 + "}")
    e = refused(p, "payload")
    assert "too large" in str(e)
    p = task_text(tmp_path, "u.json", '{"targets": [{"position": [1' + "0" * 30 + ', 0, 0.3], "axis": [0, 0, 1]}]}')
    refused(p, "targets[0].position[0]")
    # a number beyond the float range, which Python's parser would silently turn into infinity
    p = task_text(tmp_path, "v.json", '{"targets": [{"position": [0.3, 0, 0.3], "axis": [0, 1e999, 1]}]}')
    refused(p, "targets[0].axis[1]")
    # and a Python int from the API
    with pytest.raises(TaskError, match="payload"):
        Task.from_dict({"targets": [ONE], "payload": 10 ** 400})


@pytest.mark.parametrize("suffix", ["json", "yaml"])
def test_non_utf8_file_refused_naming_the_file(tmp_path, suffix):
    body = '{"name": "caf\xe9", "targets": [{"position": [0.3, 0, 0.3], "axis": [0, 0, 1]}]}'
    p = task_text(tmp_path, f"latin1.{suffix}", body.encode("latin-1"))
    with pytest.raises(TaskError) as e:
        Task.load(p)
    assert str(e.value).startswith(f"{p}: not UTF-8") and "0xe9" in str(e.value)
    res = run("tasks", "check", p)
    one_line_error(res, str(p), "not UTF-8")


# -- duplicate keys, aliases -----------------------------------------------------------------------------------------
def test_duplicate_keys_refused_json_and_yaml(tmp_path):
    p = task_text(tmp_path, "d.json", '{"targets": [{"position": [0.3, 0, 0.3], "axis": [0, 0, 1], '
                                      '"axis": [1, 0, 0]}]}')
    refused(p, "targets[0].axis")
    p = task_text(tmp_path, "d.yaml", "targets:\n  - position: [0.3, 0, 0.3]\n    axis: [0, 0, 1]\n"
                                      "payload: 1\npayload: 2\n")
    e = refused(p, "payload")
    assert "line 5" in str(e)
    res = run("tasks", "check", p)
    one_line_error(res, "payload", str(p), "twice")


def test_alias_bomb_is_refused_at_once(tmp_path):
    # nine levels of nine aliases: 9^9 (387 million) lists if expanded, inside an obstacle's value
    lines = ["targets: [{position: [0.3, 0, 0.3], axis: [0, 0, 1]}]", "obstacles:", "  boxes:",
             "    - center: [1, 1, 1]", "      size: &l0 [0.1, 0.1, 0.1]"]
    for k in range(1, 10):
        lines.append(f"      l{k}: &l{k} [" + ", ".join([f"*l{k - 1}"] * 9) + "]")
    p = task_text(tmp_path, "bomb.yaml", "\n".join(lines) + "\n")
    assert p.stat().st_size < 1024
    tracemalloc.start()
    t0 = time.thread_time()
    try:
        with pytest.raises(TaskError) as e:
            Task.load(p)
        cpu = time.thread_time() - t0
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert "aliases" in str(e.value) and e.value.field == "obstacles.boxes[0].l1[0]"
    # the acceptance bound (a hang guard, with a hundredfold margin; the refusal reads nine lines)
    assert cpu < 1.0 and peak < 100 * 2 ** 20, (cpu, peak)


def test_yaml_tags_that_build_objects_are_refused(tmp_path):
    p = task_text(tmp_path, "tag.yaml", "targets: [{position: [0.3, 0, 0.3], axis: [0, 0, 1]}]\n"
                                        "name: !!python/object/apply:os.system ['echo owned']\n")
    e = refused(p, "name")
    assert "not allowed" in str(e)


def test_deep_nesting_is_refused_not_a_recursion_error(tmp_path):
    for suffix in ("json", "yaml"):
        p = task_text(tmp_path, f"deep.{suffix}", '{"targets": ' + "[" * 50_000 + "]" * 50_000 + "}")
        with pytest.raises(TaskError, match="nested|not valid"):
            Task.load(p)


# -- physical bounds ---------------------------------------------------------------------------------------------------
def test_axis_tolerance_must_keep_its_meaning():
    for bad in (2, 2.5, 0, -0.1):
        with pytest.raises(TaskError) as e:
            Task.from_dict({"targets": [ONE], "tolerance": {"axis": bad}})
        assert e.value.field == "tolerance.axis"
    assert Task.from_dict({"targets": [ONE], "tolerance": {"axis": 1.99}}).eps_n == 1.99
    for bad in (0, 1.5):
        with pytest.raises(TaskError, match="tolerance.position"):
            Task.from_dict({"targets": [ONE], "tolerance": {"position": bad}})


def test_huge_axis_is_normalised_not_zeroed(tmp_path):
    p = task_text(tmp_path, "a.json", '{"targets": [{"position": [0.3, 0, 0.3], "axis": [1e200, 0, 0]}, '
                                      '{"position": [0.3, 0, 0.3], "axis": [1e300, 1e300, 0]}, '
                                      '{"position": [0.3, 0, 0.3], "axis": [0, 0, 1e-300]}]}')
    t = Task.load(p)
    np.testing.assert_array_equal(t.targets[0].axis, [1.0, 0.0, 0.0])
    np.testing.assert_allclose(t.targets[1].axis, [math.sqrt(0.5), math.sqrt(0.5), 0.0], rtol=1e-15)
    np.testing.assert_array_equal(t.targets[2].axis, [0.0, 0.0, 1.0])


def test_weights_that_would_make_the_cost_infinite_are_refused():
    for key in ("joints", "mass"):
        with pytest.raises(TaskError) as e:
            Task.from_dict({"targets": [ONE], "weights": {key: 1e308}})
        assert e.value.field == f"weights.{key}"
    t = Task.from_dict({"targets": [ONE], "weights": {"joints": 1e6, "mass": 1e6}})
    assert math.isfinite(t.w_joints * 16 + t.w_mass * 1e4)


def test_positions_payload_and_restarts_bounded():
    with pytest.raises(TaskError, match=r"targets\[1\].position: positions must lie within"):
        Task.from_dict({"targets": [ONE, {"position": [0, 150, 0], "axis": [0, 0, 1]}]})
    with pytest.raises(TaskError, match="payload"):
        Task.from_dict({"targets": [ONE], "payload": 5000})
    for bad in (0, 1001, 1.5, True, "16"):
        with pytest.raises(TaskError) as e:
            Task.from_dict({"targets": [ONE], "restarts": bad})
        assert e.value.field == "restarts"
    assert Task.from_dict({"targets": [ONE], "restarts": 1000}).restarts == 1000


def test_restarts_and_grid_that_would_exhaust_memory_refused_at_check(tmp_path):
    p = task_text(tmp_path, "r.json", json.dumps({"targets": [ONE], "restarts": 1_000_000}))
    one_line_error(run("tasks", "check", p), "restarts", str(p))
    p = task_text(tmp_path, "g.json", json.dumps({"targets": [ONE], "obstacles": {"grid": {
        "origin": [-1, -1, -1], "voxel_size": 0.001, "shape": [2000, 2000, 2000]}}}))
    one_line_error(run("tasks", "check", p), "obstacles.grid.shape", "8,000,000,000 voxels")
    many = [ONE] * (MAX_TARGETS + 1)
    with pytest.raises(TaskError, match=f"more than the maximum of {MAX_TARGETS}"):
        Task.from_dict({"targets": many})


# -- obstacles around the base -----------------------------------------------------------------------------------------
@pytest.mark.parametrize("obstacles,field", [
    ({"boxes": [{"center": [0, 0, 0], "size": [0.2, 0.2, 0.2]}]}, "obstacles.boxes[0]"),
    ({"grid": {"occupied": [[2, 2, 2]]}}, "obstacles.grid.occupied"),  # voxel (2, 2, 2) spans -0.125..0.125
    ({"spheres": [{"center": [0.05, 0, 0], "radius": 0.1}]}, "obstacles.spheres[0]"),
    ({"cylinders": [{"center": [0, 0, 0], "radius": 0.05, "length": 1.0, "axis": [1, 1, 0]}]}, "obstacles.cylinders[0]"),
])
def test_obstacle_enclosing_the_base_is_refused(obstacles, field):
    with pytest.raises(TaskError) as e:
        Task.from_dict({"targets": [ONE], "obstacles": obstacles})
    assert e.value.field == field and "encloses the robot's base" in str(e.value)


def test_obstacle_touching_the_base_is_allowed():
    # a table whose top is at the base's height: the robot stands on it
    t = Task.from_dict({"targets": [ONE], "obstacles": {"boxes": [{"center": [0, 0, -0.01], "size": [1, 1, 0.02]}]}})
    assert len(t.boxes) == 1


def test_the_base_position_is_where_enclosure_is_checked():
    box = {"center": [1.0, 0, 0], "size": [0.2, 0.2, 0.2]}
    with pytest.raises(TaskError, match="obstacles.boxes.0.: encloses the robot's base at .1.0, 0.0, 0.0."):
        Task.from_dict({"targets": [ONE], "obstacles": {"boxes": [box]}, "base": {"position": [1.0, 0, 0]}})
    around_origin = {"center": [0, 0, 0], "size": [0.2, 0.2, 0.2]}
    t = Task.from_dict({"targets": [ONE], "obstacles": {"boxes": [around_origin]}, "base": {"position": [1.0, 0, 0]}})
    assert len(t.boxes) == 1


# -- tasks check: the module set -----------------------------------------------------------------------------------------
def test_tasks_check_refuses_an_unknown_module_set(tmp_path):
    p = task_text(tmp_path, "t.json", json.dumps({"module_set": "hebi-12", "targets": [ONE]}))
    one_line_error(run("tasks", "check", p), "module_set", "hebi-12", str(p))
    ok = task_text(tmp_path, "ok.json", json.dumps({"module_set": "hebi-11", "targets": [ONE]}))
    assert run("tasks", "check", ok).exit_code == 0


def test_tasks_check_accepts_a_catalogue_path_that_exists(tmp_path):
    cat = tmp_path / "cats" / "mine.json"
    cat.parent.mkdir()
    cat.write_text((REPO / "module_sets" / "hebi-11.json").read_text().replace('"hebi-11"', '"mine"', 1))
    p = task_text(tmp_path, "t.json", json.dumps({"module_set": "cats/mine.json", "targets": [ONE]}))
    res = run("tasks", "check", p)
    assert res.exit_code == 0, res.output
    q = task_text(tmp_path, "q.json", json.dumps({"module_set": "cats/missing.json", "targets": [ONE]}))
    one_line_error(run("tasks", "check", q), "module_set", "missing.json")


# -- arrangement text ----------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("text", ["base-up >> X5-9 > tool", "base-up > X5-9 > tool >", "> base-up > X5-9 > tool",
                                  "base-up > , X5-9 > tool"])
def test_empty_component_in_arrangement_text_refused(hebi11, text):
    with pytest.raises(ValueError, match="no module name at position"):
        Arrangement.parse(hebi11, text)


def test_cli_refuses_double_separator(tmp_path):
    p = task_text(tmp_path, "t.json", json.dumps({"targets": [ONE]}))
    res = run("evaluate", p, "--set", "hebi-11", "--arrangement", "base-up >> X5-9 > tool", "--out", tmp_path / "o")
    one_line_error(res, "base-up >> X5-9 > tool", "position 1")


# -- plugin options ------------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("evaluators,option", [
    (("casadi-ik", "torque"), "margin=-0.5"),
    (("casadi-ik", "torque"), "margin=nan"),
    (("casadi-ik", "torque"), "margin=NaN"),
    (("casadi-ik",), "restarts=0"),
    (("casadi-ik",), "body_radius=-0.01"),
    (("casadi-ik",), "body_radius=nan"),
])
def test_bad_evaluator_options_refused(tmp_path, evaluators, option):
    p = task_text(tmp_path, "t.json", json.dumps({"targets": [ONE]}))
    args = ["evaluate", p, "--set", "hebi-11", "--arrangement", "base-up > X5-9 > tool", "--out", tmp_path / "o"]
    for e in evaluators:
        args += ["--evaluator", e]
    one_line_error(run(*args, "--option", option), option.split("=")[0])


def test_heuristic_boolean_option_is_a_real_boolean(tmp_path):
    p = task_text(tmp_path, "t.json", json.dumps({"targets": [ONE]}))
    res = run("search", p, "--set", "hebi-11", "--heuristic", "dqn", "--heuristic-option", "past_cost=maybe",
              "--max-evaluations", 1, "--no-pictures", "--out", tmp_path / "o")
    one_line_error(res, "past_cost")


# -- budgets ---------------------------------------------------------------------------------------------------------------
def _many_targets(n, seed=0):
    rng = np.random.default_rng(seed)
    return Task.from_dict({"name": "many", "targets": [
        {"position": rng.uniform(-0.6, 0.6, 3).tolist(), "axis": rng.uniform(-1, 1, 3).tolist()} for _ in range(n)]})


def test_an_evaluation_past_its_deadline_is_incomplete_and_claims_nothing(reg, hebi11):
    task = _many_targets(40)
    stack = EvaluatorStack([reg.evaluator("casadi-ik"), reg.evaluator("torque")])
    ev = stack.evaluate(Arrangement.parse(hebi11, "base-up > X5-9 > link-0.50 > X5-9 > tool"), task,
                        deadline=time.perf_counter())
    assert not ev.complete and not ev.feasible and ev.n_reached == 0
    assert {t.failure for t in ev.targets} == {"time"}
    assert ev.to_dict()["complete"] is False
    json.dumps(ev.to_dict(), allow_nan=False)  # the errors of unsolved targets are real numbers, not NaN


def test_chunked_ik_gives_the_answers_of_one_batch(reg, hebi11, monkeypatch):
    """The targets are solved in chunks so that a deadline can be checked between them; chunking must not change
    any answer (each restart is its own column of the batched solver)."""
    import modsyn_plugins.casadi_ik as ik_module
    arm = Arrangement.parse(hebi11, "base-up > X5-9 > link-0.50 > X5-9 > link-0.50-twist > X5-9 > tool")
    reachable, _ = fk_targets(Robot(arm), np.random.default_rng(3), 20)
    task = _many_targets(10, seed=3).with_targets(list(reachable) + list(_many_targets(10, seed=3).targets))
    whole = EvaluatorStack([reg.evaluator("casadi-ik")]).evaluate(arm, task)
    monkeypatch.setattr(ik_module, "CHUNK_COLUMNS", 50)  # 16 restarts each: 3 targets per chunk
    chunked = EvaluatorStack([reg.evaluator("casadi-ik")]).evaluate(arm, task, deadline=time.perf_counter() + 600)
    assert chunked.complete and whole.complete
    assert 0 < whole.n_reached < len(task.targets)
    for a, b in zip(whole.targets, chunked.targets):
        assert a.reached == b.reached and a.failure == b.failure
        np.testing.assert_array_equal(a.joint_angles, b.joint_angles)


def test_ten_thousand_targets_search_honours_its_time_limit(reg, hebi11):
    task = _many_targets(10_000)
    # best-first asks for verdicts, which stop at a robot's first failing target; genetic evaluates every target
    for name, heuristic in (("best-first", reg.heuristic("none")), ("genetic", None)):
        stack = EvaluatorStack([reg.evaluator("casadi-ik")])
        result = search(task, hebi11, reg.searcher(name), stack, heuristic, Budget(seconds=2))
        assert result.stopped_by == "time", name
    # genetic's full evaluation of the 10,000 targets was stopped by the clock inside (targets left with failure
    # "time"), not after the whole task: how soon after the limit is a speed, measured by bench/time_limit.py
    answer = result.answer
    assert answer is not None and not answer.complete and len(answer.targets) == 10_000
    assert sum(t.failure == "time" for t in answer.targets) > 0


# -- the loader and writer themselves ------------------------------------------------------------------------------------
def test_atomic_write_never_leaves_half_a_file(tmp_path, monkeypatch):
    import os

    from modsyn.files import atomic_write
    target = tmp_path / "result.json"
    atomic_write(target, '{"old": true}\n')

    def crash(fd):
        raise OSError(28, "No space left on device")
    monkeypatch.setattr(os, "fsync", crash)
    with pytest.raises(OSError):
        atomic_write(target, '{"new": true}\n' * 1000)
    assert target.read_text() == '{"old": true}\n'
    assert sorted(p.name for p in tmp_path.iterdir()) == ["result.json"]  # no temporary file left behind


def test_written_files_are_strict(tmp_path):
    from modsyn.files import save_data_file
    with pytest.raises(ValueError):  # JSON has no NaN: a result is never written with one
        save_data_file({"cost": float("nan")}, tmp_path / "r.json")
    assert not (tmp_path / "r.json").exists()
    # words YAML 1.1 readers would re-type are quoted, so any YAML tool reads the file the same
    words = {"name": "yes", "a": "on", "b": "2001-12-14", "c": "1e5", "d": "010", "e": "true", "f": "null"}
    save_data_file(words, tmp_path / "w.yaml")
    import yaml
    assert yaml.safe_load((tmp_path / "w.yaml").read_text()) == words
    assert load_data_file(tmp_path / "w.yaml") == words


def test_loader_refuses_what_is_not_plain_data(tmp_path):
    cases = {
        "k.yaml": ("1: 2\n", "keys must be strings"),
        "m.yaml": ("--- {a: 1}\n--- {b: 2}\n", "more than one YAML document"),
        "s.yaml": ("a: !!set {x, y}\n", "not allowed"),
        "t.json": ("[1, 2]", "top level must be a mapping"),
        "n.json": ('{"a": {"b": [1, {"c": 1, "c": 2}]}}', "twice"),
    }
    for name, (text, why) in cases.items():
        p = task_text(tmp_path, name, text)
        with pytest.raises(DataFileError, match=why) as e:
            load_data_file(p)
        assert str(e.value).startswith(str(p))
    with pytest.raises(DataFileError) as e:
        load_data_file(task_text(tmp_path, "n2.json", '{"a": {"b": [1, {"c": 1, "c": 2}]}}'))
    assert e.value.field == "a.b[1].c"


def test_restarts_option_cannot_exceed_the_ik_problem_bound(reg, hebi11):
    task = _many_targets(1001)  # 1001 x 1000 restarts: just over the 1,000,000 problems a robot may pose
    ik = reg.evaluator("casadi-ik", restarts=1000)
    with pytest.raises(ValueError, match="1001 targets x 1000 restarts is more than 1,000,000"):
        EvaluatorStack([ik]).evaluate(Arrangement.parse(hebi11, "base-up > X5-9 > tool"), task)


def test_a_key_with_control_characters_is_named_on_one_line(tmp_path):
    p = task_text(tmp_path, "k.json", json.dumps({"targets": [ONE], "na\nme": 1}))
    e = refused(p, "'na\\nme'")
    assert "unknown key" in str(e)
    p = task_text(tmp_path, "d.json", '{"targets": [{"position": [0.3, 0, 0.3], "axis": [0, 0, 1], "\\u001b[2J": 1, '
                                      '"\\u001b[2J": 2}]}')
    refused(p, "targets[0].'\\x1b[2J'")

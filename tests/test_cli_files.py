"""The command line and the files around it: a catalogue file works wherever a set is named, a result directory is
never silently overwritten or mixed, results are written atomically, every refusal (click's own included) is one
line, a closed pipe is quiet, and a broken installed catalogue stops only the commands that use it."""
from __future__ import annotations

import csv
import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from click.testing import CliRunner

import modsyn.cli
from modsyn import ModuleSet
from modsyn.cli import main
from modsyn.hookspecs import hookimpl
from modsyn.registry import Registry, make_plugin_manager

from test_catalogue import MINI
from test_cli import ARM11, _error, check_result_dir, make_task_file

SHORT = "base-up > X5-9 > link-0.50 > X5-9 > tool"


def run(*args):
    return CliRunner().invoke(main, [str(a) for a in args])


@pytest.fixture()
def kit(tmp_path, hebi11) -> Path:
    """The issue's new user: hebi-11 minus one link, saved as a catalogue of their own, in JSON and in YAML."""
    d = hebi11.to_dict()
    d["name"], d["description"] = "my-kit", "hebi-11 without link-0.25"
    d["modules"] = [m for m in d["modules"] if m["name"] != "link-0.25"]
    folder = tmp_path / "kits"
    folder.mkdir()
    ModuleSet.from_dict(d).save(folder / "my-kit.yaml")
    ModuleSet.from_dict(d).save(folder / "my-kit.json")
    return folder / "my-kit.json"


def test_sets_show_and_evaluate_take_a_catalogue_file(tmp_path, kit, hebi11, rng, monkeypatch):
    res = run("sets", "show", kit.with_suffix(".yaml"))
    assert res.exit_code == 0, res.output
    assert res.stdout.startswith("my-kit: hebi-11 without link-0.25")
    rows = [ln.split()[1] for ln in res.stdout.splitlines()[2:]]
    assert rows == [n for n in hebi11.names if n != "link-0.25"]

    task = make_task_file(tmp_path / "task.json", hebi11, ARM11, rng, n=2, module_set_key=False)
    res = run("evaluate", task, "--set", kit, "--arrangement", ARM11, "--out", tmp_path / "e")
    assert res.exit_code == 0, res.output
    d = check_result_dir(tmp_path / "e", task, ARM11, "my-kit")
    assert d["module_set_file"] == str(kit.resolve())
    _error(run("evaluate", task, "--set", kit, "--arrangement", "base-up > X5-9 > link-0.25 > tool", "--out",
               tmp_path / "e2"), "'link-0.25' is not in set my-kit")

    # a task file's module_set is a path from the task file's folder, wherever the command runs
    tasks = tmp_path / "tasks"
    tasks.mkdir()
    local = make_task_file(tasks / "t.yaml", hebi11, ARM11, rng, n=2, module_set_key=False,
                           extra={"module_set": "../kits/my-kit.yaml"})
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    res = run("evaluate", local, "--arrangement", ARM11, "--out", tmp_path / "e3")
    assert res.exit_code == 0, res.output
    assert json.loads((tmp_path / "e3" / "result.json").read_text())["module_set"] == "my-kit"
    broken = make_task_file(tasks / "b.json", hebi11, ARM11, rng, n=1, module_set_key=False,
                            extra={"module_set": "kits/missing.json"})
    _error(run("evaluate", broken, "--arrangement", ARM11, "--out", tmp_path / "e4"), "missing.json", "cannot read")


def test_search_and_export_take_a_catalogue_file(tmp_path, kit, hebi11, rng):
    task = make_task_file(tmp_path / "task.json", hebi11, SHORT, rng, n=2, module_set_key=False)
    out = tmp_path / "s"
    res = run("search", task, "--set", kit, "--heuristic", "none", "--max-evaluations", 2, "--no-pictures",
              "--out", out)
    assert res.exit_code == 0, res.output
    d = json.loads((out / "result.json").read_text())
    assert d["module_set"] == "my-kit" and d["module_set_file"] == str(kit.resolve())
    assert d["evaluations"] >= 1 and "link-0.25" not in d["arrangement"]
    # export finds the catalogue again through the result, with no --set
    hrdf = tmp_path / "arm.hrdf"
    res = run("export", "hrdf", out, "--out", hrdf)
    assert res.exit_code == 0, res.output
    assert hrdf.read_text().count('type="X5-9"') == d["arrangement"].count("X5-9")
    assert run("export", "hrdf", out, "--out", tmp_path / "arm2.hrdf", "--set", kit.with_suffix(".yaml")).exit_code == 0


def test_a_catalogue_without_a_network_of_its_own_is_searched_with_the_universal_one(tmp_path, kit, hebi11, rng):
    """Issue 10, deliverable 4: the catalogue's own network where one ships, else the universal network (anytime
    search); genetic only where no network takes the catalogue (n_max above the universal network's)."""
    from modsyn.cli import default_method
    from modsyn.registry import registry
    reg = registry()
    my_kit = ModuleSet.load(kit)
    assert default_method(reg, reg.module_set("hebi-11"), None, None) == ("anytime", "dqn")
    assert default_method(reg, my_kit, None, None) == ("anytime", "dqn")
    too_long = ModuleSet("too-long", my_kit.modules, 17, "n_max above the universal network's 16")
    assert default_method(reg, too_long, None, None) == ("genetic", None)
    assert default_method(reg, too_long, "best-first", None) == ("best-first", "ha-nlp")

    task = make_task_file(tmp_path / "task.json", hebi11, SHORT, rng, n=2, module_set_key=False)
    out = tmp_path / "s"
    res = run("search", task, "--set", kit, "--max-evaluations", 2, "--no-pictures", "--out", out)
    assert res.exit_code == 0, res.output
    d = json.loads((out / "result.json").read_text())
    assert (d["searcher"], d["heuristic"]) == ("anytime", "dqn")
    assert d["plugins"]["heuristic"]["weights"] == "universal"  # the record says which network made it
    assert Path(d["plugins"]["heuristic"]["file"]).name == "universal.pt"
    assert d["plugins"]["heuristic"]["members"] == ["universal-near-misses"]  # ... and the portfolio's other one
    assert "dqn [weights universal]" in res.stderr
    res = run("search", task, "--set", "hebi-11", "--max-evaluations", 1, "--no-pictures", "--out", tmp_path / "own")
    assert res.exit_code == 0, res.output
    own = json.loads((tmp_path / "own" / "result.json").read_text())["plugins"]["heuristic"]
    assert own["weights"] == "hebi-11-workcells"  # the task has a box: the catalogue's own network for workcells


def test_bench_takes_a_catalogue_file(tmp_path, kit):
    out = tmp_path / "b"
    res = run("bench", "--set", kit, "--methods", "best-first+none", "--generate", 3, 1, "--budget", 20,
              "--stop-at-first", "--workers", 1, "--no-progress", "--out", out)
    assert res.exit_code == 0, res.output
    with open(out / "runs.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 1 and rows[0]["method"] == "best-first+none"
    assert "my-kit" in rows[0]["set"]


def test_train_takes_a_catalogue_file(tmp_path, kit):
    small = ["--option", "episodes_per_batch=32", "--option", "buffer_episodes=4000", "--option",
             "validate_every=100000", "--option", "validation_count=1", "--option", "validation_evaluations=2"]
    res = run("train", "--set", kit, "--episodes", 32, *small, "--out", tmp_path / "r")
    assert res.exit_code == 0, res.output
    assert (tmp_path / "r" / "best.pt").exists()


# -- result directories -----------------------------------------------------------------------------------------------
def test_out_is_never_overwritten_or_mixed(tmp_path, hebi11, rng):
    task = make_task_file(tmp_path / "task.json", hebi11, SHORT, rng, n=1)
    out = tmp_path / "out"
    args = ["evaluate", task, "--arrangement", SHORT, "--out", out]
    assert run(*args).exit_code == 0
    first = (out / "result.json").read_text()
    _error(run(*args), str(out), "already holds a result", "--overwrite")
    assert (out / "result.json").read_text() == first
    # --overwrite clears the earlier result first: a stale picture of another robot does not stay beside it
    (out / "robot.png").write_bytes(b"an older robot")
    res = run(*args[:3], "base-up > X5-9 > link-0.25 > X5-9 > tool", "--out", out, "--overwrite")
    assert res.exit_code == 0, res.output
    assert sorted(p.name for p in out.iterdir()) == ["result.json", "robot.urdf"]
    assert "link-0.25" in json.loads((out / "result.json").read_text())["arrangement"]
    # a directory holding anything else is never cleared, not even with --overwrite
    (out / "notes.txt").write_text("mine")
    _error(run(*args, "--overwrite"), "notes.txt", "no modsyn result")
    assert (out / "notes.txt").read_text() == "mine" and (out / "result.json").exists()
    # search: the same rule, checked before the search runs
    _error(run("search", task, "--heuristic", "none", "--max-evaluations", 1, "--out", out), "no modsyn result")
    shutil.rmtree(out)
    out.mkdir()
    (out / "robot.html").write_text("old view")
    _error(run("search", task, "--heuristic", "none", "--max-evaluations", 1, "--out", out), "already holds")
    res = run("search", task, "--heuristic", "none", "--max-evaluations", 1, "--no-pictures", "--overwrite",
              "--out", out)
    assert res.exit_code == 0, res.output
    assert sorted(p.name for p in out.iterdir()) == ["result.json", "robot.urdf"]


def test_single_output_files_need_overwrite(tmp_path, hebi11, rng):
    task = make_task_file(tmp_path / "task.json", hebi11, SHORT, rng, n=1)
    assert run("evaluate", task, "--arrangement", SHORT, "--out", tmp_path / "r").exit_code == 0
    hrdf = tmp_path / "arm.hrdf"
    hrdf.write_text("keep")
    _error(run("export", "hrdf", tmp_path / "r", "--out", hrdf), "arm.hrdf", "exists", "--overwrite")
    assert hrdf.read_text() == "keep"
    assert run("export", "hrdf", tmp_path / "r", "--out", hrdf, "--overwrite").exit_code == 0
    assert "X5-9" in hrdf.read_text()
    fixture = Path(__file__).parent / "fixtures" / "A-2085-06G.hrdf"
    cat = tmp_path / "kit.json"
    cat.write_text("{}")
    _error(run("sets", "from-hrdf", fixture, "--name", "k", "--out", cat), "kit.json", "exists")
    assert cat.read_text() == "{}"
    assert run("sets", "from-hrdf", fixture, "--name", "k", "--out", cat, "--overwrite").exit_code == 0
    assert ModuleSet.load(cat).name == "k"


def test_results_are_written_atomically(tmp_path, hebi11, rng, monkeypatch):
    import modsyn.files
    import modsyn.results
    written = []
    real = modsyn.files.atomic_write

    def recording(path, data):
        written.append(Path(path).name)
        real(path, data)

    monkeypatch.setattr(modsyn.results, "atomic_write", recording)
    monkeypatch.setattr(modsyn.files, "atomic_write", recording)
    task = make_task_file(tmp_path / "task.json", hebi11, SHORT, rng, n=1)
    assert run("evaluate", task, "--arrangement", SHORT, "--out", tmp_path / "r").exit_code == 0
    assert run("export", "hrdf", tmp_path / "r", "--out", tmp_path / "a.hrdf").exit_code == 0
    assert written == ["result.json", "robot.urdf", "a.hrdf"]
    assert not [p for p in (tmp_path / "r").iterdir() if p.name.endswith(".tmp")]


# -- refusals ---------------------------------------------------------------------------------------------------------
def test_usage_errors_are_one_line(tmp_path, hebi11, rng):
    task = make_task_file(tmp_path / "task.json", hebi11, SHORT, rng, n=1)
    _error(run("search", task, "--seed", "abc", "--out", tmp_path / "o"), "--seed", "'abc' is not a valid integer")
    _error(run("search", task), "Missing option '--out'")
    _error(run("search"), "TASK_FILE")
    _error(run("frobnicate"), "No such command 'frobnicate'")
    _error(run("evaluate", task, "--arrangement", SHORT, "--out", tmp_path / "o", "--bogus"), "--bogus")
    base = ["evaluate", task, "--arrangement", SHORT, "--out", tmp_path / "o"]
    _error(run(*base, "--option", "restarts=0"), "casadi-ik", "option restarts", "[1, 1024]")
    _error(run(*base, "--option", "restarts=2.5"), "option restarts", "integer")
    _error(run(*base, "--option", "body_radius=nan"), "option body_radius")
    _error(run(*base, "--option", "restarts=4", "--option", "restarts=8"), "restarts", "twice")
    _error(run(*base, "--evaluator", "casadi-ik", "--evaluator", "torque", "--option", "margin=-1"), "option margin")
    _error(run("search", task, "--searcher", "exhaustive", "--searcher-option", "stop_at_first=maybe", "--out",
               tmp_path / "o"), "searcher exhaustive: option stop_at_first", "true or false")
    _error(run("search", task, "--searcher", "genetic", "--searcher-option", "colour=red", "--out", tmp_path / "o"),
           "unknown option(s) colour", "population")
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("command", ["sets", "plugins"])
def test_a_closed_pipe_is_quiet(command):
    exe = Path(sys.executable).parent / "modsyn"
    exe = str(exe) if exe.exists() else shutil.which("modsyn")
    p = subprocess.run(["bash", "-c", f"'{exe}' {command} | head -1"], capture_output=True, text=True, timeout=120)
    assert p.stdout.count("\n") == 1
    assert p.stderr == ""


def _broken_catalogue_plugin(path: Path):
    class BrokenKitPackage:
        @hookimpl
        def modsyn_module_sets(self):
            return [path]
    return BrokenKitPackage()


def test_a_broken_installed_catalogue_stops_only_what_uses_it(tmp_path, hebi11, rng, monkeypatch):
    bad = dict(MINI, name="broken-kit")
    bad["modules"] = [dict(m) for m in MINI["modules"]]
    del bad["modules"][1]["joint"]
    path = tmp_path / "broken-kit.json"
    path.write_text(json.dumps(bad))
    reg = Registry(make_plugin_manager([_broken_catalogue_plugin(path)]))
    monkeypatch.setattr(modsyn.cli, "_registry", lambda: reg)
    task = make_task_file(tmp_path / "task.json", hebi11, SHORT, rng, n=1)
    res = run("search", task, "--set", "hebi-11", "--heuristic", "none", "--max-evaluations", 2, "--no-pictures",
              "--out", tmp_path / "o")
    assert res.exit_code == 0, res.output
    warned = [ln for ln in res.stderr.splitlines() if ln.startswith("modsyn: warning:")]
    assert len(warned) == 1 and f"{path}: modules[1] (motor).joint: required" in warned[0], res.stderr
    assert json.loads((tmp_path / "o" / "result.json").read_text())["module_set"] == "hebi-11"
    # the command that uses it is refused, in one line naming the file and the field
    res = run("search", task, "--set", "broken-kit", "--out", tmp_path / "o2")
    assert res.exit_code == 2 and res.stderr.count("modsyn: error:") == 1, res.stderr
    error = [ln for ln in res.stderr.splitlines() if ln.startswith("modsyn: error:")][0]
    assert f"{path}: modules[1] (motor).joint: required" in error

"""`modsyn bench` end to end on tiny tasks: every run written once with its history, the report agrees with the runs,
a resumed benchmark does only what is missing, and a local Ray cluster gives the same runs as the process pool.

The runs use an evaluation budget, so what they find does not depend on how fast the machine is; only the timing
columns may differ between two benchmarks.

One file over 400 lines: most tests read the one benchmark that the module fixture `pooled` runs, the rest its helpers.
"""
from __future__ import annotations

import csv
import json
import os
import shutil
import signal
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from modsyn import Arrangement, Robot, Task
from modsyn.cli import main
from modsyn.evaluation import EvaluatorStack
from modsyn.registry import registry

from conftest import fk_targets

# cheap arms, so that uniform-cost search reaches them within the budget; their cost bounds the optimum
ARMS = {"fk0": "base-up > X5-9 > link-0.50 > X5-9 > tool",
        "fk1": "base-side > X5-9 > link-0.25 > X5-9 > tool",
        "fk2": "base-up > X5-9 > bracket-light-right > X5-9 > link-0.25 > tool"}
METHODS = ["best-first+none", "genetic"]
EVALS = 60
# what an evaluation budget makes independent of speed
STABLE = ["set", "method", "task", "found", "first_evaluations", "first_cost", "best_cost", "evaluations",
          "stopped_by"]
PAPER = "paper (i5 + GTX 1050, 5 min budget)"


def invoke(*args):
    return CliRunner().invoke(main, [str(a) for a in args])


def bench(tasks, out, *extra):
    return invoke("bench", "--set", "hebi-11", "--methods", ",".join(METHODS), "--sets", tasks,
                  "--max-evaluations", EVALS, "--no-progress", "--out", out, *extra)


def read_csv(path: Path) -> list[dict]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def run_files(out: Path) -> list[Path]:
    return sorted((out / "runs").rglob("*.json"))


def table_rows(text: str, set_name: str) -> dict[str, list[str]]:
    section = text.split(f"## {set_name} ", 1)[1].split("\n## ", 1)[0]
    rows = [[c.strip() for c in line.strip().strip("|").split("|")] for line in section.splitlines()
            if line.startswith("| ")]
    return {r[0]: r[1:] for r in rows[1:]}


@pytest.fixture(scope="module")
def tasks(tmp_path_factory):
    d = tmp_path_factory.mktemp("tasks")
    ms = registry().module_set("hebi-11")
    for k, (stem, text) in enumerate(ARMS.items()):
        targets, _ = fk_targets(Robot(Arrangement.parse(ms, text)), np.random.default_rng(k), 2)
        Task(tuple(targets), name=stem).save(d / f"{stem}.json")
    return d


@pytest.fixture(scope="module")
def pooled(tasks, tmp_path_factory):
    out = tmp_path_factory.mktemp("bench") / "pool"
    r = bench(tasks, out, "--workers", 2)
    assert r.exit_code == 0, r.output
    assert "6 runs: 6 run now, 0 already done" in r.output
    return out


def test_every_run_is_written_once_with_its_history(pooled, tasks):
    files = run_files(pooled)
    assert [f.relative_to(pooled / "runs").as_posix() for f in files] == sorted(
        f"hebi-11/{m}/{t}.json" for m in METHODS for t in ARMS)
    ms = registry().module_set("hebi-11")
    stack = EvaluatorStack([registry().evaluator("casadi-ik")])
    for f in files:
        r = json.loads(f.read_text())
        assert r["budget"] == {"seconds": None, "evaluations": EVALS}
        assert r["evaluations"] == EVALS and r["stopped_by"] == "evaluations"
        assert r["found"], f
        hist = r["history"]
        assert r["first"] == hist[0] and r["best"] == hist[-1]
        assert r["first_feasible"] == {k: hist[0][k] for k in ("seconds", "evaluations", "cost")}
        assert all(a["cost"] > b["cost"] and a["evaluations"] < b["evaluations"] for a, b in zip(hist, hist[1:]))
        task = Task.load(tasks / f"{r['task']}.json")
        arm = Arrangement.parse(ms, ARMS[r["task"]])
        if r["method"] == "best-first+none":
            # uniform-cost search meets robots in order of cost: its first feasible robot is its best, and no
            # dearer than the arm that made the targets
            assert r["first"] == r["best"] and r["best"]["cost"] <= task.cost(arm) + 1e-12
        best = Arrangement.from_names(ms, r["best"]["arrangement"])
        ev = stack.evaluate(best, task)
        assert ev.feasible and ev.cost == pytest.approx(r["best"]["cost"])


def test_runs_are_what_search_gives_for_the_same_seed_and_budget(pooled, tasks):
    """The harness adds nothing to a search and loses nothing of it: every run, recomputed here by calling
    `search()` directly with hebi-11's evaluator (reach alone: it declares no other check), the seed (0) and the
    evaluation budget, finds the same robots after the same evaluations. Only the timing fields may differ."""
    from modsyn.search import Budget, search
    reg = registry()
    ms = reg.module_set("hebi-11")

    def stable(event):
        return None if event is None else (event["evaluations"], event["cost"], event["arrangement"])

    for f in run_files(pooled):
        r = json.loads(f.read_text())
        searcher, _, heuristic = r["method"].partition("+")
        result = search(Task.load(tasks / f"{r['task']}.json"), ms, reg.searcher(searcher),
                        EvaluatorStack([reg.evaluator("casadi-ik")]), reg.heuristic(heuristic) if heuristic else None,
                        Budget(evaluations=EVALS), 0)
        assert r["evaluators"] == ["casadi-ik"]
        assert (r["found"], r["evaluations"], r["stopped_by"]) == (result.feasible, result.evaluations,
                                                                    result.stopped_by), f
        assert [stable(e) for e in r["history"]] == [stable(e.to_dict()) for e in result.history], f
        assert stable(r["first"]) == stable(result.first_feasible.to_dict()), f


def test_csv_holds_one_row_per_run_file(pooled):
    rows = read_csv(pooled / "runs.csv")
    assert list(rows[0]) == ["set", "method", "task", "found", "first_seconds", "first_evaluations", "first_cost",
                             "best_cost", "evaluations", "seconds", "stopped_by", "proven_infeasible"]
    records = {(r["method"], r["task"]): r for r in map(json.loads, map(Path.read_text, run_files(pooled)))}
    assert len(rows) == len(records) == 6
    for row in rows:
        r = records[(row["method"], row["task"])]
        assert row["found"] == "true"
        assert float(row["first_seconds"]) == r["first"]["seconds"]
        assert int(row["first_evaluations"]) == r["first"]["evaluations"]
        assert float(row["first_cost"]) == r["first"]["cost"]
        assert float(row["best_cost"]) == r["best"]["cost"]
        assert int(row["evaluations"]) == r["evaluations"] and float(row["seconds"]) == r["seconds"]
        assert row["proven_infeasible"] == "false" and not r.get("proven_infeasible")


def close(cell: str, value: float, digits: int) -> bool:
    return abs(float(cell) - value) <= 0.5 * 10 ** -digits + 1e-9


def test_table_agrees_with_the_csv(pooled):
    text = (pooled / "table.md").read_text()
    table = table_rows(text, "hebi-11")
    rows = read_csv(pooled / "runs.csv")
    for m in METHODS:
        mine = [r for r in rows if r["method"] == m]
        found = [r for r in mine if r["found"] == "true"]
        t = [float(r["first_seconds"]) for r in found]
        cells = table[m]
        assert close(cells[0], statistics.mean(t), 2) and close(cells[1], statistics.stdev(t), 2)
        assert close(cells[2], statistics.mean(t) / 60, 3) and close(cells[3], statistics.stdev(t) / 60, 3)
        assert close(cells[4], statistics.mean(int(r["first_evaluations"]) for r in found), 2)
        assert close(cells[5], statistics.mean(float(r["first_cost"]) for r in found), 3)
        assert close(cells[6], statistics.mean(float(r["best_cost"]) for r in found), 3)
        assert cells[7] == f"{len(mine) - len(found)}/{len(mine)}"
        assert cells[8] == cells[9] == "-"  # no best-first+dqn run to compare with
    # the paper's rows, ratios to its own DQN row
    assert table[f"best-first+dqn — {PAPER}"][:8] == ["15.60", "8.40", "0.260", "0.140", "10.31", "0.570", "0.520",
                                                     "1/50"]
    assert table[f"genetic — {PAPER}"][8:] == [f"{0.64 / 0.26:.2f}", f"{138.12 / 10.31:.2f}"]
    assert f"{EVALS} complete-robot evaluations per run" in text
    assert f"{os.cpu_count()} cores" in text and "platform.processor()" in text


def test_plots_are_images(pooled):
    import matplotlib.image
    for name in ("anytime.png", "time_to_first.png"):
        img = matplotlib.image.imread(pooled / name)
        assert img.ndim == 3 and img.shape[0] > 300 and img.shape[1] > 300
        assert img[..., :3].std() > 0.05  # something is drawn


def test_resumed_benchmark_runs_each_missing_run_once(pooled, tasks, tmp_path):
    out = tmp_path / "resume"
    shutil.copytree(pooled, out)  # copy2 keeps the mtimes
    before = read_csv(out / "runs.csv")
    files = run_files(out)
    lost = [files[1], files[4]]
    for f in lost:
        f.unlink()
    # what a kill during a write leaves behind: a temporary file, never a torn run file
    (lost[0].parent / f".{lost[0].name}.123.tmp").write_text("{")
    kept = {f: f.stat().st_mtime_ns for f in files if f not in lost}
    r = bench(tasks, out, "--workers", 2)
    assert r.exit_code == 0, r.output
    assert "6 runs: 2 run now, 4 already done" in r.output
    assert {f: f.stat().st_mtime_ns for f in kept} == kept
    assert run_files(out) == files and all(f.exists() for f in lost)
    after = read_csv(out / "runs.csv")
    assert [[row[c] for c in STABLE] for row in after] == [[row[c] for c in STABLE] for row in before]
    # nothing left to do: the report is rebuilt, no run touched
    mtimes = {f: f.stat().st_mtime_ns for f in files}
    r = bench(tasks, out)
    assert r.exit_code == 0 and "0 run now, 6 already done" in r.output
    assert {f: f.stat().st_mtime_ns for f in files} == mtimes


def test_bad_run_files_are_named_and_redone(pooled, tasks, tmp_path):
    """What a disk, another program or a hand edit can leave in place of a run file never stops the benchmark:
    each bad file is named in one warning line and its run is done again; one that no planned run replaces is left
    out of the report."""
    out = tmp_path / "bad"
    shutil.copytree(pooled, out)
    files = run_files(out)
    good = json.loads(files[0].read_text())
    wrong_type = dict(good, evaluations="60")
    missing = {k: v for k, v in good.items() if k != "machine"}
    bad = {files[0]: b"[]\n",
           files[1]: b"\xff\xfe{" + files[1].read_bytes()[:40],
           files[2]: files[2].read_bytes()[:100],
           files[3]: json.dumps(wrong_type).encode(),
           files[4]: json.dumps(missing).encode(),
           files[5]: files[0].read_bytes()}  # a valid record, of another run
    for f, data in bad.items():
        f.write_bytes(data)
    stale = out / "runs" / "hebi-11" / "genetic" / "no-such-task.json"
    stale.write_bytes(b'{"set": "hebi-11", "set": "hebi-11"}')
    r = bench(tasks, out, "--workers", 2)
    assert r.exit_code == 0, r.output
    assert "6 runs: 6 run now, 0 already done" in r.output
    warnings = [line for line in r.output.splitlines() if line.startswith("warning: ")]
    assert len(warnings) == 7, r.output
    for f in bad:
        [line] = [w for w in warnings if w.startswith(f"warning: {f}: ")]
        assert line.endswith("the run is done again")
    [line] = [w for w in warnings if str(stale) in w]
    assert "appears twice" in line and line.endswith("left out of the report")
    assert any("not UTF-8" in w for w in warnings) and any("evaluations is '60'" in w for w in warnings)
    assert any("machine is missing" in w for w in warnings) and any("belongs elsewhere" in w for w in warnings)
    assert all(json.loads(f.read_text())["found"] for f in files)
    rows = read_csv(out / "runs.csv")
    assert [[row[c] for c in STABLE] for row in rows] == [[row[c] for c in STABLE] for row in
                                                          read_csv(pooled / "runs.csv")]


@pytest.mark.parametrize("text, why", [
    ('{"a": NaN}', "NaN is not a JSON number"),
    ('{"a": 1, "a": 2}', "appears twice"),
    ("[1, 2", "not valid JSON"),
])
def test_run_files_are_read_strictly(tmp_path, text, why):
    from modsyn.bench import read_run
    path = tmp_path / "run.json"
    path.write_text(text)
    with pytest.raises(ValueError, match=why):
        read_run(path)
    record = fake_run("genetic", "a", (1.0, 3, 0.9))
    for key, value in [("found", 1), ("evaluations", True), ("seconds", float("inf")), ("budget", {"seconds": None,
                       "evaluations": None}), ("first", None), ("history", [{"seconds": 1.0}])]:
        path.write_text(json.dumps(dict(record, **{key: value})))
        with pytest.raises(ValueError):
            read_run(path)
    path.write_text(json.dumps(record))
    assert read_run(path) == record


def test_unreadable_task_file_is_named(tasks, tmp_path):
    d = tmp_path / "sets"
    shutil.copytree(tasks, d)
    (d / "fk1.json").write_bytes(b"\xff\xfe not text")
    r = invoke("bench", "--set", "hebi-11", "--methods", "genetic", "--sets", d, "--max-evaluations", 5,
               "--no-progress", "--out", tmp_path / "o")
    assert r.exit_code == 2 and str(d / "fk1.json") in r.output and "Traceback" not in r.output, r.output
    assert len(r.output.strip().splitlines()) == 1


def _children(pid: int) -> list[int]:
    out = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid:
            out.append(int(stat.parent.name))
    return out


def _alive(pid: int) -> bool:
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="reads /proc")
def test_killed_benchmark_leaves_no_workers_and_resumes(tasks, tmp_path):
    out = tmp_path / "killed"
    args = [sys.executable, "-m", "modsyn.cli", "bench", "--set", "hebi-11", "--methods", ",".join(METHODS),
            "--sets", str(tasks), "--budget", "2", "--workers", "2", "--no-progress", "--out", str(out)]
    proc = subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 120
    while not run_files(out) and time.monotonic() < deadline and proc.poll() is None:
        time.sleep(0.05)
    workers = _children(proc.pid)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    written = {f: f.stat().st_mtime_ns for f in run_files(out)}
    assert 1 <= len(written) < 6, "the benchmark was not killed part-way"
    deadline = time.monotonic() + 30
    while any(map(_alive, workers)) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert workers and not any(map(_alive, workers)), "workers outlived their driver"
    r = bench(tasks, out, "--workers", 2)  # same runs, but an evaluation budget: refused, nothing touched
    assert r.exit_code == 2 and "budget" in r.output
    r = invoke(*args[3:])
    assert r.exit_code == 0, r.output
    assert f"6 runs: {6 - len(written)} run now, {len(written)} already done" in r.output
    assert {f: f.stat().st_mtime_ns for f in written} == written
    assert len(run_files(out)) == 6 and len(read_csv(out / "runs.csv")) == 6


def test_ray_local_cluster_gives_the_same_runs(pooled, tasks, tmp_path):
    pytest.importorskip("ray")
    out = tmp_path / "ray"
    r = bench(tasks, out, "--ray", "local", "--workers", 2)
    assert r.exit_code == 0, r.output
    ours, theirs = read_csv(out / "runs.csv"), read_csv(pooled / "runs.csv")
    assert [[row[c] for c in STABLE] for row in ours] == [[row[c] for c in STABLE] for row in theirs]
    assert all(json.loads(f.read_text())["executor"] == "ray (local)" for f in run_files(out))


def test_time_budget_on_generated_sets(tmp_path):
    out = tmp_path / "timed"
    r = invoke("bench", "--set", "hebi-11", "--methods", "genetic", "--generate", 3, 2, "--budget", 2,
               "--workers", 2, "--no-progress", "--out", out)
    assert r.exit_code == 0, r.output
    assert sorted(p.name for p in (out / "tasks").iterdir()) == ["set-000.json", "set-001.json"]
    assert all(len(Task.load(p).targets) == 10 for p in (out / "tasks").iterdir())
    for row in read_csv(out / "runs.csv"):
        assert row["stopped_by"] in ("time", "exhausted")  # the 2 s budget ended it (speed is the benchmark's)
        if row["found"] == "false":
            assert row["first_seconds"] == row["best_cost"] == ""
    assert "2 s per run" in (out / "table.md").read_text()
    # the same directory with another budget would mix incomparable runs in one table
    r = invoke("bench", "--set", "hebi-11", "--methods", "genetic", "--generate", 3, 2, "--budget", 3,
               "--no-progress", "--out", out)
    assert r.exit_code == 2 and "budget" in r.output and "Traceback" not in r.output
    # and other task sets would overwrite the ones its runs were made on
    before = {p: p.read_bytes() for p in (out / "tasks").iterdir()}
    r = invoke("bench", "--set", "hebi-11", "--methods", "genetic", "--generate", 4, 2, "--budget", 2,
               "--no-progress", "--out", out)
    assert r.exit_code == 2 and "--generate 4 2" in r.output
    assert {p: p.read_bytes() for p in (out / "tasks").iterdir()} == before


@pytest.mark.parametrize("args, message", [
    (["--methods", "best-first"], "needs a heuristic"),
    (["--methods", "no-such-searcher"], "unknown searcher"),
    (["--methods", "best-first+no-such"], "unknown heuristic"),
    (["--methods", "a+b+c"], "SEARCHER+HEURISTIC"),
    (["--set", "no-such-set"], "unknown module set"),
    (["--workers", 0], "--workers"),
    (["--sets", "missing-dir"], "not a directory"),
])
def test_bad_arguments_are_one_line(tasks, tmp_path, args, message):
    base = ["bench", "--out", tmp_path / "o", "--no-progress"]
    if "--sets" not in args:
        base += ["--sets", tasks]
    r = invoke(*base, *args)
    assert r.exit_code == 2 and message in r.output and "Traceback" not in r.output, r.output
    assert not (tmp_path / "o" / "runs").exists()


def test_task_sets_are_given_one_way(tasks, tmp_path):
    for extra in ([], ["--sets", tasks, "--generate", 1, 2]):
        r = invoke("bench", "--out", tmp_path / "o", "--methods", "genetic", *extra)
        assert r.exit_code == 2 and "--sets DIR or --generate SEED COUNT" in r.output


def test_dqn_is_run_where_a_network_takes_the_set_and_refused_where_none_does(tasks, tmp_path):
    """A kit without a network of its own gets the universal one (default methods included); a catalogue no network
    takes (n_max above the universal network's 16) is refused when dqn is asked for, and left out of the defaults."""
    from modsyn import ModuleSet
    from modsyn.bench.plan import methods_for
    from modsyn.synthetic import random_kit
    reg = registry()
    kit = random_kit(np.random.default_rng(3), "bench-kit")
    assert "best-first+dqn" in [m.name for m in methods_for(reg, kit)[0]]
    longer = ModuleSet("longer-kit", kit.modules, 17, "n_max 17")
    methods, notes = methods_for(reg, longer)
    assert "best-first+dqn" not in [m.name for m in methods] and "genetic" in [m.name for m in methods]
    assert any("best-first+dqn left out" in n for n in notes)
    path = tmp_path / "longer-kit.json"
    longer.save(path)
    r = invoke("bench", "--set", path, "--methods", "best-first+dqn", "--sets", tasks, "--out", tmp_path / "o")
    assert r.exit_code == 2 and "modsyn train" in r.output


# -- the report from run files alone, with a DQN row to take ratios to -------------------------------------------------
def fake_run(method, task, first=None, later=()):
    """A run record with the fields the report reads; `first` and `later` are (seconds, evaluations, cost)."""
    hist = [{"seconds": s, "evaluations": e, "cost": c, "arrangement": ["base-up"]}
            for s, e, c in ([first] if first else []) + list(later)]
    return {"set": "hebi-11", "method": method, "task": task, "found": bool(hist),
            "first": hist[0] if hist else None, "best": hist[-1] if hist else None, "history": hist,
            "evaluations": 100, "seconds": 300.0, "stopped_by": "time",
            "budget": {"seconds": 300.0, "evaluations": None}, "seed": 0, "task_sha256": "0" * 16, "executor": "test",
            "machine": {"host": "h", "cpus": 2, "processor": "p", "platform_processor": "", "gpu": "none"}}


def test_report_ratios_and_means_over_sets_found(tmp_path):
    from modsyn.bench import build_report, write_run
    runs = [fake_run("best-first+dqn", "a", (10.0, 4, 0.6), [(50.0, 9, 0.5)]),
            fake_run("best-first+dqn", "b", (30.0, 8, 0.7)),
            fake_run("best-first+dqn", "c"),
            fake_run("genetic", "a", (60.0, 100, 0.9), [(100.0, 200, 0.8)]),
            fake_run("genetic", "b", (20.0, 20, 0.7)),
            fake_run("genetic", "c", (100.0, 60, 0.8))]
    for r in runs:
        write_run(tmp_path, r)
    build_report(tmp_path)
    table = table_rows((tmp_path / "table.md").read_text(), "hebi-11")
    assert table["best-first+dqn"] == ["20.00", f"{statistics.stdev([10, 30]):.2f}", "0.333",
                                       f"{statistics.stdev([10, 30]) / 60:.3f}", "6.00", "0.650", "0.600", "1/3",
                                       "1.00", "1.00"]
    assert table["genetic"] == ["60.00", "40.00", "1.000", "0.667", "60.00", "0.800", "0.767", "0/3", "3.00",
                                "10.00"]
    rows = read_csv(tmp_path / "runs.csv")
    assert [(r["method"], r["task"], r["found"]) for r in rows][:3] == [
        ("best-first+dqn", "a", "true"), ("best-first+dqn", "b", "true"), ("best-first+dqn", "c", "false")]


def test_a_method_naming_a_weights_path_keeps_its_runs(tmp_path):
    """A method label may hold a path; its runs are one directory deep like any other and reported under the label."""
    from modsyn.bench import build_report, write_run
    method = "best-first+dqn[weights=/tmp/run%1/best.pt]"
    for task in ("a", "b"):
        assert write_run(tmp_path, fake_run(method, task, (1.0, 2, 0.5))).parent.parent == tmp_path / "runs" / "hebi-11"
    build_report(tmp_path)
    rows = read_csv(tmp_path / "runs.csv")
    assert [(r["method"], r["task"]) for r in rows] == [(method, "a"), (method, "b")]


def test_anytime_curves_are_steps_missing_before_the_first():
    from modsyn.bench import anytime_curves
    runs = [fake_run("genetic", "a", (1.0, 3, 0.9), [(4.0, 9, 0.5)]), fake_run("genetic", "b")]
    best = anytime_curves(runs, np.array([0.5, 1.0, 3.9, 4.0, 300.0]))
    assert np.isnan(best[0, 0]) and best[0, 1:].tolist() == [0.9, 0.9, 0.5, 0.5]
    assert np.isnan(best[1]).all()


def test_stop_at_first_on_generated_sets_with_other_target_counts(tmp_path):
    out = tmp_path / "first"
    r = invoke("bench", "--set", "hebi-11", "--methods", "best-first+dqn", "--generate", 5, 2, "--targets", 3,
               "--budget", 20, "--stop-at-first", "--workers", 1, "--no-progress", "--out", out)
    assert r.exit_code == 0, r.output
    assert all(len(Task.load(p).targets) == 3 for p in (out / "tasks").iterdir())
    rows = read_csv(out / "runs.csv")
    assert len(rows) == 2
    for row in rows:
        if row["found"] == "true":
            # the run ended with the evaluation that found its first robot
            assert row["stopped_by"] == "first"
            assert row["evaluations"] == row["first_evaluations"] and row["best_cost"] == row["first_cost"]
        else:
            assert row["stopped_by"] in ("time", "exhausted")
    assert "ending at its first feasible robot" in (out / "table.md").read_text()
    r = invoke("bench", "--set", "hebi-11", "--methods", "genetic", "--sets", out / "tasks", "--targets", 3,
               "--budget", 2, "--no-progress", "--out", tmp_path / "o")
    assert r.exit_code == 2 and "--targets applies to --generate" in r.output


def test_scaling_summary_is_recomputed_from_the_runs(tmp_path):
    import importlib.util
    spec = importlib.util.spec_from_file_location("scaling", Path(__file__).parents[1] / "bench" / "scaling.py")
    scaling = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(scaling)
    out = tmp_path / "scaling"
    scaling.main(["--sets", "hebi-11", "--targets", "1,2", "--methods", "best-first+dqn", "--count", "3",
                  "--budget", "10", "--workers", "1", "--no-progress", "--out", str(out)])
    summary = read_csv(out / "scaling.csv")
    assert [(r["set"], r["targets"], r["method"]) for r in summary] == [("hebi-11", "1", "best-first+dqn"),
                                                                       ("hebi-11", "2", "best-first+dqn")]
    for r in summary:
        runs = read_csv(out / "hebi-11" / f"targets-{r['targets']}" / "runs.csv")
        assert len(runs) == int(r["runs"]) == 3
        assert int(r["found"]) == sum(x["found"] == "true" for x in runs)
        t = sorted(float(x["first_seconds"]) if x["found"] == "true" else float("inf") for x in runs)
        assert float(r["first_seconds_median"]) == t[1]  # the middle of three
        assert float(r["first_seconds_q1"]) == t[0] and float(r["first_seconds_q3"]) == t[2]
        assert r["module_types"] == "11"
        for task in (out / "hebi-11" / f"targets-{r['targets']}" / "tasks").iterdir():
            assert len(Task.load(task).targets) == int(r["targets"])
    assert (out / "scaling.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "## best-first+dqn" in (out / "scaling.md").read_text()


def test_evaluator_options_reach_every_run_and_a_directory_keeps_one_setting(tmp_path):
    """`--option NAME=VALUE` goes to every run's evaluators that declare it (each run is what `search()` with those
    evaluator options makes, not what it makes without them), is recorded and stated in the table, and a directory
    run with other options, or an option no evaluator has, is refused by name."""
    from modsyn.search import Budget, search

    def history(events):
        return [(e["evaluations"], e["cost"], e["arrangement"]) for e in events]

    out = tmp_path / "two-restarts"
    given = ("--option", "restarts=2", "--option", "retry_restarts=0")
    r = invoke("bench", "--set", "hebi-11", "--methods", "best-first+dqn", "--generate", 3, 2, "--max-evaluations", 12,
               *given, "--workers", 1, "--no-progress", "--out", out)
    assert r.exit_code == 0, r.output
    reg = registry()
    ms = reg.module_set("hebi-11")
    differs = 0
    for f in run_files(out):
        rec = json.loads(f.read_text())
        assert rec["evaluator_options"] == {"restarts": "2", "retry_restarts": "0"}
        task = Task.load(out / "tasks" / f"{rec['task']}.json")
        runs = {}
        for name, opts in (("given", {"restarts": 2, "retry_restarts": 0}), ("default", {})):
            result = search(task, ms, reg.searcher("best-first"), EvaluatorStack([reg.evaluator("casadi-ik", **opts)]),
                            reg.heuristic("dqn"), Budget(evaluations=12))
            runs[name] = history(e.to_dict() for e in result.history)
        assert history(rec["history"]) == runs["given"]
        differs += runs["given"] != runs["default"]
    assert differs > 0
    assert "evaluator options restarts=2, retry_restarts=0" in (out / "table.md").read_text()
    again = invoke("bench", "--set", "hebi-11", "--methods", "best-first+dqn", "--generate", 3, 2,
                   "--max-evaluations", 12, "--workers", 1, "--no-progress", "--out", out)
    assert again.exit_code == 2 and "evaluator options" in again.output and "Traceback" not in again.output
    for bad, said in (("no_such_option=1", "--option no_such_option"), ("retry_restarts=-1", "retry_restarts")):
        r = invoke("bench", "--set", "hebi-11", "--methods", "genetic", "--generate", 3, 2, "--max-evaluations", 12,
                   "--option", bad, "--no-progress", "--out", tmp_path / "bad")
        assert r.exit_code == 2 and said in r.output and "Traceback" not in r.output, r.output

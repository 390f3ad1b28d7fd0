"""The DQN heuristic and its training: masking, hindsight targets, resume, and that training helps search."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from modsyn import Arrangement, Robot, Target, Task
from modsyn.arrangement import random_arrangement
from modsyn.evaluation import EvaluatorStack
from modsyn.registry import registry
from modsyn_plugins.dqn import train as dqn_train
from modsyn_plugins.dqn.heuristic import WEIGHTS, DQNHeuristic, build_network, load_network, weights_path


@pytest.fixture(scope="module")
def hebi11():
    return registry().module_set("hebi-11")


def random_prefix(ms, rng):
    """A random partial arrangement, any length from empty to one short of complete."""
    a = Arrangement(ms)
    stop = int(rng.integers(0, ms.n_max))
    while len(a) < stop:
        mask = a.valid_next() & ~ms.is_end_effector
        if not mask.any():
            break
        a = a.append(rng.choice(np.flatnonzero(mask)))
    return a


def test_masked_actions_are_never_choosable(hebi11):
    rng = np.random.default_rng(0)
    torch.manual_seed(0)
    net = build_network(hebi11.n_max, len(hebi11))
    h = DQNHeuristic.with_network(net, hebi11)
    task = Task((Target([0.4, 0.2, 0.3], [0, 0, 1]), Target([-0.3, 0.5, 0.1], [1, 0, 0])))
    for _ in range(200):
        a = random_prefix(hebi11, rng)
        q = h.q_values(a, task)
        valid = a.valid_next()  # the truth: the arrangement's own connection rule
        assert np.all(np.isneginf(q[:, ~valid]))
        assert np.all(np.isfinite(q[:, valid]))
        children = a.children()
        assert np.all(np.isfinite(h.score(a, children, task)))


def test_vectorised_masks_equal_valid_next(hebi11):
    rng = np.random.default_rng(1)
    tables = dqn_train.Tables(hebi11, dqn_train.Config())
    prefixes = [random_prefix(hebi11, rng) for _ in range(300)]
    seqs = np.full((len(prefixes), hebi11.n_max), -1)
    for k, a in enumerate(prefixes):
        seqs[k, :len(a)] = a.indices
    lengths = np.array([len(a) for a in prefixes])
    masks = tables.masks(seqs, lengths)
    for k, a in enumerate(prefixes):
        assert np.array_equal(masks[k], a.valid_next()), str(a)
        assert np.array_equal(tables.one_hot(seqs[k:k + 1], lengths[k:k + 1])[0], a.one_hot)


def test_rollouts_build_valid_complete_robots(hebi11):
    rng = np.random.default_rng(2)
    torch.manual_seed(2)
    net = build_network(hebi11.n_max, len(hebi11))
    cfg = dqn_train.Config()
    tables = dqn_train.Tables(hebi11, cfg)
    tasks = [dqn_train.random_episode_task(rng, 10, cfg) for _ in range(64)]
    for temperature in (1.0, 0.0):
        for seq in dqn_train.rollout(net, tables, tasks, temperature, rng, torch):
            assert Arrangement(hebi11, seq).complete  # the constructor refuses any invalid connection


def test_hindsight_and_fk_targets_are_really_reached(hebi11):
    """Relabelled targets: the robot reaches them collision-free (exact check) and the evaluator confirms it."""
    rng = np.random.default_rng(3)
    cfg = dqn_train.Config()
    reg = registry()
    robots = [Robot(random_arrangement(hebi11, rng, int(rng.integers(2, 6)))) for _ in range(12)]
    tasks = [dqn_train.random_episode_task(rng, 6, cfg) for _ in robots]
    evaluations = EvaluatorStack([reg.evaluator("casadi-ik")]).evaluate_many(list(zip(robots, tasks)))
    relabelled = []
    for robot, task, ev in zip(robots, tasks, evaluations):
        for t in dqn_train.hindsight_tasks(robot, task, ev, rng, cfg, 6, torque=False):
            relabelled.append((robot, t))
    assert len(relabelled) >= 12
    checker = EvaluatorStack([reg.evaluator("casadi-ik", seed=99, restarts=32)])
    reached = 0
    for robot, t in relabelled:
        target = t.targets[0]
        assert t.grid.voxel_of(target.position) not in t.grid.occupied
        reached += checker.evaluate(robot, t).feasible
    assert reached / len(relabelled) >= 0.95, f"{reached}/{len(relabelled)}"


def test_hindsight_respects_torque_limits():
    ms = registry().module_set("hebi-16-torque")
    rng = np.random.default_rng(4)
    robot = Robot(Arrangement.parse(ms, "base-side > X5-9 > link-0.50 > X5-9 > link-0.50 > X5-9 > link-0.50 > tool"))
    probe = Task((Target([1, 0, 0], [0, 0, 1]),))
    qs = [rng.uniform(-np.pi, np.pi, 3) for _ in range(200)]
    kept = dqn_train.reached_pose_targets(robot, probe, qs, torque=True)
    assert 0 < len(kept) < len(qs)  # a long X5 arm is overloaded in many poses, not in all
    for _, q in kept:
        assert np.all(np.abs(robot.gravity_torques(q)) <= 13.0)


def test_resume_after_kill_reaches_the_same_episode_count(tmp_path):
    out = tmp_path / "run"
    args = [sys.executable, "-m", "modsyn.cli", "train", "--set", "hebi-11", "--episodes", "1200", "--out", str(out),
            "--option", "checkpoint_every=128", "--option", "validate_every=100000",
            "--option", "validation_count=1", "--option", "validation_evaluations=2"]
    proc = subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 300
    while not (out / "last.pt").exists() and time.monotonic() < deadline and proc.poll() is None:
        time.sleep(0.2)
    assert (out / "last.pt").exists()
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    killed_at = torch.load(out / "last.pt", weights_only=False)["stats"]["episodes"]
    assert 0 < killed_at < 1200
    done = subprocess.run(args + ["--resume"], capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]
    summary = json.loads((out / "training.json").read_text())
    batch = dqn_train.Config().episodes_per_batch
    assert summary["episodes"] == -(-1200 // batch) * batch  # what an uninterrupted run of 1200 reaches
    net, blob = load_network(out / "best.pt", registry().module_set("hebi-11"))
    assert blob["config"]["modules"] == list(registry().module_set("hebi-11").names)
    episodes = [int(r.split(",")[0]) for r in (out / "log.csv").read_text().splitlines()[1:]]
    assert episodes == sorted(episodes) and episodes[-1] == summary["episodes"]


def test_a_minute_of_training_beats_the_untrained_network(tmp_path):
    """On a reduced catalogue and single-target tasks, ~3000 episodes lift graph-search success (3 evaluations).

    With the lower-bound targets, which learn single targets fastest (without them 3000 episodes are not enough)."""
    reg = registry()
    ms = reg.module_set("hebi-11").subset(["base-up", "base-side", "X5-9", "link-0.25", "link-0.50",
                                           "link-0.50-twist", "bracket-light-right", "tool"], name="hebi-mini",
                                          n_max=12)
    rng = np.random.default_rng(11)
    tasks = [dqn_train.random_task(rng, 1, 0, name=f"validation-{i}") for i in range(10)]
    summary = dqn_train.train(ms, tmp_path / "run", episodes=3000, progress=False, validation_tasks=tasks,
                              validation_evaluations=3, validation_seconds=30, validate_every=1500,
                              curriculum_episodes=1000, temperature_episodes=2000, max_obstacles=0, lower_bound=True)
    untrained = summary["validations"][0]
    assert untrained["episodes"] == 0
    best = summary["best_validation"]
    assert best["found"] > untrained["found"], summary["validations"]
    # the kept checkpoint is the one validation chose, and it loads for the reduced set
    net, blob = load_network(tmp_path / "run" / "best.pt", ms)
    assert blob["stats"]["best_validation"]["episodes"] == best["episodes"]


SHIPPED = sorted(p.stem for p in WEIGHTS.glob("*.pt"))


def test_the_paper_catalogues_have_shipped_networks():
    assert {"hebi-11", "hebi-16-torque"} <= set(SHIPPED)


@pytest.mark.parametrize("set_name", SHIPPED)
def test_shipped_network_repeats_its_recorded_validation(set_name):
    """The shipped weights are the checkpoint their record says: graph search with them solves the recorded
    validation sets (regenerated from the recorded seed) after the recorded number of evaluations."""
    reg = registry()
    record = json.loads(weights_path(set_name).with_suffix(".json").read_text())
    cfg, best = record["config"], record["best_validation"]
    ms = reg.module_set(set_name)
    assert cfg["modules"] == list(ms.names) and cfg["n_max"] == ms.n_max
    tasks = dqn_train.validation_set(cfg["validation_seed"], cfg["validation_count"], cfg["validation_targets"],
                                     cfg["max_obstacles"])

    def make_stack():
        return dqn_train.evaluator_stack(reg, cfg["seed"], cfg["torque"])
    # an evaluation budget only: what is found must not depend on this machine's speed
    found, evaluations, _ = dqn_train.validate(reg.heuristic("dqn"), ms, make_stack, tasks,
                                               cfg["validation_evaluations"], None)
    assert found == best["found"]
    assert evaluations == pytest.approx(best["evaluations_to_first"], abs=1e-9)

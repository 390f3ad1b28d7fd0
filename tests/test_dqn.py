"""The dqn heuristic: masking, the universal network's invariances, rollouts, hindsight, safe files, training."""
from __future__ import annotations

import json
import math
import pickle
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from modsyn import Arrangement, Robot, Target, Task
from modsyn.occupancy import clearance, encoding_of
from modsyn.task import Box, Grid, random_task
from modsyn.arrangement import random_arrangement
from modsyn.evaluation import EvaluatorStack
from modsyn.interfaces import OptionError
from modsyn.module import Joint, Module
from modsyn.moduleset import ModuleSet
from modsyn.registry import registry
from modsyn.search import Budget, search
from modsyn.synthetic import random_kit
from modsyn_plugins.dqn import env
from modsyn_plugins.dqn import train as dqn_train
from modsyn_plugins.dqn.features import FEATURES, KitArrays, masks, module_features
from modsyn_plugins.dqn.heuristic import WEIGHTS, DQNHeuristic, weights_path
from modsyn_plugins.dqn.reach import completion_tables, geometry
from modsyn_plugins.dqn.network import (build_network, build_universal, load_checkpoint, load_network,
                                        save_checkpoint, widen_to_overlap)

UNIVERSAL_CONFIG = {**dqn_train.network_config(dqn_train.Config())}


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


FORMS = {"plain": {}, "geometry": {"kinematics": True, "reach": True},  # the universal network's input forms
         "statics": {"kinematics": True, "reach": True, "statics": True},
         "clearance": {"kinematics": True, "reach": True, "statics": True, "clearance": True}}


def universal_heuristic(ms, seed=0, form="plain"):
    torch.manual_seed(seed)
    config = dqn_train.network_config(dqn_train.Config(**FORMS[form]))
    return DQNHeuristic.with_network(build_universal(**FORMS[form]).eval(), config)


TASK = Task((Target([0.4, 0.2, 0.3], [0, 0, 1]), Target([-0.3, 0.5, 0.1], [1, 0, 0])))


@pytest.mark.parametrize("kind", ["one-hot", "universal", "universal-geometry"])
def test_masked_actions_are_never_choosable(hebi11, kind):
    rng = np.random.default_rng(0)
    torch.manual_seed(0)
    if kind == "one-hot":
        cfg = {"architecture": "one-hot", "modules": list(hebi11.names), "n_max": hebi11.n_max}
        h = DQNHeuristic.with_network(build_network(hebi11.n_max, len(hebi11)).eval(), cfg)
    else:
        h = universal_heuristic(hebi11, form="geometry" if kind.endswith("geometry") else "plain")
    for _ in range(100):
        a = random_prefix(hebi11, rng)
        q = h.q_values(a, TASK)
        valid = a.valid_next()  # the truth: the arrangement's own connection rule
        assert np.all(np.isneginf(q[:, ~valid]))
        assert np.all(np.isfinite(q[:, valid]))
        assert np.all(np.isfinite(h.score(a, a.children(), TASK)))


def test_batched_masks_of_many_catalogues_equal_valid_next(hebi11):
    """The training loop's masks over padded arrays of several catalogues at once are each arrangement's own."""
    rng = np.random.default_rng(1)
    sets = [hebi11, registry().module_set("hebi-16-torque")] + [random_kit(rng, f"k{i}") for i in range(4)]
    prefixes = [random_prefix(sets[i % len(sets)], rng) for i in range(300)]
    kits = [KitArrays.of(a.module_set, 0.025, 0.1, 48) for a in prefixes]
    stacked = KitArrays(**{f: np.stack([getattr(k, f) for k in kits]) for f in KitArrays.__dataclass_fields__})
    seqs = np.full((len(prefixes), 16), -1)
    for k, a in enumerate(prefixes):
        seqs[k, :len(a)] = a.indices
    got = masks(stacked, seqs, np.array([len(a) for a in prefixes]))
    for k, a in enumerate(prefixes):
        n = len(a.module_set)
        assert np.array_equal(got[k, :n], a.valid_next()), str(a)
        assert not got[k, n:].any()


def test_module_features_say_what_the_module_is(hebi11):
    x5 = module_features(hebi11["X5-9"])
    assert x5.shape == (FEATURES,)
    assert x5[1] == 1 and x5[[0, 2, 3, 4]].sum() == 0                 # kind: actuator
    assert x5[5:8] == pytest.approx([0, 0, 0.03105])                  # output 31 mm up the joint axis
    assert x5[8:11] == pytest.approx([0, 0, 1]) and x5[11:14] == pytest.approx([1, 0, 0])
    assert x5[14:16] == pytest.approx([-1, 1])                        # joint range [-pi, pi]
    assert x5[16] == pytest.approx(math.log10(13.0))                  # 13 Nm peak
    assert x5[17] == pytest.approx(0.36)                              # kg
    link = module_features(hebi11["link-0.50-twist"])
    assert link[2] == 1 and link[5] == pytest.approx(0.5)             # a link, output 0.5 m along x
    assert link[8:11] == pytest.approx([0, -1, 0], abs=1e-12)          # twist pi/2 about x turns z to -y


def _permuted(ms, order, rename=False):
    modules = [ms.modules[i] for i in order]
    if rename:
        import dataclasses
        modules = [dataclasses.replace(m, name=f"part{k}") for k, m in enumerate(modules)]
    return ModuleSet(ms.name + "-perm", modules, ms.n_max, checks=ms.checks)


@pytest.mark.parametrize("form", FORMS)
@pytest.mark.parametrize("set_name", ["hebi-11", "hebi-16-torque"])
def test_universal_scores_are_invariant_to_permuting_and_renaming_modules(set_name, form):
    ms = registry().module_set(set_name)
    rng = np.random.default_rng(5)
    order = rng.permutation(len(ms))
    other = _permuted(ms, order, rename=True)
    position = {int(old): new for new, old in enumerate(order)}
    h1, h2 = universal_heuristic(ms, seed=3, form=form), universal_heuristic(other, seed=3, form=form)
    for _ in range(40):
        a = random_prefix(ms, rng)
        b = Arrangement(other, tuple(position[i] for i in a.indices))
        q1, q2 = h1.q_values(a, TASK), h2.q_values(b, TASK)
        np.testing.assert_allclose(q1, q2[:, [position[i] for i in range(len(ms))]], rtol=1e-5, atol=1e-5)
        s1 = h1.score(a, a.children(), TASK)
        s2 = dict(zip((c.indices[-1] for c in b.children()), h2.score(b, b.children(), TASK)))
        np.testing.assert_allclose(s1, [s2[position[c.indices[-1]]] for c in a.children()], rtol=1e-5, atol=1e-5)


def test_universal_network_takes_a_kit_of_unseen_kind_counts():
    """2 actuator types and 9 links (plus a catalogue wider than any random kit: 8 actuators, 14 links)."""
    from modsyn import hebi
    for n_act, n_links in ((2, 9), (8, 14)):
        mods = [hebi.base("b", (0, 0, 0))]
        mods += [Module(f"a{i}", "actuator", (hebi.MOUNT, hebi.LINK_END), hebi.FLANGE, mass=0.3 + 0.1 * i,
                        joint=Joint(peak_torque=5.0 + i)) for i in range(n_act)]
        mods += [hebi.x5_link(f"l{i}", 0.1 + 0.05 * i, (i % 2) * math.pi / 2) for i in range(n_links)]
        ms = ModuleSet(f"kit-{n_act}-{n_links}", mods + [hebi.tool()])
        h = DQNHeuristic()  # the default for a catalogue without weights of its own: the shipped universal network
        assert h.weights_for(ms) == weights_path("universal")
        rng = np.random.default_rng(6)
        for _ in range(30):
            a = random_prefix(ms, rng)
            q = h.q_values(a, TASK)
            assert q.shape == (2, len(ms))
            assert np.all(np.isneginf(q[:, ~a.valid_next()])) and np.all(np.isfinite(q[:, a.valid_next()]))


@pytest.mark.parametrize("form", FORMS)
def test_search_scores_equal_the_training_forward_pass(form):
    """The search scores one arrangement at all of a task's targets with the catalogue's part and the shared inputs
    of the first layer computed once; training feeds every row in full. Same Q-values."""
    rng = np.random.default_rng(6)
    ms = random_kit(rng, "k")
    h = universal_heuristic(ms, 3, form)
    task = random_task(rng, 5, 6)
    loaded = h.network(ms, task)
    local = task.in_base_frame()
    kit = KitArrays.of(ms, 0.0, 0.0)
    grid = torch.from_numpy(np.array(encoding_of(local, kind="overlap")))[None].expand(5, -1, -1, -1, -1)
    for _ in range(6):
        a = random_prefix(ms, rng)
        seq = np.zeros((16, kit.features.shape[1]), dtype=np.float32)
        seq[:len(a)] = loaded.module_features[list(a.indices)]
        geo = None
        if any(loaded.form):
            geo = torch.from_numpy(geometry(np.repeat(seq[None], 5, 0), [len(a)] * 5,
                                            [a.indices[-1] if len(a) else 0] * 5, local.target_array,
                                            loaded.tables, *loaded.form, task.payload))
        with torch.no_grad():
            full = loaded.net(torch.from_numpy(seq)[None].expand(5, -1, -1),
                              torch.from_numpy(kit.features)[None].expand(5, -1, -1),
                              torch.from_numpy(kit.valid)[None].expand(5, -1), torch.ones(5) * float(kit.torque),
                              torch.from_numpy(local.target_array.astype(np.float32)), grid, geo,
                              torch.from_numpy(np.array(clearance(local))) if loaded.net.clearance else None).numpy()
        np.testing.assert_allclose(loaded.q_values(a, task, mask=False), full, rtol=1e-5, atol=1e-5)


@pytest.mark.parametrize("form", FORMS)
def test_rollouts_of_many_kits_build_valid_complete_robots(form):
    rng = np.random.default_rng(2)
    torch.manual_seed(2)
    net = build_universal(**FORMS[form])
    cfg = dqn_train.Config(boxes_share=0.5)
    sets = [random_kit(rng, f"k{i}") for i in range(8)]
    store = env.KitStore(16, 48)
    kits = [KitArrays.of(ms, 0.025, 0.1, 48) for ms in sets]
    slots = [store.add(kit) for kit in kits]
    which = rng.integers(0, len(sets), 48)
    tables = np.stack([completion_tables(ms, 48) for ms in sets])[which]
    tasks = [env.episode_task(rng, 10, cfg) for _ in which]
    for temperature in (1.0, 0.0):
        for k, seq in zip(which, env.rollout(net, store.gather([slots[k] for k in which]), tasks, 16, temperature,
                                             rng, torch, tables=tables)):
            assert Arrangement(sets[k], seq).complete  # the constructor refuses any invalid connection


@pytest.mark.parametrize("workcells", [0.0, 0.5])
def test_hindsight_and_fk_targets_are_really_reached(hebi11, workcells):
    """Relabelled targets: the robot reaches them collision-free (exact check) and the evaluator confirms it, in
    protocol scenes, random boxes and workcell scenes alike."""
    rng = np.random.default_rng(3)
    cfg = dqn_train.Config(boxes_share=0.5 - workcells / 2)
    reg = registry()
    pool = env.WorkcellPool(6, n_targets=4) if workcells else None
    if pool:
        pool.refresh(rng, [hebi11], 6)
        assert len(pool.tasks) == 6
    robots = [Robot(random_arrangement(hebi11, rng, int(rng.integers(2, 6)))) for _ in range(12)]
    tasks = [env.episode_task(rng, 6, cfg, pool, workcells) for _ in robots]
    evaluations = EvaluatorStack([reg.evaluator("casadi-ik")]).evaluate_many(list(zip(robots, tasks)))
    relabelled = []
    for robot, task, ev in zip(robots, tasks, evaluations):
        for t in env.hindsight_tasks(robot, task, ev.feasible, ev.targets[0].joint_angles, rng, cfg, 6,
                                     torque=False, pool=pool, workcell_share=workcells):
            relabelled.append((robot, t))
    assert len(relabelled) >= 12
    checker = EvaluatorStack([reg.evaluator("casadi-ik", seed=99, restarts=32)])
    reached = 0
    for robot, t in relabelled:
        assert not any(b.contains(t.targets[0].position) for b in t.obstacles)
        reached += checker.evaluate(robot, t).feasible
    assert reached / len(relabelled) >= 0.95, f"{reached}/{len(relabelled)}"


def test_hindsight_respects_torque_limits():
    ms = registry().module_set("hebi-16-torque")
    rng = np.random.default_rng(4)
    robot = Robot(Arrangement.parse(ms, "base-side > X5-9 > link-0.50 > X5-9 > link-0.50 > X5-9 > link-0.50 > tool"))
    probe = Task((Target([1, 0, 0], [0, 0, 1]),))
    qs = [rng.uniform(-np.pi, np.pi, 3) for _ in range(200)]
    kept = env.reached_pose_targets(robot, probe, qs, torque=True)
    assert 0 < len(kept) < len(qs)  # a long X5 arm is overloaded in many poses, not in all
    for _, q in kept:
        assert np.all(np.abs(robot.gravity_torques(q)) <= 13.0)


# -- files ----------------------------------------------------------------------------------------------------------
class Exploit:
    def __reduce__(self):
        return (open, ("/tmp/modsyn-pwned", "w"))


def test_a_crafted_pickle_never_runs(tmp_path, hebi11):
    import os
    marker = "/tmp/modsyn-pwned"
    if os.path.exists(marker):
        os.remove(marker)
    bad = tmp_path / "weights.pt"
    bad.write_bytes(pickle.dumps({"state_dict": Exploit()}))
    bad.with_suffix(".json").write_text(json.dumps({"config": UNIVERSAL_CONFIG}))
    with pytest.raises(ValueError, match="weights.pt: not a modsyn checkpoint"):
        load_network(bad)
    h = DQNHeuristic(weights=str(bad))
    with pytest.raises(ValueError, match="not a modsyn checkpoint"):
        h.prepare(hebi11, TASK)
    assert not os.path.exists(marker)
    # and through the command line, as a user passing someone's "trained weights" would
    out = subprocess.run([sys.executable, "-m", "modsyn.cli", "search", "examples/shelf-pick.json", "--time-limit",
                          "2", "--heuristic", "dqn", "--heuristic-option", f"weights={bad}", "--no-pictures",
                          "--out", str(tmp_path / "out")], capture_output=True, text=True)
    assert out.returncode == 2 and "not a modsyn checkpoint" in out.stderr
    assert not os.path.exists(marker)


def test_a_file_that_is_not_a_checkpoint_is_refused_by_name(tmp_path):
    p = tmp_path / "x.pt"
    p.write_bytes(b"\x00garbage")
    with pytest.raises(ValueError, match="x.pt: not a modsyn checkpoint"):
        load_checkpoint(p)
    save_checkpoint(tmp_path / "y.pt", {"state_dict": build_universal().state_dict()}, UNIVERSAL_CONFIG)
    net, record = load_network(tmp_path / "y.pt")
    assert record["config"]["architecture"] == "universal"
    (tmp_path / "y.json").write_text("[1, 2]")
    with pytest.raises(ValueError, match="y.json"):
        load_checkpoint(tmp_path / "y.pt")


# -- training -------------------------------------------------------------------------------------------------------
SMALL = ["--option", "episodes_per_batch=32", "--option", "kits_per_batch=2", "--option", "buffer_episodes=4000",
         "--option", "validate_every=100000", "--option", "validation_count=1", "--option",
         "validation_evaluations=2"]


def test_resume_after_kill_reaches_the_same_episode_count_and_logs_each_batch_once(tmp_path):
    out = tmp_path / "run"
    args = [sys.executable, "-m", "modsyn.cli", "train", "--episodes", "640", "--out", str(out),
            "--option", "checkpoint_every=96", *SMALL]
    proc = subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 300
    while not (out / "last.pt").exists() and time.monotonic() < deadline and proc.poll() is None:
        time.sleep(0.2)
    assert (out / "last.pt").exists()
    time.sleep(1.0)  # let it log past the checkpoint, so the resumed log must drop those rows
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    killed_at = load_checkpoint(out / "last.pt")[1]["stats"]["episodes"]
    assert 0 < killed_at < 640
    done = subprocess.run(args + ["--resume"], capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]
    summary = json.loads((out / "training.json").read_text())
    assert summary["episodes"] == 640  # what an uninterrupted run reaches (640 is a whole number of batches)
    episodes = [int(r.split(",")[0]) for r in (out / "log.csv").read_text().splitlines()[1:]]
    assert episodes == list(range(32, 641, 32))  # every batch once, in order
    net, record = load_network(out / "best.pt")
    assert record["config"]["architecture"] == "universal"
    assert record["config"]["curriculum_episodes"] == 20_000  # from scratch: the paper's curriculum


PIPELINE = dict(episodes_per_batch=32, kits_per_batch=2, buffer_episodes=4000, validate_every=96,
                checkpoint_every=64, validation_count=1, validation_evaluations=2, search_every=3,
                search_evaluations=4, kinematics=True, reach=True)


def _training_record(out):
    """log.csv without its clock columns, and the stored replay buffer"""
    rows = [r.split(",") for r in (out / "log.csv").read_text().splitlines()]
    with np.load(out / "buffer.npz") as d:
        return [r[:1] + r[3:] for r in rows], {k: d[k].copy() for k in d.files}


def test_evaluation_collected_late_trains_what_evaluation_at_once_trains_and_none_is_open_at_a_checkpoint(
        tmp_path, monkeypatch):
    """The loop learns from one batch while the next is evaluated (`submit`, collected by `absorb`) and that batch's
    geometry inputs are computed (`submit_geometry`, collected when it is stored): an evaluator that does the work
    only when collected must give the same training as one that does it when asked, every batch collected once and in
    order, and no batch open when validating or checkpointing."""
    eager = tmp_path / "eager"
    dqn_train.train(None, eager, episodes=320, progress=False, **PIPELINE)

    events, reached = [], {}

    class Late(dqn_train.LocalEvaluator):
        def submit(self, triples):
            n = sum(e == "submit" for e, _ in events)
            events.append(("submit", n))

            def collect():
                events.append(("collect", n))
                reached[n] = self(triples)
                return reached[n]
            return collect

        def submit_geometry(self, *args):
            n = sum(e == "geometry" for e, _ in events)
            events.append(("geometry", n))

            def collect():
                events.append(("stored", n))
                return env.episode_geometry(*args)
            return collect

    def open_batches():
        return sum(e in ("submit", "geometry") for e, _ in events) - sum(e in ("collect", "stored") for e, _ in events)

    from modsyn_plugins.dqn import network
    save, runs = network.save_checkpoint, dqn_train.validation_runs
    monkeypatch.setattr(network, "save_checkpoint", lambda *a, **k: (events.append(("save", open_batches())),
                                                                     save(*a, **k))[1])
    monkeypatch.setattr(dqn_train, "validation_runs", lambda *a, **k: (events.append(("validate", open_batches())),
                                                                       runs(*a, **k))[1])
    monkeypatch.setattr(dqn_train, "LocalEvaluator", Late)
    late = tmp_path / "late"
    dqn_train.train(None, late, episodes=320, progress=False, **PIPELINE)

    log_eager, buffer_eager = _training_record(eager)
    log_late, buffer_late = _training_record(late)
    assert log_late == log_eager and len(log_late) == 1 + 320 // 32
    assert buffer_late.keys() == buffer_eager.keys()
    for k in buffer_eager:
        np.testing.assert_array_equal(buffer_late[k], buffer_eager[k], err_msg=k)
    rates = [float(r[log_late[0].index("reach_rate")]) for r in log_late[1:]]
    assert rates == [round(sum(f for f, _ in reached[n]) / 32, 3) for n in range(10)]  # each batch its own robots'
    submitted = [n for e, n in events if e == "submit"]
    assert submitted == list(range(10)) and [n for e, n in events if e == "collect"] == submitted
    assert [n for e, n in events if e == "geometry"] == [n for e, n in events if e == "stored"] == submitted
    opened = [n for e, n in events if e in ("save", "validate")]
    assert len(opened) >= 320 // 64 + 320 // 96 and set(opened) == {0}
    # somewhere batch n's geometry was asked for, then batch n + 1 acted, and batch n stored only after that (the
    # learning steps on the buffer without n run between them)
    trail = [(e, n) for e, n in events if e in ("geometry", "submit", "stored")]
    assert any(trail[i:i + 3] == [("geometry", n), ("submit", n + 1), ("stored", n)]
               for i, (_, n) in enumerate(trail))


def test_training_on_a_local_ray_cluster_trains_what_one_process_trains(tmp_path):
    """`--ray local` spreads the rollout evaluations over Ray workers while the trainer learns; IK restarts are seeded
    by robot, so the training must be the one of a single process, batch for batch."""
    pytest.importorskip("ray")
    records = []
    for name, extra in (("one", []), ("ray", ["--ray", "local"])):
        out = tmp_path / name
        args = [sys.executable, "-m", "modsyn.cli", "train", "--episodes", "192", "--out", str(out), *extra]
        for k, v in PIPELINE.items():
            args += ["--option", f"{k}={str(v).lower() if isinstance(v, bool) else v}"]
        done = subprocess.run(args, capture_output=True, text=True, timeout=600)
        assert done.returncode == 0, done.stderr[-2000:]
        records.append(_training_record(out))
    (log_one, buffer_one), (log_ray, buffer_ray) = records
    assert log_ray == log_one and len(log_one) == 1 + 192 // 32
    for k in buffer_one:
        np.testing.assert_array_equal(buffer_ray[k], buffer_one[k], err_msg=k)


@pytest.mark.parametrize("statics", [False, True])
def test_a_network_with_reach_inputs_trains_resumes_and_stores_each_states_geometry(tmp_path, statics):
    """kinematics=true, reach=true: the replay keeps each stored state's geometry inputs, a resumed run reads them
    back, and they are the inputs `reach.geometry` gives that state (so the search later shows the network what it
    was trained on)."""
    from modsyn_plugins.dqn import reach
    small = dict(episodes_per_batch=32, kits_per_batch=2, buffer_episodes=4000, validate_every=100000,
                 validation_count=1, validation_evaluations=2, kinematics=True, reach=True, statics=statics)
    out = tmp_path / "run"
    dqn_train.train(None, out, episodes=64, progress=False, **small)
    summary = dqn_train.train(None, out, episodes=128, resume=True, progress=False, **small)
    assert summary["episodes"] == 128
    net, record = load_network(out / "best.pt")
    assert net.reach and net.kinematics and record["config"]["reach"]
    assert net.statics == statics == record["config"]["statics"]
    assert record["dives"] is False  # validated under Algorithm 1 (the default), so its file asks for no dives
    with np.load(out / "buffer.npz") as d:
        store = env.KitStore(len(d["kit_valid"]), d["kit_valid"].shape[1])
        store.load(d)
        none = np.zeros((reach.LENGTHS, store.size, 3), dtype=np.float32)  # the kits' own tables are not stored
        for e in range(0, len(d["lengths"]), 17):
            kit = store.gather([d["kits"][e]])
            seqs = d["seqs"][e:e + 1].astype(np.int64)
            for t in range(int(d["lengths"][e]) + 1):
                want = reach.geometry(env.sequence_features(kit, seqs, np.array([t]), 16), np.array([t]),
                                      np.array([seqs[0, max(t - 1, 0)]]), d["targets"][e:e + 1], none, True, True,
                                      statics)[0]
                got = d["geometry"][e, t]
                assert got.shape == want.shape == (reach.geometry_width(True, True, statics),)
                # the chain summary, then the errors and joints (the loads of the modules so far): no table needed
                k = reach.KINEMATIC
                same = list(range(k)) + [k, k + 1, k + 5] + ([k + 6] if statics else [])
                np.testing.assert_allclose(got[same], want[same], rtol=1e-5, atol=1e-5)
                assert got[k + 3] == pytest.approx(got[k] - got[k + 2], abs=1e-5)


def test_clearance_is_each_targets_free_length_along_each_direction():
    """Hand-derived: a target 0.05 m under a board is free for 0.05 m straight up (to one step), for 0.05 sqrt 2 along
    the two upward diagonals in the board's plane of symmetry ... and all the way (1) where the rays miss the board; a
    target inside an obstacle is free nowhere (0); a target 0.1 m beside a sphere is blocked toward it only."""
    from modsyn.occupancy import CLEARANCE_DIRECTIONS, CLEARANCE_RANGE, CLEARANCE_STEP
    from modsyn.obstacles import Sphere
    board = Box([0.0, 0.0, 0.35], [2.0, 2.0, 0.02])  # bottom face at z = 0.34
    task = Task((Target([0.0, 0.0, 0.29], [0, 0, 1]), Target([0.0, 0.0, 0.35], [0, 0, 1]),
                 Target([0.0, 0.0, -0.5], [0, 0, 1])), boxes=(board,))
    free = clearance(task) * CLEARANCE_RANGE
    assert free.shape == (3, 26)
    d = CLEARANCE_DIRECTIONS
    for k in range(26):
        want = 0.05 / d[k, 2] if d[k, 2] > 0 and 0.05 / d[k, 2] <= CLEARANCE_RANGE else CLEARANCE_RANGE
        assert want - CLEARANCE_STEP - 1e-6 <= free[0, k] <= want + 1e-6, (d[k], free[0, k], want)  # float32
    assert np.all(free[1] == 0.0)  # inside the board
    assert np.all(free[2] == CLEARANCE_RANGE)  # 0.84 m below it
    ball = Task((Target([0.3, 0.0, 0.0], [0, 0, 1]),), spheres=(Sphere([0.0, 0.0, 0.0], 0.2),))
    free = clearance(ball)[0] * CLEARANCE_RANGE
    toward = int(np.argmin(d[:, 0]))  # -x
    assert 0.1 - CLEARANCE_STEP - 1e-6 <= free[toward] <= 0.1 + 1e-6
    assert np.all(free[d[:, 0] >= 0] == CLEARANCE_RANGE)  # away from the ball and across it


def test_a_network_gains_clearance_inputs_without_changing_a_score_and_trains_with_them(tmp_path, hebi11):
    """`with_clearance` adds the inputs at weight 0: same Q-values as before, on any arrangement; a warm start with
    clearance=true trains them, and its replay keeps each episode's clearance as `occupancy.clearance` gives it."""
    from modsyn_plugins.dqn.network import save_checkpoint, with_clearance
    rng = np.random.default_rng(4)
    torch.manual_seed(4)
    plain = build_universal(**FORMS["statics"]).eval()
    wide = with_clearance(plain).eval()
    config = dqn_train.network_config(dqn_train.Config(**FORMS["statics"]))
    before = DQNHeuristic.with_network(plain, config)
    after = DQNHeuristic.with_network(wide, {**config, "clearance": True})
    task = random_task(rng, 4, 8)
    for _ in range(5):
        a = random_prefix(hebi11, rng)
        np.testing.assert_allclose(after.q_values(a, task), before.q_values(a, task), rtol=1e-6, atol=1e-6)
    save_checkpoint(tmp_path / "plain.pt", {"state_dict": plain.state_dict()}, config)
    out = tmp_path / "run"
    small = dict(episodes_per_batch=32, kits_per_batch=2, buffer_episodes=4000, validate_every=100000,
                 validation_count=1, validation_evaluations=2, batch_size=32)
    dqn_train.train(None, out, episodes=96, progress=False, init=str(tmp_path / "plain.pt"), clearance=True, **small)
    net, record = load_network(out / "last.pt")
    assert net.clearance and record["config"]["clearance"] is True
    w = net.state_dict()["trunk.0.weight"]
    assert w.shape[1] == plain.state_dict()["trunk.0.weight"].shape[1] + 26
    assert torch.any(w[:, -26:] != 0)  # trained
    with np.load(out / "buffer.npz") as d:
        assert d["clearance"].shape == (len(d["lengths"]), 26)
        assert np.all((d["clearance"] >= 0) & (d["clearance"] <= 1)) and np.any(d["clearance"] < 1)
    with pytest.raises(ValueError, match="clearance=true is the network's form"):
        dqn_train.train(None, tmp_path / "other", episodes=32, progress=False, init=str(out / "last.pt"),
                        clearance=False, **small)


def test_near_surface_targets_lie_just_outside_an_obstacles_face():
    """near_surface=1: every training scene with an obstacle gets its target NEAR_SURFACE outside one of its boxes
    (distance to the nearest box, computed here by clamping), never inside one, in the targets' workspace."""
    cfg = dqn_train.Config(near_surface=1.0)
    rng = np.random.default_rng(3)
    moved = 0
    for _ in range(200):
        task = env.episode_task(rng, 10, cfg)
        boxes = [o for o in task.obstacles if o.kind == "box"]
        if not boxes:
            continue
        p = task.targets[0].position
        gaps = []
        for b in boxes:
            local = np.asarray(b.rotation).T @ (p - np.asarray(b.center))
            gaps.append(np.linalg.norm(local - np.clip(local, -np.asarray(b.size) / 2, np.asarray(b.size) / 2)))
        assert min(gaps) > 0 and np.all(np.abs(p) <= 1.0)
        moved += min(gaps) <= env.NEAR_SURFACE[1] + 1e-9
    assert moved >= 150  # nearly every scene has an obstacle; a few draws may all fail


def test_resume_refuses_a_crafted_checkpoint(tmp_path):
    import os
    marker = "/tmp/modsyn-pwned"
    if os.path.exists(marker):
        os.remove(marker)
    out = tmp_path / "run"
    out.mkdir()
    (out / "last.pt").write_bytes(pickle.dumps({"state_dict": Exploit()}))
    (out / "last.json").write_text(json.dumps({"config": UNIVERSAL_CONFIG, "stats": {}}))
    res = subprocess.run([sys.executable, "-m", "modsyn.cli", "train", "--episodes", "64", "--resume", "--out",
                          str(out), *SMALL], capture_output=True, text=True, timeout=300)
    assert res.returncode == 2 and "last.pt: not a modsyn checkpoint" in res.stderr
    assert not os.path.exists(marker)


def test_training_for_one_catalogue_beats_the_untrained_network(tmp_path):
    """A short fixed-catalogue run (10,000 episodes, about two minutes here) lifts graph search on the protocol's
    validation sets (10 targets, up to 10 voxels, 20 evaluations each) from none solved to some, in the checkpoint
    validation keeps. Validated every 2,500 episodes: this early, what one checkpoint solves swings between machines,
    whose floating point differs (on one AMD EPYC VM: all 6 at 10,048 episodes; on another: 3 at 5,056, none at
    7,552 and 10,048)."""
    ms = registry().module_set("hebi-11")
    summary = dqn_train.train(ms, tmp_path / "run", episodes=10_000, progress=False, validate_every=2_500)
    untrained = summary["validations"][0]
    assert untrained["episodes"] == 0
    best = summary["best_validation"]
    assert best["found"] > untrained["found"], summary["validations"]
    net, record = load_network(tmp_path / "run" / "best.pt")  # the kept checkpoint is the one validation chose
    assert record["stats"]["best_validation"]["episodes"] == best["episodes"]
    kept = None
    for v in summary["validations"]:  # ... by the rule, from each validation's per-set results
        done = [e for e in v["per_set"] if e is not None]
        assert len(v["per_set"]) == v["of"] == 6 and len(done) == v["found"]
        assert v["evaluations_to_first"] == (pytest.approx(np.mean(done)) if done else None)
        kept = v if dqn_train.replaces(v, kept, 0.2) else kept
    assert kept["episodes"] == best["episodes"]


def test_a_checkpoint_replaces_the_kept_one_only_on_evidence():
    """A validated checkpoint replaces the kept one when it is better on the whole and on enough of the sets where
    the two differ (one-sided sign test); a lead carried by one or two sets is not enough."""
    assert dqn_train.sign_test(3, 0) == 1 / 8
    assert dqn_train.sign_test(4, 1) == (5 + 1) / 32
    assert dqn_train.sign_test(0, 0) == 1.0

    def rec(per_set):
        done = [e for e in per_set if e is not None]
        return {"found": len(done), "evaluations_to_first": float(np.mean(done)) if done else None,
                "per_set": per_set}
    start = rec([1] * 11 + [2])
    assert not dqn_train.replaces(rec([1] * 12), start, 0.2)  # 1.00 against 1.08: one set, by one evaluation
    assert dqn_train.replaces(rec([1] * 12), start, 1.0)  # alpha 1: the averages alone
    assert not dqn_train.replaces(rec([1] * 10 + [None, 2]), rec([1] * 10 + [9, 2]), 0.2)  # one more set solved
    lead = rec([1] * 8 + [2, 3, 3, 2])
    assert dqn_train.replaces(rec([1] * 12), lead, 0.2)  # better on four sets, worse on none: p = 1/16
    assert not dqn_train.replaces(rec([1] * 12), lead, 0.05)
    assert not dqn_train.replaces(rec([2] * 3 + [1] * 9), rec([1] * 11 + [20]), 0.2)  # one set carries it
    assert not dqn_train.replaces(rec([1] * 12), rec([1] * 12), 1.0)  # equal: the earlier one stays
    assert dqn_train.replaces(rec([1] * 6), None, 0.2)
    old = {"found": 12, "evaluations_to_first": 1.08}  # a record from before per-set results: the averages alone
    assert dqn_train.replaces(rec([1] * 12), old, 0.2)
    with pytest.raises(ValueError, match="selection_alpha"):
        dqn_train.train("hebi-11", "unused", episodes=1, progress=False, selection_alpha=0.0)


def test_a_kit_share_out_of_range_is_refused_by_its_training_option_name(tmp_path):
    """The random kits' shares are refused before training starts, named as the user gave them."""
    for share in ("kit_torque_share", "kit_pedestals", "kit_broad", "kit_hebi_share"):
        for bad in (1.5, -0.1):
            with pytest.raises(ValueError, match=f"training option {share}: must be (within|>= 0)"):
                dqn_train.train(None, tmp_path / share, episodes=1, progress=False, **{share: bad})
    assert not (tmp_path / "kit_hebi_share" / "last.pt").exists()


def test_rehearsal_mixes_random_kits_into_a_one_catalogue_run_and_learning_starts_holds_back_the_steps(
        tmp_path, hebi11, monkeypatch):
    """rehearsal=0.5, 4 kits a batch: each batch draws 2 random kits beside the catalogue, the robots evaluated come
    from both, and validation stays on the catalogue; rehearsal 0 draws none (the one-catalogue run as before).
    learning_starts: no gradient step before that many episodes were stored, and steps after them."""
    drawn, evaluated = [], []
    real = dqn_train.random_kit
    monkeypatch.setattr(dqn_train, "random_kit", lambda rng, name, **kw: (drawn.append(name), real(rng, name, **kw))[1])

    class Spy(dqn_train.LocalEvaluator):
        def __call__(self, triples):
            evaluated.extend(a.module_set.name for a, _, _ in triples)
            return super().__call__(triples)
    monkeypatch.setattr(dqn_train, "LocalEvaluator", Spy)
    validated = []
    runs = dqn_train.validation_runs
    monkeypatch.setattr(dqn_train, "validation_runs",
                        lambda h, pairs, *a, **k: (validated.extend(ms.name for ms, _ in pairs), runs(h, pairs, *a, **k))[1])
    small = dict(episodes_per_batch=32, kits_per_batch=4, buffer_episodes=2000, validate_every=100_000,
                 validation_evaluations=2, validation_pairs=[(hebi11, TASK)], random_robots_start=1.0,
                 random_robots_end=1.0, batch_size=16)  # every episode a complete robot, a sample fits at once
    init = str(tmp_path / "start" / "last.pt")  # a universal network
    dqn_train.train(None, tmp_path / "start", episodes=32, progress=False, **{**small, "kits_per_batch": 1})

    drawn.clear(), evaluated.clear()
    dqn_train.train(hebi11, tmp_path / "alone", episodes=64, progress=False, init=init, **small)
    assert drawn == [] and set(evaluated) == {"hebi-11"}

    drawn.clear(), evaluated.clear(), validated.clear()
    summary = dqn_train.train(hebi11, tmp_path / "mixed", episodes=96, progress=False, init=init, rehearsal=0.5,
                              **small)
    assert len(drawn) == 2 * 3 and len(set(drawn)) == 6  # two fresh kits a batch
    assert {"hebi-11"} < set(evaluated) and set(evaluated) <= {"hebi-11", *drawn}
    assert 0.2 < evaluated.count("hebi-11") / len(evaluated) < 0.8
    assert set(validated) == {"hebi-11"}

    held = dqn_train.train(hebi11, tmp_path / "held", episodes=96, progress=False, init=init, learning_starts=64,
                           **small)
    steps = dqn_train.Config.gradient_steps_per_batch
    # a batch is stored after the steps taken while the next one is evaluated: the first batch's steps find an
    # empty buffer, the second's 32 episodes, the third's 64
    assert summary["gradient_steps"] == 2 * steps
    assert held["gradient_steps"] == 1 * steps
    assert dqn_train.train(hebi11, tmp_path / "never", episodes=96, progress=False, init=init,
                           learning_starts=10**6, **small)["gradient_steps"] == 0

    with pytest.raises(ValueError, match="training option rehearsal: mixes random kits into a one-catalogue run"):
        dqn_train.train(None, tmp_path / "no-set", episodes=1, progress=False, rehearsal=0.5)
    for bad in (1.0, 1.5):
        with pytest.raises(ValueError, match="training option rehearsal: must be within"):
            dqn_train.train(hebi11, tmp_path / "bad", episodes=1, progress=False, rehearsal=bad)
    with pytest.raises(ValueError, match="a one-hot network cannot rehearse"):
        dqn_train.train(hebi11, tmp_path / "one-hot", episodes=1, progress=False, init="hebi-11", rehearsal=0.5)


def test_the_widened_paper_network_scores_protocol_tasks_as_before_and_sees_a_thin_board(hebi11):
    """Widening the shipped one-hot network to the overlap encoding keeps every Q-value on protocol tasks (their
    voxels are the network grid's), and a 2 cm board that misses every voxel centre, invisible to the paper's input,
    changes the widened network's scores and gives it a gradient, so fine-tuning can learn what it means."""
    net, record = load_network(weights_path("hebi-11"))
    assert record["config"]["obstacles"] == "centres"
    old = DQNHeuristic.with_network(net, record["config"])
    new = DQNHeuristic.with_network(widen_to_overlap(net).eval(), {**record["config"], "obstacles": "overlap"})
    rng = np.random.default_rng(3)
    for _ in range(8):
        task, a = random_task(rng, 5, 10), random_prefix(hebi11, rng)
        assert task.grid.occupied
        np.testing.assert_allclose(new.q_values(a, task), old.q_values(a, task), rtol=0, atol=1e-6)
    free = Task(TASK.targets)
    board = Task(TASK.targets, Grid(), (Box([0.0, 0.0, 0.31], [1.2, 1.2, 0.02]),))  # voxel centres: z = 0.25, 0.5
    a = Arrangement(hebi11)
    np.testing.assert_array_equal(old.q_values(a, board), old.q_values(a, free))  # the paper's input misses it
    valid = a.valid_next()  # masked columns are -inf in both: compare the valid ones only
    assert np.abs(new.q_values(a, board)[:, valid] - new.q_values(a, free)[:, valid]).max() > 1e-3
    wide = widen_to_overlap(net)
    grid = torch.from_numpy(np.array(encoding_of(board.in_base_frame())))[None]
    one_hot = torch.from_numpy(np.array(a.one_hot))[None]
    target = torch.from_numpy(board.in_base_frame().target_array[:1].astype(np.float32))
    wide(one_hot, target, grid)[0, torch.from_numpy(a.valid_next())].sum().backward()
    assert wide.conv[0].weight.grad.abs().amax(dim=(0, 2, 3, 4)).min() > 0  # both channels learn from it


def test_fine_tuning_the_paper_network_keeps_its_form_and_its_catalogue(tmp_path, hebi11):
    out = tmp_path / "run"
    dqn_train.train(hebi11, out, episodes=128, progress=False, init="hebi-11", episodes_per_batch=32,
                    workcell_share=0.5, workcell_pool=4, validation_pairs=[(hebi11, TASK)], validation_evaluations=2)
    net, record = load_network(out / "last.pt")
    assert (net.architecture, record["config"]["obstacles"]) == ("one-hot", "overlap")
    # a trained network starts at full cost scale: no curriculum unless asked for
    assert record["config"]["curriculum_episodes"] == 0
    rows = (out / "log.csv").read_text().splitlines()
    scale = rows[0].split(",").index("scale")
    assert [r.split(",")[scale] for r in rows[1:]] == ["1.000"] * 4
    assert record["config"]["modules"] == list(hebi11.names)
    start = widen_to_overlap(load_network(weights_path("hebi-11"))[0]).state_dict()
    assert any(not torch.equal(v, start[k]) for k, v in net.state_dict().items())  # it was trained
    h = registry().heuristic("dqn", weights=str(out / "last.pt"))
    q = h.q_values(Arrangement(hebi11), TASK)
    valid = Arrangement(hebi11).valid_next()
    assert np.all(np.isfinite(q[:, valid])) and np.all(np.isneginf(q[:, ~valid]))
    with pytest.raises(ValueError, match="only on the catalogue it was trained for"):
        dqn_train.train("hebi-16-torque", tmp_path / "other", episodes=32, progress=False, init="hebi-11")
    with pytest.raises(ValueError, match="obstacles=overlap"):
        dqn_train.train(hebi11, tmp_path / "centres", episodes=32, progress=False, init="hebi-11",
                        obstacles="centres")


def test_near_misses_enter_the_buffer_each_robot_at_each_target_with_its_own_verdict(tmp_path, hebi11, monkeypatch):
    """`search_every`: the robots a search with the network evaluates on a task of several targets (as many as the
    search counts) enter the replay buffer after the batch's own episodes, each at each target, labelled by whether
    it reaches that target alone: a fresh evaluator agrees with every label, and pinocchio's FK of its answer puts the
    tool within the task's tolerances wherever the label says reached."""
    calls = []

    def spy(task, ms, *args):
        robots = searched(task, ms, *args)
        calls.append((task, ms, robots))
        return robots
    searched = env.searched_robots
    monkeypatch.setattr(env, "searched_robots", spy)
    out = tmp_path / "run"
    dqn_train.train(hebi11, out, episodes=32, progress=False, init="hebi-11", episodes_per_batch=32,
                    validation_pairs=[(hebi11, TASK)], validation_evaluations=2, search_every=1, search_evaluations=6)
    (task, ms, robots), = calls
    assert ms is hebi11 and len(task.targets) == 10 and 0 < len(robots) <= 6
    assert all(a.complete for a in robots) and len(set(robots)) == len(robots)
    n = len(robots) * len(task.targets)
    assert json.loads((out / "last.json").read_text())["stats"]["near_misses"] == n
    buf = np.load(out / "buffer.npz")
    rows = range(len(buf["lengths"]) - n, len(buf["lengths"]))  # the last rows: the batch's near misses
    fresh = dqn_train.LocalEvaluator(registry(), 0)
    singles = [(a, task.with_targets([t])) for a in robots for t in task.targets]
    verdicts = fresh([(a, single, False) for a, single in singles])
    for row, (a, single), (reached, q) in zip(rows, singles, verdicts):
        assert tuple(buf["seqs"][row, :buf["lengths"][row]]) == a.indices
        np.testing.assert_array_equal(buf["targets"][row], single.target_array[0].astype(np.float32))
        assert buf["reach"][row] == float(reached)
        if reached:
            robot = Robot(a).for_task(single)
            assert single.within(single.targets[0].errors(robot.fk(q)))
    assert 0 < sum(r for r, _ in verdicts) < n  # both kinds of episode

    # the robots are the search's: as many as it counts, for the same search outside training
    h = registry().heuristic("dqn", weights="hebi-11")
    stack = dqn_train.evaluator_stack(registry(), 0, False)
    result = search(TASK, hebi11, registry().searcher("best-first"), stack, h, Budget(None, 5))
    again = searched(TASK, hebi11, registry().searcher("best-first"), dqn_train.evaluator_stack(registry(), 0, False),
                     h, 5)
    assert len(again) == result.evaluations > 0


def test_warm_start_from_the_universal_network_keeps_its_inputs(tmp_path, hebi11):
    """`modsyn train --set X --init universal` with no other option: the run takes the network's input forms (its
    reach and kinematics inputs), its search (dives, how targets combine) and its cost scale, starts from its
    weights, and scores catalogue X; its first checkpoint scores as the network it starts from; an option asking for
    another form is refused by name."""
    shipped, shipped_record = load_network(weights_path("universal"))
    out = tmp_path / "run"
    dqn_train.train(hebi11, out, episodes=64, progress=False, init="universal", episodes_per_batch=32,
                    batch_size=32, validation_pairs=[(hebi11, TASK)], validation_evaluations=2, keep_validated=True)
    net, record = load_network(out / "last.pt")
    for form in ("kinematics", "reach", "statics"):
        assert getattr(net, form) == getattr(shipped, form) == bool(record["config"][form])
    assert record["config"]["curriculum_episodes"] == 0
    for kept in ("combine", "cost_cap"):
        assert record["config"][kept] == shipped_record["config"][kept] is not None
    root = Arrangement(hebi11)
    start = registry().heuristic("dqn", weights=str(out / "validated" / "0.pt"))
    # the universal file is a portfolio: a warm start starts from its first network
    np.testing.assert_array_equal(start.score(root, root.children(), TASK),
                                  registry().heuristic("dqn", weights="universal").score_member(root, root.children(),
                                                                                                TASK, 0))
    # judged under the search the network ships with, and its file asks for that search
    assert shipped_record["dives"] is True
    assert record["config"]["validation_dives"] is True and record["dives"] is True
    assert registry().heuristic("dqn", weights=str(out / "last.pt")).wants_dives(hebi11, TASK)
    start = shipped.state_dict()
    assert any(not torch.equal(v, start[k]) for k, v in net.state_dict().items())  # it was trained
    assert all(v.shape == start[k].shape for k, v in net.state_dict().items())  # ... from those weights' form
    q = registry().heuristic("dqn", weights=str(out / "last.pt")).q_values(Arrangement(hebi11), TASK)
    valid = Arrangement(hebi11).valid_next()
    assert np.all(np.isfinite(q[:, valid])) and np.all(np.isneginf(q[:, ~valid]))
    with pytest.raises(ValueError, match=f"reach={str(shipped.reach).lower()} is the network's form"):
        dqn_train.train(hebi11, tmp_path / "other", episodes=32, progress=False, init="universal",
                        reach=not shipped.reach)


# -- shipped networks -----------------------------------------------------------------------------------------------
SHIPPED = sorted(p.stem for p in WEIGHTS.glob("*.pt"))


def test_the_paper_catalogues_and_any_kit_have_shipped_networks():
    assert {"hebi-11", "hebi-16-torque", "universal"} <= set(SHIPPED)
    kit = random_kit(np.random.default_rng(1), "never-seen")
    assert DQNHeuristic().weights_for(kit) == weights_path("universal")
    assert DQNHeuristic.available_for(kit)  # the universal network scores it
    assert DQNHeuristic.available_for(registry().module_set("hebi-11"))
    longer = ModuleSet(kit.name, kit.modules, 17, "n_max above the universal network's")
    assert not DQNHeuristic.available_for(longer)
    with pytest.raises(ValueError, match="n_max <= 16"):
        DQNHeuristic().prepare(longer, TASK)


def test_a_task_gets_its_catalogues_network_for_its_kind_of_scene(hebi11):
    """Voxel-only tasks get the catalogue's protocol network, tasks with obstacle shapes its workcell network where
    one ships (else the protocol one); `weights=` overrides; the network used is the one named (same Q-values)."""
    from modsyn_plugins.dqn.heuristic import scene_of
    voxels = random_task(np.random.default_rng(0), 3, 5)
    shelf = Task(TASK.targets, Grid(), (Box([0.5, 0.0, 0.3], [0.3, 0.8, 0.02]),))
    assert (scene_of(voxels), scene_of(shelf)) == ("protocol", "workcells")
    h = DQNHeuristic()
    assert h.weights_for(hebi11, voxels) == h.weights_for(hebi11) == weights_path("hebi-11")
    assert h.weights_for(hebi11, shelf) == weights_path("hebi-11-workcells")
    assert DQNHeuristic(weights="hebi-11").weights_for(hebi11, shelf) == weights_path("hebi-11")
    root = Arrangement(hebi11)
    for task, name in ((shelf, "hebi-11-workcells"), (voxels, "hebi-11"), (shelf, "hebi-11-workcells")):
        np.testing.assert_array_equal(h.q_values(root, task), DQNHeuristic(weights=name).q_values(root, task))
    h16 = registry().module_set("hebi-16-torque")
    own = "hebi-16-torque-workcells" if "hebi-16-torque-workcells" in SHIPPED else "hebi-16-torque"
    assert h.weights_for(h16, shelf) == weights_path(own)
    kit = random_kit(np.random.default_rng(1), "never-seen")
    assert h.weights_for(kit, shelf) == weights_path("universal")


def test_shipped_universal_network_repeats_its_recorded_validation(tmp_path):
    """The shipped universal weights are the checkpoints their record says: the search `modsyn search --heuristic dqn`
    runs with them (best-first, dives as the file asks) on the recorded validation kits and sets (regenerated from the
    recorded seed), with the recorded evaluation budget and no time limit, solves at least the recorded sets: the
    portfolio (the file with its `members` and `turns`) those of `portfolio_validation`, its first network alone (the
    same file without them) those of `validation_dives`."""
    import shutil
    reg = registry()
    record = json.loads(weights_path("universal").with_suffix(".json").read_text())
    cfg = record["config"]
    assert record["dives"] is True and record["members"] == ["universal-near-misses"] and record["turns"] == [1, 2]
    shutil.copy(weights_path("universal"), tmp_path / "alone.pt")
    alone = {k: v for k, v in record.items() if k not in ("members", "turns")}
    (tmp_path / "alone.json").write_text(json.dumps(alone))
    tasks = dqn_train.validation_set(cfg["validation_seed"], cfg["validation_count"], cfg["validation_targets"],
                                     cfg["max_obstacles"])
    kits = dqn_train.validation_kits(cfg["validation_seed"], len(tasks))
    for weights, recorded in (("universal", record["portfolio_validation"]),
                              (str(tmp_path / "alone.pt"), record["validation_dives"])):
        h = DQNHeuristic(weights=weights)
        found = 0
        for ms, task in zip(kits, tasks):
            stack = dqn_train.evaluator_stack(reg, cfg["seed"], "torque" in ms.checks)
            result = search(task, ms, reg.searcher("best-first"), stack, h, Budget(None, recorded["evaluations"], True))
            found += result.first_feasible is not None
        assert found >= sum(r["found"] for r in recorded["sets"]) > 0


@pytest.mark.parametrize("set_name", [s for s in SHIPPED if not s.startswith("universal")])
def test_shipped_network_repeats_its_recorded_validation(set_name):
    """The shipped weights are the checkpoint their record says: graph search with them solves the recorded
    validation sets (regenerated from the recorded seed) after the recorded number of evaluations."""
    reg = registry()
    record = json.loads(weights_path(set_name).with_suffix(".json").read_text())
    cfg, best = record["config"], record["best_validation"]
    tasks = dqn_train.validation_set(cfg["validation_seed"], cfg["validation_count"], cfg["validation_targets"],
                                     cfg["max_obstacles"])
    if "validation_workcells" in cfg:  # trained by today's trainer for one catalogue (named in its record), workcells too
        ms = reg.module_set(record["module_set"])
        pairs = [(ms, t) for t in tasks] + dqn_train.validation_workcells(
            cfg["validation_seed"], cfg["validation_workcells"], cfg["validation_targets"], [ms])
        assert len(pairs) == best["of"]
        found, _, _ = dqn_train.validate(DQNHeuristic(weights=set_name), pairs,
                                         lambda m: dqn_train.evaluator_stack(reg, cfg["seed"], "torque" in m.checks),
                                         cfg["validation_evaluations"], None)
        # recorded under a time limit as well; an evaluation budget alone can only find more
        assert found >= best["found"] > 0
        return
    ms = reg.module_set(set_name)
    assert cfg["modules"] == list(ms.names) and cfg["n_max"] == ms.n_max
    # an evaluation budget only: what is found must not depend on this machine's speed; the IK as it was recorded
    pose_checks, retry = record.get("ik_pose_checks", False), record.get("ik_retry_restarts", 0)
    found, evaluations, _ = dqn_train.validate(reg.heuristic("dqn"), [(ms, t) for t in tasks],
                                               lambda _: dqn_train.evaluator_stack(reg, cfg["seed"], cfg["torque"],
                                                                                   pose_checks, retry),
                                               cfg["validation_evaluations"], None)
    assert found == best["found"]
    assert evaluations == pytest.approx(best["evaluations_to_first"], abs=1e-9)


def hebi11_weights(tmp_path, config=None, **fields) -> str:
    """hebi-11's shipped weights as tmp_path/w.pt, their record with `fields` set and `config` merged into its
    configuration: a network file asking for something, or holding a bad value."""
    import shutil
    shutil.copy(weights_path("hebi-11"), tmp_path / "w.pt")
    record = json.loads(weights_path("hebi-11").with_suffix(".json").read_text())
    record["config"].update(config or {})
    record.update(fields)
    (tmp_path / "w.json").write_text(json.dumps(record))
    return str(tmp_path / "w.pt")


def test_targets_combine_by_sum_or_by_the_worst_and_a_network_keeps_its_own(hebi11, tmp_path):
    """score = sum over targets of Q (eq. 11), or N times the worst target's Q (`combine=min`), minus N * cost paid;
    a network whose file records `combine` is searched that way unless the option says otherwise."""
    task = random_task(np.random.default_rng(3), 4, 5)
    parent = Arrangement.from_names(hebi11, ["base-up", "X5-9", "link-0.25"])
    children = parent.children()
    last = [c.indices[-1] for c in children]
    q = DQNHeuristic(weights="hebi-11").q_values(parent, task)
    paid = len(task.targets) * task.cost(parent)
    for combine, expect in (("sum", q.sum(axis=0)), ("min", len(q) * q.min(axis=0))):
        got = DQNHeuristic(weights="hebi-11", combine=combine).score(parent, children, task)
        np.testing.assert_allclose(got, expect[last] - paid, rtol=1e-6)
    assert not np.allclose(q.sum(axis=0)[last], len(q) * q.min(axis=0)[last])  # the two really differ here
    # the same weights with `combine: min` recorded
    w = hebi11_weights(tmp_path, config={"combine": "min"})
    recorded = DQNHeuristic(weights=w).score(parent, children, task)
    np.testing.assert_allclose(recorded, (len(q) * q.min(axis=0))[last] - paid, rtol=1e-6)
    overridden = DQNHeuristic(weights=w, combine="sum").score(parent, children, task)
    np.testing.assert_allclose(overridden, q.sum(axis=0)[last] - paid, rtol=1e-6)
    with pytest.raises(OptionError, match="combine"):
        registry().heuristic("dqn", combine="mean")
    w = hebi11_weights(tmp_path, config={"combine": "mean"})  # a record is data: refused, naming file and field
    with pytest.raises(ValueError, match=r"w\.pt: combine 'mean'"):
        DQNHeuristic(weights=w).score(parent, children, task)
    with pytest.raises(ValueError, match="combine"):
        dqn_train.train(hebi11, tmp_path / "run", episodes=1, progress=False, combine="mean")


def test_a_probe_first_evaluates_the_heuristics_greedy_path_and_a_network_file_can_ask_for_it(hebi11, tmp_path):
    """With `probe`, best-first's first robot is the one reached from the root by always taking the child the
    heuristic scores highest (worked out here from the heuristic's own scores); without it, Algorithm 1's heap order.
    A network's file may ask for the probe (`probe: true`), an explicit option overrides it, a bad value is refused."""
    from modsyn.bounds import Pruner
    task = random_task(np.random.default_rng(11), 6, 4)
    stack = EvaluatorStack([registry().evaluator("casadi-ik")])
    heuristic = DQNHeuristic(weights="hebi-11")
    pruner = Pruner(task, hebi11, stack.names)
    node = Arrangement(hebi11)
    while not node.complete:
        kids = [c for c, *_ in pruner.expand(node)]
        node = kids[int(np.argmax(heuristic.score(node, kids, task)))]  # the first of equals, as the heap's order

    def first_evaluated(h, **options):
        seen = {}
        search(task, hebi11, registry().searcher("best-first", **options), stack, h, Budget(evaluations=1),
               on_progress=lambda ctx: seen.setdefault("ctx", ctx))
        (a,) = seen["ctx"].cache
        return a

    assert first_evaluated(heuristic, probe=True) == node
    assert first_evaluated(heuristic, probe=False) != node  # on this task Algorithm 1 evaluates another robot first
    assert first_evaluated(heuristic) == first_evaluated(heuristic, probe=False)  # hebi-11's file asks for none
    asks = DQNHeuristic(weights=hebi11_weights(tmp_path, probe=True))
    assert asks.wants_probe(hebi11, task) and not heuristic.wants_probe(hebi11, task)
    assert first_evaluated(asks) == node
    assert first_evaluated(asks, probe=False) == first_evaluated(heuristic, probe=False)
    with pytest.raises(ValueError, match=r"w\.pt: probe 'yes'"):
        DQNHeuristic(weights=hebi11_weights(tmp_path, probe="yes")).wants_probe(hebi11, task)


DIVES_TASK = random_task(np.random.default_rng(12), 6, 4)


class GreedyDives:
    """The dives best-first should make, worked out from the heuristic's own scores: `descend` follows the best child
    (the first of equals) to a complete robot and leaves its siblings in `open` as (h, push order, node), as the
    search's heaps hold them; `take` removes the best of some open entries (highest h, first pushed)."""

    def __init__(self, ms, task, heuristic, stack):
        from modsyn.bounds import Pruner
        self.task, self.heuristic, self.pruner, self.open = task, heuristic, Pruner(task, ms, stack.names), []

    def descend(self, node):
        while not node.complete:
            kids = [c for c, *_ in self.pruner.expand(node)]
            h = self.heuristic.score(node, kids, self.task)
            best = int(np.argmax(h))
            self.open.extend((float(v), len(self.open), k) for i, (v, k) in enumerate(zip(h, kids)) if i != best)
            node = kids[best]
        return node

    def take(self, entries):
        start = min(entries, key=lambda e: (-e[0], e[1]))
        self.open.remove(start)
        return start[2]


def evaluated_robots(ms, task, stack, heuristic, evaluations, **options):
    """The robots best-first with these options evaluates, in order, within `evaluations`."""
    seen = {}
    search(task, ms, registry().searcher("best-first", **options), stack, heuristic, Budget(evaluations=evaluations),
           on_progress=lambda ctx: seen.setdefault("ctx", ctx))
    return list(seen["ctx"].cache)


def test_dives_start_each_probe_from_the_best_open_node_and_a_network_file_can_ask_for_them(hebi11, tmp_path):
    """With `dives`, the robots best-first evaluates are the greedy descents (worked out here from the heuristic's
    own scores): the first from the root, the next from the best node left open by the first (siblings of its path,
    first of equals as the heap orders them), and so on. A network's file may ask for dives; an option overrides it;
    a bad value is refused."""
    task, heuristic = DIVES_TASK, DQNHeuristic(weights="hebi-11")
    stack = EvaluatorStack([registry().evaluator("casadi-ik")])
    dives = GreedyDives(hebi11, task, heuristic, stack)
    expected = [dives.descend(Arrangement(hebi11))]
    for _ in range(3):
        expected.append(dives.descend(dives.take(dives.open)))

    def evaluated(h, **options):
        return evaluated_robots(hebi11, task, stack, h, 4, **options)

    assert evaluated(heuristic, dives=True) == expected
    assert evaluated(heuristic) == evaluated(heuristic, dives=False) != expected  # hebi-11's file asks for none
    asks = DQNHeuristic(weights=hebi11_weights(tmp_path, dives=True))
    assert asks.wants_dives(hebi11, task) and not heuristic.wants_dives(hebi11, task)
    assert evaluated(asks) == expected
    assert evaluated(asks, dives=False) == evaluated(heuristic)
    with pytest.raises(ValueError, match=r"w\.pt: dives 1"):
        DQNHeuristic(weights=hebi11_weights(tmp_path, dives=1)).wants_dives(hebi11, task)


def test_explore_starts_every_kth_dive_from_the_best_open_node_of_the_next_depth(hebi11):
    """`explore=2` with dives: the robots evaluated are the greedy descents from the root, then alternately from the
    best open node and from the best open node of the next depth that has one (1, then 2, ...), worked out here from
    the heuristic's own scores; `explore=0` is plain dives."""
    task, heuristic = DIVES_TASK, DQNHeuristic(weights="hebi-11")
    stack = EvaluatorStack([registry().evaluator("casadi-ik")])
    dives = GreedyDives(hebi11, task, heuristic, stack)
    expected, depth, depths = [dives.descend(Arrangement(hebi11))], 0, []
    for dive in range(1, 5):
        if dive % 2:
            expected.append(dives.descend(dives.take(dives.open)))
        else:
            depth = min(len(e[2]) for e in dives.open if len(e[2]) > depth)
            depths.append(depth)
            expected.append(dives.descend(dives.take([e for e in dives.open if len(e[2]) == depth])))
    assert depths[0] == 1 and depths[1] > 1  # the root's children first

    def evaluated(**options):
        return evaluated_robots(hebi11, task, stack, heuristic, 5, dives=True, **options)

    assert evaluated(explore=2) == expected
    plain = evaluated(explore=0)
    assert plain == evaluated() and plain[:2] == expected[:2] and plain != expected  # the same until an explore dive
    with pytest.raises(ValueError, match="explore"):
        registry().searcher("best-first", explore=-1)


def portfolio_weights(tmp_path, members=("b",), **fields) -> str:
    """A portfolio file: hebi-11's network as tmp_path/a.pt naming `members` (and `fields`), the universal file's first
    network as b.pt."""
    import shutil
    for name, source in (("a", "hebi-11"), ("b", "universal")):
        shutil.copy(weights_path(source), tmp_path / f"{name}.pt")
        record = json.loads(weights_path(source).with_suffix(".json").read_text())
        for portfolio_field in ("members", "turns"):  # the shipped universal file is a portfolio itself
            record.pop(portfolio_field, None)
        if name == "a":
            record.update(members=members, **fields)  # as given: a bad value too
        (tmp_path / f"{name}.json").write_text(json.dumps(record))
    return str(tmp_path / "a.pt")


def test_a_portfolio_of_networks_takes_turns_by_evaluation_each_in_its_own_open_set(hebi11, tmp_path):
    """A weights file naming `members` is a portfolio: with dives, its networks take turns, each in an open set of its
    own, so the robots evaluated are each network's own robots alone (found here by searching with it alone), taken
    in turn (one each, or as the file's `turns` say): the next one of the first network not evaluated yet, then the
    second's, and so on (a robot the other already evaluated is answered from the cache, uncounted). Its `score` is
    the mean of its networks' own and each member scores as it does alone; a member's name can point nowhere but
    the file's own folder."""
    task, stack = DIVES_TASK, EvaluatorStack([registry().evaluator("casadi-ik")])
    pair = DQNHeuristic(weights=portfolio_weights(tmp_path))
    alone = [DQNHeuristic(weights="hebi-11"), DQNHeuristic(weights=str(tmp_path / "b.pt"))]
    n = 9
    own = [evaluated_robots(hebi11, task, stack, h, n, dives=True) for h in alone]
    assert own[0][:2] != own[1][:2]  # the networks disagree, so the order tells them apart

    def in_turns(order):
        expected, next_of = [], [0, 0]
        while len(expected) < n:
            for k in order:
                while own[k][next_of[k]] in expected:
                    next_of[k] += 1
                expected.append(own[k][next_of[k]])
        return expected[:n]

    assert evaluated_robots(hebi11, task, stack, pair, n, dives=True) == in_turns((0, 1))
    (tmp_path / "t").mkdir()
    one_two = DQNHeuristic(weights=portfolio_weights(tmp_path / "t", turns=[1, 2]))
    assert evaluated_robots(hebi11, task, stack, one_two, n, dives=True) == in_turns((0, 1, 1)) != in_turns((0, 1))
    assert pair.turns(hebi11, task) == (1, 1) and one_two.turns(hebi11, task) == (1, 2)
    assert alone[0].turns(hebi11, task) == (1,)
    root = Arrangement(hebi11)
    kids = root.children()
    for k, h in enumerate(alone):
        np.testing.assert_array_equal(pair.score_member(root, kids, task, k), h.score(root, kids, task))
    np.testing.assert_allclose(pair.score(root, kids, task),
                               (alone[0].score(root, kids, task) + alone[1].score(root, kids, task)) / 2)
    for i, (bad, fields, message) in enumerate((
            (["../b"], {}, "members must be a list"), (["c"], {}, "member c.pt is missing"),
            ("b", {}, "members must be a list"), (["a"], {}, "has members of its own"),
            (["b"], {"turns": [1]}, "turns must be a list of 2"), (["b"], {"turns": [1, 0]}, "turns must be"),
            (["b"], {"turns": [1, True]}, "turns must be"), (["b"], {"turns": [1, 2.5]}, "turns must be"))):
        (tmp_path / str(i)).mkdir()
        with pytest.raises(ValueError, match=message):
            DQNHeuristic(weights=portfolio_weights(tmp_path / str(i), bad, **fields)).turns(hebi11, task)


def test_validation_compares_checkpoints_under_the_search_it_names(hebi11, tmp_path):
    """`validate` runs Algorithm 1, or best-first with dives when told (`validation_dives`), whatever the network's
    file asks for: every checkpoint of a run is compared under the same search."""
    h = DQNHeuristic(weights=hebi11_weights(tmp_path, dives=True))  # asks for dives
    reg = registry()
    pairs = [(hebi11, random_task(np.random.default_rng(30 + i), 8, 6)) for i in range(3)]

    def stack(ms):
        return dqn_train.evaluator_stack(reg, 0, False)
    for dives in (False, True):
        found, evaluations, _ = dqn_train.validate(h, pairs, stack, 6, None, dives)
        runs = [search(t, ms, reg.searcher("best-first", probe=False, dives=dives), stack(ms), h, Budget(None, 6))
                for ms, t in pairs]
        firsts = [r.first_feasible.evaluations for r in runs if r.first_feasible]
        assert found == len(firsts) and evaluations == (np.mean(firsts) if firsts else math.inf)


def test_a_run_can_be_judged_on_a_named_catalogue_and_keep_every_judged_checkpoint(tmp_path, hebi11):
    """`validation_module_set` (a catalogue file here) puts every validation task on that catalogue instead of the
    random validation kits, and `keep_validated` keeps the checkpoint behind each validation: each kept file,
    searched again on that catalogue's validation tasks, scores what the run recorded for it."""
    kit = tmp_path / "judge.json"
    kit.write_text(json.dumps({**hebi11.to_dict(), "name": "judge-kit"}))
    out = tmp_path / "run"
    summary = dqn_train.train(None, out, episodes=64, progress=False, episodes_per_batch=32, kits_per_batch=2,
                              batch_size=32, validate_every=32, validation_count=2, validation_evaluations=3,
                              validation_seconds=600.0,
                              validation_module_set=str(kit), keep_validated=True)
    validations = summary["validations"]
    assert [v["episodes"] for v in validations] == [0, 32, 64]  # the start, every 32 (the end: just validated)
    assert sorted(int(p.stem) for p in (out / "validated").glob("*.pt")) == [0, 32, 64]
    cfg = summary["config"]
    tasks = dqn_train.validation_set(cfg["validation_seed"], 2, cfg["validation_targets"], cfg["max_obstacles"])
    reg = registry()
    judge = reg.module_set(str(kit))
    for v in validations[:3]:
        h = DQNHeuristic(weights=str(out / "validated" / f"{v['episodes']}.pt"))
        found, evaluations, _ = dqn_train.validate(h, [(judge, t) for t in tasks],
                                                   lambda ms: dqn_train.evaluator_stack(reg, 0, False), 3, None)
        assert (v["of"], v["found"]) == (2, found)
        assert v["evaluations_to_first"] == (evaluations if found else None)
    # and each record says the IK it was validated with, for searching it again so
    record = json.loads((out / "validated" / "0.json").read_text())
    assert record["ik_pose_checks"] is True
    assert record["ik_retry_restarts"] == reg.options("evaluators", "casadi-ik", {})["retry_restarts"] > 0
    with pytest.raises(ValueError, match="validation_module_set: unknown module set .no-such-kit."):
        dqn_train.train(None, tmp_path / "other", episodes=32, progress=False, validation_module_set="no-such-kit")


def test_cost_share_adds_back_the_least_cost_the_finished_robot_can_have():
    """`final_cost` is the cheapest complete robot through a node (brute force over a small catalogue's complete
    arrangements); cost_share=c adds (1 - c) N times it to each child's score and nothing else."""
    import small_tasks as st
    from modsyn_plugins.dqn.heuristic import final_cost
    ms, task, _ = st.small_task_setup("reach")
    every = st.enumerate_complete(ms)
    prefixes = {a.indices[:k] for a in every for k in range(1, len(a) + 1)}
    for p in sorted(prefixes):
        cheapest = min(task.cost(a) for a in every if a.indices[:len(p)] == p)
        assert final_cost(Arrangement(ms, p), task) == pytest.approx(cheapest, abs=1e-12), p
    h = universal_heuristic(ms, 4)
    shared = universal_heuristic(ms, 4)
    shared.cost_share = 0.25
    node = Arrangement(ms, next(p for p in sorted(prefixes) if len(p) == 3 and not Arrangement(ms, p).complete))
    kids = node.children()
    extra = 0.75 * len(task.targets) * np.array([final_cost(c, task) for c in kids])
    np.testing.assert_allclose(shared.score(node, kids, task) - h.score(node, kids, task), extra, rtol=1e-6)
    assert registry().heuristic("dqn", cost_share=1.0).cost_share == 1.0
    with pytest.raises(OptionError, match="cost_share"):
        registry().heuristic("dqn", cost_share=1.5)


def test_cost_cap_scales_a_kits_costs_so_its_costliest_robot_costs_the_cap():
    """With `cost_cap`, the reward's module costs (`KitArrays.penalty`) are the task's costs times one factor per
    catalogue, such that the costliest complete robot (brute force) costs exactly the cap, or unchanged where it costs
    less; the heuristic counts the cost already paid in the same units, and nothing else in h moves."""
    import small_tasks as st
    from modsyn_plugins.dqn.features import cost_scale
    ms, task, _ = st.small_task_setup("reach")
    every = st.enumerate_complete(ms)
    most = max(task.cost(a) for a in every)
    plain = KitArrays.of(ms, task.w_joints, task.w_mass)
    for cap, factor in ((most / 4, 0.25), (most, 1.0), (2 * most, 1.0)):
        kit = KitArrays.of(ms, task.w_joints, task.w_mass, cost_cap=cap)
        np.testing.assert_allclose(kit.penalty, factor * plain.penalty, rtol=1e-6)
        assert max(kit.penalty[list(a.indices)].sum() for a in every) == pytest.approx(min(cap, most), rel=1e-6)
    assert cost_scale(ms, None, task.w_joints, task.w_mass) == 1.0
    torch.manual_seed(3)
    net = build_universal(**FORMS["plain"]).eval()
    config = dqn_train.network_config(dqn_train.Config(**FORMS["plain"]))
    scaled = DQNHeuristic.with_network(net, {**config, "cost_cap": most / 4})
    h = DQNHeuristic.with_network(net, config)
    node = next(a for a in (Arrangement(ms, b.indices[:3]) for b in every) if not a.complete and a.cost(0.025, 0.1))
    kids = node.children()
    factor = cost_scale(ms, most / 4, config["w_joints"], config["w_mass"])  # the network's weights, not the task's
    assert factor < 1
    np.testing.assert_allclose(scaled.score(node, kids, task) - h.score(node, kids, task),
                               (1 - factor) * len(task.targets) * task.cost(node), rtol=1e-5)
    assert dqn_train.checked_overrides({"cost_cap": 1})["cost_cap"] == 1.0

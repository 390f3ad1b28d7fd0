"""The universal network's reach inputs (`plugins/dqn/reach.py`) against independent truth: the chain's own FK,
poses that FK says a robot reaches, the reach bound, and completions enumerated by brute force."""
from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("torch")

from modsyn import Arrangement, hebi
from modsyn.arrangement import random_arrangement
from modsyn.chain import Chain
from modsyn.module import Joint, Module
from modsyn.moduleset import ModuleSet
from modsyn.synthetic import random_kit
from modsyn_plugins.dqn import env, reach
from modsyn_plugins.dqn.features import FEATURES, KitArrays, module_features


def features_of(a: Arrangement, width: int = 16) -> np.ndarray:
    f = np.zeros((1, width, FEATURES), dtype=np.float32)
    if len(a):
        f[0, :len(a)] = [module_features(m) for m in a.modules]
    return f


def robots(seed: int, count: int):
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < count:
        ms = random_kit(rng, f"kit-{len(out)}")
        try:
            out.append(random_arrangement(ms, rng, n_joints=int(rng.integers(0, 7))))
        except ValueError:  # this kit holds no robot of that many joints
            continue
    return rng, out


def test_chains_from_features_have_the_chains_fk_and_limits():
    rng, arms = robots(1, 30)
    for a in arms:
        ch = Chain.of(a)
        c = reach.chains_of(features_of(a), np.array([len(a)]))
        assert c.joints[0] == ch.n_joints
        np.testing.assert_allclose(c.lower[0], ch.lower, atol=1e-6)
        np.testing.assert_allclose(c.upper[0], ch.upper, atol=1e-6)
        np.testing.assert_allclose(c.peak[0], ch.peak_torque, rtol=1e-5)
        q = rng.uniform(ch.lower, ch.upper)
        tip, _ = reach._tip_and_axes(c.fixed, q[None])
        np.testing.assert_allclose(tip[0], ch.fk(q), atol=1e-6)  # features are float32


def test_the_chain_summary_is_the_chains_shoulder_and_zero_angle_end():
    """Against `modsyn.chain.Chain`: the shoulder is F[0]'s origin, the end and tool axis are FK at zero angles, and
    the length past the shoulder sums the offsets of the modules after the first actuator; for prefixes too."""
    rng, arms = robots(11, 30)
    for a in arms:
        for n in range(len(a) + 1):
            prefix = Arrangement(a.module_set, a.indices[:n])
            ch = Chain.of(prefix)
            t = rng.uniform(-0.6, 0.6, (2, 6))
            got = reach.geometry(features_of(prefix), [n], [a.indices[n - 1] if n else 0], t, None, kinematics=True,
                                 reach=False)
            end = ch.fk(np.zeros(ch.n_joints))
            shoulder = ch.fixed[0][:3, 3]
            first = next((k for k, m in enumerate(prefix.modules) if m.joint is not None), None)
            beyond = 0.0 if first is None else sum(np.linalg.norm(m.transform.matrix[:3, 3])
                                                   for m in prefix.modules[first + 1:])
            gap = np.linalg.norm(t[:, :3] - shoulder, axis=1)
            want = np.column_stack([np.tile(shoulder, (2, 1)), np.tile(end[:3, 3], (2, 1)), np.tile(end[:3, 2], (2, 1)),
                                    gap, np.full(2, beyond), beyond - gap, t[:, 2] - shoulder[2]])
            assert got.shape == (2, reach.KINEMATIC)
            np.testing.assert_allclose(got, want, atol=1e-5)


def test_relaxed_reach_finds_poses_the_robot_reaches_and_never_beats_the_reach_bound():
    rng, arms = robots(3, 120)
    solved = 0
    for a in arms:
        ch = Chain.of(a)
        q = rng.uniform(ch.lower, ch.upper)
        T = ch.fk(q)
        far = T[:3, 3] + rng.normal(size=3) * 0.5
        targets = np.array([np.r_[T[:3, 3], T[:3, 2]], np.r_[far, T[:3, 2]]])
        f = np.repeat(features_of(a), 2, 0)
        c = reach.chains_of(f, np.full(2, len(a)))
        pe, ae, q_found = reach.relaxed_reach(c.fixed, c.lower, c.upper, targets)
        solved += pe[0] < 0.01 and ae[0] < 0.01
        # the angles it reports are within the limits and give the errors it reports
        assert np.all((q_found >= c.lower - 1e-9) & (q_found <= c.upper + 1e-9))
        tip = np.array([ch.fk(qk)[:3, 3] for qk in q_found])
        np.testing.assert_allclose(np.linalg.norm(tip - targets[:, :3], axis=1), pe, atol=1e-5)
        # no angles bring the tip closer than the sum of the offsets allows
        assert pe[1] >= np.linalg.norm(far) - ch.reach - 1e-6
        if ch.n_joints == 0:  # nothing moves: the error is the distance
            assert pe[1] == pytest.approx(np.linalg.norm(far - T[:3, 3]), abs=1e-6)
    assert solved >= 0.7 * len(arms)  # a local method from 4 starts: 79 % measured on these robots


def test_relaxed_reach_of_a_row_does_not_depend_on_the_rows_beside_it():
    """With each chain's joint count, a batch of chains from 0 to 6 joints gives every chain, to the last bit, what
    it gets alone (what lets the trainer split a batch's geometry over Ray workers), and the same poses as solving
    the batch padded to its longest chain."""
    rng, arms = robots(5, 40)
    f = np.concatenate([features_of(a) for a in arms])
    lengths = np.array([len(a) for a in arms])
    c = reach.chains_of(f, lengths)
    assert len(set(c.joints.tolist())) >= 5
    targets = np.array([np.r_[Chain.of(a).fk(rng.uniform(Chain.of(a).lower, Chain.of(a).upper))[:3, 3]
                              + rng.normal(size=3) * 0.05, 0.0, 0.0, 1.0] for a in arms])
    pe, ae, q = reach.relaxed_reach(c.fixed, c.lower, c.upper, targets, c.joints)
    for k in range(len(arms)):
        one = reach.chains_of(f[k:k + 1], lengths[k:k + 1])
        pe1, ae1, q1 = reach.relaxed_reach(one.fixed, one.lower, one.upper, targets[k:k + 1], one.joints)
        assert pe1[0] == pe[k] and ae1[0] == ae[k]
        assert np.array_equal(q1[0], q[k, :one.joints[0]]) and not q[k, one.joints[0]:].any()
    pe_all, ae_all, q_all = reach.relaxed_reach(c.fixed, c.lower, c.upper, targets)
    np.testing.assert_allclose(pe, pe_all, atol=1e-9)
    np.testing.assert_allclose(q, q_all, atol=1e-9)


def test_static_load_is_pinocchios_gravity_torque_over_the_peak_torque():
    """At random angles and payloads, with gravity down or along a turned base's z, the static load from module
    features equals max_j |tau_j| / peak_j of RNEA on the robot's pinocchio model (`Robot.gravity_torques`)."""
    from modsyn.robot import Robot
    rng, arms = robots(5, 40)
    checked = 0
    for a in arms:
        ch = Chain.of(a)
        if not ch.n_joints:
            continue
        c = reach.chains_of(features_of(a), np.array([len(a)]))
        q, payload = rng.uniform(ch.lower, ch.upper), float(rng.uniform(0, 2))
        want = np.max(np.abs(Robot(a).gravity_torques(q, payload)) / ch.peak_torque)
        assert reach.static_load(c, q[None], np.array([payload]))[0] == pytest.approx(want, rel=1e-5, abs=1e-9)
        # a base turned so that its x points up: gravity is -x in its frame
        R = np.array([[0.0, 0, -1], [0, 1, 0], [1, 0, 0]])
        lifted = reach.static_load(c, q[None], np.array([payload]), down=R.T @ [0, 0, -1.0])[0]
        assert lifted == pytest.approx(np.max(np.abs(_gravity_along(Robot(a), q, payload, R)) / ch.peak_torque),
                                       rel=1e-5, abs=1e-9)
        checked += 1
    assert checked >= 20


def _gravity_along(robot, q, payload, R):
    """RNEA with the world's gravity seen from a base turned by R (gravity R^T (0, 0, -9.81) in the base's frame)."""
    import pinocchio as pin
    model = robot._payload_model(payload) if payload else robot.model
    model = pin.Model(model)
    model.gravity.linear = R.T @ np.array([0.0, 0.0, -9.81])
    return pin.computeGeneralizedGravity(model, model.createData(), q)


def _brute_force(ms: ModuleSet, prefix: Arrangement) -> tuple[float, float, float]:
    """The largest offset sum, the most joints and the least mass that the modules of some completion of `prefix`
    append."""
    offsets = [float(np.linalg.norm(m.transform.matrix[:3, 3])) for m in ms.modules]
    best = [-np.inf, -np.inf, np.inf]

    def walk(a, offset, joints, mass):
        if a.complete:
            best[:] = max(best[0], offset), max(best[1], joints), min(best[2], mass)
            return
        for j in np.flatnonzero(a.valid_next()):
            m = ms.modules[j]
            walk(a.append(int(j)), offset + offsets[j], joints + (m.joint is not None), mass + m.mass)
    walk(prefix, 0.0, 0, 0.0)
    return tuple(best) if np.isfinite(best[0]) else (0.0, 0.0, 0.0)


def test_completion_tables_equal_a_brute_force_over_completions():
    mods = [hebi.base("b0"), hebi.base("b1", (np.pi / 2, 0.0, 0.0))]
    mods += [Module(f"a{i}", "actuator", (hebi.MOUNT, hebi.LINK_END), hebi.FLANGE, mass=0.5,
                    joint=Joint(peak_torque=9.0)) for i in range(2)]
    mods += [hebi.x5_link("l0", 0.12, 0.0), hebi.x5_link("l1", 0.3, np.pi / 2), hebi.tool()]
    ms = ModuleSet("tiny", mods, n_max=6)
    table = reach.completion_tables(ms)
    states = {}  # (length, last) -> one prefix in that state: the tables depend on nothing else
    layer = [Arrangement(ms)]
    while layer:
        for a in layer:
            states.setdefault((len(a), a.indices[-1] if len(a) else 0), a)
        layer = [a.append(int(j)) for a in layer if not a.complete for j in np.flatnonzero(a.valid_next())
                 if (len(a) + 1, int(j)) not in states]
    for key, a in states.items():
        np.testing.assert_allclose(table[key], _brute_force(ms, a), atol=1e-6, err_msg=str(key))
    assert len(states) > 10  # every (length, last) a prefix can be in: 15 for this kit


def test_the_completions_states_are_those_arrangements_reach_with_their_masks():
    """`Completions` walks states, not arrangements: its states are exactly the (last, length) that arrangements
    grown by `Arrangement.valid_next` reach, and each state's successors are such an arrangement's mask."""
    from modsyn.bounds import Completions
    rng = np.random.default_rng(11)
    for i in range(8):
        ms = random_kit(rng, f"k{i}", torque_share=0.5, pedestals=0.5)
        walked, layer = {}, [Arrangement(ms)]
        while layer:
            for a in layer:
                walked.setdefault((a.indices[-1] if a.indices else None, len(a)), a)
            layer = [a.append(int(j)) for a in layer for j in np.flatnonzero(a.valid_next())
                     if (int(j), len(a) + 1) not in walked]
            layer = list({(a.indices[-1], len(a)): a for a in layer}.values())
        c = Completions.of(ms)
        assert set(c.states()) == set(walked)
        for (last, length), a in walked.items():
            np.testing.assert_array_equal(c.successors(last, length), np.flatnonzero(a.valid_next()))


def test_the_least_cost_of_a_completion_is_the_fronts_first_entry():
    """`Completions.min_cost` (no front built) equals `least_cost` with no reach asked, the front's cheapest entry,
    exactly, at every state of random kits and for several weights."""
    from modsyn.bounds import Completions
    rng = np.random.default_rng(7)
    for i in range(12):
        ms = random_kit(rng, f"k{i}", torque_share=0.5, pedestals=0.5)
        c = Completions.of(ms)
        for wj, wm in ((0.0, 1.0), (0.025, 0.1), (1.0, 0.0)):
            for last, length in c.states():
                assert c.min_cost(last, length, wj, wm) == c.least_cost(last, length, wj, wm, -np.inf)
    # one complete arrangement only (base, actuator, tool): its cost, by hand
    tiny = ModuleSet("one-arm", [hebi.base("b"), Module("a", "actuator", (hebi.MOUNT, hebi.LINK_END), hebi.FLANGE,
                                                        mass=0.5, joint=Joint(peak_torque=9.0)), hebi.tool()], 3)
    c = Completions.of(tiny)
    assert c.count(None, 0) == 1
    assert c.min_cost(None, 0, 0.025, 0.1) == pytest.approx(0.025 + 0.1 * sum(m.mass for m in tiny.modules))


@pytest.mark.parametrize("statics", [False, True])
def test_stored_geometry_is_the_geometry_of_each_state(statics):
    """What training stores per state (`episode_geometry`, one batched call) equals the inputs the search computes
    for that state alone (`reach_inputs`), so the network is trained on what it is later shown."""
    rng, arms = robots(5, 6)
    kits = [KitArrays.of(a.module_set, 0.025, 0.1, 48) for a in arms]
    stacked = KitArrays(**{f: np.stack([getattr(k, f) for k in kits]) for f in KitArrays.__dataclass_fields__})
    tables = np.stack([reach.completion_tables(a.module_set, 48) for a in arms])
    targets = rng.uniform(-0.6, 0.6, (len(arms), 6))
    targets[:, 3:] /= np.linalg.norm(targets[:, 3:], axis=1, keepdims=True)
    targets = targets.astype(np.float32)  # as a buffer holds them
    rows = env.episode_geometry(stacked, tables, [a.indices for a in arms], targets, 16, (True, True, statics))
    for a, k, t, got in zip(arms, kits, targets, rows):
        assert len(got) == len(a) + 1
        for n in range(len(a) + 1):
            prefix = Arrangement(a.module_set, a.indices[:n])
            last = np.array([a.indices[n - 1] if n else 0])
            want = reach.geometry(features_of(prefix), np.array([n]), last, t[None],
                                  reach.completion_tables(a.module_set), True, True, statics)
            assert want.shape == (1, reach.geometry_width(True, True, statics))
            np.testing.assert_allclose(got[n], want[0], rtol=1e-5, atol=1e-5)


def test_random_completions_have_exactly_the_joints_asked_for_or_are_refused():
    from modsyn.bounds import Completions
    rng = np.random.default_rng(4)
    for i in range(20):
        ms = random_kit(rng, f"k{i}")
        c = Completions.of(ms)
        most = int(c.max_joints())
        for n in range(1, most + 1):
            seq = c.random_completion(rng, n)
            a = Arrangement(ms, seq)  # the constructor refuses any invalid connection
            assert a.complete and int(ms.is_actuator[list(seq)].sum()) == n
        with pytest.raises(ValueError, match="no complete arrangement"):
            c.random_completion(rng, most + 1)


@pytest.mark.parametrize("statics", [False, True])
def test_one_arrangement_at_many_targets_is_that_arrangement_repeated(statics):
    """The search's form (one row of features, every target) gives what one row per target gives."""
    rng, arms = robots(7, 8)
    for a in arms:
        targets = rng.uniform(-0.6, 0.6, (10, 6))
        targets[:, 3:] /= np.linalg.norm(targets[:, 3:], axis=1, keepdims=True)
        tables, f, last = reach.completion_tables(a.module_set), features_of(a), a.indices[-1]
        once = reach.geometry(f, [len(a)], [last], targets, tables, True, True, statics, payload=0.5)
        rows = reach.geometry(np.repeat(f, 10, 0), np.full(10, len(a)), np.full(10, last), targets, tables, True,
                              True, statics, payload=0.5)
        np.testing.assert_array_equal(once, rows)

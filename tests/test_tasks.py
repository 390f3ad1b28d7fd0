"""Task files: malformed files refused with a message naming the field, save/load round trips, and the benchmark
generator `modsyn tasks generate`."""
from __future__ import annotations

import copy
import json
import math

import numpy as np
import pytest
import yaml
from click.testing import CliRunner

from modsyn import Task, TaskError
from modsyn.cli import main

GOOD = {
    "name": "shelf-pick",
    "module_set": "hebi-11",
    "targets": [{"position": [0.4, 0.1, 0.3], "axis": [0, 0, -2]},
                {"position": [-0.3, 0.2, 0.5], "axis": [1, 1, 0]}],
    "obstacles": {
        "grid": {"origin": [-0.625, -0.625, -0.625], "voxel_size": 0.25, "shape": [5, 5, 5], "occupied": [[0, 1, 2]]},
        "boxes": [{"center": [0.3, 0, -0.2], "size": [0.1, 0.4, 0.02]}],
    },
    "tolerance": {"position": 0.02, "axis": 0.005},
    "weights": {"joints": 0.05, "mass": 0.2},
    "payload": 0.25,
}


def write(path, data, fmt):
    if fmt == "json":
        path.write_text(json.dumps(data))    # json.dumps writes NaN / Infinity for non-finite floats
    else:
        path.write_text(yaml.safe_dump(data))  # and yaml .nan / .inf
    return path


def _set(path, value):
    def mutate(d):
        *head, last = path
        for k in head:
            d = d[k]
        d[last] = value
    return mutate


def _delete(path):
    def mutate(d):
        *head, last = path
        for k in head:
            d = d[k]
        del d[last]
    return mutate


def _append(path, value):
    def mutate(d):
        for k in path:
            d = d[k]
        d.append(value)
    return mutate


T, OB, GRID = "targets", "obstacles", ("obstacles", "grid")
NAN, INF = float("nan"), float("inf")

# (case id, file format, mutation of GOOD, the field the message must name)
MALFORMED = [
    ("unknown-key", "json", _set(("colour",), "red"), "colour"),
    ("unknown-key-yaml", "yaml", _set((OB, "meshes"), []), "obstacles.meshes"),
    ("unknown-target-key", "json", _set((T, 0, "normal"), [0, 0, 1]), "targets[0].normal"),
    ("unknown-tolerance-key", "yaml", _set(("tolerance", "angle"), 5), "tolerance.angle"),
    ("position-wrong-length", "json", _set((T, 0, "position"), [0.1, 0.2]), "targets[0].position"),
    ("axis-wrong-length", "yaml", _set((T, 1, "axis"), [0, 0, 1, 0]), "targets[1].axis"),
    ("position-nan", "json", _set((T, 1, "position"), [NAN, 0, 0]), "targets[1].position"),
    ("axis-infinity", "json", _set((T, 0, "axis"), [0, INF, 1]), "targets[0].axis"),
    ("axis-minus-inf-yaml", "yaml", _set((T, 0, "axis"), [0, -INF, 1]), "targets[0].axis"),
    ("origin-nan", "json", _set(GRID + ("origin",), [NAN, 0, 0]), "obstacles.grid.origin"),
    ("zero-axis", "json", _set((T, 0, "axis"), [0, 0, 0]), "targets[0].axis"),
    ("zero-axis-yaml", "yaml", _set((T, 1, "axis"), [0.0, 0.0, 0.0]), "targets[1].axis"),
    ("voxel-outside-grid", "json", _append(GRID + ("occupied",), [5, 0, 0]), "obstacles.grid.occupied[1]"),
    ("voxel-negative-yaml", "yaml", _append(GRID + ("occupied",), [-1, 2, 2]), "obstacles.grid.occupied[1]"),
    ("voxel-not-whole", "json", _append(GRID + ("occupied",), [1.5, 0, 0]), "obstacles.grid.occupied[1]"),
    ("voxel-wrong-length", "json", _append(GRID + ("occupied",), [1, 2]), "obstacles.grid.occupied[1]"),
    # (0.4, 0.1, 0.3): floor((0.4 + 0.625) / 0.25) = 4, floor(0.725 / 0.25) = 2, floor(0.925 / 0.25) = 3
    ("target-in-voxel", "json", _append(GRID + ("occupied",), [4, 2, 3]), "targets[0].position"),
    ("target-in-box", "yaml", _append((OB, "boxes"), {"center": [-0.3, 0.25, 0.45], "size": [0.2, 0.2, 0.2]}),
     "targets[1].position"),
    ("negative-payload", "json", _set(("payload",), -0.5), "payload"),
    ("payload-string", "yaml", _set(("payload",), "heavy"), "payload"),
    ("tolerance-zero", "yaml", _set(("tolerance", "position"), 0), "tolerance.position"),
    ("tolerance-negative", "json", _set(("tolerance", "position"), -0.01), "tolerance.position"),
    ("tolerance-string", "json", _set(("tolerance", "axis"), "tight"), "tolerance.axis"),
    ("tolerance-nan", "json", _set(("tolerance", "axis"), NAN), "tolerance.axis"),
    ("targets-mapping", "json", _set((T,), {"position": [0, 0, 0.5], "axis": [0, 0, 1]}), "targets"),
    ("targets-string-yaml", "yaml", _set((T,), "everywhere"), "targets"),
    ("targets-empty", "json", _set((T,), []), "targets"),
    ("targets-missing", "json", _delete((T,)), "targets"),
    ("position-missing", "json", _delete((T, 1, "position")), "targets[1].position"),
    ("axis-missing-yaml", "yaml", _delete((T, 0, "axis")), "targets[0].axis"),
    ("position-string", "json", _set((T, 0, "position"), "0 0 0"), "targets[0].position"),
    ("box-size-negative", "yaml", _set((OB, "boxes", 0, "size"), [0.1, -0.4, 0.02]), "obstacles.boxes[0].size"),
    ("box-center-missing", "json", _delete((OB, "boxes", 0, "center")), "obstacles.boxes[0].center"),
    ("box-center-short", "json", _set((OB, "boxes", 0, "center"), [0.3, 0]), "obstacles.boxes[0].center"),
    ("boxes-not-list", "json", _set((OB, "boxes"), {"center": [0, 0, 0]}), "obstacles.boxes"),
    ("grid-shape-fraction", "json", _set(GRID + ("shape",), [5, 5.5, 5]), "obstacles.grid.shape"),
    ("voxel-size-zero", "json", _set(GRID + ("voxel_size",), 0), "obstacles.grid.voxel_size"),
    ("obstacles-list", "yaml", _set((OB,), [[0, 1, 2]]), "obstacles"),
    ("weights-negative", "json", _set(("weights", "mass"), -1), "weights.mass"),
    ("weights-bool", "json", _set(("weights", "joints"), True), "weights.joints"),
    ("restarts-zero", "yaml", _set(("restarts",), 0), "restarts"),
    ("name-not-string", "json", _set(("name",), 7), "name"),
]


@pytest.mark.parametrize("fmt", ["json", "yaml"])
def test_good_file_loads_with_its_values(tmp_path, fmt):
    t = Task.load(write(tmp_path / f"good.{fmt}", GOOD, fmt))
    assert t.name == "shelf-pick" and t.module_set == "hebi-11"
    assert len(t.targets) == 2
    np.testing.assert_allclose(t.targets[0].position, [0.4, 0.1, 0.3])
    np.testing.assert_allclose(t.targets[0].axis, [0, 0, -1])                  # normalised
    np.testing.assert_allclose(t.targets[1].axis, [math.sqrt(0.5), math.sqrt(0.5), 0])
    assert (t.eps_p, t.eps_n, t.w_joints, t.w_mass, t.payload) == (0.02, 0.005, 0.05, 0.2, 0.25)
    assert t.grid.occupied == ((0, 1, 2),) and len(t.boxes) == 1
    obstacles = t.obstacles
    assert len(obstacles) == 2
    # voxel (0, 1, 2): origin + (index + 0.5) * 0.25
    np.testing.assert_allclose(obstacles[0].center, [-0.5, -0.25, 0.0])
    np.testing.assert_allclose(obstacles[0].size, [0.25, 0.25, 0.25])
    np.testing.assert_allclose(obstacles[1].center, [0.3, 0, -0.2])


@pytest.mark.parametrize("case,fmt,mutate,field", MALFORMED, ids=[c[0] for c in MALFORMED])
def test_malformed_task_refused_naming_the_field(tmp_path, case, fmt, mutate, field):
    data = copy.deepcopy(GOOD)
    mutate(data)
    path = write(tmp_path / f"{case}.{fmt}", data, fmt)
    with pytest.raises(TaskError) as e:
        Task.load(path)
    assert e.value.field == field
    message = str(e.value)
    assert message.startswith(f"{field}: "), message
    assert str(path) in message
    assert "\n" not in message


def test_there_are_enough_malformed_cases():
    assert len(MALFORMED) >= 15
    assert {"json", "yaml"} == {c[1] for c in MALFORMED}


def test_unparseable_files_refused_naming_the_file(tmp_path):
    p = tmp_path / "broken.json"
    p.write_text('{"targets": [ {"position": [0, 0, 0.5], ')
    with pytest.raises(ValueError, match="broken.json: not valid JSON"):
        Task.load(p)
    p = tmp_path / "broken.yaml"
    p.write_text("targets: [ {position: [0, 0, 0.5]\n")
    with pytest.raises(ValueError, match="broken.yaml: not valid YAML"):
        Task.load(p)
    p = tmp_path / "list.json"
    p.write_text("[1, 2, 3]")
    with pytest.raises(ValueError, match="list.json: the top level must be a mapping"):
        Task.load(p)
    with pytest.raises(ValueError, match="missing.json: cannot read"):
        Task.load(tmp_path / "missing.json")


def test_defaults(tmp_path):
    p = tmp_path / "minimal.yaml"
    p.write_text("targets:\n  - {position: [0.5, 0, 0.2], axis: [0, 0, 1]}\n")
    t = Task.load(p)
    assert t.name == "minimal"  # the file's stem
    assert (t.eps_p, t.eps_n, t.w_joints, t.w_mass, t.payload, t.restarts) == (0.01, 0.01, 0.025, 0.1, 0.0, 16)
    assert t.grid.shape == (5, 5, 5) and t.grid.voxel_size == 0.25 and t.grid.occupied == () and t.boxes == ()
    np.testing.assert_allclose(t.grid.origin, [-0.625] * 3)


@pytest.mark.parametrize("fmt", ["json", "yaml"])
def test_save_load_round_trip(tmp_path, fmt):
    t = Task.load(write(tmp_path / f"good.{fmt}", GOOD, fmt))
    out = tmp_path / f"saved.{fmt}"
    t.save(out)
    u = Task.load(out)
    assert u.to_dict() == t.to_dict()
    assert u.name == "shelf-pick" and u.module_set == "hebi-11"
    np.testing.assert_array_equal(u.target_array, t.target_array)
    assert u.grid.occupied == ((0, 1, 2),)
    np.testing.assert_array_equal(u.boxes[0].size, [0.1, 0.4, 0.02])
    assert (u.eps_p, u.eps_n, u.w_joints, u.w_mass, u.payload) == (0.02, 0.005, 0.05, 0.2, 0.25)
    # and across formats
    other = tmp_path / ("saved.yaml" if fmt == "json" else "saved.json")
    u.save(other)
    assert Task.load(other).to_dict() == t.to_dict()


def test_occupancy_marks_voxels_whose_centre_a_box_holds():
    t = Task.from_dict({"targets": [{"position": [0.5, 0.5, 0.5], "axis": [0, 0, 1]}],
                        "obstacles": {"grid": {"occupied": [[0, 0, 0]]},
                                      "boxes": [{"center": [0.0, 0.0, 0.3], "size": [0.1, 0.1, 0.2]},
                                                {"center": [0.5, 0.0, 0.05], "size": [0.3, 0.3, 0.02]}]}})
    occ = t.occupancy()
    assert occ.shape == (5, 5, 5)
    # voxel (i, j, k) has its centre at -0.625 + 0.25 (i + 0.5): voxel (2, 2, 3) at (0, 0, 0.25), inside the first
    # box (z in [0.2, 0.4]); the thin board (z in [0.04, 0.06]) holds no voxel centre (those are at z = 0, 0.25)
    expected = np.zeros((5, 5, 5))
    expected[0, 0, 0] = 1
    expected[2, 2, 3] = 1
    np.testing.assert_array_equal(occ, expected)


# -- modsyn tasks generate --------------------------------------------------------------------------------------------
def _generate(tmp_path, name, seed, count):
    out = tmp_path / name
    res = CliRunner().invoke(main, ["tasks", "generate", "--seed", str(seed), "--count", str(count), str(out)])
    assert res.exit_code == 0, res.output
    return out


def _voxel(p):
    """Voxel index of the default grid (origin -0.625, 0.25 m voxels), computed here."""
    return tuple(int(math.floor((x + 0.625) / 0.25)) for x in p)


def test_generate_is_deterministic_and_valid(tmp_path):
    # 200 sets: enough that a generator leaving the base voxel to chance would, almost surely, occupy it somewhere
    a = _generate(tmp_path, "a", 7, 200)
    b = _generate(tmp_path, "b", 7, 200)
    c = _generate(tmp_path, "c", 8, 200)
    files = sorted(p.name for p in a.iterdir())
    assert files == [f"set-{i:03d}.json" for i in range(200)]
    assert sorted(p.name for p in b.iterdir()) == files
    for f in files:
        assert (a / f).read_bytes() == (b / f).read_bytes()
    assert any((a / f).read_bytes() != (c / f).read_bytes() for f in files)
    assert all((a / f).read_bytes() != (c / f).read_bytes() for f in files)
    counts = []
    for f in files:
        t = Task.load(a / f)
        assert len(t.targets) == 10
        occupied = set(t.grid.occupied)
        counts.append(len(occupied))
        assert 0 <= len(occupied) <= 10
        assert all(0 <= i < 5 for v in occupied for i in v)
        assert (2, 2, 2) not in occupied            # the base voxel: floor(0.625 / 0.25) = 2
        for tg in t.targets:
            assert np.all(np.abs(tg.position) <= 1.0)
            assert np.linalg.norm(tg.axis) == pytest.approx(1.0)
            assert _voxel(tg.position) not in occupied
        assert t.boxes == ()
    assert max(counts) > 0 and len(set(counts)) > 1  # obstacle counts vary across sets


def test_generate_writes_the_requested_count(tmp_path):
    out = _generate(tmp_path, "five", 123, 5)
    assert len(list(out.iterdir())) == 5
    res = CliRunner().invoke(main, ["tasks", "generate", "--seed", "1", "--count", "0", str(tmp_path / "none")])
    assert res.exit_code == 2 and res.stderr.startswith("modsyn: error:")


def test_tasks_check(tmp_path):
    good = write(tmp_path / "good.json", GOOD, "json")
    res = CliRunner().invoke(main, ["tasks", "check", str(good)])
    assert res.exit_code == 0 and "ok, 2 targets, 1 occupied voxels, 1 boxes" in res.stdout
    bad = copy.deepcopy(GOOD)
    bad["payload"] = -1
    badp = write(tmp_path / "bad.json", bad, "json")
    res = CliRunner().invoke(main, ["tasks", "check", str(badp)])
    assert res.exit_code == 2
    assert res.stderr.startswith("modsyn: error: payload:") and res.stderr.count("\n") == 1

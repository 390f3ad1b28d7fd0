"""Property-based fuzzing of everything that reads user input: the task loader, the catalogue loader and the
arrangement parser (issue 14). For any generated document, loading either succeeds with a value that saves and
reloads equal, or refuses with a TaskError / CatalogueError (ValueError subclasses) naming a field or the file;
never another exception, never a hang.

Fixed seed (`derandomize=True`) and bounded example counts, so CI runs the same cases every time, in well under
two minutes.
"""
from __future__ import annotations

import copy
import json
import math
from pathlib import Path

import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from modsyn import Arrangement, ModuleSet, Task, TaskError
from modsyn.moduleset import CatalogueError

REPO = Path(__file__).resolve().parent.parent
FUZZ = settings(derandomize=True, deadline=None, max_examples=250,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                                       HealthCheck.function_scoped_fixture])

VALID_TASK = {
    "name": "fuzz",
    "module_set": "hebi-11",
    "targets": [{"position": [0.4, 0.1, 0.3], "axis": [0, 0, -1]},
                {"position": [-0.3, 0.2, 0.5], "quaternion": [0.0, 1.0, 0.0, 0.0]},
                {"position": [0.2, -0.4, 0.2], "orientation": [[1, 0, 0], [0, -1, 0], [0, 0, -1]]}],
    "obstacles": {
        "grid": {"origin": [-0.625, -0.625, -0.625], "voxel_size": 0.25, "shape": [5, 5, 5], "occupied": [[0, 1, 2]]},
        "boxes": [{"center": [0.3, 0, -0.2], "size": [0.1, 0.4, 0.02]}],
        "spheres": [{"center": [-0.4, -0.4, 0.4], "radius": 0.05}],
        "cylinders": [{"center": [0.5, 0.5, 0.0], "radius": 0.03, "length": 0.4, "axis": [0, 1, 1]}],
    },
    "tolerance": {"position": 0.02, "axis": 0.005, "orientation": 0.05},
    "weights": {"joints": 0.05, "mass": 0.2},
    "payload": 0.25,
    "restarts": 8,
    "base": {"position": [0.0, 0.0, 0.05]},
}


def _catalogue() -> dict:
    d = json.loads((REPO / "module_sets" / "hebi-11.json").read_text())
    keep = {"base-up", "X5-9", "link-0.25", "link-0.50-twist", "tool"}
    d["name"] = "fuzz-set"
    d["modules"] = [m for m in d["modules"] if m["name"] in keep]
    return d


VALID_SET = _catalogue()

# values a hostile or careless user puts where a number, a list or a mapping belongs
JUNK = st.one_of(
    st.booleans(), st.none(),
    st.text(max_size=6),
    st.sampled_from(["0.3", "1e5", "yes", "no", "on", "off", "", "nan", "Infinity", "-", "0x10", "1_000"]),
    st.integers(min_value=-10 ** 25, max_value=10 ** 25),
    st.sampled_from([0, -1, 1, 2, 3, 16, 1000, 10 ** 6, 2 ** 53 + 1, 2 ** 63, -2 ** 63 - 1, 10 ** 400, -10 ** 400]),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([1e308, -1e308, 5e-324, 1e200, -0.0, 0.5, 2.0, math.pi]),
    st.lists(st.one_of(st.floats(), st.integers(-5, 5), st.booleans(), st.text(max_size=3)), max_size=5),
    st.dictionaries(st.text(max_size=5), st.integers(-3, 3), max_size=3),
    st.lists(st.lists(st.integers(-3, 6), max_size=4), max_size=4),
)


def _paths(doc, prefix=()):
    """Every path to a value in the document (the root excluded)."""
    items = doc.items() if isinstance(doc, dict) else enumerate(doc) if isinstance(doc, list) else ()
    for k, v in items:
        yield prefix + (k,)
        yield from _paths(v, prefix + (k,))


def _mutate(doc, data) -> dict:
    """One to three edits of a valid document: replace a value with junk, delete a key or item, add a key."""
    doc = copy.deepcopy(doc)
    for _ in range(data.draw(st.integers(1, 3), label="edits")):
        paths = list(_paths(doc))
        if not paths:
            break
        path = data.draw(st.sampled_from(paths), label="path")
        parent = doc
        for k in path[:-1]:
            parent = parent[k]
        op = data.draw(st.sampled_from(["replace", "replace", "delete", "add"]), label="op")
        if op == "replace":
            parent[path[-1]] = data.draw(JUNK, label="junk")
        elif op == "delete":
            del parent[path[-1]]
        elif isinstance(parent, dict):
            parent[data.draw(st.text(min_size=1, max_size=8), label="key")] = data.draw(JUNK, label="value")
        else:
            parent.append(data.draw(JUNK, label="item"))
    return doc


def _json_text(doc) -> str:
    return json.dumps(doc)  # NaN, Infinity and 400-digit integers are written as Python's json writes them


def _yaml_text(doc) -> str:
    return yaml.safe_dump(doc)


# -- tasks ----------------------------------------------------------------------------------------------------------
def _task_round_trip(task: Task, tmp: Path) -> None:
    d = task.to_dict()
    assert Task.from_dict(d).to_dict() == d
    for suffix in ("json", "yaml"):
        p = tmp / f"saved.{suffix}"
        task.save(p)
        assert Task.load(p).to_dict() == d


def _check_task_dict(doc, tmp: Path) -> None:
    try:
        task = Task.from_dict(doc)
    except TaskError as e:
        assert e.field and str(e).startswith(f"{e.field}: ") and "\n" not in str(e)
        return
    _task_round_trip(task, tmp)


def _check_task_file(path: Path, tmp: Path) -> None:
    try:
        task = Task.load(path)
    except TaskError as e:
        assert e.field and "\n" not in str(e)
        assert str(path) in str(e)  # the file is always named
        return
    _task_round_trip(task, tmp)


def test_the_valid_documents_are_valid(tmp_path):
    _task_round_trip(Task.from_dict(VALID_TASK), tmp_path)
    ms = ModuleSet.from_dict(VALID_SET, source="fuzz")
    assert ModuleSet.from_dict(ms.to_dict()).to_dict() == ms.to_dict()


@FUZZ
@given(data=st.data())
def test_mutated_task_documents(tmp_path, data):
    _check_task_dict(_mutate(VALID_TASK, data), tmp_path)


@FUZZ
@given(data=st.data(), fmt=st.sampled_from(["json", "yaml"]))
def test_mutated_task_files(tmp_path, data, fmt):
    doc = _mutate(VALID_TASK, data)
    p = tmp_path / f"task.{fmt}"
    p.write_text(_json_text(doc) if fmt == "json" else _yaml_text(doc))
    _check_task_file(p, tmp_path)


JSON_VALUES = st.recursive(
    st.one_of(st.none(), st.booleans(), st.integers(), st.floats(), st.text(max_size=5)),
    lambda inner: st.one_of(st.lists(inner, max_size=4), st.dictionaries(st.text(max_size=8), inner, max_size=4)),
    max_leaves=25)
TASK_KEYS = st.sampled_from(sorted(Task.KEYS) + ["position", "axis", "grid", "boxes", "center", "size"])


@FUZZ
@given(doc=st.dictionaries(TASK_KEYS, JSON_VALUES, max_size=6))
def test_arbitrary_task_shaped_documents(tmp_path, doc):
    _check_task_dict(doc, tmp_path)


@settings(FUZZ, max_examples=150)
@given(raw=st.one_of(st.binary(max_size=200), st.text(max_size=200).map(str.encode)),
       fmt=st.sampled_from(["json", "yaml"]))
def test_arbitrary_bytes_as_task_files(tmp_path, raw, fmt):
    p = tmp_path / f"junk.{fmt}"
    p.write_bytes(raw)
    _check_task_file(p, tmp_path)


@settings(FUZZ, max_examples=150)
@given(data=st.data())
def test_yaml_syntax_mutations(tmp_path, data):
    """Edits of the YAML text itself (anchors, aliases, tags, flow markers, duplicate lines) rather than of values."""
    lines = _yaml_text(VALID_TASK).splitlines()
    for _ in range(data.draw(st.integers(1, 3))):
        k = data.draw(st.integers(0, len(lines) - 1))
        edit = data.draw(st.sampled_from(["dup", "anchor", "alias", "tag", "flow", "drop", "indent"]))
        if edit == "dup":
            lines.insert(k, lines[k])
        elif edit == "anchor":
            lines[k] = lines[k].replace(": ", ": &a ", 1)
        elif edit == "alias":
            lines[k] = lines[k].split(":")[0] + ": *a" if ":" in lines[k] else lines[k] + " *a"
        elif edit == "tag":
            tag = data.draw(st.sampled_from(["!!str", "!!int", "!!float", "!!bool", "!!binary", "!!set",
                                             "!!python/tuple", "!custom"]))
            lines[k] = lines[k].replace(": ", f": {tag} ", 1)
        elif edit == "flow":
            lines[k] += data.draw(st.sampled_from(["[", "]", "{", "}", ",", ":"]))
        elif edit == "drop":
            del lines[k]
        else:
            lines[k] = " " + lines[k]
        if not lines:
            lines = ["{}"]
    p = tmp_path / "task.yaml"
    p.write_text("\n".join(lines) + "\n")
    _check_task_file(p, tmp_path)


# -- catalogues -----------------------------------------------------------------------------------------------------
def _set_round_trip(ms: ModuleSet, tmp: Path) -> None:
    d = ms.to_dict()
    assert ModuleSet.from_dict(d).to_dict() == d
    p = tmp / "saved-set.json"
    ms.save(p)
    assert ModuleSet.load(p).to_dict() == d


@settings(FUZZ, max_examples=200)
@given(data=st.data(), fmt=st.sampled_from(["dict", "json", "yaml"]))
def test_mutated_catalogues(tmp_path, data, fmt):
    doc = _mutate(VALID_SET, data)
    try:
        if fmt == "dict":
            ms = ModuleSet.from_dict(doc, source="fuzz")
        else:
            p = tmp_path / f"set.{fmt}"
            p.write_text(_json_text(doc) if fmt == "json" else _yaml_text(doc))
            ms = ModuleSet.load(p)
    except CatalogueError as e:
        assert e.field or e.source or e.problem
        assert "\n" not in str(e)
        if fmt != "dict":
            assert str(p) in str(e)
        return
    _set_round_trip(ms, tmp_path)


# -- arrangement text -----------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def small_set():
    return ModuleSet.from_dict(VALID_SET, source="fuzz")


@settings(FUZZ, max_examples=300)
@given(data=st.data())
def test_arrangement_text(small_set, data):
    words = st.one_of(st.sampled_from(list(small_set.names)), st.text(max_size=6))
    seps = st.sampled_from([" > ", ">", ",", " , ", ">>", " > > ", "", " "])
    parts = data.draw(st.lists(st.tuples(words, seps), max_size=8))
    text = "".join(w + s for w, s in parts)
    try:
        a = Arrangement.parse(small_set, text)
    except (ValueError, KeyError) as e:  # KeyError: a name not in the catalogue (ModuleSet.index)
        assert str(e) and "\n" not in str(e)
        return
    assert Arrangement.parse(small_set, str(a)) == a
    assert a.names == tuple(p.strip() for p in text.replace(",", ">").split(">"))

"""Reading and writing the project's files: catalogues and tasks (JSON or YAML), results (JSON), atomically.

The one place where data files are decoded. What a loaded document can hold is plain data only: mappings with string
keys, lists, strings, integers, floats, booleans and null. Refused, naming the file and (where there is one) the
field:

- bytes that are not UTF-8, files over `MAX_FILE_BYTES`, nesting deeper than `MAX_DEPTH`;
- a key given twice in one mapping (JSON and YAML: neither parser refuses it by itself, the last one would win);
- YAML aliases (`*name`): they are what an alias bomb is made of, and no project file needs them;
- YAML tags other than the core ones (`!!binary`, `!!set`, `!!timestamp`, `!!python/...`);
- integers beyond +-2^63 and numbers that overflow a float (`1e400`): numpy and float() would fail on them later
  with an OverflowError that names nothing.

YAML is read with the YAML 1.2 core schema: only `true`/`false` are booleans (`yes`, `no`, `on`, `off` stay
strings), `010` is ten, and `1e5` is a number. Not-a-number and infinities pass through (`NaN` in JSON, `.nan` in
YAML): each format's validator refuses them with its own field name.
"""
from __future__ import annotations

import json
import math
import os
import re
import tempfile
from functools import lru_cache
from pathlib import Path

import numpy as np

MAX_FILE_BYTES = 64 * 2 ** 20  # a 10,000-target task is about 1 MB
MAX_DEPTH = 64                 # nesting of mappings and lists; project files use fewer than 10 levels
MAX_INT = 2 ** 63              # integers with |n| >= MAX_INT are refused


class DataFileError(ValueError):
    """A data file that cannot be read as plain data; `file` and `field` (e.g. `targets[2].axis`) say where."""

    def __init__(self, file, field: str, reason: str):
        self.file = None if file is None else str(file)
        self.field = field
        self.reason = reason
        super().__init__(": ".join(p for p in (self.file, field, reason) if p))


def key_text(key) -> str:
    """A mapping key as a field name shows it: as it is when plain, quoted (repr) when it holds control characters,
    separators or nothing, so that an error stays one line and its field path unambiguous."""
    key = str(key)
    return key if key and key.isprintable() and not any(c in key for c in ".[] ") else repr(key)


def field_path(parts) -> str:
    """('targets', 2, 'axis') -> 'targets[2].axis'."""
    out = ""
    for p in parts:
        out += f"[{p}]" if isinstance(p, int) else (f".{key_text(p)}" if out else key_text(p))
    return out


def data_format(path) -> str:
    return "yaml" if Path(path).suffix.lower() in (".yaml", ".yml") else "json"


def load_data_file(path, top=dict):
    """Read a JSON or YAML file (by suffix) as plain data whose top level is a `top` (a mapping by default)."""
    path = Path(path)
    try:
        with open(path, "rb") as f:
            raw = f.read(MAX_FILE_BYTES + 1)
    except OSError as e:
        raise DataFileError(path, "", f"cannot read ({e.strerror})") from None
    if len(raw) > MAX_FILE_BYTES:
        raise DataFileError(path, "", f"larger than {MAX_FILE_BYTES // 2 ** 20} MiB")
    data = parse_data(raw, data_format(path), path)
    if top is not None and not isinstance(data, top):
        raise DataFileError(path, "", f"the top level must be a {'mapping' if top is dict else top.__name__}")
    return data


def parse_data(raw: bytes | str, fmt: str, source=None):
    """Decode one JSON or YAML document under the rules above; `source` (a path) is named in errors."""
    if isinstance(raw, bytes):
        try:
            text = raw.decode("utf-8")
        except UnicodeDecodeError as e:
            raise DataFileError(source, "", f"not UTF-8 text (byte 0x{raw[e.start]:02x} at offset {e.start})") \
                from None
    else:
        text = raw
    text = text.removeprefix("\ufeff")  # a byte-order mark, as some editors write
    try:
        return _parse_yaml(text, source) if fmt == "yaml" else _parse_json(text, source)
    except DataFileError:
        raise
    except RecursionError:
        raise DataFileError(source, "", f"nested more than {MAX_DEPTH} levels deep") from None
    except Exception as e:  # both parsers' errors carry line and column
        detail = " ".join(str(e).split())
        raise DataFileError(source, "", f"not valid {fmt.upper()}: {detail}") from None


# -- JSON ---------------------------------------------------------------------------------------------------------------
class _Refused:
    """Left in place of a value by the JSON hooks, which do not know where they are; `_check_json` names the field."""

    def __init__(self, reason: str, key: str | None = None):
        self.reason, self.key = reason, key


def _json_object(pairs):
    d = {}
    for k, v in pairs:
        if k in d:
            return _Refused("key given twice (duplicate keys are refused)", k)
        d[k] = v
    return d


def _json_int(s: str):
    if len(s) > 20 or abs(int(s)) >= MAX_INT:  # the length test first: int() of 5000 digits is itself refused
        return _Refused(f"integer {s[:20]}{'...' if len(s) > 20 else ''} is too large (limit 2^63)")
    return int(s)


def _json_float(s: str):
    v = float(s)
    return _Refused(f"number {s[:30]} is too large for a float") if math.isinf(v) else v


def _parse_json(text: str, source):
    data = json.loads(text, object_pairs_hook=_json_object, parse_int=_json_int, parse_float=_json_float)
    stack = [(data, ())]
    while stack:  # iterative: the parser allows deeper nesting than Python's recursion would
        value, where = stack.pop()
        if isinstance(value, _Refused):
            raise DataFileError(source, field_path(where + ((value.key,) if value.key is not None else ())),
                                value.reason)
        if len(where) > MAX_DEPTH:
            raise DataFileError(source, "", f"nested more than {MAX_DEPTH} levels deep")
        if isinstance(value, dict):
            stack.extend((v, where + (k,)) for k, v in reversed(value.items()))
        elif isinstance(value, list):
            stack.extend((v, where + (i,)) for i, v in reversed(list(enumerate(value))))
    return data


# -- YAML -----------------------------------------------------------------------------------------------------------------
_CORE_SCHEMA = [  # YAML 1.2 core schema: (tag, pattern, first characters)
    ("bool", r"true|True|TRUE|false|False|FALSE", "tTfF"),
    ("null", r"~|null|Null|NULL|", ["~", "n", "N", ""]),
    ("int", r"[-+]?[0-9]+|0o[0-7]+|0x[0-9a-fA-F]+", "-+0123456789"),
    ("float", r"[-+]?(?:\.[0-9]+|[0-9]+(?:\.[0-9]*)?)(?:[eE][-+]?[0-9]+)?|[-+]?\.(?:inf|Inf|INF)|\.(?:nan|NaN|NAN)",
     "-+.0123456789"),
]
_TAG = "tag:yaml.org,2002:"


@lru_cache(maxsize=None)
def _yaml_classes():
    """(loader, dumper) built on first use: `import yaml` is not paid by commands that read no YAML."""
    import yaml

    resolvers: dict = {}
    for tag, pattern, first in _CORE_SCHEMA:
        for ch in first:
            resolvers.setdefault(ch, []).append((_TAG + tag, re.compile(f"^(?:{pattern})$")))
    if yaml.__with_libyaml__:
        from yaml.cyaml import CParser
        bases = (CParser, yaml.resolver.BaseResolver)
    else:  # the pure-Python parser: only its events and the resolver are used, never its constructor
        bases = (yaml.SafeLoader,)
    loader = type("StrictYamlLoader", bases, {"yaml_implicit_resolvers": resolvers})
    # The dumper also quotes what YAML 1.1 readers would take for something else (yes, 2001-12-14), so a file this
    # project writes reads the same in any YAML tool.
    both = {ch: resolvers.get(ch, []) + yaml.SafeDumper.yaml_implicit_resolvers.get(ch, [])
            for ch in set(resolvers) | set(yaml.SafeDumper.yaml_implicit_resolvers)}
    dumper_base = yaml.CSafeDumper if yaml.__with_libyaml__ else yaml.SafeDumper  # the same text, twice as fast
    dumper = type("StrictYamlDumper", (dumper_base,), {"yaml_implicit_resolvers": both})
    return loader, dumper


def _yaml_scalar(tag: str, value: str, where: str):
    kind = tag[len(_TAG):] if tag.startswith(_TAG) else None
    if kind == "str":
        return value
    if kind == "null" and value in ("~", "null", "Null", "NULL", ""):
        return None
    if kind == "bool" and value.lower() in ("true", "false"):
        return value.lower() == "true"
    if kind == "int" and re.fullmatch(_CORE_SCHEMA[2][1], value):
        digits = value.lstrip("+-")
        if len(digits) > 20:
            raise ValueError(f"integer {value[:20]}... is too large (limit 2^63)")
        base = 8 if digits.startswith("0o") else 16 if digits.startswith("0x") else 10
        n = int(digits[2:] if base != 10 else digits, base) * (-1 if value.startswith("-") else 1)
        if abs(n) >= MAX_INT:
            raise ValueError(f"integer {value} is too large (limit 2^63)")
        return n
    if kind == "float" and re.fullmatch(_CORE_SCHEMA[3][1], value):
        low = value.lower()
        if low.endswith(".nan"):
            return math.nan
        if low.endswith(".inf"):
            return -math.inf if low.startswith("-") else math.inf
        v = float(value)
        if math.isinf(v):
            raise ValueError(f"number {value[:30]} is too large for a float")
        return v
    if kind in ("null", "bool", "int", "float"):
        raise ValueError(f"{value[:30]!r} is not a valid !!{kind}")
    raise ValueError(f"the YAML tag {tag} is not allowed (plain data only)")


def _parse_yaml(text: str, source):
    """An iterative composer over the parser's events: the first alias is refused before anything expands."""
    import yaml
    from yaml import events as ev

    loader_cls, _ = _yaml_classes()
    loader = loader_cls(text)
    stack: list = []  # [container, path, pending mapping key or None]
    result, documents = None, 0

    def line(event) -> str:
        return f"line {event.start_mark.line + 1}"

    def where(key=None) -> str:
        """The field of the next value: the pending key's, the next list index's, or (for a key) the mapping's."""
        if not stack:
            return ""
        container, path, pending = stack[-1]
        if key is not None:
            return field_path(path + (key,))
        if isinstance(container, list):
            return field_path(path + (len(container),))
        return field_path(path + ((pending,) if pending is not None else ()))

    def place(value):
        nonlocal result
        if not stack:
            result = value
            return ()
        top = stack[-1]
        if isinstance(top[0], list):
            top[0].append(value)
            return top[1] + (len(top[0]) - 1,)
        key = top[2]
        top[0][key] = value
        top[2] = None
        return top[1] + (key,)

    try:
        while loader.check_event():
            e = loader.get_event()
            if isinstance(e, ev.AliasEvent):
                raise DataFileError(source, where(), f"{line(e)}: YAML aliases (*{e.anchor}) are not allowed")
            if isinstance(e, ev.DocumentStartEvent):
                documents += 1
                if documents > 1:
                    raise DataFileError(source, "", f"{line(e)}: more than one YAML document")
                continue
            awaiting_key = bool(stack) and isinstance(stack[-1][0], dict) and stack[-1][2] is None
            if isinstance(e, ev.ScalarEvent):
                tag = e.tag if e.tag not in (None, "!") else loader.resolve(yaml.ScalarNode, e.value, e.implicit)
                if e.tag == "!":
                    tag = _TAG + "str"
                try:
                    value = _yaml_scalar(tag, e.value, where())
                except ValueError as err:
                    raise DataFileError(source, where(), f"{line(e)}: {err}") from None
                if awaiting_key:
                    if not isinstance(value, str):
                        raise DataFileError(source, where(), f"{line(e)}: mapping keys must be strings, "
                                                             f"got {e.value!r}")
                    if value in stack[-1][0]:
                        raise DataFileError(source, where(value), f"{line(e)}: key given twice "
                                                                  "(duplicate keys are refused)")
                    stack[-1][2] = value
                else:
                    place(value)
            elif isinstance(e, (ev.SequenceStartEvent, ev.MappingStartEvent)):
                is_map = isinstance(e, ev.MappingStartEvent)
                expected = _TAG + ("map" if is_map else "seq")
                if e.tag not in (None, "!", expected):
                    raise DataFileError(source, where(), f"{line(e)}: the YAML tag {e.tag} is not allowed")
                if awaiting_key:
                    raise DataFileError(source, where(), f"{line(e)}: mapping keys must be strings")
                if len(stack) >= MAX_DEPTH:
                    raise DataFileError(source, "", f"{line(e)}: nested more than {MAX_DEPTH} levels deep")
                container = {} if is_map else []
                path = place(container)
                stack.append([container, path, None])
            elif isinstance(e, (ev.SequenceEndEvent, ev.MappingEndEvent)):
                stack.pop()
    finally:
        loader.dispose()
    return result


# -- writing --------------------------------------------------------------------------------------------------------------
def json_default(o):
    """`json.dumps(default=...)` for numpy values in results."""
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(f"{type(o).__name__} is not JSON serialisable")


def json_text(data, indent=2) -> str:
    """Strict JSON: NaN and infinities are refused (ValueError) rather than written as the non-JSON `NaN`."""
    return json.dumps(data, indent=indent, default=json_default, allow_nan=False) + "\n"


def yaml_text(data) -> str:
    import yaml
    return yaml.dump(data, Dumper=_yaml_classes()[1], sort_keys=False, allow_unicode=True)


def save_data_file(data: dict, path) -> None:
    path = Path(path)
    atomic_write(path, yaml_text(data) if data_format(path) == "yaml" else json_text(data))


_UMASK = os.umask(0o022)
os.umask(_UMASK)  # the only way to read the umask is to set it; done once, at import


def atomic_write(path, data: bytes | str) -> None:
    """Write to a temporary file in the same folder, fsync, then os.replace: a killed process (or a crash) leaves
    either the old file or the new one, never half a file. The one home for atomic writes; text is UTF-8."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    raw = data.encode("utf-8") if isinstance(data, str) else bytes(data)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            # mkstemp makes the file private (0600); a result file gets the mode a plain open() would give it
            os.fchmod(f.fileno(), 0o666 & ~_UMASK)
            f.write(raw)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise


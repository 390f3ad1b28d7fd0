"""Reading and writing the project's files: catalogues and tasks (JSON or YAML), results (JSON), atomically."""
from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path

import numpy as np


def load_data_file(path: Path) -> dict:
    """Read a JSON or YAML mapping, naming the file in any error."""
    try:
        text = path.read_text()
    except OSError as e:
        raise ValueError(f"{path}: cannot read ({e.strerror})") from None
    try:
        if path.suffix.lower() in (".yaml", ".yml"):
            import yaml
            data = yaml.safe_load(text)
        else:
            data = json.loads(text)
    except Exception as e:  # both parsers' errors carry line and column
        raise ValueError(f"{path}: not valid {'YAML' if path.suffix.lower() in ('.yaml', '.yml') else 'JSON'}: {e}") \
            from None
    if not isinstance(data, dict):
        raise ValueError(f"{path}: the top level must be a mapping")
    return data


def save_data_file(data: dict, path: Path) -> None:
    if path.suffix.lower() in (".yaml", ".yml"):
        import yaml
        atomic_write(path, yaml.safe_dump(data, sort_keys=False))
    else:
        atomic_write(path, json.dumps(data, indent=2) + "\n")


def json_default(o):
    """`json.dumps(default=...)` for numpy values in results."""
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(f"{type(o).__name__} is not JSON serialisable")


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


write_atomic = atomic_write  # the earlier name, still used by modsyn/bench.py

"""Result directories: the files a search or an evaluation writes, each atomically, never mixed with an earlier run's.

A result directory holds only modsyn's result files (`RESULT_FILES`). Writing into one that is not empty is refused
unless `overwrite` is given; then the earlier result files are removed first, so a new result never sits beside an
old robot's pictures. A directory that holds anything else is refused even with `overwrite`: clearing it is never
modsyn's call (a mistyped `--out ~/Documents --overwrite` deletes nothing).
"""
from __future__ import annotations

from pathlib import Path

from .files import atomic_write, json_text

RESULT_FILES = ("result.json", "robot.urdf", "robot.png", "robot.html")


class ResultDirError(ValueError):
    pass


def _ours(name: str) -> bool:
    # a temporary file of an interrupted atomic write (`.result.json.XXXX.tmp`) is ours too
    return name in RESULT_FILES or (name.startswith(".") and name.endswith(".tmp")
                                    and any(name.startswith(f".{f}.") for f in RESULT_FILES))


def check_result_dir(out: Path, overwrite: bool, option: str = "--out") -> None:
    """Refuse, before any work, a result directory that a run may not write into."""
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise ResultDirError(f"{option} {out}: exists and is not a directory")
    if not out.exists():
        return
    entries = sorted(p.name for p in out.iterdir())
    if not entries:
        return
    foreign = [n for n in entries if not _ours(n)]
    if foreign:
        shown = ", ".join(foreign[:5]) + (", ..." if len(foreign) > 5 else "")
        raise ResultDirError(f"{option} {out}: holds files that are no modsyn result ({shown}); a result "
                             f"directory holds only {', '.join(RESULT_FILES)}: choose another directory")
    if not overwrite:
        raise ResultDirError(f"{option} {out}: already holds a result ({', '.join(entries)}); give --overwrite to "
                             f"replace it, or choose another directory")


def clear_result_dir(out: Path, overwrite: bool, option: str = "--out") -> None:
    """Check again (the directory may have changed during the run), then remove the earlier result files."""
    check_result_dir(out, overwrite, option)
    out = Path(out)
    if out.is_dir():
        for p in out.iterdir():
            if _ours(p.name):
                p.unlink()


def check_output_file(path: Path, overwrite: bool, option: str = "--out") -> None:
    """A single output file (a catalogue, an HRDF file): an existing one is replaced only with `overwrite`."""
    path = Path(path)
    if path.is_dir():
        raise ResultDirError(f"{option} {path}: is a directory, expected a file name")
    if path.exists() and not overwrite:
        raise ResultDirError(f"{option} {path}: exists; give --overwrite to replace it")


def write_result(out: Path, evaluation, extra: dict, task=None) -> Path:
    """result.json and robot.urdf (the arm at the task's base), each written atomically."""
    from .robot import Robot
    out = Path(out)
    d = evaluation.to_dict()
    d.update(extra)
    # strict JSON: a non-finite number is a bug to surface, not `Infinity` in a file that is then no JSON
    atomic_write(out / "result.json", json_text(d))
    atomic_write(out / "robot.urdf", Robot(evaluation.arrangement, task.base if task is not None else None).urdf())
    return out / "result.json"

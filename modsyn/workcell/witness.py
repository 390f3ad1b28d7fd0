"""The witness of a workcell: an arrangement and one joint solution per target, written beside each task file."""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from ..arrangement import Arrangement
from ..files import load_data_file
from ..task import Task


@dataclass(frozen=True)
class Witness:
    """An arrangement and one joint solution per target: the proof that a task is feasible."""

    arrangement: Arrangement
    joint_angles: tuple[tuple[float, ...], ...]

    def to_dict(self) -> dict:
        return {"module_set": self.arrangement.module_set.name, "arrangement": str(self.arrangement),
                "joint_angles": [list(q) for q in self.joint_angles]}

    @classmethod
    def from_dict(cls, d: dict, module_set) -> "Witness":
        return cls(Arrangement.parse(module_set, d["arrangement"]),
                   tuple(tuple(float(x) for x in q) for q in d["joint_angles"]))


@dataclass(frozen=True)
class Workcell:
    task: Task
    witness: Witness
    family: str
    scene: dict = field(default_factory=dict)  # the scene parameters as drawn (or given)

    def witness_dict(self) -> dict:
        return {"family": self.family, "task": self.task.name, **self.witness.to_dict(), "scene": self.scene}


def witness_path(task_path: str | Path) -> Path:
    """Where the witness of a task file is: in a subfolder, so that the folder's own files are all task files."""
    p = Path(task_path)
    return p.parent / "witnesses" / p.name


def load_witness(task_path: str | Path, module_set) -> Witness:
    return Witness.from_dict(load_data_file(witness_path(task_path)), module_set)

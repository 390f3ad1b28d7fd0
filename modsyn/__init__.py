"""modsyn: task-specific design of modular serial manipulators."""
from .module import Joint, Module, Origin, Shape
from .moduleset import ModuleSet
from .arrangement import Arrangement
from .task import Box, Grid, Target, Task, TaskError
from .robot import Robot

__version__ = "0.1.0"

__all__ = ["Arrangement", "Box", "Grid", "Joint", "Module", "ModuleSet", "Origin", "Robot", "Shape", "Target", "Task",
           "TaskError", "__version__"]

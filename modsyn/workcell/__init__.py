"""Workcells: seeded families of realistic scenes whose targets some arm of the catalogue provably reaches.

Families (parameters in docs/workcells.md; any may be fixed by keyword, the others are drawn):

- `shelf`: 2-4 boards at random heights between two side walls, with a back, turned by a random yaw about the
  vertical and open towards the robot; targets between the boards, tool axis pointing into the shelf.
- `table`: a thin table top on four legs with objects on it; top-down grasps just above the objects.
- `bins`: open boxes of thin walls on a stand; targets inside the bins, tool axis pointing down into them.
- `wall`: a thin wall with targets in front of it and behind it below its top (reach over), or a floor-to-ceiling
  cylindrical pillar with targets on both sides of it (reach around).
- `random-boxes`: boxes of random sizes, aspect ratios and orientations, some thin, with some spheres and cylinders,
  each placed near a target.

All but `random-boxes` stand on a floor below the base.

Construction (why no set is infeasible): a *witness* arm is drawn first, a random complete arrangement of the
catalogue with 4-6 joints, and its tip poses at random joint angles (core FK, `Robot.fk`) form a cloud. The scene is
placed around a pose of that cloud, then targets are picked among the cloud poses that suit the family (in a shelf
bay pointing in, above the table pointing down, ...); where the cloud is thin, poses accepted so far are perturbed
(their joint angles moved slightly) and the new FK poses re-checked like any other. A pose becomes a target only if,
at its joint angles, the witness is free of self-collision and of every obstacle grown by `CLEARANCE` (core collision
checker), its tip lies outside every grown obstacle, and, where the catalogue declares torque checks
(`"torque" in module_set.checks`), every static joint torque is within its limit. Obstacles added after the targets
(objects, random boxes) must pass the same test against every target chosen. A target is the exact FK pose, so the
witness reaches it with zero error; the witness arrangement and its joint angles per target come with the task
(`Workcell.witness`) and are written beside each task file (`witnesses/set-000.json`), for anyone to re-check.

The robot's surroundings stay free: no obstacle comes within `base_keepout(module_set)` of the base (the farthest
point of any base and the module mounted on it, plus 6 cm), so no arm is rejected for its first body. Scenes are
anchored within about 0.65 m of the base and the floor spans the grid's footprint, so that the obstacles lie mostly
in the protocol's grid, [-0.625, 0.625]^3 (docs/workcells.md gives the measured fractions).

One module per family (`shelf`, `table`, `bins`, `wall`, `random_boxes`), on the shared machinery of `arm` (the
witness arm, its cloud and the clearance rules) and `layout` (parameters, frame, floor, placing); `build` runs them.
"""
from .arm import CLEARANCE, base_keepout, torque_checked
from .build import FAMILIES, build_workcell, generate_workcell, generate_workcell_files, set_rng
from .witness import Witness, Workcell, load_witness, witness_path

__all__ = ["CLEARANCE", "FAMILIES", "Witness", "Workcell", "base_keepout", "build_workcell", "generate_workcell",
           "generate_workcell_files", "load_witness", "set_rng", "torque_checked", "witness_path"]

"""The catalogue commands of `modsyn`: `sets show` (an installed set or a catalogue file), `sets from-hrdf`,
`sets from-timor` (a catalogue file from HEBI's or Timor's formats) and `export hrdf` (a result for HEBI's tools)."""
from __future__ import annotations

import json
from pathlib import Path

import click

from .cli import UsageFailure, _registry, friendly, main, sets


@sets.command("show")
@click.argument("name")
@friendly
def sets_show(name):
    """Print each module of a set (an installed NAME or a catalogue FILE): kind, mass, joint limits and torque,
    allowed successors."""
    ms = _registry().module_set(name)
    click.echo(f"{ms.name}: {ms.description} (n_max {ms.n_max})")
    click.echo(f"{'#':>2}  {'module':<28} {'kind':<12} {'mass kg':>8}  {'joint (limits rad, peak Nm)':<30} successors")
    for i, m in enumerate(ms.modules):
        if m.joint:
            j = m.joint
            joint = f"[{j.lower:+.3f}, {j.upper:+.3f}] {j.peak_torque:g} Nm"
        else:
            joint = "-"
        succ = ", ".join(ms.successors(i)) or "-"
        click.echo(f"{i:>2}  {m.name:<28} {m.kind:<12} {m.mass:>8.3f}  {joint:<30} {succ}")


# -- HRDF and Timor catalogues ---------------------------------------------------------------------------------------
@sets.command("from-hrdf")
@click.argument("files", nargs=-1, required=True, type=click.Path())
@click.option("--name", required=True, help="name of the new module set")
@click.option("--out", type=click.Path(dir_okay=False), required=True, help="catalogue file to write (.json/.yaml)")
@click.option("--description", default="", help="one-line description of the set")
@click.option("--n-max", type=int, help="most modules in an arrangement (default 16, more if a file's arm is longer)")
@click.option("--overwrite", is_flag=True, help="replace OUT if it exists")
@friendly
def sets_from_hrdf(files, name, out, description, n_max, overwrite):
    """A module set from the HEBI parts of HRDF files (a kit inventory); each distinct element becomes a module."""
    from .hrdf import import_hrdf
    from .results import check_output_file
    imp = import_hrdf(files, name, description, n_max)
    check_output_file(Path(out), overwrite)
    imp.module_set.save(Path(out))
    ms = imp.module_set
    click.echo(f"wrote {out}: module set {ms.name}, {len(ms)} modules: {', '.join(ms.names)}")
    for robot, a, problem in zip(imp.robots, imp.arrangements, imp.problems):
        if a is not None:
            click.echo(f"  {robot.path.name}: {a}  ({a.n_joints} joints, {a.mass:.4f} kg)")
        else:
            click.echo(f"  {robot.path.name}: its chain is no arrangement of the set ({problem})")


@sets.command("from-timor")
@click.argument("modules_json", type=click.Path())
@click.option("--name", required=True, help="name of the new module set")
@click.option("--out", type=click.Path(dir_okay=False), required=True, help="catalogue file to write (.json/.yaml)")
@click.option("--description", default="", help="one-line description of the set")
@click.option("--n-max", type=int, default=16, show_default=True, help="most modules in an arrangement")
@click.option("--strict", is_flag=True, help="refuse the database if any module is unsupported (default: leave "
              "those out, each named with why)")
@click.option("--skip-unsupported", is_flag=True, hidden=True, help="the default; kept for older scripts")
@click.option("--overwrite", is_flag=True, help="replace OUT if it exists")
@friendly
def sets_from_timor(modules_json, name, out, description, n_max, strict, skip_unsupported, overwrite):
    """A module set from the serial modules of a Timor / CoBRA module database (modules.json); modules that cannot be
    kept are left out and named, each with why."""
    from .results import check_output_file
    from .timor import import_timor
    imp = import_timor(modules_json, name, description, n_max, skip_unsupported=not strict)
    check_output_file(Path(out), overwrite)
    imp.module_set.save(Path(out))
    ms = imp.module_set
    click.echo(f"wrote {out}: module set {ms.name}, {len(ms)} modules: {', '.join(ms.names)}")
    for why in imp.skipped:
        click.echo(f"  left out: {why}")
    for note in imp.notes:
        click.echo(f"  {note}")


@main.group("export")
def export_group():
    """Write a search result in another format."""


@export_group.command("hrdf")
@click.argument("result_dir", type=click.Path(file_okay=False))
@click.option("--out", type=click.Path(dir_okay=False), required=True, help="HRDF file to write")
@click.option("--set", "set_source", help="module set name or catalogue file (default: the result's module_set)")
@click.option("--overwrite", is_flag=True, help="replace OUT if it exists")
@friendly
def export_hrdf_command(result_dir, out, set_source, overwrite):
    """The arm of RESULT_DIR/result.json as an HRDF file for HEBI's tools (HEBI X-series modules only)."""
    from .arrangement import Arrangement
    from .files import atomic_write
    from .hrdf import export_hrdf
    from .results import check_output_file
    path = Path(result_dir) / "result.json"
    try:
        result = json.loads(path.read_text())
    except OSError as e:
        raise UsageFailure(f"{path}: cannot read ({e.strerror})")
    except json.JSONDecodeError as e:
        raise UsageFailure(f"{path}: not valid JSON: {e}")
    if not isinstance(result, dict) or "arrangement" not in result or "module_set" not in result:
        raise UsageFailure(f"{path}: needs 'module_set' and 'arrangement' (a modsyn search or evaluate result)")
    reg = _registry()
    if set_source:
        ms = reg.module_set(set_source)
    elif isinstance(result.get("module_set_file"), str):  # the result of a search with a catalogue file
        ms = reg.module_set(Path(result["module_set_file"]))
    else:
        ms = reg.module_set(result["module_set"])
    arrangement = Arrangement.from_names(ms, result["arrangement"])
    check_output_file(Path(out), overwrite)
    atomic_write(Path(out), export_hrdf(arrangement))
    click.echo(f"wrote {out}: {arrangement} ({arrangement.n_joints} actuators, {arrangement.mass:.4f} kg)")

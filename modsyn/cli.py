"""The `modsyn` command line. Every refusal is one line on stderr, `modsyn: error: ...`, and exit status 2 (click's own
usage errors included); a closed output pipe ends the command quietly.

Over 400 lines because it is every command's face: each command is a short function reading its options and calling
the core; the catalogue commands have their own file (`cli_catalogues.py`)."""
from __future__ import annotations

import errno
import functools
import json
import os
import sys
import time
import warnings
from pathlib import Path

import click

from . import __version__


class UsageFailure(click.ClickException):
    exit_code = 2

    def show(self, file=None):
        click.echo(f"modsyn: error: {self.format_message()}", err=True)


class Modsyn(click.Group):
    """The command group: click's errors (a bad `--seed abc`, a missing `--out`) as one line, plugin warnings as one
    line each, and a reader that closes the pipe (`modsyn sets | head -2`) ends the command without a word."""

    def main(self, args=None, prog_name=None, complete_var=None, standalone_mode=True, **extra):
        if not standalone_mode:
            return super().main(args, prog_name, complete_var, standalone_mode, **extra)
        with warnings.catch_warnings():
            warnings.showwarning = functools.partial(_show_warning, warnings.showwarning)
            try:
                code = super().main(args, prog_name, complete_var, standalone_mode=False, **extra)
            except click.ClickException as e:
                message = " ".join(e.format_message().split())
                hint = f" (see: {e.ctx.command_path} --help)" if isinstance(e, click.UsageError) and e.ctx else ""
                click.echo(f"modsyn: error: {message}{hint}", err=True)
                sys.exit(2)
            except click.Abort:
                click.echo("modsyn: error: aborted", err=True)
                sys.exit(1)
            except BrokenPipeError:
                _quiet_pipe()
            except OSError as e:
                if e.errno != errno.EPIPE:
                    raise
                _quiet_pipe()
        sys.exit(code if isinstance(code, int) else 0)


def _quiet_pipe():
    # the reader is gone: point stdout at /dev/null so the interpreter's final flush has nowhere to fail
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError):
        pass
    sys.exit(1)


def _show_warning(show, message, category, filename, lineno, file=None, line=None):
    from .registry import PluginWarning
    if issubclass(category, PluginWarning):
        click.echo(f"modsyn: warning: {message}", err=True)
    else:
        show(message, category, filename, lineno, file, line)


def friendly(fn):
    """Turn expected failures (bad files, unknown names, bad values) into one-line errors."""
    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        try:
            return fn(*args, **kwargs)
        except (click.ClickException, BrokenPipeError):
            raise
        except (ValueError, LookupError, OSError) as e:
            msg = e.args[0] if isinstance(e, KeyError) and e.args else str(e)
            raise UsageFailure(str(msg)) from None
        except Exception as e:  # a bug: still one line, unless asked for the traceback
            if os.environ.get("MODSYN_DEBUG"):
                raise
            raise UsageFailure(f"internal error: {type(e).__name__}: {e} (MODSYN_DEBUG=1 shows the traceback)") \
                from None
    return wrapper


def _registry():
    from .registry import registry
    return registry()


def _load_task(path):
    from .task import Task
    return Task.load(path)


def _parse_options(pairs, what):
    """`--option name=value` pairs as text; each plugin's option table types them (`Registry.options`)."""
    out = {}
    for p in pairs:
        k, sep, v = p.partition("=")
        if not sep or not k.strip():
            raise UsageFailure(f"{what} option {p!r}: expected NAME=VALUE")
        if k in out:
            raise UsageFailure(f"{what} option {k}: given twice ({out[k]!r} and {v!r})")
        out[k] = v
    return out


def _untyped(options: dict) -> dict:
    """Option text for a receiver without an option table (a trainer): JSON where it parses, else the string."""
    from .interfaces import Option
    return {k: Option(None, None, "").parse(v, k) for k, v in options.items()}


def _plugin(reg, group, name, pairs, what):
    """A plugin made from command-line option text, typed and checked by its option table."""
    return reg.create(group, name, **reg.options(group, name, _parse_options(pairs, what), text=True))


@click.group(cls=Modsyn, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="modsyn")
def main():
    """Design modular serial robots for a task."""


# -- plugins and catalogues ------------------------------------------------------------------------------------------
@main.command()
@friendly
def plugins():
    """List every installed plugin: group, name, description, source package."""
    rows = [(p.group, p.name, p.description, f"{p.package} {p.version}") for p in _registry().plugins()]
    widths = [max(len(r[i]) for r in rows + [("group", "name", "", "package")]) for i in (0, 1)]
    click.echo(f"{'group':<{widths[0]}}  {'name':<{widths[1]}}  package / description")
    for g, n, d, pkg in rows:
        click.echo(f"{g:<{widths[0]}}  {n:<{widths[1]}}  [{pkg}] {d}")


@main.group(invoke_without_command=True)
@click.pass_context
@friendly
def sets(ctx):
    """List module sets (`modsyn sets show NAME` for one)."""
    if ctx.invoked_subcommand is None:
        reg = _registry()
        for name in reg.module_set_names():
            ms = reg.module_set(name)
            click.echo(f"{name:<18} {len(ms):>3} modules  n_max {ms.n_max:<3} {ms.description}")


# -- tasks -----------------------------------------------------------------------------------------------------------
@main.group()
def tasks():
    """Task files: generate benchmark sets, check files."""


@tasks.command("generate")
@click.option("--seed", type=int, required=True, help="random seed; the same seed writes the same files")
@click.option("--count", type=int, default=50, show_default=True, help="number of task files")
@click.option("--targets", "n_targets", type=int, default=10, show_default=True, help="targets per task")
@click.option("--max-obstacles", type=int, default=10, show_default=True, help="occupied voxels: 0 to this many")
@click.option("--workcell", help="a workcell family instead of random voxels: shelf, table, bins, wall or "
                                 "random-boxes (docs/workcells.md)")
@click.option("--set", "set_name", help="with --workcell: the catalogue whose arms reach the targets (default hebi-11)")
@click.argument("outdir", type=click.Path(file_okay=False))
@friendly
def tasks_generate(seed, count, n_targets, max_obstacles, workcell, set_name, outdir):
    """Write the benchmark protocol's task sets into OUTDIR (or, with --workcell, workcells and their witnesses)."""
    from .task import generate_task_files
    if count < 1 or n_targets < 1 or max_obstacles < 0:
        raise UsageFailure("--count and --targets must be >= 1, --max-obstacles >= 0")
    if workcell is None:
        if set_name is not None:
            raise UsageFailure("--set applies to --workcell (protocol sets are the same for every catalogue)")
        paths = generate_task_files(outdir, seed, count, n_targets, max_obstacles)
        click.echo(f"wrote {len(paths)} task files to {outdir}")
        return
    if click.get_current_context().get_parameter_source("max_obstacles") == click.core.ParameterSource.COMMANDLINE:
        raise UsageFailure("--max-obstacles applies to protocol sets; a workcell family places its own obstacles")
    from .workcell import generate_workcell_files
    paths = generate_workcell_files(outdir, workcell, seed, count, _registry().module_set(set_name or "hebi-11"),
                                    n_targets)
    click.echo(f"wrote {len(paths)} {workcell} task files and their witnesses to {outdir}")


@tasks.command("check")
@click.argument("files", nargs=-1, required=True, type=click.Path())
@friendly
def tasks_check(files):
    """Validate task files; report each one's targets and obstacles."""
    for f in files:
        t = _load_task(f)
        if t.module_set:  # a name must be installed, a catalogue path must exist and load
            try:
                _registry().module_set(t.module_set, relative_to=Path(f).parent)
            except (ValueError, LookupError, OSError) as e:
                raise UsageFailure(f"module_set: {e} (in {f})") from None
        click.echo(f"{f}: ok, {len(t.targets)} targets, {len(t.grid.occupied)} occupied voxels, {len(t.boxes)} boxes")


# CoBRA task files (modsyn/cobra.py)
@tasks.command("from-cobra")
@click.argument("files", nargs=-1, required=True, type=click.Path())
@click.option("--out", "outdir", type=click.Path(file_okay=False), required=True, help="directory for the task files")
@friendly
def tasks_from_cobra(files, outdir):
    """CoBRA task JSON files to modsyn task files (OUT/<file name>); what is refused is named, per file."""
    from .cobra import CobraError, import_cobra
    from .files import save_data_file
    out, refused = Path(outdir), 0
    for f in files:
        try:
            imp = import_cobra(f)
        except CobraError as e:
            refused += 1
            click.echo(f"modsyn: error: {e}", err=True)
            continue
        out.mkdir(parents=True, exist_ok=True)
        path = out / f"{Path(f).stem}.json"
        save_data_file(imp.task.to_dict(), path)
        click.echo(f"{f}: wrote {path} ({len(imp.task.targets)} targets, {len(imp.task.obstacles)} obstacles)")
        for note in imp.notes:
            click.echo(f"  {note}")
    if refused:
        raise UsageFailure(f"{refused} of {len(files)} CoBRA file(s) refused (each named above)")


@tasks.command("to-cobra")
@click.argument("task_file", type=click.Path())
@click.option("--out", type=click.Path(dir_okay=False), required=True, help="CoBRA task JSON to write")
@friendly
def tasks_to_cobra(task_file, out):
    """A modsyn task file as a CoBRA task (full-pose targets; see modsyn/cobra.py for what has no CoBRA form)."""
    from .cobra import export_cobra
    from .files import atomic_write, json_text
    task = _load_task(task_file)
    atomic_write(Path(out), json_text(export_cobra(task)))
    click.echo(f"wrote {out}: {len(task.targets)} goals, {len(task.obstacles)} obstacles")


@tasks.command("whitman2020")
@click.option("--seed", type=int, required=True, help="random seed; the same seed and set write the same files")
@click.option("--count", type=int, default=20, show_default=True, help="number of CoBRA task files")
@click.option("--set", "set_name", default="hebi-11", show_default=True, help="the catalogue whose witness arms "
              "reach the goals")
@click.option("--goals", default="3,5", show_default=True, help="goals per task, drawn per task from these counts")
@click.option("--max-cubes", type=int, default=10, show_default=True, help="0.25 m cubes drawn per task: 0 to this")
@click.argument("outdir", type=click.Path(file_okay=False))
@friendly
def tasks_whitman2020(seed, count, set_name, goals, max_cubes, outdir):
    """Write Whitman2020-style CoBRA task files (full-pose goals by FK of a witness arm, 0.25 m grid cubes, q and tau
    limits) and their witnesses into OUTDIR (modsyn/workcell/whitman2020.py); import them with `tasks from-cobra`."""
    from .workcell.whitman2020 import generate_whitman2020_files
    try:
        counts = [int(g) for g in goals.split(",")]
    except ValueError:
        counts = []
    if not counts or min(counts) < 1:
        raise UsageFailure(f"--goals: expected whole numbers >= 1 separated by commas, got {goals!r}")
    if count < 1 or max_cubes < 0:
        raise UsageFailure("--count must be >= 1, --max-cubes >= 0")
    paths = generate_whitman2020_files(outdir, seed, count, _registry().module_set(set_name), counts, max_cubes)
    click.echo(f"wrote {len(paths)} Whitman2020-style CoBRA task files and their witnesses to {outdir}")


# -- evaluation ------------------------------------------------------------------------------------------------------
def _evaluator_stack(reg, names, module_set, options=(), task=None):
    from .evaluation import EvaluatorStack, default_evaluators
    names = list(names) or default_evaluators(module_set, task)
    opts = _parse_options(options, "evaluator")
    stack, used = [], set()
    for n in names:
        try:
            mine = reg.declared("evaluators", n, opts)
        except LookupError as e:
            if n in module_set.checks:  # the catalogue's data asked for it
                raise UsageFailure(f"module set {module_set.name}: checks: {e}") from None
            raise
        used |= set(mine)
        stack.append(reg.create("evaluators", n, **reg.options("evaluators", n, mine, text=True)))
    unused = set(opts) - used
    if unused:
        raise UsageFailure(f"--option {', '.join(sorted(unused))}: no chosen evaluator ({', '.join(names)}) has "
                           f"such an option")
    return EvaluatorStack(stack)


def _resolve_set(reg, set_name, task, task_file):
    """--set (a name, or a catalogue file from the working directory), else the task file's `module_set` (a name, or
    a catalogue file from the task file's folder)."""
    if set_name:
        return reg.module_set(set_name)
    if not task.module_set:
        raise UsageFailure("no module set: pass --set NAME|FILE or give the task file a `module_set`")
    return reg.module_set(task.module_set, relative_to=Path(task_file).parent)


def _set_record(reg, ms) -> dict:
    """What a result records of a catalogue that came from a file: the file, so `modsyn export` finds it again."""
    src = reg.file_of(ms)
    return {"module_set_file": src} if src else {}


OVERWRITE = click.option("--overwrite", is_flag=True,
                         help="replace the result files already in OUT (a directory holding other files is refused)")


@main.command()
@click.argument("task_file", type=click.Path())
@click.option("--set", "set_name", help="module set name or catalogue file (default: the task file's module_set)")
@click.option("--arrangement", "arrangement_text", required=True,
              help='modules in order, e.g. "base-up > X5-9 > link-0.50 > X5-9 > tool"')
@click.option("--evaluator", "evaluators", multiple=True, help="evaluator plugin, repeatable, in order")
@click.option("--option", "options", multiple=True, help="evaluator option NAME=VALUE, repeatable")
@click.option("--out", type=click.Path(file_okay=False), required=True, help="result directory")
@OVERWRITE
@friendly
def evaluate(task_file, set_name, arrangement_text, evaluators, options, out, overwrite):
    """Evaluate one arrangement on a task; writes OUT/result.json and OUT/robot.urdf."""
    from .arrangement import Arrangement
    from .results import check_result_dir, clear_result_dir, write_result
    check_result_dir(Path(out), overwrite)
    reg = _registry()
    task = _load_task(task_file)
    ms = _resolve_set(reg, set_name, task, task_file)
    arrangement = Arrangement.parse(ms, arrangement_text)
    if not arrangement.complete:
        raise UsageFailure(f"the arrangement must end with an end-effector: {arrangement}")
    stack = _evaluator_stack(reg, evaluators, ms, options, task)
    t0 = time.perf_counter()
    ev = stack.evaluate(arrangement, task)
    seconds = time.perf_counter() - t0
    clear_result_dir(Path(out), overwrite)
    path = write_result(Path(out), ev, {"task": task.name, "evaluations": stack.evaluations, "seconds": seconds,
                                        **_set_record(reg, ms)}, task)
    click.echo(f"{arrangement}: {'feasible' if ev.feasible else 'infeasible'}, {ev.n_reached}/{len(ev.targets)} "
               f"targets, cost {ev.cost:.4f}, {seconds * 1e3:.0f} ms -> {path}")


# -- search ----------------------------------------------------------------------------------------------------------
def default_method(reg, module_set, searcher: str | None, heuristic: str | None) -> tuple[str, str | None]:
    """(searcher, heuristic) for what the user left out. Where a learned network can score the catalogue
    (`CatalogueSpecific.available_for`: its own shipped network, else the universal one): the anytime search guided
    by it. Elsewhere (no network takes the catalogue, e.g. n_max above 16), with neither named: the genetic
    algorithm; a searcher that needs a heuristic then gets the NLP heuristic of Ha et al."""
    from .interfaces import CatalogueSpecific
    learned = False
    if "dqn" in reg.names("heuristics"):
        cls = reg.get_class("heuristics", "dqn")
        learned = isinstance(cls, CatalogueSpecific) and bool(cls.available_for(module_set))
    if searcher is None and heuristic is None and not learned:
        return "genetic", None
    return searcher or "anytime", heuristic or ("dqn" if learned else "ha-nlp")


class ProgressLine:
    """One live status line on a terminal; on a pipe, a line per improvement and one every few seconds."""

    def __init__(self, budget, stream=None):
        self.stream = stream or sys.stderr
        self.tty = self.stream.isatty()
        self.budget = budget
        self.last = 0.0
        self.first = None

    def event(self, e):
        if self.first is None:
            self.first = e
        if not self.tty:
            click.echo(f"  feasible: cost {e.cost:.4f} at {e.seconds:.2f} s after {e.evaluations} evaluations: "
                       f"{e.arrangement}", err=True)

    def tick(self, ctx):
        now = ctx.elapsed()
        if now - self.last >= (0.1 if self.tty else 5.0):
            self.last = now
            self.show(now, ctx.evaluations, ctx.best, bound=ctx.bound())

    def show(self, seconds, evaluations, best, final=False, bound=None):
        from .search import optimality_gap
        limit = f"/{self.budget.seconds:g}" if self.budget.seconds else ""
        ev_limit = f"/{self.budget.evaluations}" if self.budget.evaluations else ""
        gap = optimality_gap(best.cost if best else None, bound)
        bound = "" if bound is None else ", bound none feasible" if bound == float("inf") else f", bound {bound:.4f}"
        best = (f"best {best.cost:.4f}{bound}" + ("" if gap is None else f", gap {100 * gap:.0f}%")) if best else \
            f"no feasible robot yet{bound}"
        line = f"search {seconds:6.1f}{limit} s  evaluations {evaluations}{ev_limit}  {best}"
        if self.tty:
            click.echo("\r" + line.ljust(78), nl=final, err=True)
        else:
            click.echo(line, err=True)


@main.command("search")
@click.argument("task_file", type=click.Path())
@click.option("--set", "set_name", help="module set name or catalogue file (default: the task file's module_set)")
@click.option("--searcher", help="searcher plugin (default: anytime where a network takes the set: its own, else the "
                                 "universal one; else genetic)")
@click.option("--heuristic", help="heuristic plugin (default: dqn where a network takes the set, else ha-nlp for a "
                                  "searcher that needs one)")
@click.option("--evaluator", "evaluators", multiple=True,
              help="evaluator plugin, repeatable, in order (default: casadi-ik, plus torque for torque sets)")
@click.option("--option", "options", multiple=True, help="evaluator option NAME=VALUE, repeatable")
@click.option("--searcher-option", "searcher_options", multiple=True, help="searcher option NAME=VALUE")
@click.option("--heuristic-option", "heuristic_options", multiple=True, help="heuristic option NAME=VALUE")
@click.option("--time-limit", type=float, help="search seconds (default 60 when no budget is given)")
@click.option("--max-evaluations", type=int, help="complete robots to evaluate at most")
@click.option("--prove", is_flag=True, help="go on until the best robot is proven optimal (gap 0) or the budget "
                                            "ends; with no budget given, no time limit")
@click.option("--seed", type=int, default=0, show_default=True)
@click.option("--pictures/--no-pictures", default=True, show_default=True, help="write robot.png and robot.html")
@click.option("--out", type=click.Path(file_okay=False), required=True, help="result directory")
@OVERWRITE
@friendly
def search_command(task_file, set_name, searcher, heuristic, evaluators, options, searcher_options,
                   heuristic_options, time_limit, max_evaluations, prove, seed, pictures, out, overwrite):
    """Search for the cheapest robot that reaches every target of TASK_FILE."""
    from .results import check_result_dir, clear_result_dir, write_result
    from .search import Budget, search
    check_result_dir(Path(out), overwrite)
    reg = _registry()
    task = _load_task(task_file)
    ms = _resolve_set(reg, set_name, task, task_file)
    if time_limit is None and max_evaluations is None and not prove:
        time_limit = 60.0
    budget = Budget(time_limit, max_evaluations, prove=prove)
    stack = _evaluator_stack(reg, evaluators, ms, options, task)
    searcher, heuristic = default_method(reg, ms, searcher, heuristic)
    h = None if heuristic is None else _plugin(reg, "heuristics", heuristic, heuristic_options, "heuristic")
    searcher_opts = _parse_options(searcher_options, "searcher")
    if prove and "prove" in reg.get_class("searchers", searcher).options:
        searcher_opts.setdefault("prove", True)
    s = reg.create("searchers", searcher, **reg.options("searchers", searcher, searcher_opts, text=True))
    from .interfaces import Reports
    used = h.provenance(ms, task) if isinstance(h, Reports) else {}
    shown = "" if heuristic is None else " + " + heuristic + "".join(f" [{k} {v}]" for k, v in used.items()
                                                                    if k != "file")
    click.echo(f"searching {task.name} ({len(task.targets)} targets, {len(task.obstacles)} obstacles) with {ms.name}: "
               f"{searcher}{shown}, evaluators {' + '.join(stack.names)}", err=True)
    progress = ProgressLine(budget)
    result = search(task, ms, s, stack, h, budget, seed, on_event=progress.event, on_progress=progress.tick)
    progress.show(result.seconds, result.evaluations, result.best, final=True, bound=result.lower_bound)
    answer = result.answer
    if result.stats.get("unreachable"):
        raise UsageFailure(f"no robot of {ms.name} can do this task (proven before any evaluation): "
                           + "; ".join(result.stats["unreachable"]))
    if answer is None:
        raise UsageFailure("the search evaluated no complete robot within its budget")
    plugins_used = {"searcher": _plugin_entry(reg, s), "heuristic": None if h is None else {**_plugin_entry(reg, h),
                                                                                             **used},
                    "evaluators": [_plugin_entry(reg, e) for e in stack.evaluators]}
    extra = {"task": task.name, "searcher": searcher, "heuristic": heuristic, "seed": seed,
             "budget": {"seconds": budget.seconds, "evaluations": budget.evaluations},
             **result.summary(), "plugins": plugins_used, **_set_record(reg, ms)}
    if not result.feasible:
        extra["note"] = "no feasible robot found: this is the best infeasible one (most targets reached, then cheapest)"
    outdir = Path(out)
    clear_result_dir(outdir, overwrite)
    write_result(outdir, answer, extra, task)
    if pictures:
        from .picture import robot_html, robot_png
        robot_png(answer, task, outdir / "robot.png")
        # a motion evaluator's planned segments, animated; failed ones have no path to show
        paths = [s["path"] for s in answer.extra.get("motion", []) if s.get("success") and s.get("path")]
        robot_html(answer, task, outdir / "robot.html", paths=paths or None)
    status = "feasible" if result.feasible else "NO feasible robot; best infeasible"
    click.echo(f"{status}: {answer.arrangement}  cost {answer.cost:.4f}, {answer.n_reached}/{len(answer.targets)} "
               f"targets; {result.evaluations} evaluations in {result.seconds:.2f} s (stopped by {result.stopped_by})"
               f" -> {outdir}/result.json")


def _plugin_entry(reg, obj) -> dict:
    pkg, ver = reg.version_of(obj)
    return {"name": obj.name, "package": pkg, "version": ver}


# -- training --------------------------------------------------------------------------------------------------------
@main.command()
@click.option("--set", "set_name",
              help="train for this catalogue (name or file); default: across random kits (the universal network)")
@click.option("--init", help="start from these weights: a checkpoint path or a shipped name (e.g. universal)")
@click.option("--heuristic", default="dqn", show_default=True, help="a trainable heuristic plugin")
@click.option("--episodes", type=int, help="stop after this many episodes")
@click.option("--minutes", type=float, help="stop after this much wall time")
@click.option("--resume", is_flag=True, help="continue the run in OUT from its last checkpoint")
@click.option("--ray", "ray_address", metavar="ADDRESS",
              help="evaluate rollouts as Ray tasks: `local` starts Ray here, else a cluster address")
@click.option("--seed", type=int, default=0, show_default=True)
@click.option("--option", "options", multiple=True, help="training hyper-parameter NAME=VALUE (see the plugin)")
@click.option("--out", type=click.Path(file_okay=False), required=True, help="run directory")
@friendly
def train(set_name, init, heuristic, episodes, minutes, resume, ray_address, seed, options, out):
    """Train a learned heuristic; OUT gets best.pt (kept by validation), last.pt, buffer.npz, log.csv."""
    reg = _registry()
    ms = reg.module_set(set_name) if set_name else None
    cls = reg.get_class("heuristics", heuristic)
    from .interfaces import Trainable
    if not isinstance(cls, Trainable):
        raise UsageFailure(f"heuristic {heuristic} is not trainable")
    extra = {k: v for k, v in (("init", init), ("ray", ray_address)) if v}
    summary = cls.train(module_set=ms, out=out, episodes=episodes, minutes=minutes, resume=resume, seed=seed,
                        **extra, **_untyped(_parse_options(options, "training")))
    best = summary["best_validation"]
    click.echo(f"trained {summary['episodes']} episodes in {summary['wall_seconds'] / 60:.1f} min; best validation "
               f"{best['found']}/{best['of']} sets solved"
               + (f", {best['evaluations_to_first']:.1f} evaluations to first" if best["found"] else "")
               + f" (at {best['episodes']} episodes) -> {out}/best.pt")


# -- benchmark -------------------------------------------------------------------------------------------------------
@main.command("bench")
@click.option("--set", "set_names", multiple=True,
              help="module set, repeatable or comma-separated (default: hebi-11 and hebi-16-torque)")
@click.option("--methods", "methods", multiple=True,
              help="SEARCHER[OPTS]+HEURISTIC[OPTS] (best-first+dqn, anytime[prove=true]+dqn[weights=universal]) "
                   "or SEARCHER (genetic), repeatable or comma-separated (default per set: the protocol's; dqn "
                   "only where a network takes the set)")
@click.option("--sets", "sets_dir", type=click.Path(file_okay=False), help="directory of task files")
@click.option("--generate", nargs=2, type=int, metavar="SEED COUNT",
              help="generate COUNT protocol task sets from SEED into OUT/tasks")
@click.option("--targets", "n_targets", type=int,
              help="targets per generated task set (default 10, the protocol's; for scaling studies)")
@click.option("--budget", type=float, help="search seconds per run (default 300 unless --max-evaluations is given)")
@click.option("--max-evaluations", type=int, help="complete robots evaluated per run at most")
@click.option("--stop-at-first", is_flag=True,
              help="end each run at its first feasible robot (time-to-first studies; best cost is then its cost)")
@click.option("--workers", type=int, help="parallel worker processes (default: one per core)")
@click.option("--ray", "ray_address", metavar="ADDRESS",
              help="run on a Ray cluster (ray.init(address=...)); `local` starts one here with --workers CPUs")
@click.option("--seed", type=int, default=0, show_default=True, help="search seed of every run")
@click.option("--option", "options", multiple=True,
              help="evaluator option NAME=VALUE for every run (e.g. retry_restarts=0), repeatable")
@click.option("--progress/--no-progress", default=True, show_default=True, help="progress bar on stderr")
@click.option("--out", type=click.Path(file_okay=False), required=True,
              help="benchmark directory: runs/, runs.csv, table.md, plots; re-run to resume")
@friendly
def bench(set_names, methods, sets_dir, generate, n_targets, budget, max_evaluations, stop_at_first, workers, ray_address, seed,
          options, progress, out):
    """The paper's comparison benchmark (Table 1): every method on every task set with the same budget."""
    from .bench import generate_sets, run_benchmark, task_files_in
    from .search import Budget
    if bool(sets_dir) == bool(generate):
        raise UsageFailure("give the task sets: --sets DIR or --generate SEED COUNT (one of them)")
    if n_targets is not None and not generate:
        raise UsageFailure("--targets applies to --generate; task files given with --sets have their own targets")
    task_files = generate_sets(out, *generate, n_targets or 10) if generate else task_files_in(sets_dir)
    if budget is None and max_evaluations is None:
        budget = 300.0
    summary = run_benchmark(out, task_files, set_names, methods, Budget(budget, max_evaluations, stop_at_first), seed,
                            workers, ray_address, progress, log=lambda m: click.echo(m, err=True),
                            evaluator_options=_parse_options(options, "evaluator"))
    click.echo(f"{summary.total} runs: {summary.ran} run now, {summary.skipped} already done"
               + (f", {len(summary.failures)} failed" if summary.failures else "")
               + f" -> {Path(out) / 'table.md'}")
    if summary.failures:
        label, error = summary.failures[0]
        raise UsageFailure(f"{len(summary.failures)} run(s) failed (first: {label}: {error}); the others are "
                           f"written, re-run the same command to retry the failed ones")


# the catalogue commands (sets show, sets from-*, export) live in their own room
from . import cli_catalogues  # noqa: E402,F401  (registers them on `sets` and `main`)


if __name__ == "__main__":
    main()

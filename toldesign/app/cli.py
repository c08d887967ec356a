"""The `toldesign` command line: thin wrappers that load, call the public API, and print.

Text comes from `report`, JSON from each result's `to_dict()`; the core's errors name its
parameters (`samples`, `held`, ...), which `_flag` maps to this command line's options.
Each command imports the layers it runs when it runs (`toldesign list` needs no numpy).
"""

import contextlib
import errno
import json
import os
import shlex
import sys
import warnings
from pathlib import Path
from typing import TYPE_CHECKING

import click

from ..errors import InputError, Note, ToldesignError, install_hint
from ..model import bundled
from ..model.names import SEMANTICS
from . import report
from . import reproduce as paper
from .printable import printable

if TYPE_CHECKING:
    from ..model.problem import Problem

__all__ = ["cli", "main"]

# the core's parameter names -> this command line's options
FLAGS = {"problem": "PROBLEM", "samples": "--samples", "certify": "--certify", "x": "--x",
         "y": "--y", "held": "--hold", "tolerances": "--tolerance", "out": "--out",
         "figures": "--figures", "junit": "--junit", "targets": "FILE_OR_NAME",
         "semantics": "--semantics", "scheduler": "--scheduler", "precision": "--precision",
         "relative_precision": "--relative-precision", "max_draws": "--max-draws",
         "envelope": "--envelope", "from": "--from", "to": "--to", "steps": "--steps",
         "grid": "--grid", "samples_per_cell": "--samples-per-cell", "x_range": "--x-range",
         "y_range": "--y-range", "versus_joint_box": "--versus-joint-box",
         "store": "--store"}


def _flag(exc: ToldesignError) -> ToldesignError:
    """The error with its field named as the command line's option, where it is one."""
    if not isinstance(exc, InputError):
        return exc
    head, sep, rest = exc.field.partition(" ")
    if head not in FLAGS:
        return exc
    return InputError(FLAGS[head] + sep + rest, exc.message)


EXIT_CODES = """\b
Exit codes, the same for every command:
  0    success: every envelope passes, a solve succeeds, every expectation holds
  1    a check failed (an envelope of analyze or validate, an expectation of check,
       an entry of reproduce --check); the full table is still printed
  2    the input is refused: bad input, an infeasible or unbounded problem
  3    an internal error (a bug: please report it, with TOLDESIGN_DEBUG=1)
  130  interrupted"""
CHECK_FAILED, REFUSED, INTERNAL, INTERRUPTED = 1, 2, 3, 130
# a write that fails for want of room or a device: the output cannot be written
UNWRITABLE = {errno.ENOSPC, errno.EDQUOT, errno.EFBIG, errno.EIO}


class _Group(click.Group):
    """Turns every ToldesignError, and click's usage errors, into one line on stderr and
    exit code 2; a bug into one line and exit code 3; an interrupt into 130."""

    def main(self, *args, **kwargs):
        with _notes():
            return self._main(*args, **kwargs)

    def _main(self, *args, **kwargs):
        kwargs["standalone_mode"] = False
        try:
            code = super().main(*args, **kwargs)  # an exit code, once ctx.exit has run
            if isinstance(code, int):
                raise SystemExit(code)
            return code
        except click.exceptions.NoArgsIsHelpError as exc:  # bare `toldesign`: the help
            click.echo(exc.ctx.get_help())
            raise SystemExit(0) from None
        except click.UsageError as exc:
            hint = f" (see `{exc.ctx.command_path} --help`)" if exc.ctx else ""
            click.echo(f"toldesign: error: {exc.format_message()}{hint}", err=True)
            raise SystemExit(REFUSED) from None
        except click.exceptions.Exit as exc:
            raise SystemExit(exc.exit_code) from None
        except (click.Abort, KeyboardInterrupt):
            click.echo("toldesign: interrupted", err=True)
            raise SystemExit(INTERRUPTED) from None

    def invoke(self, ctx):
        try:
            return super().invoke(ctx)
        except ToldesignError as exc:
            click.echo(f"toldesign: error: {printable(str(_flag(exc)))}", err=True)
            ctx.exit(REFUSED)
        except BrokenPipeError:  # `toldesign list | head -1`: the reader has gone, quietly
            os.dup2(os.open(os.devnull, os.O_WRONLY), 1)
            ctx.exit(0)  # (click would take it for a failure, exit 1)
        except (click.exceptions.Exit, click.ClickException, click.Abort, KeyboardInterrupt):
            raise
        except OSError as exc:
            if exc.errno not in UNWRITABLE:
                raise
            click.echo(f"toldesign: error: output: cannot be written ({exc.strerror})",
                       err=True)  # e.g. `toldesign list > /dev/full`
            ctx.exit(REFUSED)
        except Exception as exc:  # a bug: say so in one line; TOLDESIGN_DEBUG=1 shows where
            if os.environ.get("TOLDESIGN_DEBUG"):
                raise
            click.echo(f"toldesign: internal error ({type(exc).__name__}: {exc}); please "
                       "report it, with TOLDESIGN_DEBUG=1 for the traceback", err=True)
            ctx.exit(INTERNAL)


@contextlib.contextmanager
def _notes():
    """Python warnings never reach stderr as Python prints them: toldesign's own notices
    (`Note`, e.g. the fall-back to the CasADi VM) are one line each, `toldesign: note: ...`,
    each text once; every other warning is silenced (TOLDESIGN_DEBUG=1 shows them)."""
    debug = bool(os.environ.get("TOLDESIGN_DEBUG"))
    python_shows = warnings.showwarning
    shown: set[str] = set()

    def show(message, category, filename, lineno, file=None, line=None):
        if issubclass(category, Note):
            text = " ".join(str(message).split())
            if text not in shown:
                shown.add(text)
                click.echo(f"toldesign: note: {printable(text)}", err=True)
        elif debug:
            python_shows(message, category, filename, lineno, file, line)

    with warnings.catch_warnings():
        warnings.simplefilter("default" if debug else "ignore")
        warnings.simplefilter("always", Note)
        warnings.showwarning = show
        yield


@click.group(cls=_Group, epilog=EXIT_CODES)
@click.version_option(package_name="toldesign")
def cli():
    """Joint-tolerance design for robot manipulators (Benhabib, Fenton & Goldenberg 1987)."""


def _failed_if(failed: bool) -> None:
    """Exit with CHECK_FAILED once the output is printed, if a check failed."""
    if failed:
        click.get_current_context().exit(CHECK_FAILED)


problem_argument = click.argument("problem", metavar="PROBLEM")
json_option = click.option("--json", "as_json", is_flag=True, help="Print JSON (SI units).")
tolerance_option = click.option(
    "--tolerance", "-t", "tolerances", multiple=True, metavar="JOINT=VALUE",
    help="A joint tolerance, e.g. q1=0.5mm or q4=20arcsec (bare numbers: m, rad). "
         "Joints not given are exact (0).")
semantics_option_override = click.option(
    "--semantics", type=click.Choice(SEMANTICS), default=None,
    help="Override the problem's [allocation] semantics.")
semantics_option = click.option(
    "--semantics", type=click.Choice(SEMANTICS), default="worst-case", show_default=True,
    help="worst-case: exact over the joint-error box; paper: eq. 17 as printed; abs-bound: "
         "eq. 26's conservative bound; statistical: random joint errors, [allocation.statistical]."
)


def _strictly(ctx, param, value):
    if value:  # for the whole command: loading, analysing, solving
        from ..errors import strict

        ctx.with_resource(strict())
    return value


strict_option = click.option(
    "--strict", is_flag=True, expose_value=False, callback=_strictly,
    help="Refuse (exit 2) what would be a note that the input is likely not what was meant: "
         "a bare number very likely in another unit, an optimum no envelope limits (as "
         "[options] strict = true in the file does).")


samples_option = click.option(
    "--samples", type=click.IntRange(1), default=None,
    help="Sample this many configurations instead of [workspace].samples (more than "
         "200,000 are streamed in bounded memory).")


def _progress(unit: str = "configurations"):
    """Progress of streamed passes on a terminal's stderr (nothing when it is not one), in
    configurations or (a task workspace's) poses."""
    if not sys.stderr.isatty():
        return None

    def show(stage: str, done: int, total: int) -> None:
        end = "\n" if done >= total else ""
        click.echo(f"\r{stage}: {done:,} of {total:,} {unit} ({done / total:.0%})",
                   err=True, nl=False)
        if end:
            click.echo(err=True)

    return show


def _load(name_or_path: str, samples: int | None = None) -> "Problem":
    from ..model.loader import load_problem

    problem = load_problem(name_or_path)
    return problem if samples is None else problem.with_samples(samples)


def _echo(text: str, err: bool = False) -> None:
    """Text for the terminal, the problem file's control characters escaped (`printable`)."""
    click.echo(printable(text, keep="\n"), err=err)


def parse_assignments(values, flag: str):
    """`model.tolerances.parse_assignments`, imported when a command uses it."""
    from ..model.tolerances import parse_assignments as parse

    return parse(values, flag)


def _print_json(data: dict) -> None:
    click.echo(json.dumps(data, indent=2))


@cli.command("list")
@json_option
def list_problems(as_json):
    """List the bundled problems."""
    listed = bundled.summaries()
    if as_json:
        _print_json(listed)
        return
    _echo(report.table(("name", "joints", "robot", "kinematics from"),
                       [(p["name"], _joint_count(p), p["robot"], _shortened(p["source"]))
                        for p in listed["problems"]]))
    click.echo("(toldesign show NAME: the problem's title, envelopes and allocation)")


def _joint_count(summary: dict) -> str:
    """"6", or "6 + 4 geometric" with geometric tolerance contributors."""
    extra = summary["geometric"]
    return f"{summary['joints']}" + (f" + {extra} geometric" if extra else "")


def _shortened(text: str, width: int = 64) -> str:
    text = " ".join(text.split()) or "-"
    return text if len(text) <= width else text[:width - 3].rstrip() + "..."


@cli.command()
@strict_option
@problem_argument
@json_option
def show(problem, as_json):
    """Show a problem's robot, joints, workspace and envelopes."""
    p = _load(problem)
    if as_json:
        _print_json(p.to_dict())
        return
    _echo(report.problem(p))


@cli.command("init")
@click.option("--dh", type=click.Path(dir_okay=False, path_type=Path), default=None,
              metavar="FILE.csv", help="A DH table: columns name, type, a, alpha, d, theta "
              "(optionally lower, upper), units in the header: a [mm], alpha [deg].")
@click.option("--convention", type=click.Choice(["standard", "modified"]),
              default="standard", show_default=True, help="The DH table's convention.")
@click.option("--ets", default=None, metavar="TEXT",
              help='An ETS string, e.g. "rz(q1) tx(0.4 m) rz(q2) tx(0.3 m)".')
@click.option("--urdf", "urdf_file", type=click.Path(dir_okay=False, path_type=Path),
              default=None, metavar="FILE", help="A URDF (with --base and --tip).")
@click.option("--base", default=None, metavar="LINK", help="The URDF chain's base link.")
@click.option("--tip", default=None, metavar="LINK", help="The URDF chain's tip link.")
@click.option("--name", default=None, help="The robot's name (default: the file's).")
@click.option("--out", type=click.Path(dir_okay=False, path_type=Path), required=True,
              metavar="FILE.toml", help="The problem file to write.")
@click.option("--force", is_flag=True, help="Replace --out if it exists.")
def init_command(dh, convention, ets, urdf_file, base, tip, name, out, force):
    """Write a commented problem file from a robot's kinematics, to edit and solve: a
    0.1 mm sphere at the tool, 2000 Sobol samples, one tolerance per joint type; limits
    the input lacks +-180 deg and +-0.5 m, said in a comment."""
    from . import init_problem

    init_problem.write(out, dh=dh, convention=convention, ets=ets, urdf_file=urdf_file,
                       base=base, tip=tip, name=name, force=force,
                       command=shlex.join(["toldesign", *sys.argv[1:]])
                       if sys.argv[1:2] == ["init"] else "toldesign init")
    click.echo(f"wrote {out}; next: toldesign solve {out} --strict", err=True)


@cli.command()
@strict_option
@problem_argument
@tolerance_option
@semantics_option
@samples_option
@click.option("--contributions", "with_contributions", is_flag=True,
              help="Also each contributor's share of each envelope's worst error: at the "
                   "worst configuration, median and largest over the workspace.")
@click.option("--out", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="With --contributions: also draw them as a bar chart (.png or .svg).")
@json_option
def analyze(problem, tolerances, semantics, samples, with_contributions, out, as_json):
    """Direct analysis: the worst task-space error of given joint tolerances."""
    from . import contributions_view, style

    if out is not None:
        if not with_contributions:
            raise InputError("--out", "draws the contributions: add --contributions")
        style.check_target(out)  # refused now, not after the analysis
    p = _load(problem, samples)
    result = p.analyze(parse_assignments(tolerances, "--tolerance"), semantics,
                       _progress(p.sampler.unit if p.streamed else "configurations"),
                       contributions=with_contributions)
    if out is not None:
        contributions_view.draw(result, out)
    if as_json:
        _print_json(result.to_dict())
    else:
        _echo(report.analysis(result))
        if with_contributions:
            _echo("\n" + contributions_view.text(result))
    _failed_if(not result.passed)


@cli.command()
@strict_option
@problem_argument
@semantics_option_override
@click.option("--certify", is_flag=True,
              help="Also search the continuous joint box for configurations the samples "
                   "missed, and re-solve until none overruns (1 + 1e-6).")
@samples_option
@click.option("--scheduler", default=None, metavar="ADDRESS",
              help="Spread a streamed workspace's passes over the workers of the Dask "
                   "scheduler at ADDRESS, e.g. tcp://host:8786 (the studies extra).")
@click.option("--cross-check", is_flag=True,
              help="Also solve each ray as a convex program (cvxpy), which must agree with "
                   "its closed form to 1e-6 (JSON: scale, cross_checked).")
@click.option("--versus-joint-box", "versus", is_flag=True,
              help="A task-space workspace: also solve over the joint box, and print both, "
                   "how much looser the task's allocation is, and where the box's is set.")
@click.option("--prove", "proved", is_flag=True,
              help="Certify, then prove each answer over the whole joint and error boxes "
                   "(as `toldesign prove`), shrinking it until proved <= 1.")
@click.option("--budget", type=click.FloatRange(0, min_open=True), default=60.0,
              show_default=True, help="With --prove: seconds for each proof.")
@click.option("--gap", type=click.FloatRange(0, min_open=True), default=1e-2,
              show_default=True, help="With --prove: each proof's gap.")
@json_option
def solve(problem, semantics, certify, samples, scheduler, cross_check, versus, proved, budget,
          gap, as_json):
    """Inverse analysis: the largest joint tolerances that keep every envelope."""
    from ..kinematics.workspace import IN_MEMORY

    p = _load(problem, samples)
    if versus:
        from . import joint_box

        comparison = joint_box.compare(p, semantics, certify)
        _print_json(comparison.to_dict()) if as_json else click.echo(joint_box.text(comparison))
        return
    if scheduler is not None and not p.streamed:
        warnings.warn(Note(f"--scheduler spreads streamed workspaces (more than "
                           f"{IN_MEMORY:,} samples); these {p.size:,} are solved here"),
                      stacklevel=1)
        scheduler = None
    if scheduler is not None:
        from .distributed import on_cluster

        with on_cluster(scheduler, problem, samples) as spread:
            solution = p.solve(semantics, certify=certify,
                               progress=_progress(p.sampler.unit), spread=spread,
                               cross_check=cross_check, prove=proved, budget=budget, gap=gap)
    else:
        solution = p.solve(semantics, certify=certify,
                           progress=_progress(p.sampler.unit if p.streamed else
                                              "configurations"), cross_check=cross_check,
                           prove=proved, budget=budget, gap=gap)
    if as_json:
        _print_json(solution.to_dict())
        return
    _echo(report.solution(solution))


@cli.command("validate")
@strict_option
@problem_argument
@tolerance_option
@click.option("--uniform", "uniform_samples", type=click.IntRange(0, 10_000), default=0,
              show_default=True,
              help="Uniform joint errors inside the box per configuration, besides its vertices.")
@click.option("--seed", type=click.IntRange(min=0), default=0, show_default=True,
              help="Seed of --uniform.")
@samples_option
@json_option
def validate_command(problem, tolerances, uniform_samples, seed, samples, as_json):
    """Nonlinear check: the real errors of given tolerances through the exact kinematics."""
    p = _load(problem, samples)
    result = p.validate(parse_assignments(tolerances, "--tolerance"), uniform_samples, seed)
    if as_json:
        _print_json(result.to_dict())
    else:
        _echo(report.validation(result))
    for note in result.notes:  # the ratios not given ("-", JSON null), and why
        click.echo(f"toldesign: note: {printable(note)}", err=True)
    _failed_if(not result.passed)


def _prove_progress():
    """The search's state on a terminal's stderr, one line rewritten (nothing on a pipe)."""
    if not sys.stderr.isatty():
        return None
    from .proof_view import progress_line

    def show(state: dict) -> None:
        click.echo("\r" + progress_line(state).ljust(78), err=True, nl=False)

    return show


@cli.command("prove")
@problem_argument
@tolerance_option
@click.option("--budget", type=click.FloatRange(0, min_open=True), default=60.0,
              show_default=True, help="Seconds for all the envelopes together.")
@click.option("--gap", type=click.FloatRange(0, min_open=True), default=1e-3, show_default=True,
              help="Stop when each upper bound is within this fraction of its lower bound.")
@click.option("--proof", "proof_file", type=click.Path(dir_okay=False, path_type=Path),
              default=None, help="Also write the proof (the partition, every leaf's bound) "
                                 "for `toldesign check-proof`.")
@semantics_option
@json_option
def prove_command(problem, tolerances, budget, gap, proof_file, semantics, as_json):
    """Proved bounds: each envelope's largest utilisation over the whole joint box and the
    whole joint-error box, through fk(q + dq), in outward-rounded interval arithmetic;
    exit 0 when every envelope is proved <= 1, 1 when one is disproved or left open."""
    from .proof_view import text

    if proof_file is not None:
        _writable(proof_file)
    p = _load(problem)
    progress = _prove_progress()
    result = p.prove(parse_assignments(tolerances, "--tolerance"), budget, gap, semantics,
                     progress)
    if progress is not None:
        click.echo(err=True)
    if proof_file is not None:
        proof_file.write_text(json.dumps(result.file_dict()))
        click.echo(f"wrote {proof_file}", err=True)
    if as_json:
        _print_json(result.to_dict())
    else:
        click.echo(text(result))
    _failed_if(not result.passed)


def _writable(path: Path) -> None:
    """Refuse an output file that cannot be written, before any work."""
    if path.exists() and path.is_dir() or not path.parent.is_dir():
        raise InputError("--proof", f"cannot write {path}: no such folder")


@cli.command("check-proof")
@click.argument("proof_file", metavar="FILE", type=click.Path(dir_okay=False, path_type=Path))
@click.option("--iv-leaves", type=click.IntRange(0), default=1000, show_default=True,
              help="Leaves per envelope re-checked with mpmath's iv too (all, below this).")
@json_option
def check_proof_command(proof_file, iv_leaves, as_json):
    """Re-check a proof file (`prove --proof`) with other interval libraries: every leaf
    with Codac, a sample with mpmath's iv, and the leaves' cover of the box; exit 1 naming
    the first leaf that is not confirmed (the prove extra)."""
    from ..analysis.check_proof import check_proof
    from ..model.loader import read_text_file
    from .proof_view import check_text

    try:
        data = json.loads(read_text_file(proof_file, 2**31, "proof file"))
    except json.JSONDecodeError as exc:
        raise InputError("FILE", f"{proof_file} is not JSON: {exc}") from None
    result = check_proof(data, iv_leaves)
    if as_json:
        _print_json(result.to_dict())
    else:
        click.echo(check_text(result))
    _failed_if(not result.passed)


@cli.command("yield")
@strict_option
@problem_argument
@tolerance_option
@click.option("--precision", type=click.FloatRange(0, 0.5, min_open=True), default=1e-3,
              show_default=True,
              help="Draw until every yield's 95 % interval has at most this half-width.")
@click.option("--relative-precision", type=click.FloatRange(0, 1, min_open=True),
              default=None, help="And at most this fraction of its defects per million.")
@click.option("--max-draws", type=click.IntRange(10_000, 100_000_000), default=1_000_000,
              show_default=True, help="Stop drawing here, precision reached or not (said).")
@click.option("--seed", type=click.IntRange(min=0), default=0, show_default=True,
              help="Seed of the configurations and joint errors drawn.")
@samples_option
@json_option
def yield_command(problem, tolerances, precision, relative_precision, max_draws, seed,
                  samples, as_json):
    """Yield and Cp/Cpk of given tolerances: worst case, RSS and Monte Carlo through
    J dq and fk(q + dq), under [allocation.statistical]'s joint errors."""
    from . import capability_report

    p = _load(problem, samples)
    result = p.capability(parse_assignments(tolerances, "--tolerance"), precision,
                          relative_precision, max_draws, seed)
    if as_json:
        _print_json(result.to_dict())
    else:
        _echo(capability_report.capability(result))
    for note in result.notes:  # the cap stopped the draws before the precision
        click.echo(f"toldesign: note: {printable(note)}", err=True)


@cli.command("reproduce")
@click.argument("study", type=click.Choice(["benhabib1987"]))
@click.option("--overrun-samples", type=click.IntRange(1, 10_000_000),
              default=paper.OVERRUN_SAMPLES, show_default=True,
              help="Fresh random configurations for the paper-overrun column.")
@click.option("--figures", type=click.Path(file_okay=False, path_type=Path), default=None,
              help="Also write Figs. 9 and 10 (exact domains) as PNG and SVG into this folder.")
@click.option("--check", "run_checks", is_flag=True,
              help="Also hold the paper problems' expectations (Tables I and II as printed, "
                   "within what the print allows) and exit 1 if one fails.")
@json_option
def reproduce_command(study, overrun_samples, figures, run_checks, as_json):
    """The paper's Tables I and II: printed, recomputed in its reading, and exact."""
    if figures is not None:
        from . import figures as paper_figures

        paper_figures.prepare(figures)  # refused now, not after the tables are computed
    reproduction = paper.reproduce(overrun_samples)
    if figures is not None:
        written = paper_figures.write(figures, reproduction.table_two)
        click.echo(f"wrote {', '.join(written)}", err=True)
    if as_json:
        _print_json(reproduction.to_dict())
    else:
        _echo(report.reproduction(reproduction))
    if run_checks:
        from . import check

        outcomes = [o for name in paper.PROBLEMS for o in check.check_problem(_load(name))]
        _echo(check.summary(outcomes, len(paper.PROBLEMS)), err=as_json)
        _failed_if(not all(o.passed for o in outcomes))


@cli.command("cache")
@click.option("--clear", is_flag=True,
              help="Remove every compiled kernel and Sobol draw in the cache.")
@json_option
def cache_command(clear, as_json):
    """The cache of compiled kernels and small Sobol draws: its folder, files and size
    against its cap ($TOLDESIGN_CACHE_MB, least recently used evicted first)."""
    from ..kinematics import compiled

    if clear:
        count = compiled.clear_cache()
        click.echo(f"removed {count} files from {compiled.cache_dir()}", err=True)
    state = compiled.cache_state()
    if as_json:
        _print_json(state.to_dict())
        return
    click.echo(f"cache: {state.folder}\n{len(state.libraries)} libraries, "
               f"{len(state.draws)} Sobol draws, "
               f"{state.size / 2**20:.1f} MB of {state.limit / 2**20:.0f} MB "
               "(least recently used evicted first; TOLDESIGN_CACHE_MB sets the cap)")


@cli.command("check")
@strict_option
@click.argument("targets", nargs=-1, required=True, metavar="FILE_OR_NAME...")
@click.option("--junit", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Also write the outcomes as JUnit XML (one testcase per expectation).")
def check_command(targets, junit):
    """Hold every expectation ([[expect]]) of the problem files given (or found in folders,
    recursively): one line each, exit 1 if any fails. Problems are checked side by side in
    forked workers, one per core ($TOLDESIGN_WORKERS)."""
    from ..kinematics import parallel
    from . import check

    files, skipped = check.problem_files(list(targets))
    if junit is not None:  # an output that cannot be written is found before any solve
        check.ensure_writable(junit)
    problems = [_load(path) for path in files]  # every file valid before any runs
    # forked workers only from the command's own process, which has solved nothing yet
    outcomes = check.check_problems(problems, parallel.workers() if _OWN_PROCESS else 1)
    _echo(check.summary(outcomes, len(files), len(skipped)))
    if junit is not None:
        check.write_junit(outcomes, junit)
        click.echo(f"wrote {junit}", err=True)
    _failed_if(not all(o.passed for o in outcomes))


@cli.command()
@strict_option
@problem_argument
@click.option("--x", "x", required=True, metavar="GROUP", help="The group on the x axis.")
@click.option("--y", "y", required=True, metavar="GROUP", help="The group on the y axis.")
@click.option("--hold", "held", multiple=True, metavar="JOINT=VALUE",
              help="Hold a joint outside both groups at this tolerance (default: "
                   "[allocation].fixed, else 0).")
@semantics_option_override
@click.option("--out", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Also draw the domain into this .png or .svg file.")
@json_option
def domain(problem, x, y, held, semantics, out, as_json):
    """The exact feasible domain of two joint groups: vertices and active pieces."""
    p = _load(problem)
    if out is not None:
        from . import figures, style

        style.check_target(out)  # refused now, not after the domain is computed
    result = p.domain(x, y, parse_assignments(held, "--hold"), semantics)
    if out is not None:
        figures.draw_domain(result, out)
    if as_json:
        _print_json(result.to_dict())
        return
    _echo(report.domain(result))
    if out is not None:
        click.echo(f"wrote {out}", err=True)


@cli.command("report")
@strict_option
@problem_argument
@tolerance_option
@click.option("--certify", is_flag=True, help="Certify the solve (without --tolerance).")
@click.option("--result", type=click.IntRange(0), default=None,
              help="Which result of a ratio sweep the report is about (default: the "
                   "binding ray, where every group binds).")
@click.option("--domain-x", default=None, metavar="GROUP",
              help="The domain's x group (default: the allocation's first).")
@click.option("--domain-y", default=None, metavar="GROUP",
              help="The domain's y group (default: its second).")
@click.option("--map-x", default=None, metavar="JOINT",
              help="The map's x joint (default: of the two along which the worst "
                   "utilisation varies most over the samples, the first in the robot).")
@click.option("--map-y", default=None, metavar="JOINT", help="The map's y joint.")
@click.option("--grid", type=int, default=41, show_default=True,
              help="Map grid points per axis (2 to 401).")
@click.option("--max-draws", type=click.IntRange(10_000, 100_000_000), default=1_000_000,
              show_default=True, help="Cap on the yield's Monte Carlo draws.")
@click.option("--seed", type=click.IntRange(min=0), default=0, show_default=True,
              help="Seed of the yield's and the map's draws.")
@samples_option
@click.option("--out", type=click.Path(dir_okay=False, path_type=Path), required=True,
              help="The .html file to write.")
def report_command(problem, tolerances, certify, result, domain_x, domain_y, map_x, map_y,
                   grid, max_draws, seed, samples, out):
    """One self-contained HTML report: the problem and robot, the allocation (or the
    tolerances given), analysis, contributions, yield, feasible domain and utilisation map."""
    from . import html_report

    html_report.check_target(out)  # refused now, not after the solve
    p = _load(problem, samples)
    built = html_report.build(p, parse_assignments(tolerances, "--tolerance"), certify,
                              result, (domain_x, domain_y), (map_x, map_y), grid, max_draws,
                              seed, html_report.command_line(click.get_current_context()))
    html_report.write(built, out)
    click.echo(f"wrote {out}", err=True)


@cli.command("pareto")
@strict_option
@problem_argument
@click.option("--envelope", type=int, required=True, metavar="N",
              help="The envelope to sweep, by its index in the problem (toldesign show).")
@click.option("--from", "start", required=True, metavar="SIZE",
              help="The smallest size (its largest limit), in the envelope's unit: 0.5mm, 0.1deg.")
@click.option("--to", "stop", required=True, metavar="SIZE", help="The largest size.")
@click.option("--steps", type=int, default=11, show_default=True,
              help="Sizes from --from to --to, both included (2 to 200).")
@click.option("--log", "log_spacing", is_flag=True,
              help="Space the sizes geometrically (and draw both axes on log scales).")
@semantics_option_override
@samples_option
@click.option("--out", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Also draw the cost against the size into this .png or .svg file.")
@json_option
def pareto_command(problem, envelope, start, stop, steps, log_spacing, semantics, samples,
                   out, as_json):
    """The cost trade-off: the minimum cost of the [allocation] (min-cost) as one envelope's
    size sweeps, one program re-solved per size; which envelope binds along the way."""
    from ..synthesis.pareto import envelope_sizes
    from . import pareto_view, style

    p = _load(problem, samples)
    if out is not None:
        style.check_target(out)  # refused now, not after the sweep
    sizes = envelope_sizes(p, envelope, start, stop, steps, log_spacing)
    curve = p.pareto(envelope, sizes, semantics)
    if out is not None:
        pareto_view.draw(curve, out, log=log_spacing)
    if as_json:
        _print_json(curve.to_dict())
    else:
        _echo(pareto_view.text(curve))
    if out is not None:
        click.echo(f"wrote {out}", err=True)


@cli.command("map")
@strict_option
@problem_argument
@tolerance_option
@click.option("--x", "x", required=True, metavar="JOINT", help="The joint on the x axis.")
@click.option("--y", "y", required=True, metavar="JOINT", help="The joint on the y axis.")
@click.option("--grid", type=int, default=41, show_default=True,
              help="Grid points per axis, limits included (2 to 401).")
@click.option("--x-range", "x_range", nargs=2, default=None, metavar="LOW HIGH",
              help="Span of the x axis inside the joint's limits (default: the limits).")
@click.option("--y-range", "y_range", nargs=2, default=None, metavar="LOW HIGH",
              help="Span of the y axis inside the joint's limits.")
@click.option("--hold", "held", multiple=True, metavar="JOINT=VALUE",
              help="Hold another joint at this coordinate (e.g. q1=30deg); joints not held "
                   "are drawn per cell.")
@click.option("--samples-per-cell", "samples_per_cell", type=int, default=None,
              help="Draws of the joints not held, per cell (default 16); the cell is the "
                   "worst of them.")
@click.option("--seed", type=click.IntRange(min=0), default=0, show_default=True,
              help="Seed of the draws.")
@semantics_option
@click.option("--out", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Also draw the heat map into this .png or .svg file.")
@json_option
def map_command(problem, tolerances, x, y, grid, x_range, y_range, held, samples_per_cell,
                seed, semantics, out, as_json):
    """Where the envelopes bind: the worst utilisation of given tolerances over a grid of
    two joints, the others held or drawn; exit 1 if a cell overruns."""
    from . import map_view, style

    p = _load(problem)
    if out is not None:
        style.check_target(out)  # refused now, not after the map
    result = p.utilisation_map(parse_assignments(tolerances, "--tolerance"), x, y, grid,
                               parse_assignments(held, "--hold"), samples_per_cell, seed,
                               semantics, x_range, y_range)
    if out is not None:
        map_view.draw(result, out)
    if as_json:
        _print_json(result.to_dict())
    else:
        _echo(map_view.text(result))
    if out is not None:
        click.echo(f"wrote {out}", err=True)
    _failed_if(not result.passed)


@cli.command("study")
@click.argument("study_file", metavar="STUDY.toml",
                type=click.Path(dir_okay=False, path_type=Path))
@click.option("--out", type=click.Path(file_okay=False, path_type=Path), default=None,
              help="Folder for points/, results.csv, results.json and figures/ "
                   "(default: beside the study file, named after it).")
@click.option("--scheduler", default=None, metavar="ADDRESS",
              help="An existing Dask scheduler, e.g. tcp://host:8786 (default: a local "
                   "cluster, started and closed with the study).")
@click.option("--workers", type=click.IntRange(1, 1024), default=None,
              help="Worker processes of the local cluster (default: one per core).")
@click.option("--retry-failed", is_flag=True,
              help="Solve again the points stored as failed (stored results are kept).")
@click.option("--no-figures", is_flag=True, help="Write the tables only.")
@strict_option
def study_command(study_file, out, scheduler, workers, retry_failed, no_figures):
    """A design study: a base problem swept over its fields, every point solved on Dask;
    finished points are stored at once, so a rerun resumes where the last one stopped.
    STUDY.toml is a study file or a bundled study's name (tool-length, tool-length-200)."""
    from ..model.bundled import resolve_study
    from ..model.study import load_study
    from . import study as runner

    if scheduler is not None and workers is not None:
        raise click.UsageError("--workers sizes the local cluster; not with --scheduler")
    path, bundled = resolve_study(study_file)
    s = load_study(path)  # every point validated before any is solved
    # a bundled study's results go to the current folder, never into the package
    out = out if out is not None else Path(study_file.name) if bundled else path.with_suffix("")
    try:
        run = runner.run_study(s, out, scheduler, workers, progress=sys.stderr.isatty(),
                               retry_failed=retry_failed, figures=not no_figures)
    except InputError as exc:
        raise (InputError("--" + exc.field, exc.message) if exc.field == "scheduler"
               else exc) from None
    click.echo(f"{len(s.points)} points: {run.computed} solved on {run.workers} workers, "
               f"{run.reused} stored before, {run.failed} failed; {run.wall_time:.1f} s")
    figures = (f" and {len(run.written) - 2} figures in {out / 'figures'}"
               if len(run.written) > 2 else "")
    click.echo(f"wrote {', '.join(str(p) for p in run.written[:2])}{figures}", err=True)
    _failed_if(run.failed > 0)


class _Finite(click.ParamType):
    """A finite number above 0 (click's FloatRange lets NaN through: NaN > 0 is False, and
    so is NaN <= 0)."""

    name = "seconds"

    def convert(self, value, param, ctx):
        import math

        try:
            number = float(value)
        except (TypeError, ValueError):
            self.fail(f"{value!r} is not a number", param, ctx)
        if not math.isfinite(number) or number <= 0:
            self.fail(f"{value!r} is not a finite number above 0", param, ctx)
        return number


SECONDS = _Finite()
store_option = click.option(
    "--store", default=None, metavar="URL", envvar="TOLDESIGN_STORE",
    help="The jobs' and keys' database: sqlite:///PATH, or postgresql://USER@HOST/DB for "
         "several servers on one store (default: service.sqlite3 in the user's data folder, "
         "$XDG_DATA_HOME/toldesign).")


@cli.command("serve")
@click.option("--host", default="127.0.0.1", show_default=True,
              help="The address to listen on (loopback by default; beyond it, every /v1 "
                   "request needs an API key).")
@click.option("--port", type=click.IntRange(0, 65535), default=8000, show_default=True)
@click.option("--workers", type=click.IntRange(1, 256), default=None,
              envvar="TOLDESIGN_SERVICE_WORKERS",
              help="Worker processes that solve (default: one per core; each evaluates its "
                   "kernels on one thread unless TOLDESIGN_WORKERS says otherwise).")
@click.option("--scheduler", default=None, metavar="ADDRESS", envvar="TOLDESIGN_SCHEDULER",
              help="Run solves and jobs on the Dask cluster at ADDRESS, e.g. "
                   "tcp://host:8786, instead of worker processes here (the studies extra).")
@store_option
@click.option("--resume", is_flag=True, envvar="TOLDESIGN_RESUME",
              help="Run again the jobs a stopped server left interrupted.")
@click.option("--require-keys", is_flag=True, envvar="TOLDESIGN_REQUIRE_KEYS",
              help="Require an API key on loopback too (e.g. behind a proxy on this host).")
@click.option("--max-body-bytes", type=click.IntRange(1), default=None,
              envvar="TOLDESIGN_MAX_BODY_BYTES", help="Cap on a request body (default 1 MiB).")
@click.option("--body-seconds", type=SECONDS, default=None, envvar="TOLDESIGN_BODY_SECONDS",
              help="A request's body must have arrived within this time (default 30).")
@click.option("--max-samples", type=click.IntRange(1), default=None,
              envvar="TOLDESIGN_MAX_SAMPLES", help="Cap on samples (default 1,000,000).")
@click.option("--max-joints", type=click.IntRange(1), default=None,
              envvar="TOLDESIGN_MAX_JOINTS", help="Cap on a robot's joints (default 32).")
@click.option("--max-envelopes", type=click.IntRange(1), default=None,
              envvar="TOLDESIGN_MAX_ENVELOPES", help="Cap on envelopes (default 64).")
@click.option("--max-study-points", type=click.IntRange(1), default=None,
              envvar="TOLDESIGN_MAX_STUDY_POINTS",
              help="Cap on a study job's points (default 1000).")
@click.option("--solve-seconds", type=SECONDS, default=None, envvar="TOLDESIGN_SOLVE_SECONDS",
              help="Time limit of a synchronous request's solve (default 60).")
@click.option("--job-seconds", type=SECONDS, default=None, envvar="TOLDESIGN_JOB_SECONDS",
              help="Time limit of a job (default 3600).")
@click.option("--max-jobs", type=click.IntRange(1), default=None, envvar="TOLDESIGN_MAX_JOBS",
              help="Jobs kept in the store (default 1000).")
@click.option("--job-age-seconds", type=SECONDS, default=None,
              envvar="TOLDESIGN_JOB_AGE_SECONDS",
              help="How long a finished job is kept (default 3600).")
@click.option("--grace-seconds", type=SECONDS, default=None, envvar="TOLDESIGN_GRACE_SECONDS",
              help="On SIGTERM, how long running requests may take to finish (default 30).")
def serve_command(host, port, **settings):
    """The HTTP service (FastAPI on uvicorn; the `service` extra): POST /v1/analyze, solve,
    validate, domain, yield, pareto, map and /v1/jobs; API documentation at /docs."""
    context = click.get_current_context()
    if settings["scheduler"] is not None and context.get_parameter_source("workers") \
            == click.core.ParameterSource.COMMANDLINE:
        raise click.UsageError("--workers sizes the local pool; not with --scheduler")
    service = _service()
    settings = {k: v for k, v in settings.items() if v not in (None, False)}
    service.serve(service.Settings.from_env(**settings), host=host, port=port)


def _service():
    try:
        from . import service
        from .service import server  # noqa: F401 - its dependencies, now
    except ImportError as exc:
        raise InputError("serve", f"needs the service extra ({exc.name} is missing): "
                                  f"{install_hint('service')}") from None
    return service


@cli.group("keys")
def keys_group():
    """The service's API keys (in its store): add, list, remove."""


def _store(url):
    _service()
    from .service.settings import default_store
    from .service.store import Store

    store = Store(url or default_store())
    store.migrate()
    return store


@keys_group.command("add")
@click.argument("name")
@click.option("--max-jobs", type=click.IntRange(1), default=None,
              help="Jobs this key may have queued or running at once (default: no quota).")
@click.option("--max-samples", type=click.IntRange(1), default=None,
              help="Samples a request of this key may ask for (default: the server's cap).")
@store_option
def keys_add(name, max_jobs, max_samples, store):
    """Make a key named NAME: printed once (only its hash is kept); send it as
    `Authorization: Bearer KEY`."""
    if not 0 < len(name) <= 100 or not name.isprintable():
        raise InputError("NAME", "a key's name is 1 to 100 printable characters")
    kept = _store(store)
    click.echo(kept.add_key(name, max_jobs, max_samples))
    click.echo(f"added key {name!r} to {kept.shown()}: it is shown this once", err=True)


@keys_group.command("list")
@store_option
@json_option
def keys_list(store, as_json):
    """The keys' names and quotas (never the keys)."""
    found = _store(store).keys()
    if as_json:
        _print_json({"keys": found})
        return
    for key in found:
        state = "removed" if key["revoked"] else "active"
        click.echo(f"{key['name']}: {state}, max jobs {key['max_jobs'] or '-'}, max samples "
                   f"{key['max_samples'] or '-'}")


@keys_group.command("remove")
@click.argument("name")
@store_option
def keys_remove(name, store):
    """Remove the key NAME: it opens nothing from now on (its jobs stay, unreachable, until
    they expire)."""
    if not _store(store).revoke_key(name):
        raise InputError("NAME", f"no active key named {name!r}")
    click.echo(f"removed key {name!r}", err=True)


_OWN_PROCESS = False  # set by `main`: this process was started to run one command


def main():
    global _OWN_PROCESS
    _OWN_PROCESS = True
    try:
        cli(prog_name="toldesign")
    except BrokenPipeError:  # e.g. `toldesign list | head -1`: the reader has gone
        os.dup2(os.open(os.devnull, os.O_WRONLY), 1)
        raise SystemExit(0) from None
    finally:  # output that could not be written (said above) is dropped, not retried at exit
        try:
            sys.stdout.flush()
        except OSError:
            os.dup2(os.open(os.devnull, os.O_WRONLY), 1)

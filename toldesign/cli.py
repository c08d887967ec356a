"""The `toldesign` command line: thin wrappers that load, call the core, and print."""

import json
import os
import sys
from pathlib import Path

import click
import numpy as np

from . import bundled, report, workspace
from . import reproduce as paper
from .direct import PASS_SLACK, direct_analysis
from .domain import feasible_domain
from .envelopes import SEMANTICS
from .errors import InputError, ToldesignError
from .inverse import domain_allocator, solve_problem
from .problem import Problem, load_problem
from .scale import direct_streaming
from .tolerances import parse_assignments, tolerance_vector
from .validate import validate


class _Group(click.Group):
    """Turns every ToldesignError, and click's usage errors, into one line on stderr and
    exit code 2."""

    def main(self, *args, **kwargs):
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
            raise SystemExit(2) from None
        except click.exceptions.Exit as exc:
            raise SystemExit(exc.exit_code) from None
        except click.Abort:
            raise SystemExit(1) from None

    def invoke(self, ctx):
        try:
            return super().invoke(ctx)
        except ToldesignError as exc:
            click.echo(f"toldesign: error: {exc}", err=True)
            ctx.exit(2)
        except (click.exceptions.Exit, click.ClickException, click.Abort, BrokenPipeError):
            raise
        except Exception as exc:  # a bug: say so in one line; TOLDESIGN_DEBUG=1 shows where
            if os.environ.get("TOLDESIGN_DEBUG"):
                raise
            click.echo(f"toldesign: internal error ({type(exc).__name__}: {exc}); please "
                       "report it, with TOLDESIGN_DEBUG=1 for the traceback", err=True)
            ctx.exit(1)


@click.group(cls=_Group)
@click.version_option(package_name="toldesign")
def cli():
    """Joint-tolerance design for robot manipulators (Benhabib, Fenton & Goldenberg 1987)."""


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


samples_option = click.option(
    "--samples", type=click.IntRange(1), default=None,
    help="Sample this many configurations instead of [workspace].samples (more than "
         "200,000 are streamed in bounded memory).")


def _progress():
    """Progress of streamed passes on a terminal's stderr (nothing when it is not one)."""
    if not sys.stderr.isatty():
        return None

    def show(stage: str, done: int, total: int) -> None:
        end = "\n" if done >= total else ""
        click.echo(f"\r{stage}: {done:,} of {total:,} configurations ({done / total:.0%})",
                   err=True, nl=False)
        if end:
            click.echo(err=True)

    return show


def _tolerance_line(p: Problem, t) -> str:
    return "tolerances: " + ", ".join(f"{j.name} = {report.quantity(v, j.unit)}"
                                      for j, v in zip(p.robot.joints, t, strict=True))


def _load(name_or_path: str, samples: int | None = None) -> Problem:
    problem = load_problem(bundled.resolve(name_or_path))
    return problem if samples is None else problem.with_samples(samples)


@cli.command("list")
def list_problems():
    """List the bundled problems."""
    rows = []
    for name, path in bundled.bundled_problems().items():
        problem = load_problem(path)
        rows.append((name, problem.robot.dof, problem.title))
    click.echo(report.table(("name", "joints", "title"), rows))


@cli.command()
@problem_argument
def show(problem):
    """Show a problem's robot, joints, workspace and envelopes."""
    p = _load(problem)
    click.echo(f"{p.title}\n  robot: {p.robot.name}  ({p.spec.robot.source or 'no source given'})")
    click.echo(f"  chain: {p.robot.ets}\n")
    click.echo(report.table(
        ("joint", "type", "lower", "upper"),
        [(j.name, j.type, report.limit(j.lower, j.unit), report.limit(j.upper, j.unit))
         for j in p.robot.joints]))
    w = p.spec.workspace
    where = (f"{len(w.configurations)} listed configurations" if w.configurations
             else f"{p.size:,} {w.method} samples, seed {w.seed}")
    click.echo(f"\nworkspace: {where}\nenvelopes:")
    for i, e in enumerate(p.envelopes):
        click.echo(f"  [{i}] {e.label}")
    a = p.allocation
    groups = "; ".join(f"{name} = {', '.join(p.robot.joint_names[j] for j in joints)}"
                       for name, joints in zip(a.groups.names, a.groups.members, strict=True))
    click.echo(f"allocation: {a.objective}, {a.semantics} semantics; groups: {groups}")
    if a.ratios:
        click.echo(f"  ratios k1/k2: {', '.join(f'{r:g}' for r in a.ratios)}")


@cli.command()
@problem_argument
@tolerance_option
@semantics_option
@samples_option
@json_option
def analyze(problem, tolerances, semantics, samples, as_json):
    """Direct analysis: the worst task-space error of given joint tolerances."""
    p = _load(problem, samples)
    t = tolerance_vector(p.robot, parse_assignments(tolerances))
    semantics = p.semantics(semantics)
    if p.streamed:
        results = direct_streaming(p.robot, p.sampler, p.envelopes, t, semantics, _progress())
    else:
        results = direct_analysis(p.robot, p.configurations, p.envelopes, t, semantics)
    if as_json:
        click.echo(json.dumps({
            "problem": p.name, "semantics": str(semantics), "configurations": p.size,
            "tolerances": dict(zip(p.robot.joint_names, t.tolist(), strict=True)),
            "envelopes": [{
                "index": r.index, "type": r.envelope.kind, "label": r.envelope.label,
                "utilisation": r.utilisation, "passed": r.passed,
                "worst_configuration": r.configuration.tolist(),
                "worst_configuration_index": r.configuration_index,
                "limiting_row": r.row, "error": r.error, "allowed": r.allowed,
            } for r in results]}, indent=2))
        return
    click.echo(f"{p.title}: direct analysis, {semantics} semantics, {p.size:,} configurations")
    click.echo(_tolerance_line(p, t))
    rows = []
    for r in results:
        show_value = report.length if r.envelope.rows[0] < 3 else report.angle
        rows.append((r.index, r.envelope.label, r.row or "norm", show_value(r.error),
                     show_value(r.allowed), f"{r.utilisation:.4f}", "pass" if r.passed else "FAIL",
                     r.configuration_index))
    click.echo(report.table(("#", "envelope", "component", "worst error", "allowed",
                             "utilisation", "", "at sample"), rows))


@cli.command()
@problem_argument
@semantics_option_override
@click.option("--certify", is_flag=True,
              help="Also search the continuous joint box for configurations the samples "
                   "missed, and re-solve until none overruns (1 + 1e-6).")
@samples_option
@json_option
def solve(problem, semantics, certify, samples, as_json):
    """Inverse analysis: the largest joint tolerances that keep every envelope."""
    p = _load(problem, samples)
    solution = solve_problem(p, semantics, certify, _progress())
    if as_json:
        click.echo(json.dumps(report.solution_json(p, solution), indent=2))
        return
    click.echo(report.solution(p, solution))


@cli.command("validate")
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
    t = tolerance_vector(p.robot, parse_assignments(tolerances))
    if p.streamed:
        raise InputError("--samples", f"validate holds its configurations: at most "
                                      f"{workspace.IN_MEMORY:,}")
    Q = p.configurations
    results = validate(p.robot, Q, p.envelopes, t, uniform_samples, seed)
    if as_json:
        click.echo(json.dumps({
            "problem": p.name, "configurations": len(Q), "uniform_samples": uniform_samples,
            "seed": seed, "tolerances": dict(zip(p.robot.joint_names, t.tolist(), strict=True)),
            "envelopes": [{
                "index": r.index, "type": r.envelope.kind, "label": r.envelope.label,
                "nonlinear": r.nonlinear, "linear": r.linear,
                "ratio": None if np.isnan(r.ratio) else r.ratio,
                "passed": r.nonlinear <= 1 + PASS_SLACK,
                "worst_configuration_index": r.configuration_index,
                "worst_configuration": Q[r.configuration_index].tolist(),
                "worst_dq": r.dq.tolist(), "at_vertex": r.at_vertex,
            } for r in results]}, indent=2))
        return
    extra = f", {uniform_samples} uniform samples each" if uniform_samples else ""
    click.echo(f"{p.title}: nonlinear validation, {len(Q):,} configurations x "
               f"{2 ** int(np.count_nonzero(t))} sign vertices{extra}")
    click.echo(_tolerance_line(p, t))
    rows = []
    for r in results:
        signs = "".join("0" if v == 0 else "+" if v > 0 else "-" for v in r.dq)
        rows.append((r.index, r.envelope.label, f"{r.nonlinear:.4f}", f"{r.linear:.4f}",
                     f"{r.ratio:.6f}", "pass" if r.nonlinear <= 1 + PASS_SLACK else "FAIL",
                     r.configuration_index, signs if r.at_vertex else "uniform sample"))
    click.echo(report.table(("#", "envelope", "nonlinear", "linearised", "ratio", "",
                             "at sample", "worst dq"), rows))


@cli.command("reproduce")
@click.argument("study", type=click.Choice(["benhabib1987"]))
@click.option("--overrun-samples", type=click.IntRange(1, 10_000_000),
              default=paper.OVERRUN_SAMPLES, show_default=True,
              help="Fresh random configurations for the paper-overrun column.")
@click.option("--figures", type=click.Path(file_okay=False, path_type=Path), default=None,
              help="Also write Figs. 9 and 10 (exact domains) as PNG and SVG into this folder.")
@json_option
def reproduce_command(study, overrun_samples, figures, as_json):
    """The paper's Tables I and II: printed, recomputed in its reading, and exact."""
    one = paper.table_one(_load("benhabib1987"), overrun_samples)
    two = paper.table_two([_load(f"benhabib1987-cone-{a}deg") for a in ("0.1", "0.2", "0.5")])
    if figures is not None:
        _write_figures(figures, two)
    if as_json:
        pair = ("dq_p", "dq_r")
        click.echo(json.dumps({
            "overrun_samples": overrun_samples,
            "table1": [{"k": r.k, "paper": dict(zip(pair, r.paper, strict=True)),
                        "paper_reading": dict(zip(pair, r.paper_reading, strict=True)),
                        "worst_case": dict(zip(pair, r.worst_case, strict=True)),
                        "paper_overrun": r.paper_overrun} for r in one],
            "table2": [{"alpha_e": r.alpha_e, "paper": {"dq_r": r.paper},
                        "paper_reading": {"dq_r": r.paper_reading},
                        "worst_case": {"dq_r": r.worst_case}} for r in two]}, indent=2))
        return
    click.echo(report.reproduction(one, two, overrun_samples))


@cli.command()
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
    holds = parse_assignments(held, "--hold")
    t0 = p.allocation.fixed.copy()
    named = [p.robot.joint_names.index(n) for n in holds if n in p.robot.joint_names]
    t0[named] = tolerance_vector(p.robot, holds, field="--hold")[named]
    solver = domain_allocator(p, x, y, t0, semantics)
    result = feasible_domain(solver)
    if out is not None:
        from . import plot

        units = tuple(p.robot.joints[m[0]].unit for m in solver.groups.members)
        ratios = p.allocation.ratios or ()
        points = np.array([solver.ray(np.array([r, 1.0])).group_tolerances for r in ratios])
        plot.draw([plot.Curve(result, p.title, filled=True, points=points,
                              points_label="ray sweep over [allocation].ratios")
                   if ratios else plot.Curve(result, p.title, filled=True)],
                  units, f"{p.title}\nfeasible domain of {x} and {y}, {solver.semantics}", out)
    if as_json:
        click.echo(json.dumps({
            "problem": p.name, "x": x, "y": y, "semantics": solver.semantics,
            "held": dict(zip(p.robot.joint_names, solver.t0.tolist(), strict=True)),
            "vertices": result.vertices.tolist(),
            "outer": None if result.outer is None else result.outer.tolist(),
            "gap": result.gap,
            "pieces": [{"from": c.start.tolist(), "to": c.end.tolist(), "kind": c.kind,
                        "quadratic": None if c.quadratic is None else c.quadratic.tolist(),
                        "envelope": c.envelope,
                        "row": None if c.row is None
                        else p.envelopes[c.envelope].row_names.index(c.row),
                        "component": c.row, "configuration": c.configuration}
                       for c in result.pieces]}, indent=2))
        return
    ux, uy = (p.robot.joints[m[0]].unit for m in solver.groups.members)
    click.echo(f"{p.title}\nfeasible domain of {x} and {y}, {solver.semantics} semantics, "
               f"{len(p.configurations)} configurations; boundary counter-clockwise from the "
               f"{x} axis")
    rows = [(k, report.quantity(c.start[0], ux), report.quantity(c.start[1], uy),
             report.quantity(c.end[0], ux), report.quantity(c.end[1], uy), c.kind,
             f"[{c.envelope}] {c.row or 'norm'}", c.configuration)
            for k, c in enumerate(result.pieces)]
    click.echo(report.table(("#", f"from {x}", f"from {y}", f"to {x}", f"to {y}", "piece",
                             "envelope", "at sample"), rows))
    if result.outer is not None:
        click.echo(f"held tolerances make the Euclidean pieces affine: the boundary is "
                   f"bracketed between an inner and an outer polygon of {len(result.vertices)} "
                   f"vertices, within a relative gap of {result.gap:.2g}")
    if out is not None:
        click.echo(f"wrote {out}", err=True)


def _write_figures(folder: Path, table_two) -> None:
    from . import plot

    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError("--figures", f"cannot make folder {str(folder)!r} ({exc})") from None
    nine = (paper.domain_curves(_load("benhabib1987"), "c = 1.0 mm", "C0", filled=True,
                                printed=True)
            + paper.domain_curves(_load("benhabib1987-c05"), "c = 0.5 mm", "C2"))
    cones = tuple((r.worst_case, f"cone alpha_e = {r.alpha_e * 1e3:.4g} mrad (Table II)")
                  for r in table_two)
    ten = paper.domain_curves(_load("benhabib1987-fig10"), "c = 1.0 mm and alpha_e = 8.725 mrad",
                              "C0", filled=True)
    for suffix in (".png", ".svg"):
        plot.draw(nine, ("m", "rad"), "Fig. 9: feasible joint-tolerance domains, exact",
                  folder / f"fig9{suffix}", levels=cones, field="--figures")
        plot.draw(ten, ("m", "rad"), "Fig. 10: c = 1.0 mm and alpha_e = 0.008725 rad, exact",
                  folder / f"fig10{suffix}", field="--figures")
    click.echo(f"wrote {folder}/fig9.png, fig9.svg, fig10.png, fig10.svg", err=True)


def main():
    try:
        cli(prog_name="toldesign")
    except BrokenPipeError:  # e.g. `toldesign list | head -1`: the reader has gone
        os.dup2(os.open(os.devnull, os.O_WRONLY), 1)
        raise SystemExit(0) from None

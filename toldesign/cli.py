"""The `toldesign` command line: thin wrappers that load, call the core, and print."""

import json
from pathlib import Path

import click
import numpy as np

from . import bundled, report
from . import reproduce as paper
from .direct import direct_analysis
from .domain import feasible_domain
from .envelopes import SEMANTICS
from .errors import ToldesignError
from .inverse import domain_allocator, solve_optimal, solve_rays
from .problem import Problem, load_problem
from .tolerances import parse_assignment, tolerance_vector


class _Group(click.Group):
    """Turns every ToldesignError into one line on stderr and exit code 2."""

    def invoke(self, ctx):
        try:
            return super().invoke(ctx)
        except ToldesignError as exc:
            click.echo(f"toldesign: error: {exc}", err=True)
            ctx.exit(2)


@click.group(cls=_Group)
@click.version_option(package_name="toldesign")
def cli():
    """Joint-tolerance design for robot manipulators (Benhabib, Fenton & Goldenberg 1987)."""


problem_argument = click.argument("problem", metavar="PROBLEM")
json_option = click.option("--json", "as_json", is_flag=True, help="Print JSON (SI units).")
semantics_option_override = click.option(
    "--semantics", type=click.Choice(SEMANTICS), default=None,
    help="Override the problem's [allocation] semantics.")
semantics_option = click.option(
    "--semantics", type=click.Choice(SEMANTICS), default="worst-case", show_default=True,
    help="worst-case: exact over the joint-error box; paper: eq. 17 as printed.")


def _load(name_or_path: str) -> Problem:
    return load_problem(bundled.resolve(name_or_path))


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
             else f"{w.samples or 500} {w.method} samples, seed {w.seed}")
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
@click.option("--tolerance", "-t", "tolerances", multiple=True, metavar="JOINT=VALUE",
              help="A joint tolerance, e.g. q1=0.5mm or q4=20arcsec (bare numbers: m, rad). "
                   "Joints not given are exact (0).")
@semantics_option
@json_option
def analyze(problem, tolerances, semantics, as_json):
    """Direct analysis: the worst task-space error of given joint tolerances."""
    p = _load(problem)
    t = tolerance_vector(p.robot, dict(parse_assignment(s) for s in tolerances))
    Q = p.configurations
    results = direct_analysis(p.robot, Q, p.envelopes, t, semantics)
    if as_json:
        click.echo(json.dumps({
            "problem": p.name, "semantics": semantics, "configurations": len(Q),
            "tolerances": dict(zip(p.robot.joint_names, t.tolist(), strict=True)),
            "envelopes": [{
                "index": r.index, "type": r.envelope.kind, "label": r.envelope.label,
                "utilisation": r.utilisation, "passed": r.passed,
                "worst_configuration": r.configuration.tolist(),
                "worst_configuration_index": r.configuration_index,
                "limiting_row": r.row, "error": r.error, "allowed": r.allowed,
            } for r in results]}, indent=2))
        return
    click.echo(f"{p.title}: direct analysis, {semantics} semantics, {len(Q)} configurations")
    click.echo("tolerances: " + ", ".join(
        f"{j.name} = {report.quantity(v, j.unit)}" for j, v in zip(p.robot.joints, t, strict=True)))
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
@json_option
def solve(problem, semantics, as_json):
    """Inverse analysis: the largest joint tolerances that keep every envelope."""
    p = _load(problem)
    if p.allocation.objective != "ray":
        _solve_optimal(p, semantics, as_json)
        return
    results = solve_rays(p, semantics)
    groups = p.allocation.groups
    units = [p.robot.joints[joints[0]].unit for joints in groups.members]
    if as_json:
        click.echo(json.dumps({
            "problem": p.name, "semantics": semantics or p.allocation.semantics,
            "configurations": len(p.configurations),
            "results": [{
                "ratio": r.ratio, "direction": dict(zip(groups.names, r.direction.tolist(),
                                                        strict=True)),
                "scale": r.scale, "closed_form_scale": r.closed_form_scale,
                "tolerances": dict(zip(p.robot.joint_names, r.tolerances.tolist(), strict=True)),
                "utilisation": r.utilisation,
                "active": {"envelope": r.active.envelope, "row": r.active.row,
                           "configuration": r.active.configuration},
            } for r in results]}, indent=2))
        return
    click.echo(f"{p.title}\ninverse analysis, {semantics or p.allocation.semantics} semantics, "
               f"{len(p.configurations)} configurations")
    headers = (["k1/k2"] if p.allocation.ratios else []) + [
        f"{name} ({'mm' if unit == 'm' else 'mrad'})" for name, unit in zip(groups.names, units,
                                                                          strict=True)]
    rows = []
    for r in results:
        values = [f"{v * 1e3:.6g}" for v in r.group_tolerances]
        a = r.active
        active = f"[{a.envelope}] {a.row or 'norm'} at sample {a.configuration}"
        rows.append(([f"{r.ratio:g}"] if r.ratio is not None else []) + values + [active])
    click.echo(report.table(headers + ["limited by"], rows))


def _solve_optimal(p: Problem, semantics, as_json: bool) -> None:
    result = solve_optimal(p, semantics)
    setup = p.allocation
    if as_json:
        costs = result.joint_costs
        click.echo(json.dumps({
            "problem": p.name, "objective": result.objective,
            "semantics": semantics or setup.semantics, "configurations": len(p.configurations),
            "tolerances": dict(zip(p.robot.joint_names, result.tolerances.tolist(), strict=True)),
            "costs": None if costs is None else dict(zip(p.robot.joint_names, costs.tolist(),
                                                         strict=True)),
            "total_cost": result.total_cost, "utilisation": result.utilisation,
            "envelopes": [{"index": e.envelope, "utilisation": e.utilisation,
                           "active": {"envelope": e.where.envelope, "row": e.where.row,
                                      "configuration": e.where.configuration},
                           "saving_per_percent": e.saving_per_percent}
                          for e in result.envelopes],
            "at_bound": result.at_bound}, indent=2))
        return
    click.echo(report.optimal(p, result, semantics or setup.semantics))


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
    holds = dict(parse_assignment(s, "--hold") for s in held)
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
                        "row": c.row, "configuration": c.configuration}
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

    nine = (paper.domain_curves(_load("benhabib1987"), "c = 1.0 mm", "C0", printed=True)
            + paper.domain_curves(_load("benhabib1987-c05"), "c = 0.5 mm", "C2"))
    cones = tuple((r.worst_case, f"cone alpha_e = {r.alpha_e * 1e3:.4g} mrad (Table II)")
                  for r in table_two)
    ten = paper.domain_curves(_load("benhabib1987-fig10"), "c = 1.0 mm and alpha_e = 8.725 mrad",
                              "C0", filled=True)
    for suffix in (".png", ".svg"):
        plot.draw(nine, ("m", "rad"), "Fig. 9: feasible joint-tolerance domains, exact",
                  folder / f"fig9{suffix}", levels=cones)
        plot.draw(ten, ("m", "rad"), "Fig. 10: c = 1.0 mm and alpha_e = 0.008725 rad, exact",
                  folder / f"fig10{suffix}")
    click.echo(f"wrote {folder}/fig9.png, fig9.svg, fig10.png, fig10.svg", err=True)


def main():
    cli(prog_name="toldesign")

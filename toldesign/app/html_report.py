"""`toldesign report`: one self-contained HTML page about a problem and its tolerances.

The page holds, in order: the problem and its robot's chain (`toldesign show`); the
allocation (`toldesign solve`: the tolerances the problem's [allocation] admits), or the
tolerances given; the direct analysis of those tolerances (`analyze`); each joint's share of
every envelope's worst error (the contributions, see `analysis.contributions`); their yield
(`yield`); the feasible
domain of two groups (`domain`) and the utilisation map over two joints (`map`), each
drawn as inline SVG; and a footer with the toldesign version, the command and the date.
Every number is the CLI's own text (`report`, `capability_report`, `map_view`), laid out as
HTML by `html_text`; nothing is fetched (no script, stylesheet, font or image from
elsewhere), so the file opens anywhere, offline, and can be archived with a design.

Every section judges under the allocation's semantics (`[allocation] semantics`, the one
the solve used), and says so: tolerances admitted under the statistical semantics are
analysed and mapped statistically, not shown as failing a worst case they were never meant
to meet. The yield is the exception: it draws the joint errors of `[allocation.statistical]`
and needs no semantics.

Without tolerances the problem is solved and the report is about the answer (for a sweep of
ratios, result `result`, by default the binding ray). The domain takes the allocation's
first two groups and the map the two joints along which the worst utilisation varies most,
unless told otherwise; what the report picks, and what it says in words (map cells over 1
at tolerances that passed, constant maps, an uninformative yield), is `report_picks`'.
Figures fill the page's width, each with its full title as caption; a print stylesheet
lays the page on A4 or Letter without cutting a figure or a table.
"""

import importlib.metadata
import shlex
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path

import click
import numpy as np

from ..analysis.direct import Analysis
from ..errors import InputError
from ..model.problem import Problem
from . import capability_report, contributions_view, figures, map_view, report, report_picks, style
from .html_text import block
from .printable import escape
from .svg_inline import inline

__all__ = ["Report", "build", "check_target", "command_line", "render", "write"]

SECTIONS = (("problem", "Problem and robot"), ("allocation", "Allocation"),
            ("analysis", "Direct analysis"), ("contributions", "Contributions"),
            ("yield", "Yield"), ("domain", "Feasible domain"), ("map", "Utilisation map"))


@dataclass(frozen=True)
class Report:
    """What the page shows: the results of each command, and where they came from."""

    problem: Problem
    tolerances: np.ndarray  # (N,) SI: given, or the solved result's
    solution: object | None  # `Solution` when solved (no tolerances given)
    result: int  # which of the solution's results the tolerances are
    analysis: Analysis
    capability: object  # `Capability`
    domain: object | None  # `DomainResult`, or None for fewer than two groups
    utilisation_map: object | None  # `UtilisationMap`, or None for fewer than two joints
    command: str
    version: str
    date: str
    result_reason: str = ""  # why the sections are about this result (`report_picks`)
    map_reason: str = ""  # why the map is over these joints


def check_target(out: Path) -> None:
    """Refuse, before anything is computed, a report that cannot be written: a name not
    ending in .html, a missing folder, no matplotlib (the figures need it)."""
    if out.suffix.lower() != ".html":
        raise InputError("--out", f"write an .html file, not {out.name!r}")
    if not out.parent.is_dir():
        raise InputError("--out", f"no folder {str(out.parent)!r} to write {out.name!r} into")
    style.check_target(out.with_suffix(".svg"), "--out")  # matplotlib is there


def build(problem: Problem, tolerances: dict | None = None, certify: bool = False,
          result: int | None = None, domain_axes=(None, None), map_axes=(None, None),
          grid: int = 41, max_draws: int = 1_000_000, seed: int = 0,
          command: str = "toldesign report") -> Report:
    """Run what the page shows: solve (unless `tolerances` are given), analyse, yield,
    domain and map; `result` None: the binding ray (`report_picks.binding_result`). Errors
    name the report's options (--result, --domain-x, --map-y, ...)."""
    if tolerances and certify:
        raise InputError("--certify", "certifies a solved allocation; not with --tolerance")
    solution, reason = None, ""
    if tolerances:
        t = problem.tolerances(tolerances)
    else:
        solution = problem.solve(certify=certify)
        if result is None:
            result, reason = report_picks.binding_result(problem, solution)
        if not 0 <= result < len(solution.results):
            raise InputError("--result", f"no result {result}; the solve has 0 to "
                                         f"{len(solution.results) - 1}")
        t = solution.results[result].tolerances
    # None: the allocation's semantics; the workspace's shares need every configuration held
    analysis = problem.analyze(t, semantics=None, contributions=not problem.streamed)
    capability = problem.capability(t, relative_precision=report_picks.YIELD_PRECISION,
                                    max_draws=max_draws, seed=seed)
    chosen, why = _map(problem, t, *map_axes, grid, seed)
    return Report(problem, t, solution, result or 0, analysis, capability,
                  _domain(problem, *domain_axes), chosen, command, _version(),
                  datetime.now(UTC).strftime("%Y-%m-%d %H:%M UTC"), reason, why)


def _domain(problem: Problem, x: str | None, y: str | None):
    """The domain of groups x and y (default: the allocation's first two); None when the
    allocation has fewer than two groups and none were named."""
    names = problem.allocation.groups.names
    if x is None and y is None and len(names) < 2:
        return None
    x = names[0] if x is None else x
    y = next((n for n in names if n != x), names[0]) if y is None else y
    return _renamed(lambda: problem.domain(x, y), {"x": "--domain-x", "y": "--domain-y"})


def _map(problem: Problem, t, x: str | None, y: str | None, grid: int, seed: int):
    """The map over joints x and y (default: the two along which the worst utilisation
    varies most, in the robot's order; a cell's: its first two task coordinates), and why
    those ('' when named); None when the robot has fewer than two such joints and none
    were named."""
    cell = _cell_axes(problem)
    why = ""
    if x is None and y is None and len(cell) >= 2:
        x, y = cell[:2]
    elif x is None or y is None:
        ranked, why = report_picks.map_joints(problem, t, problem.semantics())
        if x is None and y is None:
            if len(ranked) < 2:
                return None, ""
            names = problem.robot.joint_names
            x, y = sorted(ranked[:2], key=names.index)
        else:
            given = x if x is not None else y
            other = next((n for n in ranked if n != given), given)
            x, y = (given, other) if x is not None else (other, given)
            why = ""
    return _renamed(lambda: problem.utilisation_map(t, x, y, grid=grid, seed=seed,
                                                    semantics=problem.semantics()),
                    {"x": "--map-x", "y": "--map-y", "grid": "--grid"}), why


def _cell_axes(problem: Problem) -> list[str]:
    """A cell workspace's task coordinates that move (x, y of a panel, ...); [] else."""
    task = problem.task
    if task is None or problem.workspace.kind != "cell":
        return []
    moving = task.unit_limits[:, 1] > task.unit_limits[:, 0]
    return [n for n, m in zip(task.names, moving, strict=True) if m]


def _renamed(call, options: dict):
    """`call()`, its InputError's field renamed to this command's option."""
    try:
        return call()
    except InputError as exc:
        head, sep, rest = exc.field.partition(" ")
        if head in options:
            raise InputError(options[head] + sep + rest, exc.message) from None
        raise


def _version() -> str:
    try:
        return importlib.metadata.version("toldesign")
    except importlib.metadata.PackageNotFoundError:  # run from a checkout not installed
        return "unknown"


def command_line(ctx: click.Context) -> str:
    """The command that made the report, from what was given on the command line (options
    left at their defaults are not repeated), quoted for a POSIX shell."""
    words = ["toldesign", ctx.info_name]
    for param in ctx.command.params:
        if ctx.get_parameter_source(param.name) is not click.core.ParameterSource.COMMANDLINE:
            continue
        value = ctx.params[param.name]
        if isinstance(param, click.Argument):
            words.append(str(value))
        elif getattr(param, "is_flag", False):
            words.append(param.opts[-1])
        else:
            for v in value if param.multiple else (value,):
                words += [param.opts[-1], str(v)]
    return shlex.join(words)


def render(r: Report) -> str:
    """The page, as one HTML document with its figures inline."""
    p = r.problem
    body = "\n".join(f'<section id="{key}">\n<h2>{heading}</h2>\n{content}\n</section>'
                     for (key, heading), content in zip(SECTIONS, _contents(r), strict=True))
    nav = " · ".join(f'<a href="#{key}">{heading}</a>' for key, heading in SECTIONS)
    what = ("a report on the tolerances given" if r.solution is None
            else "a report on the tolerances its allocation admits")
    return f"""<!DOCTYPE html>
<html lang="en">
<head>
<meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<title>toldesign report: {escape(p.title)}</title>
<style>{_STYLE}</style>
</head>
<body>
<header>
<h1>{escape(p.title)}</h1>
<p>toldesign problem <code>{escape(p.name)}</code>: {what}.</p>
<nav>{nav}</nav>
</header>
<main>
{body}
</main>
<footer id="provenance">
<p>Made by toldesign <span id="version">{escape(r.version)}</span> on
<span id="date">{escape(r.date)}</span> with</p>
<pre id="command">{escape(r.command)}</pre>
</footer>
</body>
</html>
"""


def _contents(r: Report) -> list[str]:
    p = r.problem
    source = f'<p class="source">{escape(p.source)}</p>\n' if p.source.strip() else ""
    user = user_text(p)
    return [source + block(report.problem(p), omit_first=p.title, user=user),
            _allocation(r, user),
            _semantics(r.analysis.semantics)
            + block(report.analysis(r.analysis), user=user),
            _contributions(r.analysis, user),
            "<p>The joint errors drawn are those of [allocation.statistical], whatever the "
            "semantics; the worst-case column is over the box stated below the table.</p>\n"
            + block(capability_report.capability(r.capability), user=user)
            + "".join(f'\n<p class="note">{escape(n)}</p>'
                      for n in report_picks.yield_reading(r.capability)),
            _domain_section(r, user),
            _map_section(r, user)]


def _semantics(semantics) -> str:
    """The line that says which semantics a section judges under."""
    return (f'<p class="semantics">Semantics: {escape(str(semantics))} (the '
            "allocation's).</p>\n")


def user_text(p: Problem) -> list[str]:
    """The problem file's own strings that the CLI's text repeats (`html_text.block`)."""
    robot = p.robot
    return [p.title, p.source, robot.name, robot.source, *robot.joint_names,
            *(e.label for e in p.envelopes), *p.allocation.groups.names]


def _allocation(r: Report, user: list[str]) -> str:
    p = r.problem
    if r.solution is None:
        return ('<p>Not solved: the report analyses the tolerances given on the command '
                f'line.</p>\n{block(report._tolerance_line(p, r.tolerances), user=user)}')
    chosen = f'<p class="pick">{escape(r.result_reason)}</p>\n' if r.result_reason else ""
    if len(r.solution.results) > 1 and not chosen:
        chosen = (f"<p>The sections below are about result {r.result} of "
                  f"{len(r.solution.results)} (k1/k2 = {r.solution.results[r.result].ratio:g}; "
                  "--result chooses another).</p>\n")
    return (block(report.solution(r.solution), omit_first=p.title, user=user) + "\n" + chosen
            + block(report._tolerance_line(p, r.tolerances), user=user))


def _contributions(a: Analysis, user: list[str]) -> str:
    """Each joint's share of each envelope's worst error, where it peaks (`analyze --json`'s
    ``contributions``), as percentages that sum to 100 % per envelope."""
    names = a.problem.robot.joint_names
    rows = [[f"[{e.index}] {e.envelope.label}", str(e.configuration_index)]
            + [report.percent(s) for s in e.contributions.shares] for e in a.envelopes]
    text = report.table(["envelope", "at sample", *names], rows)
    share = ("joint j's part of the error's variance" if a.semantics.name == "statistical"
             else "(e . c_j) / ||e||^2, where c_j is joint j's term of the error e")
    html = (_semantics(a.semantics)
            + "<p>Each joint's share of the envelope's worst error, at the configuration "
            f"where it peaks: {share}; a share is how much of the error goes, to first "
            f"order, as that tolerance shrinks.</p>\n{block(text, user=user)}")
    if a.envelopes[0].workspace is None:  # a streamed workspace: no shares held for all
        return html
    return (html + "<p>Over the workspace (as <code>analyze --contributions</code> prints "
            "it): each contributor's median and largest share, and the one to tighten "
            "first.</p>\n"
            + _figure("contributions", inline(contributions_view.draw, a,
                                              prefix="contributions"))
            + block(contributions_view.text(a), user=user))


def _figure(key: str, drawn: tuple[str, str]) -> str:
    """A figure at the page's width, its full title the caption."""
    svg, title = drawn
    return (f'<figure id="{key}-figure">{svg}\n<figcaption>{escape(title)}</figcaption>'
            "</figure>\n")


def _domain_section(r: Report, user: list[str]) -> str:
    if r.domain is None:
        return ("<p>The allocation has one group: a feasible domain needs two "
                "(--domain-x and --domain-y name them).</p>")
    return (_semantics(r.domain.allocator.semantics)
            + _figure("domain", inline(figures.draw_domain, r.domain, prefix="domain"))
            + block(report.domain(r.domain), omit_first=r.problem.title, user=user))


def _map_section(r: Report, user: list[str]) -> str:
    m = r.utilisation_map
    if m is None:
        return "<p>The robot has fewer than two moving joints: no map.</p>"
    said = "".join(f'<p class="pick">{escape(text)}</p>\n' for text in (
        r.map_reason, report_picks.overrun(m, r.analysis.passed, bool(
            r.solution is not None and r.solution.certified), r.problem.size)) if text)
    if map_view.layers(m)[0] == [None] and style.constant(m.values):  # said, not drawn
        drawn = (f"<p>Every cell of the map is {report.fixed(float(np.nanmax(m.values)))}: "
                 f"the worst utilisation does not change over {escape(m.x)} and "
                 f"{escape(m.y)}, so no map is drawn.</p>\n")
    else:
        drawn = _figure("map", inline(map_view.draw, m, prefix="map"))
    return (_semantics(m.semantics) + said + drawn
            + block(map_view.text(m), omit_first=r.problem.title, user=user))


def write(r: Report, out: Path) -> None:
    """Write the page to `out`; InputError naming --out if it cannot be written."""
    try:
        out.write_text(render(r), encoding="utf-8")
    except OSError as exc:
        raise InputError("--out", f"cannot write {str(out)!r} ({exc.strerror or exc})") from None


_STYLE = """
body { font: 15px/1.45 system-ui, sans-serif; margin: 0 auto; max-width: 72em;
       padding: 1em 2em; color: #1b1b1b; }
h1 { font-size: 1.6em; margin-bottom: 0.2em; }
h2 { border-bottom: 1px solid #ccc; padding-bottom: 0.2em; margin-top: 1.8em; }
nav a { white-space: nowrap; }
p.cli { white-space: pre-wrap; overflow-wrap: anywhere; font-family: ui-monospace, monospace;
        font-size: 0.9em; margin: 0.25em 0; }
p.source, p.note { color: #555; white-space: pre-wrap; overflow-wrap: anywhere; }
p.pick { border-left: 3px solid #0072B2; padding-left: 0.6em; }
table.cli { border-collapse: collapse; margin: 0.6em 0; font-size: 0.9em;
            font-variant-numeric: tabular-nums; display: block; max-width: 100%;
            overflow-x: auto; }
table.cli th, table.cli td { border: 1px solid #ccc; padding: 0.2em 0.6em;
                             text-align: left; white-space: nowrap; }
table.cli th { background: #f2f2f2; }
figure { margin: 1em 0; }
figure svg { display: block; width: 100%; height: auto; }
figcaption { color: #444; font-size: 0.9em; margin-top: 0.3em; }
footer { margin-top: 3em; border-top: 1px solid #ccc; color: #555; font-size: 0.9em; }
pre { white-space: pre-wrap; overflow-wrap: anywhere; }
@page { size: auto; margin: 12mm; }
@media print {
  body { font-size: 10pt; max-width: none; margin: 0; padding: 0; }
  nav { display: none; }
  h2 { break-after: avoid; margin-top: 1.2em; }
  figure { break-inside: avoid; }
  figure svg { max-height: 230mm; }
  table.cli { display: table; width: 100%; font-size: 7.5pt; }
  table.cli th, table.cli td { white-space: normal; overflow-wrap: anywhere;
                               padding: 0.1em 0.3em; }
  tr { break-inside: avoid; }
  p.cli { font-size: 8pt; }
}
"""

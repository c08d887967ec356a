"""`toldesign report`: one self-contained HTML page, its numbers the CLI's, opened in Chromium.

The page is made once for planar2r (the 2R arm with a 1 mm sphere and a 2 mrad |rz|
triangle), whose answers have closed forms: the solve along k = 1 gives t1 = t2 = 1 mrad
(the triangle's rz = dq1 + dq2 <= 2 mrad binds; the sphere would allow 1.002 mrad), each
joint has 50 % of the triangle's error (|A_rz,j| t_j / sum = 1 / 2), and the map of those
tolerances is 1.0000 in every cell (the triangle, whatever the configuration). Every other
number is held to what the CLI's --json commands print for the same tolerances.

A second report, of the folded 2R arm of tests/helpers.py, holds a number of every section to
a closed form or a brute force (the CLI would share a wrong number): the allocation and the
analysis to the sign vertices enumerated, the shares to the hand-computed projections, the
yield to the normal closed form and a quadrature, the domain's intercepts and the map's
cells to their closed forms.

Headless Chromium is Debian's (/usr/bin/chromium, installed by .ci/run), driven by
Playwright's Python package; the browser test is skipped, saying why, when either is missing.
"""

import importlib.metadata
import json
import os
import re
import shlex
import shutil
import subprocess
from html.parser import HTMLParser
from pathlib import Path

import matplotlib
import numpy as np
import pytest
from click.testing import CliRunner
from helpers import (
    BETA,
    FOLDED_2R,
    L1,
    L2,
    RADIUS,
    disc_yield,
    folded_grid,
    folded_worst,
    normal_within,
    planar_jacobian,
)

from toldesign.app import html_report, html_text, report
from toldesign.app.cli import cli
from toldesign.model.bundled import PROBLEMS_DIR
from toldesign.model.loader import load_problem

CHROMIUM = Path("/usr/bin/chromium")
# a fresh profile (Playwright makes one per launch) and no background connections: this
# closed network refuses them, and Chromium waits on them otherwise
CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
                 "--no-first-run", "--disable-background-networking",
                 "--disable-component-update", "--disable-sync"]
FAST = ["--grid", "21", "--max-draws", "10000"]  # 21 x 21 map cells, the yield's fewest draws
PLANAR2R = PROBLEMS_DIR / "planar2r.toml"
HEADINGS = [heading for _, heading in html_report.SECTIONS]


class Page(HTMLParser):
    """What a test reads from the page: each section's tables (rows of cell texts), every
    tag with its attributes, the text outside tags, and the <style> blocks."""

    def __init__(self, text: str):
        super().__init__()
        self.tables, self.tags, self.text, self.styles = {}, [], [], []
        self._section = self._row = self._cell = None
        self._in_style = False
        self.feed(text)

    def handle_starttag(self, tag, attrs):
        attrs = dict(attrs)
        self.tags.append((tag, attrs))
        if tag == "section":
            self._section = attrs["id"]
        elif tag == "table":
            self.tables.setdefault(self._section, []).append([])
        elif tag == "tr":
            self._row = []
            self.tables[self._section][-1].append(self._row)
        elif tag in ("td", "th"):
            self._cell = []
        self._in_style = tag == "style"

    def handle_endtag(self, tag):
        if tag in ("td", "th"):
            self._row.append("".join(self._cell))
            self._cell = None
        self._in_style = False

    def handle_data(self, data):
        if self._cell is not None:
            self._cell.append(data)
        (self.styles if self._in_style else self.text).append(data)

    def column(self, section: str, table: int, header: str) -> list[str]:
        rows = self.tables[section][table]
        k = rows[0].index(header)
        return [row[k] for row in rows[1:]]


def run(*args) -> str:
    result = CliRunner().invoke(cli, list(args))
    assert result.exit_code == 0, result.output
    return result.stdout


@pytest.fixture(scope="module")
def made(tmp_path_factory):
    """The planar2r report through the CLI, its path, and the command that made it."""
    out = tmp_path_factory.mktemp("report") / "planar2r.html"
    args = ["report", "planar2r", *FAST, "--out", str(out)]
    run(*args)
    return out, args


@pytest.fixture(scope="module")
def page(made):
    return Page(made[0].read_text(encoding="utf-8"))


@pytest.fixture(scope="module")
def solved():
    """`toldesign solve planar2r --json`: the tolerances the report is about."""
    return json.loads(run("solve", "planar2r", "--json"))["results"][0]["tolerances"]


def tolerance_args(tolerances: dict) -> list[str]:
    return [a for name, v in tolerances.items() for a in ("-t", f"{name}={v!r}")]  # SI, exact


@pytest.mark.slow
def test_the_page_is_self_contained(page):
    """Nothing is fetched: no script, stylesheet link, frame or image, and no attribute or
    style that names another address: the only references are the page's own #anchors and
    the map's raster, inline as a data: URI."""
    assert not [t for t, _ in page.tags if t in ("script", "link", "img", "iframe", "object")]
    for tag, attrs in page.tags:
        for name, value in attrs.items():
            raster = (value or "").startswith("data:image/png;base64,")  # "/" is base64's
            assert raster or "//" not in (value or ""), (tag, name, value)
            if name.endswith("href") or name == "src":
                assert value.startswith(("#", "data:image/png;base64,")), (tag, name)
    style = "".join(page.styles)
    assert "url(" not in style and "@import" not in style
    assert "http" not in "".join(page.text)  # planar2r's own text has no address either


def test_every_section_and_the_footer(made, page):
    out, args = made
    headings = [t for t, _ in page.tags if t == "h2"]
    assert len(headings) == len(HEADINGS)
    assert [a["id"] for t, a in page.tags if t == "section"] == [k for k, _ in
                                                                html_report.SECTIONS]
    text = "".join(page.text)
    assert all(h in text for h in HEADINGS)
    assert "chain: rz(q1) tx(0.4) rz(q2) tx(0.3)" in text  # the file's chain, in SI
    assert sum(t == "svg" for t, _ in page.tags) == 3  # contributions, the domain, the map
    assert f"toldesign {importlib.metadata.version('toldesign')}" in " ".join(text.split())
    assert shlex.join(["toldesign", *args]) in text  # the command exactly, to rerun it


def test_numbers_are_the_cli_json(page, solved):
    """Each section's numbers are what the CLI's --json gives for the same tolerances, as
    its text prints them (mm / mrad to 6 significant digits, utilisation to 4 decimals)."""
    assert solved == pytest.approx({"q1": 1e-3, "q2": 1e-3}, rel=1e-9)  # closed form, above
    tolerances = [f"{v * 1e3:.6g}" for v in solved.values()]
    allocation = page.tables["allocation"][0]
    assert allocation[1][:2] == tolerances == ["1", "1"]

    t = tolerance_args(solved)
    analysis = json.loads(run("analyze", "planar2r", *t, "--json"))
    assert page.column("analysis", 0, "utilisation") == [f"{e['utilisation']:.4f}"
                                                         for e in analysis["envelopes"]]
    contributions = page.tables["contributions"][0]
    for row, e in zip(contributions[1:], analysis["envelopes"], strict=True):
        assert row[2:] == [report.percent(s) for s in e["contributions"].values()]
    assert contributions[2][2:] == ["50.0 %", "50.0 %"]  # the triangle: 1 / 2 each
    workspace = json.loads(run("analyze", "planar2r", *t, "--contributions", "--json"))
    for table, e in zip(page.tables["contributions"][1:], workspace["envelopes"],
                        strict=True):  # one table per envelope: contributor, worst, median..
        assert table[0] == ["contributor", "at worst", "median", "largest"]
        assert {row[0]: row[2:] for row in table[1:]} == {
            j: [report.percent(e["contributions_median"][j]),
                report.percent(e["contributions_largest"][j])]
            for j in e["contributions_median"]}

    capability = json.loads(run("yield", "planar2r", *t, "--max-draws", "10000", "--json"))
    assert page.column("yield", 0, "envelope")[-1] == "all at once"
    for header, key in (("RSS yield", "rss"), ("linearised MC", "linear"),
                        ("nonlinear MC", "nonlinear")):
        printed = [f"{100 * (e[key] if key == 'rss' else e[key]['fraction']):.4f} %"
                   for e in [*capability["envelopes"], capability["overall"]]]
        assert page.column("yield", 0, header) == printed, header

    domain = json.loads(run("domain", "planar2r", "--x", "q1", "--y", "q2", "--json"))
    assert page.column("domain", 0, "from q1") == [report.angle(piece["from"][0])
                                                   for piece in domain["pieces"]]
    assert page.column("domain", 0, "from q1")[0] == "1.4319 mrad"  # 1 mm / 0.6984 m, the
    # sphere's x intercept: 1 mm over the largest ||J_1|| = sqrt(0.52 + 0.48 cos q2) m

    grid = json.loads(run("map", "planar2r", *t, "--x", "q1", "--y", "q2", "--grid", "21",
                          "--json"))
    worst = page.column("map", 0, "worst")
    assert worst == [f"{max(max(r) for r in layer):.4f}" for layer in grid["per_envelope"]]
    assert worst[1] == "1.0000"  # the triangle is 1 in every cell


# --- every section held to a closed form: the folded 2R arm (tests/helpers.py) ------------

@pytest.fixture(scope="module")
def folded(tmp_path_factory):
    """The folded arm's report (its own allocation solved) as a Page."""
    folder = tmp_path_factory.mktemp("folded")
    problem = folder / "folded.toml"
    problem.write_text(FOLDED_2R)
    run("report", str(problem), *FAST, "--out", str(folder / "folded.html"))
    return Page((folder / "folded.html").read_text(encoding="utf-8"))


def number(cell: str) -> float:
    """The leading number of a cell ("2.5", "42.5 %", "3.8881 mrad", "1.0000 inside")."""
    return float(cell.split()[0])


def test_the_allocation_and_the_analysis_are_the_vertex_brute_force(folded):
    """The solve along k = 1 is t = R / l1 = 2.5 mrad (the vertex (+, -) binds at every
    configuration: l1 t), and a brute force over all 4 sign vertices on the closed-form
    Jacobian puts the sphere at exactly 1 there and the triangle at 2t / beta = 0.8333. The
    page prints 5 significant digits: 1e-4 relative. Caught: a sign-vertex table one row
    short (it drops (+, -): 2.5641 mrad, 1.026 by brute force)."""
    assert folded.tables["problem"][0][1:] == [["q1", "revolute", "-30 deg", "30 deg"],
                                              ["q2", "revolute", "140 deg", "160 deg"]]
    t = [number(c) * 1e-3 for c in folded.tables["allocation"][0][1][:2]]
    assert t == pytest.approx([RADIUS / L1] * 2, rel=1e-4)
    sphere, triangle = folded_worst(t)
    assert sphere == pytest.approx(1.0, abs=1e-4)
    rows = folded.tables["analysis"][0][1:]
    assert [number(r[5]) for r in rows] == pytest.approx([sphere, triangle], abs=1e-4)
    assert number(rows[0][3]) * 1e-3 == pytest.approx(L1 * t[0], rel=1e-4)  # "1 mm"
    assert number(rows[1][3]) * 1e-3 == pytest.approx(t[0] + t[1], rel=1e-4)  # "5 mrad"


def test_the_shares_are_the_hand_computed_projections(folded):
    """At the worst vertex (+, -) e = l1 u1 and joint 2's term is -l2 u12, so joint 2's
    share is -(l2 / l1) cos q2 at the sample the page names, and its median and largest
    over the grid are those of q2 = 150 and 160 deg; the triangle's rz = dq1 + dq2 splits
    50 / 50. The page prints 0.1 %: 0.06 % allowed. Caught: abs-sum shares
    |c_j| / sum |c_j| (46.2 % for q1 at 140 deg, not 42.5 %)."""
    header, sphere, triangle = folded.tables["contributions"][0]
    Q = folded_grid()
    k = int(sphere[1])
    share = -(L2 / L1) * np.cos(Q[k, 1])
    assert [number(c) / 100 for c in sphere[2:]] == pytest.approx([1 - share, share],
                                                                  abs=6e-4)
    assert [number(c) for c in triangle[2:]] == [50.0, 50.0]
    over = {row[0]: [number(c) / 100 for c in row[1:]]
            for row in folded.tables["contributions"][1][1:]}
    q2_shares = -(L2 / L1) * np.cos(Q[:, 1])
    assert over["q2"][1:] == pytest.approx([np.median(q2_shares), q2_shares.max()],
                                           abs=6e-4)


def test_the_yield_is_the_normal_closed_form(folded):
    """sigma = t / z_t = 2.5 mrad per joint. The triangle: rz = dq1 + dq2, so P = 2 Phi(beta
    / (sqrt 2 sigma)) - 1 = 0.9103, exactly, in both Monte Carlo columns; the sphere: the
    2-D normal J dq's chance of the disc, by quadrature (tests/helpers.py `disc_yield`),
    averaged over the grid (0.719). 10,000 draws: a standard error <= 0.45 %, 4.5 of them
    allowed. Cp of rz is beta / (3 sqrt 2 sigma) = 0.5657 (4 digits). Caught: the Monte
    Carlo drawing half the errors (the triangle at 99.8 %, the sphere at 99.9 %)."""
    table = {row[0]: row for row in folded.tables["yield"][0][1:]}
    sigma = RADIUS / L1  # the solved tolerance, read as 1 sigma
    closed = {"[1] triangle about z_t, beta = 6 mrad": normal_within(BETA, np.sqrt(2) * sigma),
              "[0] sphere R = 1 mm": disc_yield(planar_jacobian(folded_grid())[:, :2],
                                                [sigma, sigma], RADIUS)}
    for label, p in closed.items():
        allowed = 4.5 * np.sqrt(p * (1 - p) / 10_000)
        for column in (4, 6):  # linearised, nonlinear
            assert number(table[label][column]) / 100 == pytest.approx(p, abs=allowed)
    assert number(table["[1] triangle about z_t, beta = 6 mrad"][2]) / 100 == pytest.approx(
        closed["[1] triangle about z_t, beta = 6 mrad"], abs=1e-6)
    cp = BETA / (3 * np.sqrt(2) * sigma)
    assert f"Cp {cp:.4f}" in "".join(folded.text)


def test_the_domain_and_the_map_are_their_closed_forms(folded):
    """One joint alone: t1 <= R / max |p| (at q2 = 140 deg) and t2 <= R / l2, the domain's
    end vertices (5 significant digits: 1e-4); the map of t = R / l1: the sphere at l1 t / R
    = 1 in every cell (the vertex (+, -): 441 of 441 cells its worst), the triangle 2t / beta
    = 0.8333 (4 digits)."""
    rows = folded.tables["domain"][0][1:]
    tip = np.sqrt(L1**2 + L2**2 + 2 * L1 * L2 * np.cos(np.radians(140)))
    assert number(rows[0][1]) * 1e-3 == pytest.approx(RADIUS / tip, rel=1e-4)
    assert number(rows[0][2]) == 0
    assert number(rows[-1][4]) * 1e-3 == pytest.approx(RADIUS / L2, rel=1e-4)
    sphere, triangle = folded.tables["map"][0][1:]
    assert number(sphere[1]) == pytest.approx(1.0, abs=1e-4) and sphere[4:] == ["0", "441"]
    assert number(triangle[1]) == pytest.approx(2 * RADIUS / L1 / BETA, abs=1e-4)


def test_problem_text_stays_text(tmp_path):
    """A title or source with markup in it is shown as the characters typed, not run."""
    title = '<script>alert("x")</script> & <b>bold</b>'
    path = tmp_path / "hostile.toml"
    path.write_text(f'extends = "{PLANAR2R}"\ntitle = \'{title}\'\n'
                    "source = 'see https://example.org/<i>'\n")
    problem = load_problem(path)
    assert problem.title == title
    page_text = html_report.render(html_report.build(
        problem, {"q1": "1 mrad", "q2": "1 mrad"}, grid=3, max_draws=10_000))
    parsed = Page(page_text)
    assert not [t for t, _ in parsed.tags if t in ("script", "b", "i")]
    assert title in "".join(parsed.text) and "https://example.org/<i>" in "".join(parsed.text)


def test_a_cli_table_becomes_an_html_table():
    """The cells come back as `report.table` was given them: with spaces inside, an empty
    header and trailing cell; the sentence after the table is no row of it."""
    rows = [["0", "sphere r = 1 mm", "pass", ""], ["12", "x", "FAIL", "at sample 3"]]
    text = report.table(["#", "envelope", "", "where"], rows) + "\nworst cell: 1.0000 at q1"
    parsed = Page(f'<section id="s">{html_text.block(text)}</section>')
    assert parsed.tables["s"] == [[["#", "envelope", "", "where"], *rows]]
    assert "worst cell: 1.0000 at q1" in parsed.text


@pytest.mark.parametrize("args, option", [
    (["--out", "report.txt"], "--out"),
    (["--out", "no/such/folder/report.html"], "--out"),
    (["-t", "q1=1mrad", "--certify", "--out", "{tmp}/r.html"], "--certify"),
    (["--result", "3", "--out", "{tmp}/r.html"], "--result"),
    (["--map-x", "q9", "--out", "{tmp}/r.html"], "--map-x"),
    (["--domain-y", "q9", "--out", "{tmp}/r.html"], "--domain-y"),
])
def test_errors_name_the_option(tmp_path, args, option):
    args = [a.replace("{tmp}", str(tmp_path)) for a in args]
    result = CliRunner().invoke(cli, ["report", "planar2r", *FAST, *args])
    assert result.exit_code == 2, result.output
    assert result.stderr.startswith(f"toldesign: error: {option}"), result.stderr
    assert not list(tmp_path.iterdir())  # nothing written


@pytest.mark.slow
def test_a_statistical_allocation_is_analysed_and_mapped_statistically(tmp_path):
    """planar2r solved under the statistical semantics: its direct analysis and its map use
    that semantics (and say so), as `analyze` and `map --semantics statistical` print them
    for the same tolerances, so the admitted tolerances pass, not FAIL a worst case."""
    problem = tmp_path / "statistical.toml"
    problem.write_text(f'extends = "{PLANAR2R}"\n[allocation]\nsemantics = "statistical"\n')
    out = tmp_path / "statistical.html"
    run("report", str(problem), *FAST, "--out", str(out))
    page = Page(out.read_text(encoding="utf-8"))
    t = tolerance_args(json.loads(run("solve", str(problem), "--json"))["results"][0]
                       ["tolerances"])
    analysis = json.loads(run("analyze", str(problem), *t, "--semantics", "statistical",
                              "--json"))
    assert page.column("analysis", 0, "utilisation") == [f"{e['utilisation']:.4f}"
                                                         for e in analysis["envelopes"]]
    assert page.column("analysis", 0, "") == ["pass", "pass"]
    mapped = CliRunner().invoke(cli, ["map", str(problem), *t, "--x", "q1", "--y", "q2",
                                      "--grid", "21", "--semantics", "statistical", "--json"])
    assert mapped.exit_code in (0, 1), mapped.output  # 1: a grid point between the samples
    grid = json.loads(mapped.stdout)  # the solve held may overrun, by 0.2 % here
    assert page.column("map", 0, "worst") == [f"{max(max(r) for r in layer):.4f}"
                                              for layer in grid["per_envelope"]]
    text = " ".join("".join(page.text).split())
    said = "Semantics: statistical (normal, z_t = 3, z_e = 3) (the allocation's)"
    assert text.count(said) == 4  # analysis, contributions, domain, map
    assert "worst-case semantics" not in text and "FAIL" not in text


DOLLARS = r"$\foo^$ costs $5 to $10"  # mathtext would fail on \foo, and eat $5 to $


def dollar_problem(tmp_path) -> Path:
    """planar2r titled with dollars, its robot's source underlined in Markdown."""
    text = PLANAR2R.read_text(encoding="utf-8").replace(
        'title = "Planar 2R arm (l1 = 0.4 m, l2 = 0.3 m): closed-form Jacobian check"',
        f"title = '{DOLLARS}'").replace(
        'source = "textbook two-link planar arm"',
        'source = """Textbook arm\n------------\nmore text"""')
    path = tmp_path / "dollars.toml"
    path.write_text(text, encoding="utf-8")
    return path


@pytest.mark.parametrize("command", [
    ["map", "-t", "q1=1mrad", "-t", "q2=1mrad", "--x", "q1", "--y", "q2", "--grid", "5"],
    ["analyze", "-t", "q1=1mrad", "-t", "q2=1mrad", "--contributions"],
    ["domain", "--x", "q1", "--y", "q2"],
], ids=lambda c: c[0])
def test_a_dollar_in_the_title_is_drawn_as_typed(tmp_path, command):
    """matplotlib reads "$...$" as mathtext: the title must reach the figure as typed, in
    every figure the CLI draws (the SVG's text kept as text to read it back)."""
    out = tmp_path / "figure.svg"
    with matplotlib.rc_context({"svg.fonttype": "none"}):
        result = CliRunner().invoke(cli, [command[0], str(dollar_problem(tmp_path)),
                                          *command[1:], "--out", str(out)])
    assert result.exit_code in (0, 1), result.output  # analyze: the triangle is at 1
    assert DOLLARS in out.read_text(encoding="utf-8")


def test_user_text_is_no_table_and_dollars_reach_the_report(tmp_path):
    """The report of that problem: its figures hold the title as typed; the source's
    Markdown underline stays text on one line (the problem section's only table is the
    joints'), the CLI's own tables still tables."""
    out = tmp_path / "dollars.html"
    run("report", str(dollar_problem(tmp_path)), *FAST, "--out", str(out))
    html = out.read_text(encoding="utf-8")
    page = Page(html)
    assert [t[0] for t in page.tables["problem"]] == [["joint", "type", "lower", "upper"]]
    assert "robot: planar 2R (Textbook arm ------------ more text)" in " ".join(
        "".join(page.text).split())
    for key in ("contributions", "domain", "map"):
        figure = html[html.index(f'id="{key}-figure"'):]
        assert DOLLARS in figure[:figure.index("</figure>")]


def test_ci_goes_on_without_root(tmp_path):
    """.ci/run's Chromium step, run as a user who is not root (a stand-in `id`) with an
    apt-get that fails, under the script's own `set -euo pipefail`: it says the browser
    test will be skipped and goes on (exit 0)."""
    script = (Path(__file__).parent.parent / ".ci" / "run").read_text(encoding="utf-8")
    start = script.index("if [ ! -x /usr/bin/chromium ]")
    step = script[start:script.index("\nfi\n", start) + 4]
    fake = tmp_path / "bin"
    fake.mkdir()
    for name, body in (("id", "echo 1000"), ("apt-get", "exit 100")):
        (fake / name).write_text(f"#!/bin/sh\n{body}\n")
        (fake / name).chmod(0o755)
    step = step.replace("/usr/bin/chromium", str(tmp_path / "no-chromium"))
    ran = subprocess.run(["bash", "-c", f"set -euo pipefail\n{step}\necho went on"],
                         capture_output=True, text=True, timeout=30,
                         env={**os.environ, "PATH": f"{fake}:{os.environ['PATH']}"})
    assert ran.returncode == 0 and ran.stdout.strip() == "went on", ran
    assert "will be skipped" in ran.stderr


@pytest.mark.slow
def test_the_page_in_headless_chromium(made, tmp_path, figure_folder):
    """Loaded from file:// in a real browser: no console error, no page error, no request
    but the file itself; the headings in the DOM, both figures drawn with a size, the
    closed-form tolerances on screen; a screenshot written (and copied to the run's
    folder, `figure_folder`)."""
    if not CHROMIUM.exists():
        pytest.skip(f"no Chromium at {CHROMIUM} (apt-get install chromium; .ci/run does)")
    sync_api = pytest.importorskip("playwright.sync_api",
                                   reason="the test extra's playwright is not installed")
    out, _ = made
    problems, requests = [], []
    with sync_api.sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=str(CHROMIUM), args=CHROMIUM_ARGS)
        try:
            page = browser.new_page(viewport={"width": 1100, "height": 900})
            page.on("console", lambda m: problems.append(f"console {m.type}: {m.text}")
                    if m.type in ("error", "warning") else None)
            page.on("pageerror", lambda e: problems.append(f"page error: {e}"))
            page.on("request", lambda r: requests.append(r.url))
            page.goto(out.as_uri(), wait_until="load")
            headings = page.locator("section > h2").all_inner_texts()
            boxes = [page.locator(f"#{k}-figure svg").bounding_box() for k in ("domain", "map")]
            allocation = page.inner_text("#allocation")
            shot = tmp_path / "report.png"
            page.screenshot(path=str(shot), full_page=True)
        finally:
            browser.close()
    assert problems == []
    assert requests == [out.as_uri()]
    assert headings == HEADINGS
    for box in boxes:  # a figure is 7 x 5.5 in at 72 pt/in: some hundreds of pixels
        assert box is not None and box["width"] > 200 and box["height"] > 150, box
    assert "tolerances: q1 = 1 mrad, q2 = 1 mrad" in allocation
    assert shot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and shot.stat().st_size > 10_000
    shutil.copy(shot, figure_folder / "report-planar2r.png")


# --- the paper's robot: what the report picks, and the page on screen and on paper ----------

@pytest.fixture(scope="module")
def benhabib(tmp_path_factory):
    """The benhabib1987 report through the CLI (21 x 21 map, 10,000 yield draws) and its
    page's text, one line per paragraph."""
    out = tmp_path_factory.mktemp("report") / "benhabib1987.html"
    run("report", "benhabib1987", *FAST, "--out", str(out))
    page = Page(out.read_text(encoding="utf-8"))
    return out, page, " ".join("".join(page.text).split())


def test_the_paper_robots_report_maps_two_revolute_joints(benhabib):
    """The map's joints are the two along which the worst utilisation varies most: on a PPP
    + ZXZ-wrist robot the Jacobian does not depend on q1..q3 (checked here: the same to
    1e-12 with them moved), so the prismatic joints explain only sampling noise of the
    variance (about (10 bins - 1) / 500 samples = 2 %), and the map is over two wrist joints."""
    _, page, text = benhabib
    p = load_problem("benhabib1987")
    Q = p.configurations[:50]
    moved = Q.copy()
    moved[:, :3] += np.array([0.3, -0.2, 0.1])
    np.testing.assert_allclose(p.robot.jacobian(moved), p.robot.jacobian(Q), rtol=0,
                               atol=1e-12)
    found = re.search(r"The map is over (\w+) and (\w+): .*?\(share of its variance each "
                      r"explains alone: \w+ ([\d.]+) %, \w+ ([\d.]+) %; the others at most "
                      r"([\d.]+) %\)", text)
    assert found, text
    x, y = found[1], found[2]
    types = {j.name: j.type for j in p.robot.joints}
    assert types[x] == types[y] == "revolute"
    assert float(found[5]) < 5.0 < float(found[4])  # the prismatic joints: noise
    assert page.column("map", 0, "at " + x) and page.column("map", 0, "at " + y)


def test_the_paper_robots_report_is_about_the_binding_ray(benhabib):
    """The ray named is the one whose smaller group share of the limiting envelope's worst
    error is largest, as `analyze --json` gives the shares for each ray's tolerances."""
    _, _, text = benhabib
    solved = json.loads(run("solve", "benhabib1987", "--json"))["results"]
    smallest = []
    for result in solved:
        a = json.loads(run("analyze", "benhabib1987", *tolerance_args(result["tolerances"]),
                           "--json"))
        shares = a["envelopes"][result["active"]["envelope"]]["contributions"]
        smallest.append(min(sum(shares[j] for j in ("q1", "q2", "q3")),
                            sum(shares[j] for j in ("q4", "q5", "q6"))))
    k = int(np.argmax(smallest))
    assert solved[k]["ratio"] == 0.1  # the paper's k = 0.1: 55 % and 45 %
    assert f"the binding ray, k1/k2 = 0.1 (result {k} of 6)" in text
    q1 = solved[k]["tolerances"]["q1"] * 1e3
    assert f"tolerances: q1 = {q1:.6g} mm" in text  # what the sections analyse


def test_map_cells_over_1_at_a_pass_are_said_with_what_to_do(benhabib):
    _, page, text = benhabib
    assert page.column("analysis", 0, "utilisation")[0] <= "1.0000"  # passed on the samples
    over = int(page.column("map", 0, "cells over 1")[0])
    assert over > 0  # the 21 x 21 grid's draws reach between the 500 samples
    assert f"{over} of 441 map cells exceed 1" in text
    assert "--certify" in text and "--samples" in text


@pytest.mark.parametrize("width, media, name", [
    (1280, "screen", "screen-1280"),
    (703, "print", "print-a4"),  # A4 210 mm less 2 x 12 mm margins, at 96 px per inch
    (725, "print", "print-letter"),  # Letter 8.5 in less 2 x 12 mm
])
@pytest.mark.slow
def test_the_report_fits_the_width_on_screen_and_on_paper(benhabib, figure_folder, width,
                                                          media, name):
    """No horizontal overflow: the page no wider than the window, every figure within it
    and at the text's full width (not half of it); a screenshot into the run's folder."""
    if not CHROMIUM.exists():
        pytest.skip(f"no Chromium at {CHROMIUM} (apt-get install chromium; .ci/run does)")
    sync_api = pytest.importorskip("playwright.sync_api",
                                   reason="the test extra's playwright is not installed")
    out = benhabib[0]
    with sync_api.sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=str(CHROMIUM), args=CHROMIUM_ARGS)
        try:
            page = browser.new_page(viewport={"width": width, "height": 900})
            page.emulate_media(media=media)
            page.goto(out.as_uri(), wait_until="load")
            sizes = page.evaluate("""() => ({
                page: document.documentElement.scrollWidth, window: window.innerWidth,
                body: document.body.getBoundingClientRect().width,
                figures: [...document.querySelectorAll('figure svg')].map(f => {
                    const box = f.getBoundingClientRect();
                    return [box.left, box.right, box.width]; })})""")
            page.screenshot(path=str(figure_folder / f"report-benhabib1987-{name}.png"),
                            full_page=True)
        finally:
            browser.close()
    assert sizes["page"] <= sizes["window"], sizes
    assert len(sizes["figures"]) == 3, sizes  # contributions, domain, map
    for left, right, figure in sizes["figures"]:
        assert left >= 0 and right <= sizes["window"] and figure >= 0.9 * sizes["body"] - 40, \
            sizes

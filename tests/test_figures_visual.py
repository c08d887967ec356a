"""The visual test (issue 24): every figure kind drawn for every bundled problem it applies
to, each checked on the drawn figure (`figure_audit.audit`: every text inside the canvas, no
legend over data, every numeric axis "name (unit)"), the log option giving log axes; the
check itself shown to fail on a clipped title and on a legend over data.

Figures are drawn small (120 workspace samples, a 9 x 9 map of 2 draws per cell, three
Pareto sizes), audited as drawn at 60 dpi (the layout is in inches, the same at any
resolution), and that drawing written as PNG to one folder that the run names in its summary
(`toldesign figures: ...`; $TOLDESIGN_SCREENSHOT_DIR to choose it), to look at.
"""

import dataclasses

import numpy as np
import pytest
from figure_audit import audit
from matplotlib import image

from toldesign.app import contributions_view, figures, map_view, pareto_view, study_figures, style
from toldesign.app import study as runner
from toldesign.app.reproduce import table_two
from toldesign.errors import InputError
from toldesign.model import bundled
from toldesign.model.bundled import bundled_problems
from toldesign.model.loader import load_problem, problem_from_dict, read_problem_file
from toldesign.model.study import load_study
from toldesign.synthesis.pareto import envelope_sizes

pytest.importorskip("matplotlib")

SAMPLES = 120
PROBLEMS = sorted(bundled_problems())
STUDIES = sorted((bundled_problems()[PROBLEMS[0]].parent.parent / "studies").glob("*.toml"))


@dataclasses.dataclass
class Drawn:
    """What the audit found in a figure, and its first axes' scales and labels."""

    found: list[str]
    scales: tuple[str, str]
    labels: tuple[str, str]


@pytest.fixture
def audited(monkeypatch, figure_folder) -> dict[str, Drawn]:
    """Every figure `style.save` would write is audited instead, and written small into
    the run's folder (`figure_folder`) to look at: file name -> `Drawn`."""
    drawn: dict[str, Drawn] = {}

    def audited_save(fig, path, field="out"):
        ax = fig.axes[0]
        fig.set_dpi(60)  # drawn once, small: the layout is in inches, the same at any dpi
        drawn[path.name] = Drawn(audit(fig), (ax.get_xscale(), ax.get_yscale()),
                                 (ax.get_xlabel(), ax.get_ylabel()))
        image.imsave(figure_folder / path.with_suffix(".png").name,
                     np.asarray(fig.canvas.buffer_rgba()))  # the audit's own drawing
        style.pyplot().close(fig)

    monkeypatch.setattr(style, "save", audited_save)
    return drawn


def faults(drawn: dict[str, Drawn]) -> dict[str, list[str]]:
    return {name: d.found for name, d in drawn.items() if d.found}


def _moving(p) -> list[str]:
    return [j.name for j in p.robot.joints if not j.geometric and j.upper > j.lower]


@pytest.mark.slow
@pytest.mark.parametrize("name", PROBLEMS)
def test_every_figure_of_a_bundled_problem(name, audited, tmp_path):
    p = load_problem(name)
    try:
        p = p.with_samples(SAMPLES)
    except InputError:  # a trajectory's poses are its own: drawn as they are
        pass
    t = p.solve().results[0].tolerances
    contributions_view.draw(p.analyze(t, contributions=True), tmp_path / f"{name}-bars.png")
    kinds = ["bars"]
    moving = _moving(p)
    if len(moving) >= 2:
        m = p.utilisation_map(t, moving[0], moving[1], grid=9, samples_per_cell=2)
        map_view.draw(m, tmp_path / f"{name}-map.png")
        kinds.append("map")
    groups = p.allocation.groups.names
    if len(groups) >= 2:
        figures.draw_domain(p.domain(groups[0], groups[1]), tmp_path / f"{name}-domain.png")
        kinds.append("domain")
    if p.allocation.objective == "min-cost" and p.allocation.catalogues is None:
        size = max(p.envelopes[0].limits)
        sizes = envelope_sizes(p, 0, size / 3, size * 3, 3, log=True)
        pareto_view.draw(p.pareto(0, sizes), tmp_path / f"{name}-pareto.png", log=True)
        kinds.append("pareto")
    assert sorted(audited) == sorted(f"{name}-{k}.png" for k in kinds)
    assert faults(audited) == {}


def test_the_log_option_gives_log_axes(audited, tmp_path):
    """`pareto --log`: both axes logarithmic, though the costs span under two decades; the
    cost in the file's `cost_unit`."""
    data = read_problem_file(bundled.resolve("puma560-cost"))
    data["allocation"]["cost_unit"] = "EUR"
    p = problem_from_dict(data, "puma560-cost").with_samples(SAMPLES)
    curve = p.pareto(0, envelope_sizes(p, 0, "0.25 mm", "1 mm", 3, log=True))
    for log in (True, False):
        pareto_view.draw(curve, tmp_path / f"pareto-log-{log}.png", log=log)
    costs = [q.total_cost for q in curve.points if q.status == "optimal"]
    assert max(costs) / min(costs) < 100  # so linear axes unless asked
    assert audited["pareto-log-True.png"].scales == ("log", "log")
    assert audited["pareto-log-False.png"].scales == ("linear", "linear")
    assert audited["pareto-log-True.png"].labels == ("size of envelope [0] (mm)",
                                                     "minimum total cost (EUR)")
    assert faults(audited) == {}


@pytest.mark.parametrize("unit", ["", " ", "a\nb", "x" * 41, 3])
def test_a_cost_unit_is_a_short_name(unit):
    data = read_problem_file(bundled.resolve("puma560-cost"))
    data["allocation"]["cost_unit"] = unit
    with pytest.raises(InputError, match="allocation.cost_unit"):
        problem_from_dict(data, "puma560-cost")


@pytest.mark.slow
@pytest.mark.parametrize("path", STUDIES, ids=[p.stem for p in STUDIES])
def test_a_bundled_studys_figures_show_units_and_log_ratios(path, audited, tmp_path):
    """A bundled study (every fifteenth point, 120 samples): tolerances in mm and mrad,
    the tool length in the study's unit, the ratios on a log axis."""
    study = load_study(path)
    points = [dataclasses.replace(pt, problem={**pt.problem, "workspace": {
        **pt.problem["workspace"], "samples": SAMPLES}}) for pt in study.points[::15]]
    study = dataclasses.replace(study, points=points)
    records = runner.run_here(study)
    table = runner.rows(study, records)
    written = study_figures.draw_figures(study, tmp_path, table,
                                         runner.units(study, records, table))
    assert written and faults(audited) == {}
    labels = {d.labels for d in audited.values()}
    assert {"tolerance.prismatic (mm)", "tolerance.revolute (mrad)"} <= {y for _, y in labels}
    ratio = [d for d in audited.values() if d.labels[0].startswith("allocation.ratios")]
    assert ratio and all(d.scales[0] == "log" for d in ratio)
    tool = {d.labels[0] for d in audited.values() if d.labels[0].startswith("robot.tool")}
    assert tool == {"robot.tool.xyz[2] (m)"}  # as the study wrote it


@pytest.mark.slow
def test_the_reproduced_figures_9_and_10(audited, tmp_path):
    cones = [load_problem(f"benhabib1987-cone-{a}deg") for a in ("0.1", "0.2", "0.5")]
    figures.write(tmp_path, table_two(cones))
    assert sorted(audited) == ["fig10.png", "fig10.svg", "fig9.png", "fig9.svg"]
    assert faults(audited) == {}


# --- the check fails where it must ---------------------------------------------------------

def test_the_check_finds_a_clipped_title_and_a_legend_over_data():
    """A plain matplotlib figure (no constrained layout): a title longer than the figure is
    wide runs past both edges; a legend placed at the centre sits on the line it labels.
    The same figure made in the style passes."""
    plt = style.pyplot()
    long = "A title far too long for a figure of this width, as the domain figure's was " * 2
    xs = np.linspace(0, 1, 50)

    fig, ax = plt.subplots(figsize=(6, 4.5))
    ax.plot(xs, xs, label="data")
    ax.set_title(long)
    ax.set_xlabel("x (mm)")
    ax.set_ylabel("y (mm)")
    found = audit(fig)
    plt.close(fig)
    assert len(found) == 1 and "outside the canvas" in found[0] and "A title" in found[0]

    fig, ax = plt.subplots(figsize=(6, 4.5))
    ax.plot(xs, xs, label="data")
    ax.legend(loc="center")
    ax.set_xlabel("x")
    ax.set_ylabel("y (mm)")
    found = audit(fig)
    plt.close(fig)
    assert len(found) == 2 and "lies over Line2D 'data'" in found[0], found
    assert "names no unit" in found[1]

    fig, ax = style.figure(4, 3)
    ax.plot(xs, xs, label="data")
    style.title(fig, long)
    style.labels(ax, "x (mm)", "y (mm)")
    style.legend(fig)
    found = audit(fig)
    plt.close(fig)
    assert found == []


@pytest.mark.slow
def test_many_lines_get_a_colour_bar_and_a_constant_is_drawn_flat(audited, tmp_path):
    """A bundled study's points as rows made here (no solve), audited: against the
    ratios, one line per tool length (more than eight); an output equal at every point to
    1e-10 (rounding) in mm; ratios on a log axis."""
    study = load_study(STUDIES[0])
    table = []
    for point in study.points:
        length, (ratio,) = point.si["robot.tool.xyz[2]"], point.si["allocation.ratios"]
        table.append({"point": point.index, "robot.tool.xyz[2]": length,
                      "allocation.ratios": [ratio], "result": 0, "ratio": ratio,
                      "tolerance.prismatic": 2e-3 * (1 + 1e-10 * point.index),
                      "tolerance.revolute": 1e-3 / (1 + length / ratio), "status": "ok"})
    units = {"robot.tool.xyz[2]": "m", "allocation.ratios": "1",
             "tolerance.prismatic": "m", "tolerance.revolute": "rad"}
    study_figures.draw_figures(study, tmp_path, table, units)
    assert faults(audited) == {}
    flat = audited["tolerance_prismatic--robot_tool_xyz_2.png"]
    assert flat.labels[1] == "tolerance.prismatic (mm)"
    assert audited["tolerance_revolute--allocation_ratios.png"].scales[0] == "log"


def test_drawn_figures_of_the_study(tmp_path):
    """The same rows, looked at on the figure objects: more than eight lines read off a
    colour bar of the tool length (not a 10-colour cycle); a constant one flat line with
    its value written on it, with no offset notation."""
    plt = style.pyplot()
    study = load_study(STUDIES[0])
    table = [{"point": p.index, "robot.tool.xyz[2]": p.si["robot.tool.xyz[2]"],
              "allocation.ratios": p.si["allocation.ratios"], "result": 0,
              "ratio": p.si["allocation.ratios"][0], "status": "ok",
              "tolerance.prismatic": 2e-3 * (1 + 1e-10 * p.index),
              "tolerance.revolute": 1e-3 / (1 + p.index)} for p in study.points]
    kept = []
    original = style.save
    style.save = lambda fig, path, field="out": kept.append((path.name, fig))
    try:
        study_figures.draw_figures(study, tmp_path, table, {"tolerance.prismatic": "m",
                                                            "tolerance.revolute": "rad"})
    finally:
        style.save = original
    figs = dict(kept)
    lines = figs["tolerance_revolute--allocation_ratios.png"]
    assert len(lines.axes[0].lines) > style.MAX_SERIES
    assert [ax.get_ylabel() for ax in lines.axes] == ["tolerance.revolute (mrad)",
                                                      "robot.tool.xyz[2] (m)"]  # its bar
    assert lines.legends == []
    against_ratio = figs["tolerance_prismatic--allocation_ratios.png"]
    assert len(against_ratio.axes) == 1  # constant: flat, no colour bar needed
    flat = figs["tolerance_prismatic--robot_tool_xyz_2.png"]
    (line,) = flat.axes[0].lines
    np.testing.assert_allclose(line.get_ydata(), 2.0, rtol=1e-9)  # mm: 2e-3 m to rounding
    assert [t.get_text() for t in flat.axes[0].texts] == ["constant: 2 mm"]
    assert flat.axes[0].yaxis.get_offset_text().get_text() == ""
    for _, fig in kept:
        plt.close(fig)


def test_a_constant_envelope_is_said_not_drawn(audited, tmp_path):
    """planar2r: the triangle's rz = dq1 + dq2 is the same at every configuration (a planar
    arm's rotation), so its map is constant and said in words; the sphere's varies with q2
    (sqrt(0.52 + 0.48 cos q2) m lever) and is the one drawn."""
    p = load_problem("planar2r")
    m = p.utilisation_map(p.tolerances({"q1": "1 mrad", "q2": "1 mrad"}), "q1", "q2", grid=9)
    assert map_view.layers(m) == ([0], [1])
    assert "Constant, not drawn: [1] triangle about z_t, beta = 2 mrad: 1.0000 in every " \
           "cell" in map_view.title(m)
    map_view.draw(m, tmp_path / "planar2r-map.png")
    assert faults(audited) == {}

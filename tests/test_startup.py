"""What start-up was cut to (issue 20, item 4) gives the answers it gave before: the unit
table converts as pint does, `toldesign list` reads the bundled tables into what the built
problems say, and a ray's JSON says whether the convex program ran (and agreed)."""

import json
import math

import numpy as np
import pytest
from click.testing import CliRunner

from toldesign.app.cli import cli
from toldesign.model import bundled
from toldesign.model.loader import load_problem
from toldesign.units import FACTORS, _registry, to_si

SI = {"length": "meter", "angle": "radian"}
VALUES = [0.5, 1.0, 0.1, 0.2, 0.3, 20.0, 90.0, 180.0, 1e-9, 123456.789, -7.25, 0.0]


@pytest.mark.parametrize("kind", FACTORS)
def test_the_unit_table_is_pints_conversion_to_the_bit(kind):
    """Each name of the table converts, for values of every magnitude, to pint's own
    result exactly (pint multiplies by the same factor), and a unit of the other kind is
    still refused through pint."""
    ureg = _registry()
    rng = np.random.default_rng(20)
    values = VALUES + (10 ** rng.uniform(-12, 12, 50)).tolist() + \
        rng.uniform(-1e3, 1e3, 50).tolist()
    for name in FACTORS[kind]:
        units = ureg.parse_units(name)
        for x in values:
            expected = float(ureg.Quantity(float(x), units).to(SI[kind]).magnitude)
            assert to_si(f"{x!r} {name}", kind) == expected, (name, x)
    other = "mm" if kind == "angle" else "deg"
    with pytest.raises(ValueError, match="is not an? "):
        to_si(f"1 {other}", kind)


def test_arc_marks_and_case_slips_still_go_their_way():
    assert to_si("3'", "angle") == 3 * FACTORS["angle"]["arcminute"]
    assert to_si('2"', "angle") == 2 * FACTORS["angle"]["arcsecond"]
    assert to_si("1 deg", "angle") == pytest.approx(math.pi / 180, rel=1e-16)
    with pytest.raises(ValueError, match="did you mean mm"):
        to_si("2000 Mm", "length")


def test_listing_reads_what_the_built_problems_say():
    """`bundled.summaries()` (tables only) against every bundled problem built in full."""
    listed = bundled.summaries()["problems"]
    assert [p["name"] for p in listed] == list(bundled.bundled_problems())
    for summary in listed:
        p = load_problem(summary["name"])
        assert summary == {"name": p.name, "joints": len(p.robot.moving),
                           "geometric": p.robot.dof - len(p.robot.moving), "title": p.title,
                           "robot": p.robot.name, "source": p.robot.source}, p.name
    assert any(s["geometric"] for s in listed) and any("URDF" in s["robot"] for s in listed)


def test_a_rays_json_says_whether_the_program_ran():
    """By default the closed form alone (scale null, cross_checked false); --cross-check
    also solves the convex program, whose s agrees with the root to 1e-6 (what it is held
    to) and leaves the tolerances, taken from the root, as they were."""
    plain = json.loads(CliRunner().invoke(cli, ["solve", "planar2r", "--json"]).stdout)
    checked = CliRunner().invoke(cli, ["solve", "planar2r", "--json", "--cross-check"])
    assert checked.exit_code == 0, checked.output
    checked = json.loads(checked.stdout)
    (a,), (b,) = plain["results"], checked["results"]
    assert a["scale"] is None and a["cross_checked"] is False
    assert b["cross_checked"] is True
    assert b["scale"] == pytest.approx(b["closed_form_scale"], rel=1e-6)
    assert a["tolerances"] == b["tolerances"] and a["closed_form_scale"] == \
        b["closed_form_scale"]

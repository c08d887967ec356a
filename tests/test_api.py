"""The public Python API: the documentation's snippet (docs/reference/python-api.md),
problems built without a file, errors.

References: the same problems loaded from their files (a different construction path, so
the two must agree to round-off), the paper's Table I, and closed forms.
"""

import contextlib
import io
import json
import re
from pathlib import Path

import numpy as np
import pytest

import toldesign as td
from toldesign.model.semantics import SEMANTICS, as_semantics

API_PAGE = Path(__file__).resolve().parent.parent / "docs" / "reference" / "python-api.md"


def readme_snippet() -> str:
    text = API_PAGE.read_text()
    match = re.search(r"<!-- snippet: table-one-ray .*?-->\n```python\n(.*?)```", text, re.S)
    assert match, "the Python API page lost its snippet"
    return match.group(1)


def test_readme_snippet_solves_table_one_in_python():
    code = readme_snippet()
    assert len(code.strip().splitlines()) < 15
    assert "toml" not in code.lower()
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        exec(compile(code, str(API_PAGE), "exec"), {})
    printed = out.getvalue().strip()
    # what the page says it prints
    assert printed in " ".join(API_PAGE.read_text().split())
    # the file route: benhabib1987.toml's k = 0.1 row, the same robot and samples
    (ray,) = td.load_problem("benhabib1987").solve(ratios=[0.1]).results
    dq_p, dq_r = (float(v) for v in re.findall(r"= ([\d.]+) m", printed))
    assert dq_p == pytest.approx(ray.group_tolerances[0] * 1e3, abs=5e-6)  # printed to 5 places
    assert dq_r == pytest.approx(ray.group_tolerances[1] * 1e3, abs=5e-6)
    # Table I prints 0.00042 / 0.00420 in the paper's reading; the exact worst case is
    # tighter (docs/paper.md: 23.5 % at k = 0.1)
    assert dq_p / 0.42 == pytest.approx(1 - 0.235, abs=0.005)


def test_python_problem_equals_the_file_problem():
    """Robot.from_dh with the file's DH table gives the file's kinematics to round-off."""
    file = td.load_problem("puma560")
    rows = [(0, "90 deg", "0.672 m", 0), ("0.4318 m", 0, 0, 0), ("0.0203 m", "-90 deg",
            "0.15005 m", 0), (0, "90 deg", "0.4318 m", 0), (0, "-90 deg", 0, 0), (0, 0, 0, 0)]
    robot = td.Robot.from_dh(file.robot.joints, rows, tool=("20 mm", 0, "100 mm"))
    Q = file.configurations[:50]
    np.testing.assert_allclose(robot.fk(Q), file.robot.fk(Q), atol=1e-15)
    problem = td.Problem(robot, td.Workspace.sobol(2000, seed=560),
                         [td.prism("0.5 mm", frame="base"), td.cone("z", "5 mrad")])
    t = {"q1": "0.1 mrad", "q4": "20 arcsec"}
    ours, theirs = problem.analyze(t), file.analyze(t)
    for a, b in zip(ours.envelopes, theirs.envelopes, strict=True):
        assert a.utilisation == pytest.approx(b.utilisation, rel=1e-12)
        assert a.configuration_index == b.configuration_index


def test_load_problem_takes_a_bundled_name_or_a_path():
    by_name = td.load_problem("benhabib1987")
    by_path = td.load_problem(by_name.path)
    assert by_name.path == by_path.path and by_name.name == "benhabib1987"
    with pytest.raises(td.InputError, match="^problem: 'no-such' is neither"):
        td.load_problem("no-such")


def test_every_result_has_to_dict_and_it_is_json():
    p = td.load_problem("planar2r")
    t = {"q1": "0.5 mrad", "q2": "0.5 mrad"}
    results = [p.analyze(t), p.solve(), p.validate(t), p.domain("q1", "q2"), p]
    for result in results:
        data = json.loads(json.dumps(result.to_dict()))
        assert data and isinstance(data, dict)


@pytest.mark.parametrize("name", SEMANTICS)
def test_semantics_objects_round_trip_their_names(name):
    semantics = as_semantics(name)
    assert str(semantics).split(" ")[0] == name
    assert semantics.to_dict()["name"] == name
    assert as_semantics(semantics) is semantics


def test_errors_name_the_parameter_and_are_value_errors():
    with pytest.raises(ValueError, match="^semantics: unknown semantics 'exact'"):
        as_semantics("exact")
    with pytest.raises(td.InputError, match=r"^half_widths\[1\]: must be positive"):
        td.prism([1e-3, 0, 1e-3])
    with pytest.raises(td.InputError, match="^angle: .*is not an angle"):
        td.cone("z", "5 mm")
    with pytest.raises(td.InputError, match="^joint q1 limits: lower limit"):
        td.revolute("q1", "10 deg", "-10 deg")
    with pytest.raises(td.InputError, match="^ets: joint 'q2' must appear exactly once"):
        td.Robot.from_ets("rz(q1)", [td.revolute("q1", -1, 1), td.revolute("q2", -1, 1)])
    with pytest.raises(td.InputError, match="^frame: must be 'base' or 'tool'"):
        td.load_problem("planar2r").robot.jacobian(np.zeros(2), "world")
    p = td.load_problem("planar2r")
    with pytest.raises(td.InputError, match="^samples: must be between"):
        p.with_samples(0)
    with pytest.raises(td.InputError, match="^allocation.ratios: ratios k1/k2 need exactly two"):
        td.Problem(p.robot, p.workspace, p.envelopes, groups={"all": ["q1", "q2"]},
                   ratios=[1.0])
    with pytest.raises(td.InputError, match="^tolerances q3: the robot has no joint 'q3'"):
        p.analyze({"q3": "1 mrad"})


def test_statistical_domain_is_served():
    """It crashed with 'Object of type Statistical is not JSON serializable' (exit 1)."""
    from click.testing import CliRunner

    from toldesign.app.cli import cli

    result = CliRunner().invoke(cli, ["domain", "benhabib1987-fig10", "--x", "prismatic",
                                      "--y", "revolute", "--semantics", "statistical",
                                      "--json"])
    assert result.exit_code == 0, result.output
    data = json.loads(result.stdout)
    assert data["semantics"].startswith("statistical (normal, z_t = 3, z_e = 3)")
    # the statistical gauge of a per-component row is factor * ||A_i * t||, factor = z_e/z_t
    # = 1: along the prismatic axis alone the tool-frame rows are unit vectors of R^T, so the
    # intercept is the smallest c / max ||R_i||_2 = c = 1 mm exactly
    assert data["vertices"][0] == pytest.approx([1e-3, 0.0], rel=1e-12)

"""The documentation cannot drift from the code: a page per command, the references written
from the code, the outputs' blocks well formed, the README short, the install lines true.

The references checked against: click's command tree (every command and subcommand has its
page and its place in mkdocs.yml's nav), pydantic's own JSON Schema of the problem and study
files (every key of every table is on its page: the pages are written by walking the models'
annotations, a different path), the FastAPI app's OpenAPI document (every route), and
pyproject's extras (every install line names one that exists, in the form that works).
`.ci/run` builds the site (`mkdocs build --strict`) and runs every command block
(`scripts/docs_outputs.py check`); this file holds what needs neither.
"""

import importlib.util
import re
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
DOCS = ROOT / "docs"


def _module(name: str):
    spec = importlib.util.spec_from_file_location(name, ROOT / "scripts" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


hooks, outputs = _module("docs_hooks"), _module("docs_outputs")


def nav_pages() -> set[str]:
    text = (ROOT / "mkdocs.yml").read_text()
    return set(re.findall(r"^\s*-\s*(?:[^:\n]+:\s*)?([\w./-]+\.md)\s*$", text, re.M))


def test_every_command_has_a_page_in_the_nav_with_its_reference():
    from toldesign.app.cli import cli

    pages = nav_pages()
    for name in cli.commands:
        page = DOCS / "commands" / f"{name}.md"
        assert f"commands/{name}.md" in pages, f"{name}: not in mkdocs.yml's nav"
        assert f"<!-- click: {name} -->" in page.read_text(), f"{name}: no reference"
    for page in (DOCS / "commands").glob("*.md"):
        assert page.stem == "index" or page.stem in cli.commands, f"{page}: no such command"


def test_a_commands_reference_has_every_option_and_subcommand():
    import click

    from toldesign.app.cli import cli

    for name, command in cli.commands.items():
        text = hooks.command_page(name)
        subcommands = command.commands.values() if isinstance(command, click.Group) else []
        for each in [command, *subcommands]:
            for param in each.params:
                for flag in getattr(param, "opts", []):
                    if flag.startswith("-"):
                        assert f"`{flag}`" in text, f"{name}: {flag} missing"
        assert f"toldesign {name}" in text


def test_every_page_on_disk_is_in_the_nav():
    generated = {p for p in hooks.generated_pages() if p.endswith(".md")}
    on_disk = {str(p.relative_to(DOCS)) for p in DOCS.rglob("*.md")}
    assert on_disk | generated == nav_pages()


@pytest.mark.parametrize("model", ["problem", "study"])
def test_the_schema_pages_have_every_key_of_the_json_schema(model):
    from toldesign.model.schema import ProblemFile
    from toldesign.model.study import StudyFile

    root = {"problem": ProblemFile, "study": StudyFile}[model]
    page = hooks.generated_pages()[f"reference/{model}-schema.md"]
    schema = root.model_json_schema()
    tables = {root.__name__: schema, **schema.get("$defs", {})}
    sections = dict(re.findall(r"^## (\w+) \{#\w+\}\n(.*?)(?=^## |\Z)", page, re.M | re.S))
    assert set(sections) == set(tables)
    for name, table in tables.items():
        keys = set(re.findall(r"^\| `(\w+)` \|", sections[name], re.M))
        assert keys == set(table.get("properties", {})), name


def test_quantities_are_named_as_such_on_the_schema_page():
    """A length or an angle takes a unit: the page says so where the JSON Schema says only
    `number` (it is a number once read)."""
    page = hooks.generated_pages()["reference/problem-schema.md"]
    row = re.search(r"^\| `radius` \| (.*?) \|", page, re.M).group(1)
    assert row.startswith("length > 0")
    row = re.search(r"^\| `alpha` \| (.*?) \|", page, re.M).group(1)
    assert row.startswith("angle")
    row = re.search(r"^\| `samples` \| (.*?) \| .*? \| (.*?) \|", page, re.M)
    assert row.group(1) == "integer" and ">= 1" in row.group(2)


def test_the_http_page_has_every_route():
    pytest.importorskip("fastapi")
    document = hooks.openapi_document()
    page = hooks.http_page(document)
    for path, methods in document["paths"].items():
        for method in methods:
            assert f"## {method.upper()} `{path}`" in page


def test_every_console_block_runs_a_toldesign_command_and_no_fence_is_bare():
    for page in outputs.pages():
        for start, _, language, _, body, measured in outputs.blocks(page.read_text()):
            where = f"{page.relative_to(ROOT)}:{start + 1}"
            assert language, f"{where}: a fence with no language"
            if language == "console" and not measured:
                runs = outputs.commands(body)
                assert runs and all(expected for _, expected in runs), where


def test_the_output_check_fails_on_a_changed_number(tmp_path, monkeypatch):
    """The checker itself: a block whose output is one digit off is a difference."""
    page = tmp_path / "docs" / "page.md"
    page.parent.mkdir()
    (tmp_path / "README.md").write_text("")
    for name in ("problems", "studies"):
        (tmp_path / name).symlink_to(ROOT / name)
    from toldesign.app.cli import cli

    printed = outputs.run(cli, ["solve", "planar2r"])
    wrong = [line.replace("1", "2", 1) if "1" in line else line for line in printed]
    assert wrong != printed
    page.write_text("```console\n$ toldesign solve planar2r\n" + "\n".join(wrong) + "\n```\n")
    monkeypatch.setattr(outputs, "ROOT", tmp_path)
    monkeypatch.setattr(sys, "argv", ["docs_outputs.py", "check"])
    assert outputs.main() == 1
    page.write_text("```console\n$ toldesign solve planar2r\n" + "\n".join(printed) + "\n```\n")
    assert outputs.main() == 0


def test_a_blocks_commands_run_in_one_folder(tmp_path, monkeypatch):
    """A block is a session: `init` writes a file that the block's next command reads (the
    README's path from a DH table to a report), and a later block starts in a fresh folder."""
    page = tmp_path / "docs" / "page.md"
    page.parent.mkdir()
    (tmp_path / "README.md").write_text("")
    for name in ("problems", "studies", "docs/examples"):
        (tmp_path / name).parent.mkdir(exist_ok=True)
        (tmp_path / name).symlink_to(ROOT / name)
    session = ("```console\n$ toldesign init --dh docs/examples/kr6.csv --out kr6.toml\n"
               "$ toldesign show kr6.toml\n```\n")
    page.write_text(session + "\n```console\n$ toldesign show kr6.toml\n```\n")
    monkeypatch.setattr(outputs, "ROOT", tmp_path)
    monkeypatch.setattr(sys, "argv", ["docs_outputs.py", "record"])
    assert outputs.main() == 0
    first, second = page.read_text().split("```\n\n```console", 1)
    assert "wrote kr6.toml" in first and "A1     revolute  -170 deg  170 deg" in first
    assert "kr6.toml" in second and "A1" not in second  # not found: a fresh folder
    monkeypatch.setattr(sys, "argv", ["docs_outputs.py", "check"])
    assert outputs.main() == 0


def test_the_readme_fits_and_keeps_its_two_set_up_commands():
    text = (ROOT / "README.md").read_text()
    assert len(text.splitlines()) <= 250
    commands = re.findall(r"```sh\n(.*?)\n```", text, re.S)
    assert commands == ["pip install -e . && toldesign reproduce benhabib1987",
                        'pip install -e ".[test]" && pytest']
    for link in re.findall(r"\]\(((?:docs/)?[\w./-]+\.(?:md|png))\)", text):
        assert (ROOT / link).is_file(), link


def test_the_readme_shows_the_three_commands_from_a_dh_table_to_a_report():
    """Issue 24's acceptance: init, solve, report, as one block that docs_outputs.py runs."""
    text = (ROOT / "README.md").read_text()
    for _, _, language, _, body, measured in outputs.blocks(text):
        runs = [args[:1] for args, _ in outputs.commands(body)] if language == "console" else []
        if runs == [["init"], ["solve"], ["report"]]:
            assert not measured and "--dh" in body[0]
            return
    raise AssertionError("no init, solve, report block in the README")


def test_every_install_line_names_a_real_extra_in_the_form_that_works():
    """In the code, the scripts and the pages: `pip install 'toldesign[X]'` (a wheel or a
    release) or `pip install -e '.[X]'` (a checkout), X an extra of pyproject.toml; never
    `pip install toldesign[X]` unquoted (a shell glob) nor a bare `pip install toldesign`
    offered as if the package index had it."""
    extras = set(tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
                 ["optional-dependencies"])
    files = [*ROOT.glob("toldesign/**/*.py"), *ROOT.glob("scripts/*.py"), *DOCS.rglob("*.md"),
             ROOT / "README.md", ROOT / ".ci" / "run"]
    for file in files:
        for line in file.read_text().splitlines():
            for match in re.finditer(r"pip install ([^`\n]*)", line):
                named = re.findall(r"\[(\w+)\]", match.group(1))
                assert set(named) <= extras, f"{file}: {line.strip()}"
                assert "toldesign[" not in match.group(1).replace("'toldesign[", ""), \
                    f"{file}: unquoted extra: {line.strip()}"
                assert not re.match(r"toldesign(\s|$)", match.group(1)), \
                    f"{file}: the package index has no toldesign: {line.strip()}"


def test_a_missing_extra_message_says_the_checkouts_line_here(monkeypatch):
    """This test runs from a checkout installed editable (the README's set-up): the hint is
    `pip install -e '.[X]'`; tests/test_wheel.py sees the wheel's `toldesign[X]`."""
    from toldesign.errors import install_hint

    hint = install_hint("plot")
    assert hint.startswith("pip install -e '.[plot]'")
    plot = subprocess.run([sys.executable, "-c", "import sys; sys.modules['matplotlib'] = None;"
                           "from toldesign.app.style import pyplot; pyplot('out')"],
                          capture_output=True, text=True)
    assert "figures need matplotlib: pip install -e '.[plot]'" in plot.stderr


@pytest.mark.slow
def test_the_built_site_loads_nothing_from_another_host(tmp_path):
    """mkdocs build --strict, then every page's scripts, stylesheets, images, fonts and
    frames are the site's own files (links to elsewhere are fine: nothing is fetched)."""
    pytest.importorskip("mkdocs")
    pytest.importorskip("material")
    built = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir",
                            str(tmp_path / "site")], cwd=ROOT, capture_output=True, text=True,
                           env={"NO_MKDOCS_2_WARNING": "1", "PATH": "/usr/bin:/bin"})
    assert built.returncode == 0, built.stderr
    fetched = re.compile(r"<(?:script|img|iframe|source|embed)\b[^>]*\bsrc=\"([^\"]+)\"|"
                         r"<link\b[^>]*\bhref=\"([^\"]+)\"|url\(([^)]+)\)|@import\s+['\"]([^'\"]+)")
    pages = list((tmp_path / "site").rglob("*.html")) + list((tmp_path / "site").rglob("*.css"))
    assert len(pages) > 40
    for page in pages:
        for match in fetched.finditer(page.read_text()):
            address = next(g for g in match.groups() if g).strip("'\"")
            assert not re.match(r"(https?:)?//", address), f"{page.name}: {address}"

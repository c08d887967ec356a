"""MkDocs hook: the reference pages written from the code at build time, so they cannot drift.

- `reference/problem-schema.md` and `reference/study-schema.md`: every table of a problem file
  (`toldesign.model.schema.ProblemFile`) and of a study file (`toldesign.model.study.StudyFile`)
  with its keys, their types (a quantity's kind: a length or an angle takes a unit), defaults
  and constraints, from the pydantic models themselves; beside them the JSON Schemas
  (`model_json_schema()`) as files, for an editor;
- `reference/http-api.md` and `reference/openapi.json`: the service's routes, their queries,
  bodies and answers, from the FastAPI app's own `openapi()` (the document `/docs` serves),
  rendered here as plain tables: nothing to load from another host;
- a command's reference where its page says `<!-- click: NAME -->`: usage, help and every
  option with its default, from click's command tree itself;
- `changelog.md`: CHANGELOG.md as it is.

Used by mkdocs.yml (`hooks:`); `tests/test_docs.py` renders them too.
"""

import json
import re
import types
import typing
from pathlib import Path

from pydantic import BaseModel
from pydantic_core import PydanticUndefined

ROOT = Path(__file__).resolve().parent.parent


# --- pydantic models -> Markdown -------------------------------------------------------------

def _quantities() -> dict:
    """The annotated quantity types, named for a reader (they are floats once read)."""
    from toldesign.model import schema

    return {schema.Length: "length", schema.Angle: "angle",
            schema.PositiveLength: "length > 0", schema.PositiveAngle: "angle > 0"}


def _anchor(model: type) -> str:
    return model.__name__.lower()


def type_text(annotation, quantities: dict) -> str:
    """A field's type for a reader: `length` for a quantity (a number in SI, or a string with
    its unit), `"a" | "b"` for a choice, `[x, y, z]` for a fixed list, links to tables."""
    for known, name in quantities.items():
        if annotation == known:
            return f"{name} (number in SI, or a string with a unit)"
    origin, args = typing.get_origin(annotation), typing.get_args(annotation)
    if origin is typing.Annotated:
        return type_text(args[0], quantities)
    if origin in (typing.Union, types.UnionType):
        parts = [type_text(a, quantities) for a in args if a is not type(None)]
        return " or ".join(dict.fromkeys(parts))
    if origin is typing.Literal:
        return " \\| ".join(f'`"{a}"`' if isinstance(a, str) else f"`{a}`" for a in args)
    if origin is tuple:
        if len(args) == 2 and args[1] is Ellipsis:
            return f"list of {type_text(args[0], quantities)}"
        inner = [type_text(a, quantities) for a in args]
        if len(set(inner)) == 1:
            return f"[{len(inner)} x {inner[0]}]"
        return "[" + ", ".join(inner) + "]"
    if origin in (list, typing.List):  # noqa: UP006 - whichever spelling the model used
        return f"list of {type_text(args[0], quantities)}" if args else "list"
    if origin is dict:
        return f"table of {type_text(args[1], quantities)}" if args else "table"
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return f"[{annotation.__name__}](#{_anchor(annotation)})"
    if annotation is typing.Any:
        return "any"
    names = {str: "string", float: "number", int: "integer", bool: "boolean", dict: "table",
             list: "list"}
    return names.get(annotation, getattr(annotation, "__name__", str(annotation)))


def field_type(field, quantities: dict) -> str:
    """A field's type; a quantity field's annotation is flattened by pydantic into `float`
    and its validators, so the kind is read from the validator (and `> 0` from its bound)."""
    kinds = {typing.get_args(alias)[1].func: name for alias, name in quantities.items()
             if name in ("length", "angle")}
    for item in field.metadata:
        kind = kinds.get(getattr(item, "func", None))
        if kind:
            positive = any(getattr(m, "gt", None) == 0 for m in field.metadata)
            return f"{kind}{' > 0' if positive else ''} (number in SI, or a string with a unit)"
    return type_text(field.annotation, quantities)


def _models_in(annotation) -> list[type]:
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return [annotation]
    return [m for a in typing.get_args(annotation) for m in _models_in(a)]


def _where(root: type) -> dict[type, str]:
    """Each model reachable from `root` -> the TOML table it is first met at."""
    found, queue = {root: "(top level)"}, [(root, "")]
    while queue:
        model, path = queue.pop(0)
        for name, field in model.model_fields.items():
            key = field.alias or name
            for inner in _models_in(field.annotation):
                if inner in found:
                    continue
                listed = typing.get_origin(field.annotation) in (list, tuple) or any(
                    typing.get_origin(a) in (list, tuple)
                    for a in typing.get_args(field.annotation))
                where = f"{path}.{key}" if path else key
                found[inner] = f"[[{where}]]" if listed else f"[{where}]"
                queue.append((inner, where))
    return found


def _default(field) -> str:
    if field.default_factory is not None:
        value = field.default_factory()
    elif field.default is PydanticUndefined:
        return "required"
    else:
        value = field.default
    if isinstance(value, BaseModel):
        return "its defaults"
    if value is None:
        return "none"
    return f"`{json.dumps(value)}`"


CONSTRAINTS = {"minimum": ">= {}", "maximum": "<= {}", "exclusiveMinimum": "> {}",
               "exclusiveMaximum": "< {}", "minItems": "at least {} items",
               "maxItems": "at most {} items", "minLength": "at least {} characters",
               "maxLength": "at most {} characters", "pattern": "matches `{}`"}


def _constraints(schema: dict) -> str:
    """The JSON Schema's bounds on one property, however deep in its `anyOf`."""
    out = []
    for key, text in CONSTRAINTS.items():
        if key in schema and not (key == "minItems" and schema.get("maxItems") == schema[key]):
            out.append(text.format(schema[key]))
    for part in schema.get("anyOf", []):
        out += [c for c in _constraints(part).split("; ") if c and c not in out]
    return "; ".join(out)


def models_page(root: type, title: str, intro: str) -> str:
    """One section per table reachable from `root`, in the order they are met."""
    quantities, where = _quantities(), _where(root)
    defs = root.model_json_schema().get("$defs", {})
    lines = [f"# {title}", "", intro, ""]
    for model, path in where.items():
        props = (root.model_json_schema() if model is root
                 else defs.get(model.__name__, {})).get("properties", {})
        lines += [f"## {model.__name__} {{#{_anchor(model)}}}", "",
                  f"Table: `{path}`." if model is not root else "The file's top level.", ""]
        doc = (model.__doc__ or "").strip()
        if doc and model.__doc__ is not BaseModel.__doc__:
            lines += [" ".join(doc.split()), ""]
        extra = model.model_config.get("extra")
        if extra == "forbid":
            lines += ["Unknown keys are refused.", ""]
        lines += ["| key | type | default | constraints |", "|---|---|---|---|"]
        for name, field in model.model_fields.items():
            key = field.alias or name
            typed = field_type(field, quantities)
            lines.append(f"| `{key}` | {typed} | {_default(field)} | "
                         f"{_constraints(props.get(key, {})).replace('|', chr(92) + '|')} |")
        lines.append("")
    return "\n".join(lines)


def problem_schema_page() -> str:
    from toldesign.model.schema import ProblemFile

    return models_page(ProblemFile, "Problem-file schema", (
        "Written from `toldesign.model.schema` when the site is built: every table a problem "
        "file may hold, and each key's type and default. What the keys mean, with an annotated "
        "file: [Problem files](problem-files.md). As a JSON Schema, for an editor: "
        "[problem-file.schema.json](problem-file.schema.json) (a quantity is a number there; "
        "a string with a unit is accepted too)."))


def study_schema_page() -> str:
    from toldesign.model.study import StudyFile

    return models_page(StudyFile, "Study-file schema", (
        "Written from `toldesign.model.study` when the site is built. What a study does: "
        "[Design studies](../guides/studies.md); the command: "
        "[toldesign study](../commands/study.md). As a JSON Schema: "
        "[study-file.schema.json](study-file.schema.json)."))


# --- OpenAPI -> Markdown -----------------------------------------------------------------------

def openapi_document() -> dict:
    from toldesign.app.service.app import create_app

    return create_app().openapi()


def _schema_text(schema: dict) -> str:
    if "$ref" in schema:
        name = schema["$ref"].rsplit("/", 1)[-1]
        return f"[{name}](#{name.lower()})"
    if "anyOf" in schema:
        parts = [_schema_text(s) for s in schema["anyOf"] if s.get("type") != "null"]
        return " or ".join(dict.fromkeys(parts))
    if "enum" in schema:
        return " \\| ".join(f"`{json.dumps(v)}`" for v in schema["enum"])
    if schema.get("type") == "array":
        return f"list of {_schema_text(schema.get('items', {}))}"
    if schema.get("type") == "object" and "additionalProperties" in schema \
            and isinstance(schema["additionalProperties"], dict):
        return f"table of {_schema_text(schema['additionalProperties'])}"
    return schema.get("type", "any")


def _one_line(text: str) -> str:
    """A description on one table line: its pipes escaped, and its brackets outside code
    spans (`values[j][i]` would read as a Markdown reference)."""
    parts = " ".join(str(text).split()).replace("|", "\\|").split("`")
    return "`".join(p if i % 2 else p.replace("[", "\\[").replace("]", "\\]")
                    for i, p in enumerate(parts))


def http_page(document: dict) -> str:
    lines = ["# HTTP API", "",
             "Written from the service's own OpenAPI document (`create_app().openapi()`, what "
             "`/docs` and `/redoc` show on a running server) when the site is built; the "
             f"document itself: [openapi.json](openapi.json). Version {document['info']['version']}"
             " of the OpenAPI description of toldesign's routes. How to run the service, keys, "
             "jobs and limits: [HTTP service](service.md).", "",
             _one_line(document["info"].get("description", "")), ""]
    for path, methods in document["paths"].items():
        for method, operation in methods.items():
            lines += [f"## {method.upper()} `{path}`", "", _one_line(operation.get("summary", "")),
                      ""]
            if operation.get("description"):
                lines += [operation["description"].strip(), ""]
            if operation.get("security"):
                lines += ["Needs an API key when the server requires keys "
                          "(`Authorization: Bearer KEY`).", ""]
            params = operation.get("parameters", [])
            if params:
                lines += ["| parameter | in | type | required | description |",
                          "|---|---|---|---|---|"]
                for p in params:
                    lines.append(f"| `{p['name']}` | {p['in']} | {_schema_text(p['schema'])} | "
                                 f"{'yes' if p.get('required') else 'no'} | "
                                 f"{_one_line(p.get('description', ''))} |")
                lines.append("")
            body = operation.get("requestBody")
            if body:
                kinds = ", ".join(f"`{k}`" for k in body.get("content", {}))
                schemas = {_schema_text(c.get("schema", {}))
                           for c in body.get("content", {}).values()}
                lines += [f"Body ({kinds}): {' or '.join(sorted(schemas))}"
                          f"{'' if body.get('required') else ' (optional)'}.", ""]
            lines += ["| answer | description | body |", "|---|---|---|"]
            for code, response in operation.get("responses", {}).items():
                content = response.get("content", {})
                shown = ", ".join(sorted({_schema_text(c.get("schema", {}))
                                          for c in content.values()})) or "none"
                lines.append(f"| {code} | {_one_line(response.get('description', ''))} | "
                             f"{shown} |")
            lines.append("")
    lines += ["## Schemas", "",
              "The bodies' and answers' schemas. `ProblemFile` and `StudyFile` are a problem "
              "and a study file as JSON: see [Problem-file schema](problem-schema.md) and "
              "[Study-file schema](study-schema.md) for their tables.", ""]
    for name, schema in sorted(document.get("components", {}).get("schemas", {}).items()):
        lines += [f"### {name} {{#{name.lower()}}}", ""]
        if schema.get("description"):
            lines += [_one_line(schema["description"]), ""]
        props = schema.get("properties", {})
        if props:
            required = set(schema.get("required", []))
            lines += ["| field | type | required |", "|---|---|---|"]
            lines += [f"| `{k}` | {_schema_text(v)} | {'yes' if k in required else 'no'} |"
                      for k, v in props.items()]
        else:
            lines.append(f"Type: {_schema_text(schema)}.")
        lines.append("")
    return "\n".join(lines)


# --- click's command tree -> Markdown --------------------------------------------------------

CLICK_MARK = re.compile(r"^<!-- click: ([\w -]+) -->$", re.M)


def command_of(path: str):
    """The click command `toldesign PATH` (`keys add`), with its context."""
    import click

    from toldesign.app.cli import cli

    ctx, command = click.Context(cli, info_name="toldesign"), cli
    for name in path.split():
        command = command.commands[name]
        ctx = click.Context(command, info_name=name, parent=ctx)
    return command, ctx


def _default_text(param, ctx) -> str:
    if param.is_flag and not param.count:
        return "off" if not param.get_default(ctx, call=False) else "on"
    value = param.get_default(ctx, call=False)
    if value is None or value == () or callable(value):
        return ""
    if param.multiple and isinstance(value, list | tuple):
        return ", ".join(f"`{v}`" for v in value)
    return f"`{value}`"


def command_page(path: str, level: int = 2) -> str:
    """A command's usage, help and every option (name, value, default, help) from click."""
    import click

    command, ctx = command_of(path)
    lines = [f"{'#' * level} toldesign {path}", "",
             f"```text\n{command.get_usage(ctx)}\n```", ""]
    if command.help:
        lines += [click.unstyle(command.help).strip().replace("\b\n", ""), ""]
    options = [p for p in command.get_params(ctx) if isinstance(p, click.Option) and not p.hidden]
    if options:
        lines += ["| option | value | default | what it does |", "|---|---|---|---|"]
        for p in options:
            names = ", ".join(f"`{n}`" for n in p.opts + p.secondary_opts)
            value = "" if p.is_flag else f"`{p.make_metavar(ctx)}`"
            if p.multiple:
                value += " (repeatable)"
            help_text = _one_line(p.help or "")
            lines.append(f"| {names} | {value} | {_default_text(p, ctx)} | {help_text} |")
        lines.append("")
    if isinstance(command, click.Group):
        for name in command.commands:
            lines += [command_page(f"{path} {name}", level + 1), ""]
    return "\n".join(lines)


# --- the hook ----------------------------------------------------------------------------------

def generated_pages() -> dict[str, str]:
    """Site path -> content of every page and file written at build time."""
    from toldesign.model.schema import ProblemFile
    from toldesign.model.study import StudyFile

    document = openapi_document()
    return {
        "reference/problem-schema.md": problem_schema_page(),
        "reference/study-schema.md": study_schema_page(),
        "reference/problem-file.schema.json": json.dumps(ProblemFile.model_json_schema(),
                                                         indent=1) + "\n",
        "reference/study-file.schema.json": json.dumps(StudyFile.model_json_schema(),
                                                       indent=1) + "\n",
        "reference/http-api.md": http_page(document),
        "reference/openapi.json": json.dumps(document, indent=1) + "\n",
        "changelog.md": (ROOT / "CHANGELOG.md").read_text(),
    }


def on_page_markdown(markdown, page, config, files):
    """`<!-- click: NAME -->` on a command's page: its reference, from click."""
    return CLICK_MARK.sub(lambda m: command_page(m.group(1).strip()), markdown)


def on_files(files, config):
    from mkdocs.structure.files import File

    for path, content in generated_pages().items():
        files.append(File.generated(config, path, content=content))
    return files

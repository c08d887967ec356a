"""A request's problem (or study): read, parsed, refused if it names a file, validated and
held to the limits, on the event loop (all cheap) before any worker sees it.

The body is JSON (the problem file's schema, `ProblemFile`) or TOML text (``Content-Type:
application/toml``), or none with ``?problem=NAME`` for a bundled problem. It must arrive
whole within `body_seconds` (408 otherwise: a client that sends half a body holds no
connection for long) and be at most `max_body_bytes` (413). A client that goes away while
it sends is no error of the server's: `ClientGone`, logged as such.
"""

import asyncio
import copy
import functools
import json
import math
import tomllib

from fastapi import Request
from pydantic import ValidationError
from starlette.requests import ClientDisconnect

from ...errors import InputError
from ...kinematics.workspace import IN_MEMORY
from ...model import bundled, loader, task_specs
from ...model.schema import ProblemFile
from ...model.semantics import as_semantics
from ...model.study import StudyFile
from .errors import ServiceError, refused
from .settings import Settings
from .store import Caller

__all__ = ["ClientGone", "job_options_checked", "problem", "read_body", "study"]

TOML_TYPES = ("application/toml", "text/toml", "application/x-toml")
STUDY_BYTES = 64  # a study job's points may hold at most this many bodies' worth of problems


class ClientGone(Exception):
    """The client closed its connection before its body arrived."""


async def read_body(request: Request, settings: Settings) -> bytes:
    cap = settings.max_body_bytes
    length = request.headers.get("content-length")
    too_large = ServiceError(413, "too-large", f"the body is larger than {cap:,} bytes, this "
                                               "service's cap (--max-body-bytes, "
                                               "TOLDESIGN_MAX_BODY_BYTES)")
    if length is not None and length.isdigit() and int(length) > cap:
        raise too_large
    chunks, size = [], 0
    try:
        async with asyncio.timeout(settings.body_seconds):
            async for chunk in request.stream():
                size += len(chunk)
                if size > cap:
                    raise too_large
                chunks.append(chunk)
    except TimeoutError:
        raise ServiceError(408, "body-timeout", f"the body did not arrive within "
                                                f"{settings.body_seconds:g} s, this "
                                                "service's limit (--body-seconds, "
                                                "TOLDESIGN_BODY_SECONDS)",
                           headers={"Connection": "close"}) from None
    except ClientDisconnect:
        raise ClientGone from None
    return b"".join(chunks)


def parse(body: bytes, content_type: str) -> dict:
    kind = content_type.split(";")[0].strip().lower()
    if kind in TOML_TYPES:
        try:
            data = tomllib.loads(body.decode("utf-8").removeprefix("\ufeff"))
        except UnicodeDecodeError:
            raise refused("", "the TOML body is not UTF-8 text") from None
        except tomllib.TOMLDecodeError as exc:
            raise refused("", f"invalid TOML: {exc}") from None
        except RecursionError:
            raise refused("", "invalid TOML: nested too deeply to read") from None
    elif kind in ("application/json", "") or kind.endswith("+json"):
        try:
            data = json.loads(body)
        except (UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise refused("", f"invalid JSON: {exc}") from None
        except RecursionError:
            raise refused("", "invalid JSON: nested too deeply to read") from None
    else:
        raise ServiceError(415, "unsupported-media-type",
                           f"the body must be a problem as JSON (application/json) or TOML "
                           f"(application/toml), not {kind}")
    if not isinstance(data, dict):
        raise refused("", f"the body must be a problem (a JSON object), not "
                          f"{type(data).__name__}")
    return data


def no_files(data: dict) -> None:
    """No request may make the server read a file: `extends` and a URDF path are refused."""
    if "extends" in data:
        raise refused("extends", "a problem sent to the service can name no file: send the "
                                 "whole problem, or name a bundled one with ?problem=NAME")
    robot = data.get("robot")
    if isinstance(robot, dict) and "urdf" in robot:
        raise refused("robot.urdf", "a problem sent to the service can name no file: send "
                                    "the URDF's XML itself as robot.urdf_text")
    workspace = data.get("workspace")
    for kind in ("poses", "trajectory"):  # CSV tables: inline only
        table = workspace.get(kind) if isinstance(workspace, dict) else None
        if isinstance(table, dict) and "file" in table:
            raise refused(f"workspace.{kind}.file", "a problem sent to the service can name "
                                                    "no file: send the table as `csv` text, "
                                                    "or `columns` and `rows`")


def validated(data: dict) -> ProblemFile:
    try:
        return ProblemFile.model_validate(data)
    except ValidationError as exc:
        first = loader._first_error(exc, "")
        detail = [{"loc": ["body", *e["loc"]], "msg": e["msg"], "type": e["type"]}
                  for e in exc.errors(include_url=False)]
        raise ServiceError(422, "input", str(first), detail) from None
    except RecursionError:
        raise refused("", "the problem is nested too deeply to read") from None


def samples_of(spec: ProblemFile, samples: int | None) -> tuple[str, int, str]:
    """The field that sets how many configurations the problem has, how many (at most, for
    a task workspace: its poses times the branches they may resolve to), and what they are."""
    if spec.workspace.task is not None:
        try:
            return task_specs.at_most(spec.workspace, samples)
        except InputError as exc:  # a path that cannot be made: named as the loader does
            raise refused(exc.field, exc.message) from None
    if samples is not None:
        return "samples", samples, "samples"
    if spec.workspace.configurations is not None:
        return ("workspace.configurations", len(spec.workspace.configurations),
                "configurations")
    return "workspace.samples", spec.workspace.samples or 500, "samples"


def held_to_limits(spec: ProblemFile, settings: Settings, samples: int | None,
                   caller: Caller) -> None:
    """The service's caps (422 naming the field and the cap), then the key's (429)."""
    def over(field: str, count: int, cap: int, what: str, flag: str):
        if count > cap:
            raise refused(field, f"{count:,} {what} is more than {cap:,}, this service's cap "
                                 f"(--{flag}, TOLDESIGN_{flag.upper().replace('-', '_')})")

    field, count, what = samples_of(spec, samples)
    where = "query" if field == "samples" else "body"
    if count > settings.max_samples:
        raise refused(field, f"{count:,} {what} is more than {settings.max_samples:,}, this "
                             "service's cap (--max-samples, TOLDESIGN_MAX_SAMPLES)",
                      where=where)
    over("robot.joints", len(spec.robot.joints), settings.max_joints, "joints", "max-joints")
    over("tolerances.geometric", len(spec.tolerances.geometric), settings.max_joints,
         "geometric contributors", "max-joints")
    over("envelopes", len(spec.envelopes), settings.max_envelopes, "envelopes",
         "max-envelopes")
    if caller.max_samples is not None and count > caller.max_samples:
        raise refused(field, f"{count:,} {what} is more than {caller.max_samples:,}, the "
                             f"quota of key {caller.name!r} (toldesign keys add "
                             "--max-samples)", kind="quota", status=429, where=where)


@functools.cache
def _bundled(name: str) -> dict:
    return loader.self_contained(bundled.bundled_problems()[name])


def named(name: str) -> dict:
    """A bundled problem's tables (a copy), for ``?problem=NAME``."""
    if name not in bundled.bundled_problems():
        raise refused("problem", f"no bundled problem {name!r}; GET /v1/problems lists "
                                 "them", where="query")
    return copy.deepcopy(_bundled(name))


async def problem(request: Request, settings: Settings, samples: int | None,
                  caller: Caller, name: str | None = None) -> dict:
    """The request's problem as plain data, checked: the body, or bundled `name`."""
    body = await read_body(request, settings)
    if name is not None:
        if body.strip():
            raise refused("problem", "give a problem either as the body or as ?problem=NAME, "
                                     "not both", where="query")
        data = named(name)
    else:
        if not body.strip():
            raise refused("", "the body is empty: send a problem (JSON or TOML), or name a "
                              "bundled one with ?problem=NAME")
        data = parse(body, request.headers.get("content-type", "application/json"))
        no_files(data)
    held_to_limits(validated(data), settings, samples, caller)
    return data


def job_options_checked(data: dict, semantics: str | None, certify: bool,
                        samples: int | None) -> None:
    """A solve job's options refused before its 202 where its worker would refuse them: a
    certification of a streamed workspace, or under a semantics that has none; a catalogue
    choice over a streamed one."""
    spec = ProblemFile.model_validate(data)
    field, count, _ = samples_of(spec, samples)
    if spec.workspace.task is not None:
        return  # poses resolved by IK: the worker knows what certifying them takes
    if spec.workspace.method == "grid" and field != "workspace.configurations":
        # floor(count^(1/N))^N configurations, N the moving joints: at least as many as
        # with every joint listed moving (a URDF's are known once it is read: left to it)
        joints = len(spec.robot.joints)
        count = math.floor(count ** (1 / joints) + 1e-9) ** joints if joints else 0
    streamed = field != "workspace.configurations" and count > IN_MEMORY
    where = "query" if field == "samples" else "body"
    if certify and streamed:
        raise refused("certify", f"certify a workspace of at most {IN_MEMORY:,} samples "
                                 f"({field} is {count:,}): the continuous search makes more "
                                 "samples unnecessary", where="query")
    chosen = semantics or spec.allocation.semantics
    if certify and not as_semantics(chosen).certifiable:
        raise refused("certify", f"certification supports worst-case, paper and abs-bound "
                                 f"semantics, not {chosen}", where="query")
    if streamed and spec.allocation.catalogues:
        raise refused(field, f"a catalogue choice is solved over at most {IN_MEMORY:,} "
                             "samples held at once", where=where)


def study(data: dict, size: int, settings: Settings, caller: Caller):
    """The study of a job's body (`size` bytes), every point validated and held to the
    limits (a point that names a file is refused by `build_study`, which reads none without
    a path). Before any point is built: at most `max_study_points` points, and at most
    STUDY_BYTES x `max_body_bytes` of problems in all (each point holds a copy of its
    problem: 1000 points of a 1 MB problem would be 1 GB and minutes of validation)."""
    from ...model.study import build_study

    try:
        spec = StudyFile.model_validate(data)
    except ValidationError as exc:
        first = loader._first_error(exc, "")
        raise refused(first.field, first.message) from None
    except RecursionError:
        raise refused("", "the study is nested too deeply to read") from None
    count = spec.count()
    if count > settings.max_study_points:
        raise refused(spec.counted, f"make {count:,} points, more than "
                                    f"{settings.max_study_points:,}, this service's cap "
                                    "(--max-study-points, TOLDESIGN_MAX_STUDY_POINTS)")
    if count * size > STUDY_BYTES * settings.max_body_bytes:
        raise refused(spec.counted, f"{count:,} points of a {size:,}-byte study would hold "
                                    f"{count * size / 2**20:,.0f} MiB of problems, more than "
                                    f"{STUDY_BYTES} bodies' worth (--max-body-bytes): "
                                    "send fewer points, or run it with toldesign study")

    def limited(k: int, spec: ProblemFile) -> None:
        try:
            held_to_limits(spec, settings, None, caller)
        except ServiceError as exc:
            exc.message = f"point {k}: {exc.message}"
            for d in exc.detail:
                d["loc"] = ["body", "points", k, *d["loc"][1:]]
            raise

    try:
        return build_study(data, check=limited)
    except InputError as exc:
        raise refused(exc.field, exc.message) from None
    except RecursionError:
        raise refused("", "the study is nested too deeply to read") from None
